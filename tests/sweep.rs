//! `actemu sweep` and `sim --set`: every row of a sweep is re-run bit for
//! bit by the `sim` its `sim_args` name, whatever the number of threads.

use std::path::Path;

use crate::util::{cmd, describe, ok_in, read_csv, root, temp_dir, write};

/// A 0.05 rad step held by a command every 10 ms (the rig's command
/// timeout would float the rudder otherwise), for 0.5 s.
fn step_profile(dir: &Path) -> std::path::PathBuf {
    let rows: String = (0..50)
        .map(|i| format!("{},0.05\n", i as f64 * 0.01))
        .collect();
    write(dir, "step.csv", &format!("t,rudder.cmd\n{rows}"))
}

#[test]
fn every_sweep_row_reruns_bit_for_bit_with_sim_and_its_sim_args() {
    let dir = temp_dir("sweep-grid");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let sweep = |jobs: &str| {
        ok_in(
            &dir,
            &[
                "sweep",
                rig,
                "--profile",
                profile,
                "--duration",
                "0.5",
                "--vary",
                "rudder.kpl=20..60:3",
                "--vary",
                "rudder.je=40,60",
                "--jobs",
                jobs,
            ],
        )
    };
    let two = sweep("2");
    // The table does not depend on the number of threads.
    assert_eq!(two, sweep("1"));
    let (h, rows) = read_csv(&two);
    assert_eq!(
        h,
        [
            "run",
            "rudder.kpl",
            "rudder.je",
            "seed",
            "rudder.peak_delta",
            "rudder.overshoot_pct",
            "rudder.rise_time_s",
            "rudder.settling_time_s",
            "rudder.saturation_time_s",
            "rudder.max_rate_rad_s",
            "sim_args",
            "error"
        ]
    );
    assert_eq!(rows.len(), 6);
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    // The grid, last --vary fastest.
    let kpl: Vec<&str> = rows.iter().map(|r| r[col("rudder.kpl")].as_str()).collect();
    let je: Vec<&str> = rows.iter().map(|r| r[col("rudder.je")].as_str()).collect();
    assert_eq!(kpl, ["20", "20", "40", "40", "60", "60"]);
    assert_eq!(je, ["40", "60", "40", "60", "40", "60"]);
    // A stiffer loop rises faster and rates higher.
    let f = |r: usize, c: &str| rows[r][col(c)].parse::<f64>().unwrap();
    assert!(f(4, "rudder.rise_time_s") < f(2, "rudder.rise_time_s"));
    assert!(f(4, "rudder.max_rate_rad_s") > f(0, "rudder.max_rate_rad_s"));
    // The shipped model's own values (kpl 40, je 52.2) are not in the
    // grid, so every row differs from the shipped rig's run.
    let shipped = read_csv(&ok_in(
        &dir,
        &["sim", rig, "--profile", profile, "--duration", "0.5"],
    ))
    .1;
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row[col("error")], "", "row {r}");
        let mut args = vec!["sim", rig, "--profile", profile, "--duration", "0.5"];
        args.extend(row[col("sim_args")].split(' '));
        let (_, ticks) = read_csv(&ok_in(&dir, &args));
        assert_eq!(ticks.len(), 1000);
        // peak δ and max |δ̇| from sim's CSV: the very bits of the row.
        let delta: Vec<f64> = ticks.iter().map(|t| t[2].parse().unwrap()).collect();
        let peak = delta
            .iter()
            .copied()
            .fold(0.0f64, |p, d| if d.abs() > p.abs() { d } else { p });
        let rate = ticks
            .iter()
            .map(|t| t[3].parse::<f64>().unwrap().abs())
            .fold(0.0, f64::max);
        assert_eq!(
            peak.to_bits(),
            f(r, "rudder.peak_delta").to_bits(),
            "row {r}"
        );
        assert_eq!(
            rate.to_bits(),
            f(r, "rudder.max_rate_rad_s").to_bits(),
            "row {r}"
        );
        assert_ne!(ticks, shipped, "row {r}");
    }
}

