//! The shipped rigs, and `actemu sim` against a hand-built lockstep runner.

use actemu_core::{
    ChannelConfig, CommandTimeout, Executive, InputFrame, PlantSpec, PositionLimits, RateLimit,
    RigBuilder, SchedConfig, Stops, TimeoutAction,
};
use actemu_models::read_inp;

use crate::util::{cmd, describe, read_csv, root, shipped_rigs, temp_dir, write};

#[test]
fn every_shipped_rig_passes_check() {
    let rigs = shipped_rigs();
    assert_eq!(rigs.len(), 6, "{rigs:?}");
    for rig in rigs {
        let out = cmd().arg("check").arg(&rig).output().unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            rig.display(),
            describe(&out)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.starts_with("ok: "));
        // Each actuator line reports its mode and the physical mode's
        // sub-step count.
        let reported = stdout
            .lines()
            .filter(|l| {
                (l.contains("mode linear (physical: ") || l.contains("mode physical: "))
                    && l.contains(" sub-step")
            })
            .count();
        assert_eq!(
            reported,
            names_of(&rig).len(),
            "{}: {stdout}",
            rig.display()
        );
    }
}

#[test]
fn every_shipped_rig_simulates_a_step_as_shipped() {
    let dir = temp_dir("rigs-sim-all");
    for rig in shipped_rigs() {
        let names = names_of(&rig);
        let header: Vec<String> = names.iter().map(|n| format!("{n}.cmd")).collect();
        // A step to 0.05 rad, repeated every 10 ms as flight software would
        // (the shipped command timeouts fire if commands stop).
        let row = vec!["0.05"; names.len()].join(",");
        let rows: String = (0..50)
            .map(|i| format!("{},{row}\n", i as f64 * 0.01))
            .collect();
        let profile = write(&dir, "step.csv", &format!("t,{}\n{rows}", header.join(",")));
        let out = cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.5"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            rig.display(),
            describe(&out)
        );
        let (h, rows) = read_csv(&String::from_utf8_lossy(&out.stdout));
        assert_eq!(h.len(), 2 + 4 * names.len());
        let rate: f64 = rows[1][1].parse::<f64>().unwrap();
        assert_eq!(rows.len() as f64, (0.5 / rate).round(), "{}", rig.display());
        // The step moved every actuator toward 0.05 rad.
        let last = rows.last().unwrap();
        for i in 0..names.len() {
            let d: f64 = last[2 + 4 * i].parse().unwrap();
            assert!(
                d > 0.01 && d < 0.06,
                "{}: {} delta {d}",
                rig.display(),
                names[i]
            );
        }
    }
}

fn names_of(rig: &std::path::Path) -> Vec<String> {
    let text = std::fs::read_to_string(rig).unwrap();
    let mut in_actuator = false;
    let mut names = Vec::new();
    for l in text.lines() {
        if l.starts_with("[[actuator]]") {
            in_actuator = true;
        } else if in_actuator && let Some(n) = l.strip_prefix("name = ") {
            names.push(n.trim_matches('"').to_string());
            in_actuator = false;
        }
    }
    names
}

const ELEVON: &str = "Shuttle Elevon Actuator (with 2nd order filter)";

/// The shuttle-elevons rig built by hand from its documented meaning.
fn elevons_by_hand(dt: f64) -> actemu_core::LockstepRunner {
    let inp = read_inp(root().join("launch-configs/models/actor_models.inp")).unwrap();
    let model = inp.get(ELEVON).unwrap().build().unwrap();
    let spec = PlantSpec {
        nominal: model.ss.discretize(dt).unwrap(),
        float: Some(model.float_ss.discretize(dt).unwrap()),
        delta_state: model.delta_state,
        delta_dot_state: model.delta_dot_state,
    };
    let mut b = RigBuilder::new(dt).seed(0);
    for name in ["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"] {
        let cfg = ChannelConfig {
            name: name.into(),
            position_limits: Some(PositionLimits {
                min_rad: (-35.0f64).to_radians(),
                max_rad: 20.0f64.to_radians(),
            }),
            stops: Some(Stops {
                min_rad: (-36.0f64).to_radians(),
                max_rad: 21.0f64.to_radians(),
            }),
            rate_limit: Some(RateLimit {
                up_rad_s: 20.0f64.to_radians(),
                down_rad_s: 20.0f64.to_radians(),
            }),
            timeout: Some(CommandTimeout {
                after_s: 0.1,
                action: TimeoutAction::Hold,
            }),
            ..Default::default()
        };
        b = b.channel(cfg, spec.clone());
    }
    Executive::new(b.build().unwrap(), SchedConfig::new((dt * 1e9) as u64)).into_lockstep()
}

