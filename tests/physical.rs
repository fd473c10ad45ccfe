//! The non-linear physical mode end to end: a rig selects it per actuator
//! (`mode = "physical"`, `[actuator.physical]`), `sim` runs it (with
//! friction it differs from the linear mode, with everything off it is the
//! linear mode to 1e-9 of peak), its MCAP log records the mode and every
//! parameter and replays bit for bit, and a sweep over a physical parameter
//! re-runs row by row with `sim --set`.

use std::path::{Path, PathBuf};

use crate::util::{cmd, describe, ok_in, read_csv, root, temp_dir, write};

/// The shipped Stage-1 TVC rig text, as shipped (linear).
fn stage1_linear() -> String {
    std::fs::read_to_string(root().join("launch-configs/stage1-ema-tvc.toml")).unwrap()
}

/// The same rig with every actuator in the physical mode and `physical`
/// (a TOML inline table, or "" for none) on each.
fn stage1_physical(physical: &str) -> String {
    let extra = if physical.is_empty() {
        "mode = \"physical\"\n".to_string()
    } else {
        format!("mode = \"physical\"\nphysical = {physical}\n")
    };
    stage1_linear().replace(
        "rate_limit = { deg_s = 15.0 }\n",
        &format!("rate_limit = {{ deg_s = 15.0 }}\n{extra}"),
    )
}

/// Steps of the command (held every 10 ms, as the rig's timeout asks) and
/// a load torque on the pitch actuator, 0.6 s.
fn profile(dir: &Path) -> PathBuf {
    let rows: String = (0..60)
        .map(|i| {
            let cmd = if i < 30 { 0.02 } else { -0.01 };
            let tl = if (20..45).contains(&i) { 500.0 } else { 0.0 };
            format!("{},{cmd},{tl},{}\n", i as f64 * 0.01, cmd * 0.5)
        })
        .collect();
    write(
        dir,
        "profile.csv",
        &format!("t,tvc_pitch.cmd,tvc_pitch.tl,tvc_yaw.cmd\n{rows}"),
    )
}

/// Stdout of `sim` of `rig` over the profile, with `extra` arguments.
fn sim_stdout(dir: &Path, rig: &Path, extra: &[&str]) -> String {
    let p = profile(dir);
    let mut args = vec![
        "sim",
        rig.to_str().unwrap(),
        "--profile",
        p.to_str().unwrap(),
        "--duration",
        "0.6",
    ];
    args.extend(extra);
    ok_in(dir, &args)
}

/// `sim` of `rig` over the profile: the CSV's δ, δ̇, δ̈ columns.
fn sim(dir: &Path, rig: &Path, extra: &[&str]) -> (Vec<String>, Vec<Vec<f64>>) {
    let (h, rows) = read_csv(&sim_stdout(dir, rig, extra));
    let cols: Vec<usize> = (0..h.len())
        .filter(|&i| {
            h[i].ends_with(".delta")
                || h[i].ends_with(".delta_dot")
                || h[i].ends_with(".delta_ddot")
        })
        .collect();
    assert_eq!(cols.len(), 6, "{h:?}");
    (
        cols.iter().map(|&i| h[i].clone()).collect(),
        rows.iter()
            .map(|r| cols.iter().map(|&i| r[i].parse().unwrap()).collect())
            .collect(),
    )
}

#[test]
fn physical_mode_with_every_parameter_zero_is_the_linear_mode_to_1e_9_of_peak() {
    let dir = temp_dir("physical-linear-limit");
    let lin = write(&dir, "lin.toml", &stage1_linear());
    let phys = write(&dir, "phys.toml", &stage1_physical(""));
    let (h, a) = sim(&dir, &lin, &[]);
    let (_, b) = sim(&dir, &phys, &[]);
    assert_eq!(a.len(), 600);
    for c in 0..h.len() {
        let peak = a.iter().map(|r| r[c].abs()).fold(0.0, f64::max);
        assert!(peak > 0.0, "{}", h[c]);
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x[c] - y[c]).abs())
            .fold(0.0, f64::max);
        assert!(worst <= 1e-9 * peak, "{}: {worst:e} of peak {peak:e}", h[c]);
    }
}

