//! `actemu plot step|bode|pzmap`: the linear models' command response
//! δ/δc, drawn with the numbers of `actemu model show` (bandwidth, step
//! metrics, modes) and the margins of the equivalent unity-feedback loop.

use std::path::PathBuf;

use anyhow::{Context, bail};

use actemu_lti::{Complex, Margins, Mode, StateSpace, StepOptions};
use actemu_models::{ActuatorModel, read_inp};
use actemu_plot::{Corner, Figure, Marker, Panel, Scale, Series, Style};

use super::{NOTE_WIDTH, wrap};
use crate::cli::PlotModelArgs;

/// δc is input 0 and δ output 0 of every model.
const CMD: usize = 0;
const DELTA: usize = 0;

/// One curve: a legend label and the model's coupled system (the analysis
/// system of `model show`).
struct Curve {
    label: String,
    title: String,
    sys: StateSpace,
}

/// The models `a` names: data sets of an .Inp file, or a rig's actuators
/// (one curve per distinct model, labelled with its actuators).
fn curves(a: &PlotModelArgs) -> anyhow::Result<Vec<Curve>> {
    let is_rig = a
        .source
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"));
    let models: Vec<(String, ActuatorModel)> = if is_rig {
        if !a.title.is_empty() {
            bail!("--title selects data sets of an .Inp file; with a rig, use --actuator");
        }
        let rig = actemu_runtime::rig::load(&a.source).map_err(|errors| {
            let lines: Vec<String> = errors.0.iter().map(|e| e.to_string()).collect();
            anyhow::anyhow!("{}", lines.join("\n"))
        })?;
        for n in &a.actuator {
            if !rig.actuators.iter().any(|x| &x.name == n) {
                bail!(
                    "{}: no actuator named \"{n}\"; the rig has: {}",
                    a.source.display(),
                    rig.names().join(", ")
                );
            }
        }
        let mut by_title: Vec<(Vec<String>, ActuatorModel)> = Vec::new();
        for x in rig.actuators {
            if !a.actuator.is_empty() && !a.actuator.contains(&x.name) {
                continue;
            }
            match by_title
                .iter_mut()
                .find(|(_, m)| m.title() == x.model.title())
            {
                Some((names, _)) => names.push(x.name),
                None => by_title.push((vec![x.name], x.model)),
            }
        }
        by_title
            .into_iter()
            .map(|(names, m)| {
                let who = match names.len() {
                    1 | 2 => names.join(", "),
                    n => format!("{} and {} more", names[0], n - 1),
                };
                (format!("{who}: {}", m.title()), m)
            })
            .collect()
    } else {
        if !a.actuator.is_empty() {
            bail!("--actuator selects actuators of a rig file; with an .Inp file, use --title");
        }
        let f = read_inp(&a.source)?;
        let mut v = Vec::new();
        if a.title.is_empty() {
            for d in &f.data_sets {
                let m = d.build()?;
                if m.is_stable() {
                    v.push((d.title.clone(), m));
                }
            }
        } else {
            for t in &a.title {
                let d = f.get(t).with_context(|| {
                    format!(
                        "{}: no data set titled \"{t}\"; the file has:\n  {}",
                        a.source.display(),
                        f.titles().join("\n  ")
                    )
                })?;
                v.push((d.title.clone(), d.build()?));
            }
        }
        v
    };
    if models.is_empty() {
        bail!("{}: no stable model to draw", a.source.display());
    }
    Ok(models
        .into_iter()
        .map(|(label, m)| Curve {
            label,
            title: m.title().to_string(),
            sys: m.coupled_system(),
        })
        .collect())
}

/// The figure's title: the one model's, or how many.
fn title(what: &str, curves: &[Curve]) -> String {
    match curves {
        [c] => format!("{what} of δ/δc: {}", c.title),
        _ => format!("{what} of δ/δc: {} models", curves.len()),
    }
}