const PROFILE: &str = "# a step, a load, a reversal beyond travel, a NaN, silence
t, elevon_lo.cmd, elevon_lo.tl, elevon_li.cmd, elevon_ro.cmd, elevon_ro.tl
0,      0.05,  ,       ,      ,
0.0005, ,      2000,   -0.2,  ,
0.25,   -0.8,  ,       ,      0.3, -500
0.2501, ,      -1000,  ,      ,
0.4,    ,      ,       nan,   ,
0.6,    0.01,  0,      0.02,  0.0,
";

#[test]
fn sim_equals_a_hand_built_lockstep_runner_bit_for_bit() {
    let dir = temp_dir("rigs-sim-vs-hand");
    let profile = write(&dir, "p.csv", PROFILE);
    let rig = root().join("launch-configs/shuttle-elevons.toml");
    let out_csv = dir.join("out.csv");
    let out = cmd()
        .current_dir(&dir)
        .arg("sim")
        .arg(&rig)
        .arg("--profile")
        .arg(&profile)
        .args(["--duration", "1"])
        .arg("--out")
        .arg(&out_csv)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let (header, rows) = read_csv(&std::fs::read_to_string(&out_csv).unwrap());
    assert_eq!(
        header[..6],
        [
            "tick",
            "t",
            "elevon_lo.delta",
            "elevon_lo.delta_dot",
            "elevon_lo.delta_ddot",
            "elevon_lo.flags"
        ]
    );
    assert_eq!(rows.len(), 1000);

    // The same inputs, staged by the documented rule: a row at t applies at
    // the first tick k with k·dt >= t (0.0005 -> tick 1, 0.2501 -> tick 251),
    // values held, each row's values numbered by the row.
    let dt = 1e-3;
    let mut runner = elevons_by_hand(dt);
    let mut frame = InputFrame::new(4);
    let (lo, li, ro) = (0, 1, 3);
    for (k, row) in rows.iter().enumerate() {
        let k = k as u64;
        match k {
            0 => frame.set_cmd(lo, 0.05, 1, 0),
            1 => {
                frame.set_load(lo, 2000.0, 2, 0);
                frame.set_cmd(li, -0.2, 2, 0);
            }
            250 => {
                frame.set_cmd(lo, -0.8, 3, 0);
                frame.set_cmd(ro, 0.3, 3, 0);
                frame.set_load(ro, -500.0, 3, 0);
            }
            251 => frame.set_load(lo, -1000.0, 4, 0),
            400 => frame.set_cmd(li, f64::NAN, 5, 0),
            600 => {
                frame.set_cmd(lo, 0.01, 6, 0);
                frame.set_load(lo, 0.0, 6, 0);
                frame.set_cmd(li, 0.02, 6, 0);
                frame.set_cmd(ro, 0.0, 6, 0);
            }
            _ => {}
        }
        let status = runner.step_with(frame.channels());
        assert_eq!(row[0], k.to_string());
        assert_eq!(
            row[1].parse::<f64>().unwrap().to_bits(),
            (k as f64 * dt).to_bits()
        );
        for (i, s) in status.iter().enumerate() {
            let cell = |j: usize| row[2 + 4 * i + j].parse::<f64>().unwrap().to_bits();
            assert_eq!(cell(0), s.delta.to_bits(), "tick {k} channel {i} delta");
            assert_eq!(
                cell(1),
                s.delta_dot.to_bits(),
                "tick {k} channel {i} delta_dot"
            );
            assert_eq!(
                cell(2),
                s.delta_ddot.to_bits(),
                "tick {k} channel {i} delta_ddot"
            );
            assert_eq!(
                row[2 + 4 * i + 3],
                s.flags.0.to_string(),
                "tick {k} channel {i} flags"
            );
        }
    }
    // The inputs did something: the reversal beyond travel hit the position
    // limit (bit 5), the NaN was rejected (bit 3), the silent channel went stale (bit 2).
    let flags = |k: usize, i: usize| rows[k][2 + 4 * i + 3].parse::<u32>().unwrap();
    assert_ne!(flags(250, lo) & (1 << 5), 0);
    assert_ne!(flags(400, li) & (1 << 3), 0);
    assert_ne!(flags(200, 2) & (1 << 2), 0);
}

#[test]
fn sim_is_deterministic_across_runs() {
    let dir = temp_dir("rigs-sim-determinism");
    let profile = write(&dir, "p.csv", PROFILE);
    let rig = root().join("launch-configs/shuttle-elevons.toml");
    let run = || {
        let out = cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        out.stdout
    };
    let a = run();
    assert_eq!(a, run());
    // Without --duration the run ends at the tick of the last row (t = 0.6 s).
    assert_eq!(String::from_utf8_lossy(&a).lines().count(), 1 + 601);
}

