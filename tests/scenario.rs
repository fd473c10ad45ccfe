//! Scenario files: refused with file:line:col, each action kind acting at
//! its tick in `sim`, and the same bits from `sim` and `run --lockstep`
//! with a log that `replay --verify` reproduces.

use std::path::{Path, PathBuf};

use actemu_testkit::read_csv;

use crate::util::{cmd, describe, root, shipped_with_name, temp_dir, write};

/// A copy of the shipped elevons rig under a name unique to this test.
fn rig_copy(test: &str) -> (PathBuf, PathBuf) {
    let dir = temp_dir(&format!("scenario-{test}"));
    let name = format!("t-sc-{test}-{}", std::process::id());
    let path = write(
        &dir,
        "rig.toml",
        &shipped_with_name("shuttle-elevons.toml", &name),
    );
    (dir, path)
}

const SCENARIO: &str = r#"
[[action]]
tick = 0
override = { actuator = "elevon_lo", cmd_deg = 2.0 }

[[action]]
name = "jam"
when = { actuator = "elevon_lo", abs_delta_deg_gt = 1.0 }
fail = "elevon_lo stuck"

[[action]]
t_s = 0.2
override = { actuator = "elevon_li", cmd_deg = -1.5 }

[[action]]
t_s = 0.3
fail = "elevon_ri drift 0.01"

[[action]]
tick = 400
release = "elevon_li"

[[action]]
tick = 0
override = { actuator = "elevon_ro", cmd_deg = 15.0 }

[[action]]
t_s = 0.25
limits = { actuator = "elevon_ro", rate_deg_s = 5.0 }
"#;

/// `sim` of `rig` for 0.5 s on `profile` with `scenario`: the CSV rows.
fn sim(dir: &Path, rig: &Path, profile: &str, scenario: Option<&str>, extra: &[&str]) -> String {
    let p = write(dir, "profile.csv", profile);
    let mut c = cmd();
    c.current_dir(dir)
        .arg("sim")
        .arg(rig)
        .arg("--profile")
        .arg(&p)
        .args(["--duration", "0.5"])
        .args(extra);
    if let Some(s) = scenario {
        c.arg("--scenario").arg(write(dir, "scenario.toml", s));
    }
    let out = c.output().unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    String::from_utf8(out.stdout).unwrap()
}

/// Column `name` of CSV `text`, as the exact text written.
fn column(text: &str, name: &str) -> Vec<String> {
    let (header, rows) = read_csv(text);
    let i = header.iter().position(|h| h == name).unwrap();
    rows.into_iter().map(|r| r[i].clone()).collect()
}

#[test]
fn a_bad_scenario_file_is_refused_naming_file_line_column_and_key() {
    let (dir, rig) = rig_copy("bad");
    let p = write(&dir, "empty.csv", "t\n");
    let s = write(
        &dir,
        "bad.toml",
        "[[action]]\nt_s = 1.0\nfail = \"elevon_lo melt\"\n\n[[action]]\ntick = 2\noverride = { actuator = \"rudder\", cmd_deg = 1 }\n",
    );
    for sub in ["sim", "run"] {
        let mut c = cmd();
        c.current_dir(&dir)
            .arg(sub)
            .arg(&rig)
            .arg("--scenario")
            .arg(&s);
        if sub == "sim" {
            c.arg("--profile").arg(&p);
        } else {
            c.args(["--lockstep", "--duration", "0.01"]);
        }
        let out = c.output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
        let err = String::from_utf8_lossy(&out.stderr);
        let path = s.display();
        assert!(
            err.contains(&format!(
                "error: {path}:3:8: action[0].fail: failure request: unknown failure \"melt\""
            )),
            "{}",
            describe(&out)
        );
        assert!(
            err.contains(&format!(
                "error: {path}:7:25: action[1].override.actuator: unknown actuator \"rudder\""
            )),
            "{}",
            describe(&out)
        );
        assert!(err.contains("has 2 errors"), "{}", describe(&out));
    }
}