#[cfg(feature = "mcap")]
#[test]
fn the_shipped_physical_rig_differs_from_linear_and_replays_bit_for_bit() {
    let dir = temp_dir("physical-shipped");
    let shipped = root().join("launch-configs/stage1-ema-tvc-physical.toml");
    let lin = write(&dir, "lin.toml", &stage1_linear());
    let log = dir.join("phys.mcap");
    let (h, a) = sim(&dir, &shipped, &[]);
    let (_, b) = sim(&dir, &lin, &[]);
    // The current limit and the static frictions: δ of the pitch actuator
    // ends measurably apart from the linear run's.
    let d = h.iter().position(|c| c == "tvc_pitch.delta").unwrap();
    let apart = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x[d] - y[d]).abs())
        .fold(0.0, f64::max);
    assert!(apart > 1e-4, "max |Δδ| {apart:e} rad");
    // The log says what ran, and replays bit for bit.
    sim_stdout(&dir, &shipped, &["--log", log.to_str().unwrap()]);
    let rec = actemu_mcap::recorded_rig(&log).unwrap();
    for act in &rec.actuators {
        let p = act.physical.as_ref().expect("a physical actuator");
        let names: Vec<&str> = p.parameters.iter().map(|(k, _)| k.as_str()).collect();
        let known: Vec<&str> = actemu_core::Nonlinearities::parameters()
            .iter()
            .map(|(k, _)| *k)
            .collect();
        assert_eq!(names, known);
        assert!(p.parameters.contains(&("current_limit_a".to_string(), 2.0)));
        assert!(
            p.parameters
                .contains(&("gimbal_static_friction_ft_lb".to_string(), 200.0))
        );
        // The sites the run stepped are recorded (what replay rebuilds).
        let names: Vec<&str> = p.sites.iter().map(|s| s.name.as_str()).collect();
        assert!(names.contains(&"current_limit_a"), "{names:?}");
        assert!(names.contains(&"gimbal_static_friction_ft_lb"), "{names:?}");
    }
    let info = ok_in(&dir, &["log", "info", log.to_str().unwrap()]);
    assert!(
        info.contains("physical:   tvc_pitch (") && info.contains("current_limit_a=2"),
        "{info}"
    );
    let out = ok_in(&dir, &["replay", log.to_str().unwrap(), "--verify"]);
    assert!(out.contains("replayed bit for bit"), "{out}");
}

#[test]
fn a_sweep_over_a_physical_parameter_reruns_bit_for_bit_with_sim_set() {
    let dir = temp_dir("physical-sweep");
    let rig = write(
        &dir,
        "phys.toml",
        &stage1_physical("{ hinge_coulomb = 100.0, hinge_coulomb_band = 0.001 }"),
    );
    let p = profile(&dir);
    let (rig_s, p_s) = (rig.to_str().unwrap(), p.to_str().unwrap());
    let sweep = ok_in(
        &dir,
        &[
            "sweep",
            rig_s,
            "--profile",
            p_s,
            "--duration",
            "0.6",
            "--vary",
            "tvc_pitch.physical.hinge_coulomb=0..400:3",
            "--monte-carlo",
            "2",
            "--random",
            "tvc_yaw.physical.hinge_coulomb=uniform:50..250",
        ],
    );
    let (h, rows) = read_csv(&sweep);
    assert_eq!(rows.len(), 6, "{sweep}");
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let f = |r: usize, c: &str| rows[r][col(c)].parse::<f64>().unwrap();
    let mut peaks = Vec::new();
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row[col("error")], "", "row {r}");
        let set: Vec<&str> = row[col("sim_args")].split(' ').collect();
        assert!(
            set.iter()
                .any(|a| a.starts_with("tvc_pitch.physical.hinge_coulomb=")),
            "{set:?}"
        );
        let (hs, ticks) = sim(&dir, &rig, &set);
        let d = hs.iter().position(|c| c == "tvc_pitch.delta").unwrap();
        let peak = ticks
            .iter()
            .map(|t| t[d])
            .fold(0.0f64, |p, x| if x.abs() > p.abs() { x } else { p });
        assert_eq!(
            peak.to_bits(),
            f(r, "tvc_pitch.peak_delta").to_bits(),
            "row {r}"
        );
        peaks.push(peak);
    }
    // More friction, less travel.
    assert!(peaks[0].abs() > peaks[4].abs(), "{peaks:?}");
}

#[test]
fn physical_parameters_cannot_be_set_on_a_linear_actuator_or_misspelt() {
    let dir = temp_dir("physical-set-mistakes");
    let lin = write(&dir, "lin.toml", &stage1_linear());
    let phys = write(&dir, "phys.toml", &stage1_physical(""));
    let p = profile(&dir);
    let fails = |rig: &Path, set: &str| {
        let o = cmd()
            .current_dir(&dir)
            .args([
                "sim",
                rig.to_str().unwrap(),
                "--profile",
                p.to_str().unwrap(),
                "--set",
                set,
            ])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{set}: {}", describe(&o));
        String::from_utf8(o.stderr).unwrap()
    };
    let e = fails(&lin, "tvc_pitch.physical.hinge_coulomb=5");
    assert!(e.contains("runs in the linear mode"), "{e}");
    let e = fails(&phys, "tvc_pitch.physical.stiction=5");
    assert!(
        e.contains("no parameter \"stiction\"") && e.contains("hinge_coulomb"),
        "{e}"
    );
    let e = fails(&phys, "tvc_pitch.physical.hinge_coulomb=5");
    assert!(e.contains("hinge_coulomb_band"), "{e}");
}