#[test]
fn inline_parameters_and_degrees_give_the_same_rig_as_the_file_and_radians() {
    let dir = temp_dir("rigs-inline");
    let by_file = format!(
        "[rig]\nname = \"f\"\nrate_hz = 1000\n[[actuator]]\nname = \"elevon_lo\"\nmodel = {{ file = \"models/actor_models.inp\", title = \"{ELEVON}\" }}\nlimits = {{ min_deg = -35.0, max_deg = 20.0 }}\nrate_limit = {{ deg_s = 20.0 }}\n"
    );
    let inline = format!(
        "[rig]\nname = \"i\"\nrate_hz = 1000\n[[actuator]]\nname = \"elevon_lo\"\nmodel = {{ type = \"hydraulic-b\", kav = 198.329, kact = 0.09438, kt = 0.16020E+07, r = 0.7226, ie = 268.67, be = 1250.0, kb = 0.0, kl = 0.204E+07, tc = 0.12, kdpf = 0.26E-03, kfb = 1.38396, compensator = [2, 0.015, 65.0, 0.6, 65.0] }}\nlimits = {{ min_rad = {}, max_rad = {} }}\nrate_limit = {{ rad_s = {} }}\n",
        (-35.0f64).to_radians(),
        20.0f64.to_radians(),
        20.0f64.to_radians()
    );
    let profile = write(
        &dir,
        "p.csv",
        "t,elevon_lo.cmd,elevon_lo.tl\n0,0.3,0\n0.2,-0.7,3000\n",
    );
    let sim = |rig: &str| {
        let path = write(
            &dir,
            rig,
            if rig == "file.toml" {
                &by_file
            } else {
                &inline
            },
        );
        let out = cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&path)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.5"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        out.stdout
    };
    assert_eq!(sim("file.toml"), sim("inline.toml"));
}

#[test]
fn profile_mistakes_name_the_line_and_column() {
    let dir = temp_dir("rigs-profile-errors");
    let rig = root().join("launch-configs/ema-rudder.toml");
    for (text, expected) in [
        (
            "t,rudder.cmd,elevator.cmd\n",
            "p.csv:1: column `elevator.cmd`: unknown column: expected `<actuator>.cmd` or `<actuator>.tl` with <actuator> one of rudder",
        ),
        (
            "t,rudder.cmd\n0,0.1\n0,0.2\n",
            "p.csv:3: column `t`: must increase from row to row",
        ),
        (
            "t,rudder.cmd\n0,abc\n",
            "p.csv:2: column `rudder.cmd`: expected a number, got \"abc\"",
        ),
        (
            "rudder.cmd,t\n",
            "p.csv:1: column `rudder.cmd`: the first column must be `t`",
        ),
    ] {
        let profile = write(&dir, "p.csv", text);
        let out = cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .args(["--profile", "p.csv"])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(expected),
            "{expected}\n{}",
            describe(&out)
        );
        let _ = profile;
    }
}

#[test]
fn scheduled_failures_act_on_the_ticks_their_triggers_name() {
    let dir = temp_dir("rigs-failure");
    let rig = write(
        &dir,
        "rig.toml",
        "[rig]\nname = \"f\"\nrate_hz = 1000\n[[actuator]]\nname = \"fin\"\nmodel = { file = \"models/actor_models.inp\", title = \"Missile Actuator\" }\nlimits = { min_deg = -20, max_deg = 20 }\n[[actuator.failure]]\nkind = \"stuck\"\nstart_s = 0.1\nend_tick = 200\n[[actuator.failure]]\nkind = \"hardover\"\ndirection = \"min\"\nstart_tick = 300\n",
    );
    let profile = write(&dir, "p.csv", "t,fin.cmd\n0,0.1\n");
    let out = cmd()
        .current_dir(&dir)
        .arg("sim")
        .arg(&rig)
        .arg("--profile")
        .arg(&profile)
        .arg("--duration=0.5")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let (_, rows) = read_csv(&String::from_utf8(out.stdout).unwrap());
    let failure = |k: usize| rows[k][5].parse::<u32>().unwrap() & (1 << 4) != 0;
    let delta = |k: usize| rows[k][2].parse::<f64>().unwrap();
    assert!(
        !failure(99)
            && failure(100)
            && failure(199)
            && !failure(200)
            && !failure(299)
            && failure(300)
    );
    // Stuck latches δ; the hardover then drives it toward the lower limit.
    assert_eq!(delta(100).to_bits(), delta(199).to_bits());
    assert!(delta(499) < -0.1, "{}", delta(499));
}