/// `plot step`.
pub fn step(a: &PlotModelArgs) -> anyhow::Result<PathBuf> {
    let curves = curves(a)?;
    let mut notes = Vec::new();
    // One time axis for all: long enough for the slowest to settle.
    let mut horizon = 0.0f64;
    for c in &curves {
        let auto = c.sys.step_response(CMD, DELTA, StepOptions::default());
        let auto_h = auto.as_ref().map(|r| r.dt_s * (r.y.len() - 1) as f64);
        match c.sys.step_info(CMD, DELTA, StepOptions::default()) {
            Ok(i) => {
                horizon = horizon.max(
                    (3.0 * i.settling_time_s)
                        .max(5.0 * i.rise_time_s)
                        .min(i.horizon_s),
                );
                notes.push(format!(
                    "{}: rise (10-90 %) {:.4} s, overshoot {:.2} %, peak {:.5} at {:.4} s, settling (2 %) {:.4} s, final {:.6}",
                    c.label, i.rise_time_s, i.overshoot_pct, i.peak, i.peak_time_s, i.settling_time_s, i.final_value
                ));
            }
            Err(e) => {
                horizon = horizon.max(*auto_h.as_ref().unwrap_or(&1.0));
                notes.push(format!("{}: {e}", c.label));
            }
        }
    }
    let mut panel = Panel::new("δ (rad) for δc = 1 rad");
    for c in &curves {
        let r = c
            .sys
            .step_response(
                CMD,
                DELTA,
                StepOptions {
                    horizon_s: Some(horizon),
                    dt_s: None,
                },
            )
            .with_context(|| format!("the step response of {}", c.label))?;
        panel = panel.series(Series::line(
            c.label.clone(),
            r.y.iter().enumerate().map(|(k, &y)| (k as f64 * r.dt_s, y)),
        ));
    }
    if let [c] = &curves[..]
        && let Ok(g) = c.sys.dc_gain()
    {
        let f = g[(DELTA, CMD)];
        panel = panel
            .hline(Marker::new(f * 1.02, "final ± 2 %"))
            .hline(Marker::new(f * 0.98, ""));
    }
    let fig = with_notes(
        Figure::new(title("Unit step response", &curves), "t (s)")
            .panel(panel.legend(Corner::LowerRight)),
        &notes,
    );
    actemu_plot::render(&fig, &a.out)?;
    Ok(a.out.clone())
}