#[test]
fn sim_set_runs_the_rig_file_that_holds_the_value() {
    let dir = temp_dir("sweep-sim-set");
    let by_file = "[rig]\nname = \"f\"\nrate_hz = 1000\n[[actuator]]\nname = \"elevon\"\nmodel = { file = \"models/actor_models.inp\", title = \"Shuttle Elevon Actuator (with 2nd order filter)\" }\n";
    // The same data set inline, with kfb = 1.5 instead of 1.38396.
    let inline = "[rig]\nname = \"i\"\nrate_hz = 1000\n[[actuator]]\nname = \"elevon\"\nmodel = { type = \"hydraulic-b\", kav = 198.329, kact = 0.09438, kt = 0.16020E+07, r = 0.7226, ie = 268.67, be = 1250.0, kb = 0.0, kl = 0.204E+07, tc = 0.12, kdpf = 0.26E-03, kfb = 1.5, compensator = [2, 0.015, 65.0, 0.6, 65.0] }\n";
    let f = write(&dir, "file.toml", by_file);
    let i = write(&dir, "inline.toml", inline);
    let p = write(
        &dir,
        "p.csv",
        "t,elevon.cmd,elevon.tl\n0,0.3,0\n0.2,-0.7,3000\n",
    );
    let sim = |rig: &Path, extra: &[&str]| {
        let mut args = vec![
            "sim",
            rig.to_str().unwrap(),
            "--profile",
            p.to_str().unwrap(),
            "--duration",
            "0.5",
        ];
        args.extend(extra);
        ok_in(&dir, &args)
    };
    let set = sim(&f, &["--set", "elevon.kfb=1.5"]);
    assert_eq!(set, sim(&i, &[]));
    // By the Flixan symbol too, and it changed something.
    assert_eq!(set, sim(&f, &["--set", "elevon.Kfb=1.5"]));
    assert_ne!(set, sim(&f, &[]));
}

#[test]
fn sweep_and_set_mistakes_name_what_there_is() {
    let dir = temp_dir("sweep-mistakes");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let fails = |args: &[&str]| {
        let o = cmd().current_dir(&dir).args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        String::from_utf8(o.stderr).unwrap()
    };
    let e = fails(&[
        "sweep",
        rig,
        "--profile",
        profile,
        "--vary",
        "rudder.ka=1..2:2",
    ]);
    assert!(
        e.contains("no parameter \"ka\"") && e.contains("kpl, krf"),
        "{e}"
    );
    let e = fails(&[
        "sweep",
        rig,
        "--profile",
        profile,
        "--vary",
        "aileron.kpl=1..2:2",
    ]);
    assert!(
        e.contains("no actuator named \"aileron\"") && e.contains("rudder"),
        "{e}"
    );
    let e = fails(&[
        "sweep",
        rig,
        "--profile",
        profile,
        "--vary",
        "rudder.kpl=1..2",
    ]);
    assert!(e.contains("LO..HI:N"), "{e}");
    let e = fails(&["sim", rig, "--profile", profile, "--set", "rudder.kpl"]);
    assert!(e.contains("<actuator>.<param>=<value>"), "{e}");
    // A value the model refuses is that row's error; the others run.
    let out = ok_in(
        &dir,
        &[
            "sweep",
            rig,
            "--profile",
            profile,
            "--duration",
            "0.1",
            "--vary",
            "rudder.je=-1,52.2",
        ],
    );
    let (h, rows) = read_csv(&out);
    let err = h.iter().position(|c| c == "error").unwrap();
    assert!(
        rows[0][err].starts_with("\"rudder.je = -1: "),
        "{:?}",
        rows[0]
    );
    assert_eq!(rows[1][err], "");
}