/// A rig of three different models (6, 8 and 4 states), so the `--states`
/// columns of one channel cannot be mistaken for another's; the names are
/// those of [`PROFILE`].
const MIXED_RIG: &str = r#"[rig]
name = "mixed"
rate_hz = 1000
[[actuator]]
name = "elevon_lo"
model = { file = "models/actor_models.inp", title = "Shuttle Elevon Actuator (with 2nd order filter)" }
rate_limit = { deg_s = 20.0 }
[[actuator]]
name = "elevon_li"
model = { file = "models/actor_models.inp", title = "Electro-Mechanical Rudder Actuator, Type-B (feet)" }
[[actuator]]
name = "elevon_ro"
model = { file = "models/actor_models.inp", title = "Shuttle Elevon Actuator (without filter)" }
"#;

#[test]
fn sim_states_adds_every_model_state_as_the_lockstep_runner_holds_it() {
    let dir = temp_dir("rigs-sim-states");
    let profile = write(&dir, "p.csv", PROFILE);
    let rig = write(&dir, "mixed.toml", MIXED_RIG);
    let sim = |extra: &[&str]| {
        let out = cmd()
            .current_dir(&dir)
            .arg("sim")
            .arg(&rig)
            .arg("--profile")
            .arg(&profile)
            .args(["--duration", "0.7"])
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", describe(&out));
        String::from_utf8(out.stdout).unwrap()
    };
    let plain = sim(&[]);
    let with = sim(&["--states"]);

    // The header: the usual columns, then <actuator>.<state> in model order
    // with `model show`'s names (quoted where a name has a comma).
    let loaded = actemu_runtime::rig::load(&rig).unwrap();
    let names = loaded.names();
    let mut expected = actemu_core::csv_header(&names);
    let mut state_names = Vec::new();
    for a in &loaded.actuators {
        for s in a.model.ss.state_names() {
            state_names.push(format!("{}.{s}", a.name));
        }
    }
    let header = actemu_core::csv_cells(with.lines().next().unwrap()).unwrap();
    assert_eq!(header.len(), 2 + 4 * 3 + 6 + 8 + 4);
    assert_eq!(header[14..], state_names[..]);
    assert!(header.contains(&"elevon_lo.Engine Rotation, (Delta) (radians)".to_string()));
    assert!(
        header.contains(&"elevon_li.Torque Motor Rot Angle (mu), (radians)".to_string()),
        "{header:?}"
    );
    for a in &loaded.actuators {
        actemu_core::csv_state_columns(&mut expected, &a.name, a.model.ss.state_names());
    }
    assert_eq!(with.lines().next().unwrap(), expected);

    // Without --states the CSV is what it was; with it, every row begins
    // with the very same cells.
    assert_eq!(
        plain.lines().next().unwrap(),
        actemu_core::csv_header(&names)
    );
    assert_eq!(plain.lines().count(), with.lines().count());
    assert_eq!(plain.lines().count(), 1 + 700);
    for (p, w) in plain.lines().zip(with.lines()).skip(1) {
        assert!(
            w.starts_with(p) && w[p.len()..].starts_with(','),
            "{p}\n{w}"
        );
    }

    // The state cells are the lockstep runner's state after each tick, bit
    // for bit.
    let prof = actemu_runtime::profile::read(&profile, &names).unwrap();
    let mut runner = loaded.lockstep();
    let mut stager = actemu_runtime::profile::Stager::new(&prof, names.len(), loaded.dt_s);
    let mut moved = [false; 3];
    for (k, line) in with.lines().skip(1).enumerate() {
        runner.step_from(&mut stager, &mut []).unwrap();
        let cells = actemu_core::csv_cells(line).unwrap();
        assert_eq!(cells[0], k.to_string());
        let mut col = 14;
        for (i, m) in moved.iter_mut().enumerate() {
            for (j, x) in runner.rig().state(i).unwrap().iter().enumerate() {
                let got: f64 = cells[col].parse().unwrap();
                assert_eq!(got.to_bits(), x.to_bits(), "tick {k} channel {i} state {j}");
                *m |= *x != 0.0;
                col += 1;
            }
        }
        assert_eq!(col, cells.len());
    }
    assert_eq!(moved, [true; 3]);
}

#[test]
fn sim_states_without_a_csv_is_refused() {
    let dir = temp_dir("rigs-sim-states-no-csv");
    let profile = write(&dir, "p.csv", PROFILE);
    let rig = write(&dir, "mixed.toml", MIXED_RIG);
    let out = cmd()
        .current_dir(&dir)
        .arg("sim")
        .arg(&rig)
        .arg("--profile")
        .arg(&profile)
        .args(["--states", "--log"])
        .arg(dir.join("x.mcap"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(describe(&out).contains("--states"), "{}", describe(&out));
}
