//! `actemu model …`: inspect Flixan data sets and write their systems.

use std::fmt::Write as _;
use std::process::ExitCode;

use anyhow::{Context, bail};

use actemu_lti::{Mode, StepOptions};
use actemu_models::{
    ActuatorData, ActuatorModel, InpFile, QdrSystem, function_name, read_inp, to_matlab,
};

use actemu_runtime::Exit;

use crate::cli::{ModelCommand, QdrArgs, Select};

/// Runs one `model` subcommand. Every way it can fail comes from its input
/// (the file, the title, `--dt`): the error is printed and the exit code is
/// 2 ([`Exit::BadInput`]).
pub fn run(cmd: ModelCommand) -> anyhow::Result<ExitCode> {
    match run_model(cmd) {
        Ok(code) => Ok(code),
        Err(e) => {
            eprintln!("error: {}", crate::error_text(&e));
            Ok(Exit::BadInput.into())
        }
    }
}

fn run_model(cmd: ModelCommand) -> anyhow::Result<ExitCode> {
    match cmd {
        ModelCommand::List { file } => {
            let f = read_inp(&file)?;
            print!("{}", list(&f)?);
        }
        ModelCommand::Show(a) => {
            let (f, i) = select(&a.select)?;
            print!("{}", show(&f, &f.data_sets[i])?);
        }
        ModelCommand::Qdr(a) => print!("{}", qdr(&a)?),
        ModelCommand::Matlab(a) => {
            let (f, i) = select(&a.select)?;
            let d = &f.data_sets[i];
            let m = d.build()?;
            let sys = system(&m, a.dt)?;
            let name = a.name.unwrap_or_else(|| {
                let from_file = f
                    .matlab
                    .iter()
                    .find(|c| c.title == d.title)
                    .map(|c| c.m_file.as_str());
                function_name(from_file.unwrap_or(&d.title))
            });
            print!("{}", to_matlab(&sys, &name));
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Reads the file and finds the data set, or says which titles there are.
fn select(s: &Select) -> anyhow::Result<(InpFile, usize)> {
    let f = read_inp(&s.file)?;
    match f.data_sets.iter().position(|d| d.title == s.title) {
        Some(i) => Ok((f, i)),
        None => bail!(
            "{}: no data set titled \"{}\"; the file has:\n  {}",
            s.file.display(),
            s.title,
            f.titles().join("\n  ")
        ),
    }
}

/// The continuous system, or its ZOH discretization.
fn system(m: &ActuatorModel, dt: Option<f64>) -> anyhow::Result<QdrSystem> {
    Ok(match dt {
        None => QdrSystem::continuous(m.title(), &m.data.comments, &m.ss),
        Some(dt) => {
            let disc =
                m.ss.discretize(dt)
                    .with_context(|| format!("discretizing \"{}\" at dt = {dt} s", m.title()))?;
            QdrSystem::discrete(m.title(), &m.data.comments, &disc)
        }
    })
}

fn qdr(a: &QdrArgs) -> anyhow::Result<String> {
    let f = read_inp(&a.file)?;
    let sets: Vec<&ActuatorData> = match &a.title {
        Some(t) => vec![f.get(t).with_context(|| {
            format!(
                "{}: no data set titled \"{t}\"; the file has:\n  {}",
                a.file.display(),
                f.titles().join("\n  ")
            )
        })?],
        None => f.data_sets.iter().collect(),
    };
    let mut out = String::new();
    for d in sets {
        let m = d.build()?;
        if let Err(e) = m.require_stable() {
            eprintln!("warning: {e}");
        }
        out.push_str(&system(&m, a.dt)?.to_qdr());
        out.push('\n');
    }
    Ok(out)
}

/// The widest the TITLE column of `model list` gets.
const MAX_TITLE_COLUMN: usize = 80;

fn list(f: &InpFile) -> anyhow::Result<String> {
    let mut s = String::new();
    // A longer title overflows its column rather than widening it: a width
    // from the file would otherwise reach the formatter's limit (a title of
    // 65,536 characters made `{:w$}` panic).
    let w = f
        .data_sets
        .iter()
        .map(|d| d.title.chars().count())
        .max()
        .unwrap_or(5)
        .clamp(5, MAX_TITLE_COLUMN);
    let _ = writeln!(s, "{:w$}  {:24}  {:>6}  STABLE", "TITLE", "TYPE", "STATES");
    for d in &f.data_sets {
        let m = d.build()?;
        let stable = match m.require_stable() {
            Ok(()) => "yes".to_string(),
            Err(e) => {
                let ev: Vec<String> = e
                    .eigenvalues
                    .iter()
                    .map(|e| format!("{:.2}{:+.2}j", e.re, e.im))
                    .collect();
                format!("NO ({})", ev.join(", "))
            }
        };
        let _ = writeln!(
            s,
            "{:w$}  {:24}  {:>6}  {stable}",
            d.title,
            d.kind().inp_name(),
            m.ss.n_states()
        );
    }
    Ok(s)
}

fn show(f: &InpFile, d: &ActuatorData) -> anyhow::Result<String> {
    let m = d.build()?;
    let mut s = String::new();
    let _ = writeln!(s, "{}", d.title);
    let place = d
        .source
        .as_ref()
        .map(|src| format!(" ({}:{})", f.path.display(), src.line))
        .unwrap_or_default();
    let _ = writeln!(s, "  type: {}{place}", d.kind().inp_name());
    for c in &d.comments {
        let _ = writeln!(s, "  ! {c}");
    }
    let _ = writeln!(s, "\nParameters");
    let _ = writeln!(
        s,
        "  {:6} {:>14}  {:18} description",
        "symbol", "value", "units"
    );
    let _ = writeln!(
        s,
        "  {:6} {:>14}  {:18} compensator",
        "C(s)",
        d.compensator.inp_value(),
        ""
    );
    for (spec, v) in d.kind().specs().iter().zip(d.params.values()) {
        let _ = writeln!(
            s,
            "  {:6} {:>14}  {:18} {}",
            spec.symbol,
            format!("{v}"),
            spec.units,
            spec.description
        );
    }
    if let Some(k) = m.stiffness {
        let _ = writeln!(s, "\nDerived stiffnesses");
        let _ = writeln!(s, "  KT = {:.6e} lb/ft  (total, in series)", k.kt);
        let _ = writeln!(
            s,
            "  KL = {:.6e} lb/ft  (load + backup: what the sensor cannot see)",
            k.kl
        );
        let _ = writeln!(s, "  KT/KL = {:.6}", k.kt / k.kl);
    }
    let _ = writeln!(s, "\nStates ({})", m.ss.n_states());
    for (i, n) in m.ss.state_names().iter().enumerate() {
        let _ = writeln!(s, "  {:2}  {n}", i + 1);
    }
    let _ = writeln!(s, "\nContinuous system");
    s.push_str(&QdrSystem::continuous(m.title(), &d.comments, &m.ss).to_qdr());

    let _ = writeln!(s, "\nEigenvalues");
    let _ = writeln!(
        s,
        "  {:>28}  {:>12}  {:>9}  {:>10}",
        "lambda (rad/s)", "wn (rad/s)", "zeta", "f (Hz)"
    );
    for e in m.eigenvalues() {
        let mode = Mode::from_eigenvalue(e);
        let _ = writeln!(
            s,
            "  {:>28}  {:>12.4}  {:>9.4}  {:>10.4}",
            format!("{:.4} {:+.4}j", e.re, e.im),
            mode.wn_rad_s,
            mode.zeta,
            mode.hz
        );
    }
    for j in m.decoupled_states() {
        let _ = writeln!(
            s,
            "  (state {} \"{}\" feeds nothing: its eigenvalue at 0 is not an instability)",
            j + 1,
            m.ss.state_names()[j]
        );
    }
    match m.require_stable() {
        Ok(()) => {
            let _ = writeln!(s, "  stable");
        }
        Err(e) => {
            let _ = writeln!(s, "  UNSTABLE: {e}");
        }
    }

    let sys = m.coupled_system();
    let _ = writeln!(s, "\nDC gains");
    match sys.dc_gain() {
        Ok(g) => {
            let _ = writeln!(s, "  delta/delta_c = {:.6}", g[(0, 0)]);
            let _ = writeln!(s, "  delta/TL      = {:.6e} rad per torque unit", g[(0, 1)]);
        }
        Err(e) => {
            let _ = writeln!(s, "  n/a: {e}");
        }
    }
    if m.is_stable() {
        match sys.bandwidth_rad_s(0, 0, 1e-2, 1e5) {
            // Built models have finite matrices and eigenvalues; these
            // two guards keep a result of the analysis that overflowed
            // anyway from printing as NaN.
            Ok(Some(w)) if !w.is_finite() => {
                let _ = writeln!(s, "\nBandwidth: n/a: not finite");
            }
            Ok(Some(w)) => {
                let _ = writeln!(
                    s,
                    "\nBandwidth (-3 dB of delta/delta_c): {w:.3} rad/s ({:.3} Hz)",
                    w / std::f64::consts::TAU
                );
            }
            Ok(None) => {
                let _ = writeln!(s, "\nBandwidth (-3 dB of delta/delta_c): above 1e5 rad/s");
            }
            Err(e) => {
                let _ = writeln!(s, "\nBandwidth: n/a: {e}");
            }
        }
        match sys.step_info(0, 0, StepOptions::default()) {
            Ok(i)
                if ![
                    i.rise_time_s,
                    i.overshoot_pct,
                    i.peak_time_s,
                    i.settling_time_s,
                    i.final_value,
                ]
                .iter()
                .all(|v| v.is_finite()) =>
            {
                let _ = writeln!(s, "Step: n/a: the response is not finite");
            }
            Ok(i) => {
                let _ = writeln!(
                    s,
                    "Step delta_c -> delta: rise (10-90 %) {:.4} s, overshoot {:.2} %, peak {:.4} s, settling (2 %) {:.4} s, final {:.6}",
                    i.rise_time_s, i.overshoot_pct, i.peak_time_s, i.settling_time_s, i.final_value
                );
            }
            Err(e) => {
                let _ = writeln!(s, "Step: n/a: {e}");
            }
        }
    } else {
        let _ = writeln!(s, "\nBandwidth and step response: n/a (unstable)");
    }
    Ok(s)
}