/// The log-spaced sweep (200 points per decade) that covers every model's
/// modes a decade either side, within 0.01 to 1e6 rad/s.
fn sweep(curves: &[Curve]) -> anyhow::Result<Vec<f64>> {
    let mut lo = f64::INFINITY;
    let mut hi = 0.0f64;
    for c in curves {
        for l in c.sys.eigenvalues()? {
            let w = l.norm();
            if w > 0.0 {
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
    }
    if lo > hi {
        (lo, hi) = (1.0, 1.0);
    }
    let d0 = (lo / 10.0).log10().floor().max(-2.0);
    let d1 = (hi * 10.0).log10().ceil().min(6.0).max(d0 + 1.0);
    let n = ((d1 - d0) * 200.0) as usize;
    Ok((0..=n)
        .map(|k| 10f64.powf(d0 + (d1 - d0) * k as f64 / n as f64))
        .collect())
}

/// `plot bode`.
pub fn bode(a: &PlotModelArgs) -> anyhow::Result<PathBuf> {
    let curves = curves(a)?;
    let w = sweep(&curves)?;
    let mut mag = Panel::new("|δ/δc| (dB)");
    let mut phase = Panel::new("∠δ/δc (°)");
    let mut notes = Vec::new();
    for c in &curves {
        let pts = c
            .sys
            .frequency_response(CMD, DELTA, &w)
            .with_context(|| format!("the frequency response of {}", c.label))?;
        mag = mag.series(Series::line(
            c.label.clone(),
            pts.iter().map(|p| (p.w_rad_s, p.mag_db)),
        ));
        phase = phase.series(Series::line(
            c.label.clone(),
            pts.iter().map(|p| (p.w_rad_s, p.phase_deg)),
        ));
        let mut note = format!("{}:", c.label);
        match c.sys.bandwidth_rad_s(CMD, DELTA, 1e-2, 1e5) {
            Ok(Some(bw)) => {
                let hz = bw / std::f64::consts::TAU;
                note.push_str(&format!(" bandwidth (−3 dB) {bw:.2} rad/s ({hz:.2} Hz);"));
                mag = mag.vline(Marker::new(bw, format!("−3 dB {hz:.1} Hz")).coloured_as(&c.label));
            }
            Ok(None) => note.push_str(" bandwidth above 1e5 rad/s;"),
            Err(e) => note.push_str(&format!(" bandwidth n/a ({e});")),
        }
        // The resonance: the highest local maximum of |G| (not the dc
        // plateau's edge).
        let peak = pts
            .windows(3)
            .filter(|p| p[1].mag_db > p[0].mag_db && p[1].mag_db >= p[2].mag_db)
            .map(|p| p[1])
            .max_by(|x, y| x.mag_db.total_cmp(&y.mag_db));
        match peak {
            Some(p) => {
                let hz = p.w_rad_s / std::f64::consts::TAU;
                note.push_str(&format!(
                    " resonance peak {:.2} dB at {:.1} rad/s ({hz:.2} Hz);",
                    p.mag_db, p.w_rad_s
                ));
                mag = mag.vline(
                    Marker::new(p.w_rad_s, format!("peak {hz:.1} Hz")).coloured_as(&c.label),
                );
            }
            None => note.push_str(" no resonance peak;"),
        }
        let m = Margins::of_unity_feedback(&pts);
        note.push_str(" unity-feedback loop T/(1−T):");
        match (m.gain_margin_db, m.phase_crossover_rad_s) {
            (Some(g), Some(wp)) => note.push_str(&format!(" GM {g:.1} dB at {wp:.1} rad/s,")),
            _ => note.push_str(" GM ∞ (no −180° crossing in the sweep),"),
        }
        match (m.phase_margin_deg, m.gain_crossover_rad_s) {
            (Some(p), Some(wc)) => note.push_str(&format!(" PM {p:.1}° at {wc:.1} rad/s")),
            _ => note.push_str(" PM n/a (no 0 dB crossing)"),
        }
        notes.push(note);
    }
    if let [c] = &curves[..]
        && let Ok(g) = c.sys.dc_gain()
    {
        let db = 20.0 * g[(DELTA, CMD)].abs().log10() - 10.0 * 2f64.log10();
        mag = mag.hline(Marker::new(db, "−3 dB"));
    }
    let fig = with_notes(
        Figure::new(title("Bode plot", &curves), "ω (rad/s)")
            .x_scale(Scale::Log10)
            .panel(mag.legend(Corner::LowerLeft))
            .panel(phase.legend(Corner::LowerLeft)),
        &notes,
    );
    actemu_plot::render(&fig, &a.out)?;
    Ok(a.out.clone())
}

/// `plot pzmap`.
pub fn pzmap(a: &PlotModelArgs) -> anyhow::Result<PathBuf> {
    if let Some(r) = a.radius
        && !(r.is_finite() && r > 0.0)
    {
        bail!("--radius must be a finite number of rad/s > 0 (got {r})");
    }
    let curves = curves(a)?;
    let keep = |l: &Complex<f64>| a.radius.is_none_or(|r| l.norm() <= r);
    let mut panel = Panel::new("Im (rad/s)");
    let mut notes = Vec::new();
    for c in &curves {
        let poles = c.sys.eigenvalues()?;
        let zeros = c.sys.zeros(CMD, DELTA)?;
        let left_out = poles.iter().chain(&zeros).filter(|l| !keep(l)).count();
        panel = panel.series(Series::markers(
            format!("{} poles", c.label),
            Style::Crosses,
            poles.iter().filter(|l| keep(l)).map(|l| (l.re, l.im)),
        ));
        let mut z = Series::markers(
            format!("{} zeros", c.label),
            Style::Circles,
            zeros.iter().filter(|l| keep(l)).map(|l| (l.re, l.im)),
        );
        z.colour_of = Some(format!("{} poles", c.label));
        panel = panel.series(z);
        let modes: Vec<String> = poles
            .iter()
            .filter(|l| l.im >= 0.0)
            .map(|&l| {
                let m = Mode::from_eigenvalue(l);
                if l.im == 0.0 {
                    format!("{:.1}", l.re)
                } else {
                    format!("ωn {:.1} ζ {:.3} ({:.2} Hz)", m.wn_rad_s, m.zeta, m.hz)
                }
            })
            .collect();
        let zs: Vec<String> = zeros
            .iter()
            .filter(|l| l.im >= 0.0)
            .map(|l| {
                if l.im == 0.0 {
                    format!("{:.1}", l.re)
                } else {
                    format!("{:.1}±{:.1}j", l.re, l.im)
                }
            })
            .collect();
        notes.push(format!(
            "{}: poles {}; zeros {}{}",
            c.label,
            modes.join(", "),
            if zs.is_empty() {
                "none".to_string()
            } else {
                zs.join(", ")
            },
            if left_out > 0 {
                format!(
                    " ({left_out} beyond |s| = {} rad/s not drawn)",
                    a.radius.unwrap_or(0.0)
                )
            } else {
                String::new()
            }
        ));
    }
    let fig = with_notes(
        Figure::new(title("Poles (×) and zeros (○)", &curves), "Re (rad/s)").panel(panel),
        &notes,
    );
    actemu_plot::render(&fig, &a.out)?;
    Ok(a.out.clone())
}

fn with_notes(mut fig: Figure, notes: &[String]) -> Figure {
    for n in notes {
        for line in wrap(n, NOTE_WIDTH) {
            fig = fig.note(line);
        }
    }
    fig
}