/// `sim --states` of a 2° step on a Stage-1 rig (pitch only; yaw held at 0): per row, the named
/// state columns of `tvc_pitch`.
fn stage1_step_states(dir: &Path, rig_text: &str, name: &str, states: &[&str]) -> Vec<Vec<f64>> {
    let rig = write(dir, &format!("{name}.toml"), rig_text);
    let rows: String = (0..50)
        .map(|i| format!("{},{},0,0\n", i as f64 * 0.01, 2f64.to_radians()))
        .collect();
    let p = write(
        dir,
        &format!("{name}-step.csv"),
        &format!("t,tvc_pitch.cmd,tvc_pitch.tl,tvc_yaw.cmd\n{rows}"),
    );
    let out = dir.join(format!("{name}.csv"));
    let log = dir.join(format!("{name}.mcap"));
    ok_in(
        dir,
        &[
            "sim",
            rig.to_str().unwrap(),
            "--profile",
            p.to_str().unwrap(),
            "--duration",
            "0.4",
            "--states",
            "--out",
            out.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
        ],
    );
    // The run the rig stepped (sites from its description) replays.
    let replay = ok_in(dir, &["replay", log.to_str().unwrap(), "--verify"]);
    assert!(replay.contains("replayed bit for bit"), "{replay}");
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    let header = actemu_core::csv_cells(lines.next().unwrap()).unwrap();
    let cols: Vec<usize> = states
        .iter()
        .map(|s| {
            let c = format!("tvc_pitch.{s}");
            header
                .iter()
                .position(|h| *h == c)
                .unwrap_or_else(|| panic!("no column {c:?} in {header:?}"))
        })
        .collect();
    lines
        .map(|l| {
            let cells = actemu_core::csv_cells(l).unwrap();
            cols.iter().map(|&c| cells[c].parse().unwrap()).collect()
        })
        .collect()
}

/// The shipped physical Stage-1 rig carries the seed's Simulink
/// non-linearities: through the whole product (rig file, description,
/// `sim --states`, replay) a 2° step saturates the motor near 670 rad/s and
/// the shaft near 2.9 in/s (figures 3b, 3c), where the linear rig overshoots
/// both by more than 30 %.
#[cfg(feature = "mcap")]
#[test]
fn the_shipped_physical_stage1_rig_saturates_motor_and_shaft_as_the_seed_figures() {
    let dir = temp_dir("physical-stage1-figures");
    // The rig's 15°/s command rate limit would slow the step below the
    // motor's limit; 1000°/s leaves the step a step (the timeout's
    // neutral action needs some rate limit).
    let no_rate_limit = |t: String| {
        t.replace(
            "rate_limit = { deg_s = 15.0 }",
            "rate_limit = { deg_s = 1000.0 }",
        )
    };
    let phys = no_rate_limit(
        std::fs::read_to_string(root().join("launch-configs/stage1-ema-tvc-physical.toml"))
            .unwrap(),
    );
    let lin = no_rate_limit(stage1_linear());
    let states = [
        "Motor Rot Rate (mu-dot), (radian/sec)",
        "Screw Gear Rate (theta-dot) (rad/sec)",
    ];
    // Nscr of the data set, ft of shaft per rad of screw.
    const NSCR_FT: f64 = 0.00261;
    let peaks = |rows: &[Vec<f64>]| {
        let motor = rows.iter().map(|r| r[0].abs()).fold(0.0, f64::max);
        let shaft = rows.iter().map(|r| r[1].abs()).fold(0.0, f64::max) * NSCR_FT * 12.0;
        (motor, shaft)
    };
    let p = stage1_step_states(&dir, &phys, "phys", &states);
    let l = stage1_step_states(&dir, &lin, "lin", &states);
    assert_eq!(p.len(), 400);
    let (motor, shaft) = peaks(&p);
    let (motor_lin, shaft_lin) = peaks(&l);
    assert!((motor - 670.0).abs() <= 0.03 * 670.0, "motor {motor} rad/s");
    assert!((shaft - 2.9).abs() <= 0.05 * 2.9, "shaft {shaft} in/s");
    assert!(motor_lin > 1.3 * motor, "linear motor {motor_lin} rad/s");
    assert!(shaft_lin > 1.3 * shaft, "linear shaft {shaft_lin} in/s");
    // A plateau, not a peak: at least 20 ms within 2 % of the limit.
    let plateau = p.iter().filter(|r| r[0].abs() >= 0.98 * motor).count();
    assert!(plateau >= 20, "{plateau} ticks at the motor limit");
}