#[test]
fn each_scenario_action_acts_at_its_tick_in_sim() {
    let (dir, rig) = rig_copy("ticks");
    let with = sim(&dir, &rig, "t\n", Some(SCENARIO), &[]);
    // The override of elevon_li at t = 0.2 s drives it exactly as a profile
    // step to the same command at the same tick does.
    let step = sim(
        &dir,
        &rig,
        &format!("t,elevon_li.cmd\n0.2,{}\n", (-1.5f64).to_radians()),
        None,
        &[],
    );
    let li = column(&with, "elevon_li.delta");
    assert_eq!(li[..400], column(&step, "elevon_li.delta")[..400]);
    assert_eq!(li[199], "0");
    assert_ne!(li[200], "0");

    // The condition: the first tick k with |δ| > 1° is found in the output;
    // the stuck failure acts at k + 1, latching the last output δ(k): δ
    // still moved at k and never again.
    let lo: Vec<f64> = column(&with, "elevon_lo.delta")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    let k = lo.iter().position(|d| d.abs() > 1f64.to_radians()).unwrap();
    assert!(k > 10, "δ rises through the rate limit (k = {k})");
    assert_ne!(lo[k], lo[k - 1], "still moving at the tick that met it");
    assert!(
        lo[k..].iter().all(|&d| d == lo[k]),
        "stuck from tick {} on at δ({k})",
        k + 1
    );
    let lo_flags = column(&with, "elevon_lo.flags");
    assert_eq!(lo_flags[k], "0", "no failure flag at the tick that met it");
    assert_ne!(lo_flags[k + 1], "0", "the failure flag at the next tick");

    // The rate limit of elevon_ro drops from 20 to 5 deg/s at t = 0.25 s:
    // the same bits as without the change up to tick 249, then slower.
    let ramp = sim(
        &dir,
        &rig,
        "t\n",
        Some("[[action]]\ntick = 0\noverride = { actuator = \"elevon_ro\", cmd_deg = 15.0 }\n"),
        &[],
    );
    let ro = column(&with, "elevon_ro.delta");
    let ro_ramp = column(&ramp, "elevon_ro.delta");
    assert_eq!(ro[..250], ro_ramp[..250]);
    assert_ne!(ro[260], ro_ramp[260]);
    // Over the last 0.25 s the command ramps at 5 deg/s, not 20 (the
    // servo's lag and notch make δ̇ ring around it: compare the travel).
    let travel = |d: &[String]| -> f64 {
        (d[499].parse::<f64>().unwrap() - d[250].parse::<f64>().unwrap()).to_degrees()
    };
    assert!(travel(&ro_ramp) > 0.249 * 15.0, "{}", travel(&ro_ramp));
    assert!(travel(&ro) < 0.249 * 8.0, "{}", travel(&ro));

    // The drift of elevon_ri starts at t = 0.3 s (tick 300).
    let ri = column(&with, "elevon_ri.delta");
    assert!(ri[..=300].iter().all(|d| d == "0"), "{:?}", &ri[295..=301]);
    assert_ne!(ri[301], "0");
}

#[test]
fn a_scenario_gives_the_same_bits_in_sim_and_run_lockstep_and_both_logs_replay() {
    let (dir, rig) = rig_copy("det");
    let sim_csv = sim(
        &dir,
        &rig,
        "t\n",
        Some(SCENARIO),
        &["--out", "sim.csv", "--log", "sim.mcap"],
    );
    assert!(sim_csv.is_empty());
    let sim_csv = std::fs::read_to_string(dir.join("sim.csv")).unwrap();
    let scenario = dir.join("scenario.toml");
    for (log, mode) in [("lockstep.mcap", "--lockstep"), ("rt.mcap", "")] {
        let mut c = cmd();
        c.current_dir(&dir)
            .arg("run")
            .arg(&rig)
            .arg("--scenario")
            .arg(&scenario)
            .args(["--duration", "0.5", "--log", log]);
        if !mode.is_empty() {
            c.arg(mode);
        }
        let out = c.output().unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("scenario: ") && err.contains("(7 actions)"),
            "{}",
            describe(&out)
        );
        let out = cmd()
            .current_dir(&dir)
            .args(["log", "csv", log, "-"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        let run_csv = String::from_utf8(out.stdout).unwrap();
        if mode == "--lockstep" {
            // No transport feeds the run: its inputs are the scenario's alone,
            // as in `sim` with an empty profile; bit for bit the same.
            assert_eq!(run_csv, sim_csv);
        } else {
            // In real time the condition is evaluated on the same outputs:
            // the same ticks, the same bits.
            assert_eq!(run_csv, sim_csv, "real time");
        }
    }
    for log in ["sim.mcap", "lockstep.mcap", "rt.mcap"] {
        let out = cmd()
            .current_dir(&dir)
            .args(["replay", "--verify", log])
            .output()
            .unwrap();
        assert!(out.status.success(), "{log}: {}", describe(&out));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("OK, 500 ticks") && text.contains("(2 failure commands re-applied"),
            "{log}: {text}"
        );
        let out = cmd()
            .current_dir(&dir)
            .args(["log", "info", log])
            .output()
            .unwrap();
        let info = String::from_utf8_lossy(&out.stdout);
        assert!(info.contains("scenario_action 7"), "{log}: {info}");
        assert!(info.contains("limits_set 1"), "{log}: {info}");
        assert!(
            info.contains("failure_set        elevon_lo        stuck"),
            "{log}: {info}"
        );
    }
}

#[test]
fn the_shipped_scenario_runs_on_its_rig_and_its_log_replays() {
    let (dir, rig) = rig_copy("shipped");
    let scenario = root().join("launch-configs/scenarios/elevon-jam.toml");
    let text = std::fs::read_to_string(&scenario).unwrap();
    sim(&dir, &rig, "t\n", Some(&text), &["--log", "shipped.mcap"]);
    let out = cmd()
        .current_dir(&dir)
        .args(["replay", "--verify", "shipped.mcap"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    // `check --scenario` lists the actions as they will run.
    let out = cmd()
        .arg("check")
        .arg(root().join("launch-configs/shuttle-elevons.toml"))
        .arg("--scenario")
        .arg(&scenario)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("(6 actions)"), "{text}");
    assert!(
        text.contains(
            "action[1] \"jam\" when |elevon_lo.delta| > 0.017453292519943295 rad: fail elevon_lo stuck"
        ),
        "{text}"
    );
    assert!(
        text.contains("action[2] at t = 0.2 s (tick 200): override elevon_li cmd"),
        "{text}"
    );
}