#[test]
#[cfg(feature = "plot")]
fn sweep_runs_are_sims_csvs_and_plot_draws_their_envelope() {
    let dir = temp_dir("sweep-runs");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let summary = ok_in(
        &dir,
        &[
            "sweep",
            rig,
            "--profile",
            profile,
            "--duration",
            "0.2",
            "--vary",
            "rudder.kpl=20..60:3",
            "--vary",
            "rudder.je=40..60:3",
            "--runs",
            "runs",
        ],
    );
    let (h, rows) = read_csv(&summary);
    assert_eq!(rows.len(), 9);
    // Each run's CSV is the CSV of the sim its row names, byte for byte.
    let args = &rows[4][h.iter().position(|c| c == "sim_args").unwrap()];
    let mut sim = vec!["sim", rig, "--profile", profile, "--duration", "0.2"];
    sim.extend(args.split(' '));
    let run4 = std::fs::read_to_string(dir.join("runs/run-4.csv")).unwrap();
    assert_eq!(run4, ok_in(&dir, &sim));

    let runs: Vec<String> = (0..9).map(|i| format!("runs/run-{i}.csv")).collect();
    let mut args: Vec<&str> = vec!["plot"];
    args.extend(runs.iter().map(String::as_str));
    args.extend(["-s", "delta", "-o", "envelope.svg"]);
    ok_in(&dir, &args);
    let svg = std::fs::read_to_string(dir.join("envelope.svg")).unwrap();
    for text in [
        "envelope of 9 runs",
        "rudder: min of 9",
        "rudder: max of 9",
        "δ (rad)",
    ] {
        assert!(svg.contains(text), "no {text:?}");
    }
    assert!(!svg.contains("rate_limited"));
    // A few runs: a line each, named by its file.
    ok_in(
        &dir,
        &[
            "plot",
            "runs/run-0.csv",
            "runs/run-8.csv",
            "-s",
            "delta",
            "-o",
            "two.svg",
        ],
    );
    let svg = std::fs::read_to_string(dir.join("two.svg")).unwrap();
    assert!(svg.contains("run-0") && svg.contains("run-8"));
    // Runs of another length are refused.
    ok_in(
        &dir,
        &[
            "sim",
            rig,
            "--profile",
            profile,
            "--duration",
            "0.1",
            "--out",
            "short.csv",
        ],
    );
    let o = cmd()
        .current_dir(&dir)
        .args(["plot", "runs/run-0.csv", "short.csv", "-o", "x.svg"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        describe(&o).contains("one rig and one length"),
        "{}",
        describe(&o)
    );
}

#[test]
fn monte_carlo_draws_are_recorded_seeded_and_rerun_with_sim() {
    let dir = temp_dir("sweep-monte-carlo");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let mc = |seed: &str, jobs: &str| {
        ok_in(
            &dir,
            &[
                "sweep",
                rig,
                "--profile",
                profile,
                "--duration",
                "0.2",
                "--vary",
                "rudder.kpl=30,50",
                "--monte-carlo",
                "4",
                "--random",
                "rudder.je=normal:52.2,8,40..65",
                "--random",
                "rudder.be=uniform:1200..2000",
                "--seed",
                seed,
                "--jobs",
                jobs,
            ],
        )
    };
    let a = mc("5", "2");
    assert_eq!(a, mc("5", "1"));
    assert_ne!(a, mc("6", "2"));
    let (h, rows) = read_csv(&a);
    assert_eq!(rows.len(), 2 * 4);
    let col = |c: &str| h.iter().position(|x| x == c).unwrap();
    let je: Vec<f64> = rows
        .iter()
        .map(|r| r[col("rudder.je")].parse().unwrap())
        .collect();
    assert!(je.iter().all(|v| (40.0..=65.0).contains(v)), "{je:?}");
    // The same draws for each --vary case (common random numbers).
    assert_eq!(je[..4], je[4..]);
    assert!(je[0] != je[1]);
    // A row re-runs with its sim_args: the very peak δ.
    let mut sim = vec!["sim", rig, "--profile", profile, "--duration", "0.2"];
    sim.extend(rows[6][col("sim_args")].split(' '));
    let (_, ticks) = read_csv(&ok_in(&dir, &sim));
    let peak = ticks
        .iter()
        .map(|t| t[2].parse::<f64>().unwrap())
        .fold(0.0f64, |p, d| if d.abs() > p.abs() { d } else { p });
    assert_eq!(
        peak.to_bits(),
        rows[6][col("rudder.peak_delta")]
            .parse::<f64>()
            .unwrap()
            .to_bits()
    );
}

/// Runs `sim` with a row's `sim_args` and checks its CSV gives the row's
/// peak δ and max |δ̇| to the bit.
fn rerun_matches_row(dir: &Path, base: &[&str], h: &[String], row: &[String], r: usize) {
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    assert_eq!(row[col("error")], "", "row {r}");
    let mut args = base.to_vec();
    args.extend(row[col("sim_args")].split(' '));
    let (_, ticks) = read_csv(&ok_in(dir, &args));
    let delta = ticks.iter().map(|t| t[2].parse::<f64>().unwrap());
    let peak = delta.fold(0.0f64, |p, d| if d.abs() > p.abs() { d } else { p });
    let rate = ticks
        .iter()
        .map(|t| t[3].parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max);
    let f = |c: &str| row[col(c)].parse::<f64>().unwrap();
    assert_eq!(peak.to_bits(), f("rudder.peak_delta").to_bits(), "row {r}");
    assert_eq!(
        rate.to_bits(),
        f("rudder.max_rate_rad_s").to_bits(),
        "row {r}"
    );
}

#[test]
fn a_limits_and_failure_grid_reruns_bit_for_bit_with_sim_set() {
    let dir = temp_dir("sweep-limits-grid");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let sweep = |jobs: &str| {
        ok_in(
            &dir,
            &[
                "sweep",
                rig,
                "--profile",
                profile,
                "--duration",
                "0.5",
                "--vary",
                "rudder.limits.max_deg=1,2",
                "--vary",
                "rudder.failure.stuck.start_s=0.05,0.3",
                "--vary",
                "rudder.rate_limit.deg_s=30",
                "--jobs",
                jobs,
            ],
        )
    };
    let out = sweep("2");
    assert_eq!(out, sweep("1"));
    let (h, rows) = read_csv(&out);
    assert_eq!(
        h[1..4],
        [
            "rudder.limits.max_deg",
            "rudder.failure.stuck.start_s",
            "rudder.rate_limit.deg_s"
        ]
    );
    assert_eq!(rows.len(), 4);
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let peak = |r: usize| rows[r][col("rudder.peak_delta")].parse::<f64>().unwrap();
    // The 0.05 rad step is held to the command limit (within the servo's
    // error); stuck early, the load stops short of it.
    assert!(peak(1) <= 1f64.to_radians() * 1.02 && peak(1) > 0.9f64.to_radians());
    assert!(peak(3) <= 2f64.to_radians() * 1.02 && peak(3) > 1.8f64.to_radians());
    assert!(peak(0) < peak(1) && peak(2) < peak(3));
    let base = ["sim", rig, "--profile", profile, "--duration", "0.5"];
    for (r, row) in rows.iter().enumerate() {
        rerun_matches_row(&dir, &base, &h, row, r);
    }
}

#[test]
fn a_limits_and_failure_monte_carlo_reruns_bit_for_bit_with_sim_set() {
    let dir = temp_dir("sweep-limits-mc");
    let profile = step_profile(&dir);
    let drifting = std::fs::read_to_string(root().join("launch-configs/ema-rudder.toml"))
        .unwrap()
        .split("[log]")
        .next()
        .unwrap()
        .replace(
            "models/",
            &format!("{}/", root().join("launch-configs/models").display()),
        )
        + "[[actuator.failure]]\nkind = \"drift\"\nstart_s = 0.1\nrate_rad_s = 0.05\n";
    let rig = write(&dir, "drifting.toml", &drifting);
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let mc = |seed: &str| {
        ok_in(
            &dir,
            &[
                "sweep",
                rig,
                "--profile",
                profile,
                "--duration",
                "0.4",
                "--monte-carlo",
                "3",
                "--random",
                "rudder.stops.max_deg=uniform:20..40",
                "--random",
                "rudder.failure.drift.rate_rad_s=normal:0.05,0.05,-0.1..0.2",
                "--random",
                "rudder.failure.drift.start_s=uniform:0.05..0.2",
                "--seed",
                seed,
            ],
        )
    };
    let a = mc("11");
    assert_eq!(a, mc("11"));
    assert_ne!(a, mc("12"));
    let (h, rows) = read_csv(&a);
    assert_eq!(rows.len(), 3);
    let base = ["sim", rig, "--profile", profile, "--duration", "0.4"];
    for (r, row) in rows.iter().enumerate() {
        rerun_matches_row(&dir, &base, &h, row, r);
    }
}

#[test]
fn limit_and_failure_mistakes_name_what_is_wrong() {
    let dir = temp_dir("sweep-limits-mistakes");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let fails = |args: &[&str]| {
        let o = cmd().current_dir(&dir).args(args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", describe(&o));
        String::from_utf8(o.stderr).unwrap()
    };
    let sim = ["sim", rig, "--profile", profile, "--duration", "0.1"];
    let e = fails(&[&sim[..], &["--set", "rudder.limits.max_deg=400"]].concat());
    assert!(
        e.contains("rudder.limits.max_deg = 400: limits.max_rad must be within ± a full turn")
            && e.contains("(got 400 deg ="),
        "{e}"
    );
    let e = fails(&[&sim[..], &["--set", "rudder.failure.drift.rate_rad_s=0.1"]].concat());
    assert!(e.contains("schedules no drift failure"), "{e}");
    let sweep = ["sweep", rig, "--profile", profile, "--duration", "0.1"];
    let e = fails(&[&sweep[..], &["--vary", "rudder.stops.top_deg=1,2"]].concat());
    assert!(
        e.contains(
            "rudder.stops.top_deg: rudder: no parameter \"stops.top_deg\"; expected stops.min_rad"
        ),
        "{e}"
    );
    // A value out of range is that row's error; the others run.
    let (h, rows) = read_csv(&ok_in(
        &dir,
        &[
            &sweep[..],
            &[
                "--vary",
                "rudder.failure.stuck.start_s=0.05",
                "--vary",
                "rudder.failure.stuck.end_s=0.01,0.2",
            ],
        ]
        .concat(),
    ));
    let err = h.iter().position(|c| c == "error").unwrap();
    assert!(
        rows[0][err].starts_with(
            "\"rudder.failure.stuck.end_s = 0.01: the stuck failure must end after its start"
        ),
        "{:?}",
        rows[0]
    );
    assert_eq!(rows[1][err], "");
}

#[test]
#[cfg(feature = "mcap")]
fn a_set_limit_and_failure_are_logged_and_replay_verifies_them() {
    let dir = temp_dir("sweep-limits-log");
    let profile = step_profile(&dir);
    let rig = root().join("launch-configs/ema-rudder.toml");
    let (rig, profile) = (rig.to_str().unwrap(), profile.to_str().unwrap());
    let sim = |log: &str, sets: &[&str]| {
        let mut args = vec!["sim", rig, "--profile", profile, "--duration", "0.3"];
        args.extend(["--log", log, "--out", "ticks.csv", "--overwrite"]);
        args.extend(sets);
        ok_in(&dir, &args);
        std::fs::read_to_string(dir.join("ticks.csv")).unwrap()
    };
    let sets = [
        "--set",
        "rudder.limits.max_deg=1",
        "--set",
        "rudder.failure.stuck.start_s=0.1",
    ];
    let changed = sim("set.mcap", &sets);
    assert_ne!(changed, sim("plain.mcap", &[]));
    // The log's description carries the changed config: replay rebuilds
    // the limited, failing rig and reproduces every tick.
    let o = cmd()
        .current_dir(&dir)
        .args(["replay", "set.mcap", "--verify"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", describe(&o));
    assert!(describe(&o).contains("bit for bit"), "{}", describe(&o));
}
