//! `actemu plot LOG.mcap|OUT.csv …`: a run's signals over model time, one
//! panel per signal and one line per actuator, its status flags as shaded
//! bands; several runs of one rig (a sweep's `--runs`) drawn together, a
//! line each, or from [`ENVELOPE_FROM`] runs on their envelope (min and
//! max at each tick). The log is read by `actemu-mcap`'s strict reader (a damaged or
//! unfinished log is refused: recover it first), the CSV by the core's
//! `csv_cells` (the columns of `sim --out`, `--states` included).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};

use actemu_core::{Flags, csv_cells};
use actemu_plot::{Band, Figure, Panel, Series};

use crate::cli::PlotRunArgs;

/// A run as columns: model time, and per actuator its signals and flags.
struct Run {
    t: Vec<f64>,
    dt_s: f64,
    actuators: Vec<String>,
    /// (actuator index, signal name, values at each t).
    columns: Vec<(usize, String, Vec<f64>)>,
    /// Per actuator, the flags at each t.
    flags: Vec<Vec<u32>>,
    /// The signals drawn when none is asked for.
    default_signals: &'static [&'static str],
}

/// The axis label of a known signal (others are labelled by their name).
fn axis_label(signal: &str) -> String {
    match signal {
        "cmd" => "δc (rad)".into(),
        "cmd_applied" => "δc applied (rad)".into(),
        "delta" => "δ (rad)".into(),
        "delta_dot" => "dδ/dt (rad/s)".into(),
        "delta_ddot" => "d²δ/dt² (rad/s²)".into(),
        "load" => "TL (model torque unit)".into(),
        other => other.into(),
    }
}

/// From this many runs on, `plot` draws their envelope instead of a line
/// each.
const ENVELOPE_FROM: usize = 9;

/// One run file, read by its kind.
fn read_run(input: &Path) -> anyhow::Result<Run> {
    let is_mcap = input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if is_mcap {
        read_mcap(input)
    } else {
        read_csv(input)
    }
}

/// `plot LOG.mcap|OUT.csv …`.
pub fn series(a: &PlotRunArgs) -> anyhow::Result<PathBuf> {
    let (Some(first_input), Some(out)) = (a.input.first(), &a.out) else {
        bail!("give the run (LOG.mcap or OUT.csv) and --out PICTURE");
    };
    let runs: Vec<Run> = a
        .input
        .iter()
        .map(|p| read_run(p))
        .collect::<anyhow::Result<_>>()?;
    let run = &runs[0];
    for n in &a.actuator {
        if !run.actuators.contains(n) {
            bail!(
                "{}: no actuator named \"{n}\"; the run has: {}",
                first_input.display(),
                run.actuators.join(", ")
            );
        }
    }
    // Several runs (a sweep's --runs) must be the same rig over the same
    // ticks, to be drawn over one another.
    for (r, p) in runs.iter().zip(&a.input).skip(1) {
        if r.actuators != run.actuators || r.t != run.t {
            bail!(
                "{}: not the actuators and ticks of {} (runs drawn together must be of one rig and one length)",
                p.display(),
                first_input.display()
            );
        }
    }
    let chosen: Vec<usize> = (0..run.actuators.len())
        .filter(|&i| a.actuator.is_empty() || a.actuator.contains(&run.actuators[i]))
        .collect();
    let signals: Vec<String> = if a.signal.is_empty() {
        run.default_signals.iter().map(|s| s.to_string()).collect()
    } else {
        a.signal.clone()
    };
    let from = a.from.unwrap_or(f64::NEG_INFINITY);
    let to = a.to.unwrap_or(f64::INFINITY);
    let window: Vec<usize> = (0..run.t.len())
        .filter(|&k| run.t[k] >= from && run.t[k] <= to)
        .collect();
    if window.is_empty() {
        bail!("{}: no tick between --from and --to", first_input.display());
    }
    // The flags of one run only: the bands of many would cover the plot.
    let bands = if a.no_flags || runs.len() > 1 {
        Vec::new()
    } else {
        flag_bands(run, &chosen, &window)
    };
    let what = match &a.input[..] {
        [one] => one
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned(),
        many if many.len() >= ENVELOPE_FROM => format!("envelope of {} runs", many.len()),
        many => format!("{} runs", many.len()),
    };
    let mut fig = Figure::new(
        format!("{what} ({} ticks, dt = {} s)", window.len(), run.dt_s),
        "t (s)",
    );
    fig.panel_height_px = 240;
    let stem = |p: &PathBuf| {
        p.file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned()
    };
    for signal in &signals {
        let mut panel = Panel::new(String::new());
        let mut label = None;
        for &i in &chosen {
            let actuator = &run.actuators[i];
            let mut columns = Vec::new();
            for (r, p) in runs.iter().zip(&a.input) {
                let (name, values) = column(r, i, signal)
                    .with_context(|| format!("{}: actuator {actuator}", p.display()))?;
                label.get_or_insert_with(|| axis_label(name));
                columns.push(values);
            }
            let line = |name: String, f: &dyn Fn(usize) -> f64| {
                Series::line(name, window.iter().map(|&k| (run.t[k], f(k))))
            };
            if runs.len() >= ENVELOPE_FROM {
                let n = runs.len();
                let lo = |k: usize| columns.iter().map(|c| c[k]).fold(f64::INFINITY, f64::min);
                let hi = |k: usize| {
                    columns
                        .iter()
                        .map(|c| c[k])
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                panel = panel
                    .series(line(format!("{actuator}: min of {n}"), &lo))
                    .series(line(format!("{actuator}: max of {n}"), &hi));
            } else if runs.len() > 1 {
                for (c, p) in columns.iter().zip(&a.input) {
                    let name = if chosen.len() > 1 {
                        format!("{} {actuator}", stem(p))
                    } else {
                        stem(p)
                    };
                    panel = panel.series(line(name, &|k| c[k]));
                }
            } else {
                panel = panel.series(line(actuator.clone(), &|k| columns[0][k]));
            }
        }
        panel.y_label = label.unwrap_or_default();
        for b in &bands {
            panel = panel.band(b.clone());
        }
        fig = fig.panel(panel);
    }
    actemu_plot::render(&fig, out)?;
    Ok(out.clone())
}

/// Actuator `i`'s column for `signal`: the exact name, else the one column
/// whose name begins with it (a state name's beginning).
fn column<'r>(run: &'r Run, i: usize, signal: &str) -> anyhow::Result<(&'r str, &'r [f64])> {
    let mine: Vec<&(usize, String, Vec<f64>)> = run.columns.iter().filter(|c| c.0 == i).collect();
    if let Some(c) = mine.iter().find(|c| c.1 == signal) {
        return Ok((&c.1, &c.2));
    }
    let starts: Vec<&&(usize, String, Vec<f64>)> =
        mine.iter().filter(|c| c.1.starts_with(signal)).collect();
    match starts[..] {
        [c] => Ok((&c.1, &c.2)),
        [] => bail!(
            "no signal \"{signal}\"; it has: {}",
            mine.iter()
                .map(|c| c.1.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => bail!(
            "\"{signal}\" begins several signals: {}",
            starts
                .iter()
                .map(|c| c.1.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// One band per flag that is ever set on a chosen actuator in the window:
/// the ticks [t, t + dt) it is set, merged into runs.
fn flag_bands(run: &Run, chosen: &[usize], window: &[usize]) -> Vec<Band> {
    let mut bands = Vec::new();
    for &i in chosen {
        for (flag, name) in Flags::NAMED {
            let mut spans: Vec<(f64, f64)> = Vec::new();
            for &k in window {
                if !Flags(run.flags[i][k]).contains(flag) {
                    continue;
                }
                let (a, b) = (run.t[k], run.t[k] + run.dt_s);
                match spans.last_mut() {
                    Some(last) if (last.1 - a).abs() <= 1e-9 * run.dt_s.max(1.0) => last.1 = b,
                    _ => spans.push((a, b)),
                }
            }
            if !spans.is_empty() {
                let label = if chosen.len() > 1 {
                    format!("{}: {name}", run.actuators[i])
                } else {
                    name.to_string()
                };
                bands.push(Band { label, spans });
            }
        }
    }
    bands
}

#[cfg(feature = "mcap")]
fn read_mcap(path: &Path) -> anyhow::Result<Run> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let log = actemu_mcap::read_log_bytes(&bytes).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e} (a log cut short can be rewritten with `actemu log recover`)",
            path.display()
        )
    })?;
    let actuators = log.rig.names();
    let n = actuators.len();
    let mut columns = Vec::new();
    type Field = fn(&actemu_mcap::TickMsg) -> &Vec<f64>;
    let fields: [(&str, Field); 6] = [
        ("cmd", |m| &m.cmd),
        ("cmd_applied", |m| &m.cmd_applied),
        ("delta", |m| &m.delta),
        ("delta_dot", |m| &m.delta_dot),
        ("delta_ddot", |m| &m.delta_ddot),
        ("load", |m| &m.load_torque),
    ];
    for i in 0..n {
        for (name, field) in fields {
            let v = log
                .ticks
                .iter()
                .map(|m| field(m).get(i).copied().unwrap_or(f64::NAN))
                .collect();
            columns.push((i, name.to_string(), v));
        }
    }
    let flags = (0..n)
        .map(|i| {
            log.ticks
                .iter()
                .map(|m| m.flags.get(i).copied().unwrap_or(0))
                .collect()
        })
        .collect();
    if log.ticks.is_empty() {
        bail!("{}: the log has no tick", path.display());
    }
    Ok(Run {
        t: log.ticks.iter().map(|m| m.t_s).collect(),
        dt_s: log.rig.dt_s,
        actuators,
        columns,
        flags,
        default_signals: &["cmd", "delta", "delta_dot", "delta_ddot", "load"],
    })
}

#[cfg(not(feature = "mcap"))]
fn read_mcap(path: &Path) -> anyhow::Result<Run> {
    bail!(
        "{}: reading MCAP logs needs the `mcap` feature, not in this build",
        path.display()
    )
}

/// A per-tick CSV: `tick,t`, then `<actuator>.<signal>` columns; the
/// actuators are the names before `.delta`.
fn read_csv(path: &Path) -> anyhow::Result<Run> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines().enumerate();
    let (_, head) = lines
        .next()
        .with_context(|| format!("{}: empty file", path.display()))?;
    let header = csv_cells(head)
        .with_context(|| format!("{}:1: a quoted header cell is not closed", path.display()))?;
    if header.len() < 2 || header[0] != "tick" || header[1] != "t" {
        bail!(
            "{}:1: expected the per-tick CSV of `actemu sim` (header tick,t,<actuator>.delta,…)",
            path.display()
        );
    }
    let actuators: Vec<String> = header
        .iter()
        .filter_map(|h| h.strip_suffix(".delta").map(str::to_string))
        .collect();
    // Column j belongs to the actuator whose name and a dot begin it.
    let owner: Vec<Option<(usize, String)>> = header
        .iter()
        .map(|h| {
            actuators.iter().enumerate().find_map(|(i, a)| {
                h.strip_prefix(a.as_str())
                    .and_then(|r| r.strip_prefix('.'))
                    .map(|s| (i, s.to_string()))
            })
        })
        .collect();
    let mut t = Vec::new();
    let mut values: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for (no, line) in lines {
        if line.is_empty() {
            continue;
        }
        let cells = csv_cells(line).with_context(|| {
            format!("{}:{}: a quoted cell is not closed", path.display(), no + 1)
        })?;
        if cells.len() != header.len() {
            bail!(
                "{}:{}: {} cells, the header has {}",
                path.display(),
                no + 1,
                cells.len(),
                header.len()
            );
        }
        for (j, c) in cells.iter().enumerate().skip(1) {
            let v: f64 = c.parse().map_err(|_| {
                anyhow::anyhow!(
                    "{}:{}: column `{}`: not a number: {c:?}",
                    path.display(),
                    no + 1,
                    header[j]
                )
            })?;
            values[j].push(v);
        }
        t.push(values[1][values[1].len() - 1]);
    }
    if t.is_empty() {
        bail!("{}: no rows", path.display());
    }
    let dt_s = if t.len() > 1 { t[1] - t[0] } else { 0.0 };
    let mut columns = Vec::new();
    let mut flags = vec![vec![0; t.len()]; actuators.len()];
    for (j, o) in owner.into_iter().enumerate() {
        let Some((i, signal)) = o else { continue };
        let v = std::mem::take(&mut values[j]);
        if signal == "flags" {
            flags[i] = v.iter().map(|&f| f as u32).collect();
        } else {
            columns.push((i, signal, v));
        }
    }
    Ok(Run {
        t,
        dt_s,
        actuators,
        columns,
        flags,
        default_signals: &["delta", "delta_dot", "delta_ddot"],
    })
}
