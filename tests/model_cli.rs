//! `actemu model …` end to end.

use crate::util::{cmd, describe, fails, models_inp, ok, temp_dir, write};

fn inp() -> String {
    models_inp().display().to_string()
}

#[test]
fn model_list_shows_every_data_set_with_type_states_and_stability() {
    let out = ok(&["model", "list", &inp()]);
    assert_eq!(out.lines().count(), 12, "{out}");
    let tvc = out
        .lines()
        .find(|l| l.starts_with("TVC Engine Actuator Example"))
        .unwrap();
    assert!(
        tvc.contains("SIMPLE GENERIC MODEL") && tvc.contains(" 3 ") && tvc.contains("NO ("),
        "{tvc}"
    );
    let rudder = out.lines().find(|l| l.contains("Rudder")).unwrap();
    assert!(
        rudder.contains("ELECTROMECHANICAL TYPE B")
            && rudder.contains(" 8 ")
            && rudder.ends_with("yes"),
        "{rudder}"
    );
}

/// The printed rows of the three systems the manual prints, as they must
/// appear in `actemu model qdr` (12-digit entries only; the scan garbled
/// the others).
const PRINTED_ROWS: &[(&str, &[&str])] = &[
    (
        "TVC Engine Actuator Example ...",
        &[
            "Number of Inputs, States, Outputs, Sample Time dT (for discrete)=    2    3    3    0.0000",
            "1-Row  -0.241076622222E+02",
            "3-Row   0.925431571454E+05 -0.277629471436E+05 -0.211865354791E+01",
            "1-Row   0.146803800000E+02  0.000000000000E+00",
            "3-Row   0.000000000000E+00  0.254239442707E+00",
        ],
    ),
    (
        "Shuttle Elevon Actuator (without filter)",
        &[
            "1-Row  -0.476444909333E+02 -0.847340446418E+04 -0.167404640751E+04 -0.300977352000E+03",
            "3-Row   0.000000000000E+00  0.000000000000E+00  0.000000000000E+00  0.100000000000E+01",
            "1-Row   0.779654257565E+04  0.000000000000E+00",
            "2-Row   0.187182910200E+02  0.000000000000E+00",
            "4-Row   0.000000000000E+00  0.372203818811E-02",
            "3-Row   0.000000000000E+00  0.430865076116E+04",
        ],
    ),
    (
        "Electro-Mechanical Rudder Actuator, Type-B (feet)",
        &[
            "2-Row  -0.205278194611E+07 -0.285714285714E+00  0.210685104220E+07  0.000000000000E+00  0.119657142857E+06  0.000000000000E+00",
            "4-Row   0.141263958768E+03  0.000000000000E+00 -0.159921462756E+05 -0.306513409962E+02  0.000000000000E+00  0.000000000000E+00",
            "6-Row   0.753833969328E+06  0.000000000000E+00  0.000000000000E+00  0.000000000000E+00 -0.443431746664E+05 -0.300000000000E+04",
            "7-Row  -0.171690899847E-01  0.000000000000E+00 -0.165632943569E+01",
            "8-Row  -0.686763599390E+02  0.000000000000E+00 -0.662531774276E+04",
            "7-Row   0.360000000000E+01  0.000000000000E+00",
            "8-Row   0.144000000000E+05  0.000000000000E+00",
        ],
    ),
];

#[test]
fn model_qdr_prints_every_data_set_and_the_printed_numbers() {
    let out = ok(&["model", "qdr", &inp()]);
    assert_eq!(out.matches("STATE-SPACE SYSTEM ...").count(), 11);
    for (title, rows) in PRINTED_ROWS {
        let start = out
            .find(&format!("STATE-SPACE SYSTEM ...\n{title}\n"))
            .unwrap_or_else(|| panic!("{title}"));
        let end = out[start + 1..]
            .find("STATE-SPACE SYSTEM")
            .map_or(out.len(), |e| start + 1 + e);
        let sys = &out[start..end];
        for row in *rows {
            assert!(sys.contains(row), "{title}: missing\n{row}\nin\n{sys}");
        }
    }
}

#[test]
fn model_qdr_with_dt_writes_the_discrete_system_and_reads_back() {
    let out = ok(&[
        "model",
        "qdr",
        &inp(),
        "--title",
        "Shuttle Elevon Actuator (without filter)",
        "--dt",
        "0.001",
    ]);
    assert!(
        out.contains("(for discrete)=    2    4    3    0.0010"),
        "{out}"
    );
    let back = actemu_models::parse_qdr(&out, "stdout").unwrap();
    let m = actemu_models::read_inp(models_inp())
        .unwrap()
        .get("Shuttle Elevon Actuator (without filter)")
        .unwrap()
        .build()
        .unwrap();
    let d = m.ss.discretize(0.001).unwrap();
    for (u, v) in back[0].a.iter().zip(d.phi().iter()) {
        assert!((u - v).abs() <= 5e-12 * v.abs().max(1e-300), "{u} vs {v}");
    }
    assert_eq!(back[0].dt_s, 0.001);
}

#[test]
fn model_show_reports_stiffnesses_eigenvalues_dc_gain_and_bandwidth() {
    let out = ok(&[
        "model",
        "show",
        &inp(),
        "--title",
        "Shuttle Elevon Actuator (with 2nd order filter)",
    ]);
    for want in [
        "Parameters",
        "Kav",
        "198.329",
        "KT =",
        "Eigenvalues",
        "stable",
        "delta/delta_c = 0.99995",
        "Bandwidth (-3 dB of delta/delta_c): 42.",
        "overshoot",
    ] {
        assert!(out.contains(want), "missing {want:?}:\n{out}");
    }
    let out = ok(&[
        "model",
        "show",
        &inp(),
        "--title",
        "TVC Engine Actuator Example ...",
    ]);
    assert!(out.contains("UNSTABLE"), "{out}");
}

#[test]
fn model_matlab_writes_a_function_named_from_the_files_conversion_block() {
    let out = ok(&[
        "model",
        "matlab",
        &inp(),
        "--title",
        "Electro-Mechanical Stage-1 Actuator",
    ]);
    assert!(out.starts_with("function [a,b,c,d] = ema_stg1\n"), "{out}");
    assert!(out.trim_end().ends_with("end"));
}

#[test]
fn model_commands_name_the_problem_when_input_is_wrong() {
    let err = fails(&["model", "show", &inp(), "--title", "No Such Actuator"]);
    assert!(
        err.contains("no data set titled \"No Such Actuator\"")
            && err.contains("Shuttle Elevon Actuator (without filter)"),
        "{err}"
    );
    let err = fails(&["model", "list", "/nonexistent.inp"]);
    assert!(
        err.contains("/nonexistent.inp:0: cannot read file"),
        "{err}"
    );
    let err = fails(&["model", "qdr", &inp(), "--dt", "0"]);
    assert!(err.contains("dt"), "{err}");
    let err = fails(&["model", "qdr", &inp(), "--dt=-1e-3"]);
    assert!(err.contains("dt"), "{err}");
}

#[test]
fn every_model_command_has_help() {
    for sub in [
        &["model", "--help"][..],
        &["model", "list", "--help"],
        &["model", "show", "--help"],
        &["model", "qdr", "--help"],
        &["model", "matlab", "--help"],
    ] {
        let out = ok(sub);
        assert!(out.contains("Usage:"), "{sub:?}: {out}");
    }
}

// ---- Bad and extreme input files (issue 11) ----

/// The Shuttle elevon set of the manual (§4.5.4) with `r` as its moment arm
/// R, on line 10 of the file.
fn elevon_inp(r: &str) -> String {
    format!(
        "ACTUATOR INPUT DATA ............ HYDRAULIC TYPE B\n\
         Shuttle Elevon Actuator (without filter)\n\
         Symbol Parameter Description (Units) Value\n\
         C(s) Order of Compensat:(0,1,2), Coefficients (---) 0\n\
         Kav  Total Gain of Amplifier + Torque Motor (ft-lb/rad) 198.329\n\
         Kact Actuator Gain ........................(ft/s/ft-lb) 0.09438\n\
         Kt   Piston Ram Stiffness ................... (lb/ft) 0.16020E+07\n\
         \n\
         ! the arm\n\
         R    Moment Arm of Actuator Ram from Gimbal (feet) {r}\n\
         Ie   Elevon Inertia about Gimbal ............(ft-lb-s^2) 268.67\n\
         Be   Elevon Viscous Damping ................(ft-lb-sec) 1250.0\n\
         Kb   Elevon Gimbal Bearing Spring Constant (ft-lb/rad) 0.0\n\
         Kl   Elevon Mount Structural Stiffness ...... (lb/ft) 0.204E+07\n\
         Tc   Different. Pressure Feedbk Time Constant (seconds) 0.12\n\
         Kdpf Differ Pressure Feedbk Linearizat. Gain (ft-lb/lb) 0.26E-03\n\
         Kfb  Position Feedback Gain ................ (rad/feet) 1.38396\n"
    )
}

/// A one-actuator rig on `file`'s elevon set, named for this test.
fn elevon_rig(dir: &std::path::Path, test: &str, file: &str) -> std::path::PathBuf {
    write(
        dir,
        &format!("{test}.toml"),
        &format!(
            "[rig]\nname = \"t-{test}-{}\"\nrate_hz = 1000\n\n[[actuator]]\nname = \"elevon\"\n\
             model = {{ file = \"{file}\", title = \"Shuttle Elevon Actuator (without filter)\" }}\n",
            std::process::id()
        ),
    )
}

/// Runs `actemu <args>` in `dir`; it must exit 2 without a panic.
fn bad_input(dir: &std::path::Path, args: &[&str]) -> String {
    let out = cmd().current_dir(dir).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(
        out.status.code(),
        Some(2),
        "actemu {args:?}: {}",
        describe(&out)
    );
    assert!(!stderr.contains("panicked"), "actemu {args:?}: {stderr}");
    assert!(
        !String::from_utf8_lossy(&out.stdout).contains("NaN"),
        "{}",
        describe(&out)
    );
    stderr
}

#[test]
fn an_extreme_moment_arm_is_refused_by_model_show_check_and_run_naming_file_line_and_r() {
    let dir = temp_dir("model-extreme-r");
    write(&dir, "bad.inp", &elevon_inp("1.0E+300"));
    let want = "bad.inp:10: Shuttle Elevon Actuator (without filter): R is out of range";
    let err = bad_input(
        &dir,
        &[
            "model",
            "show",
            "bad.inp",
            "--title",
            "Shuttle Elevon Actuator (without filter)",
        ],
    );
    assert!(err.contains(want) && err.contains("(got 1e300)"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let err = bad_input(&dir, &["model", "list", "bad.inp"]);
    assert!(err.contains(want), "{err}");
    let err = bad_input(&dir, &["model", "qdr", "bad.inp"]);
    assert!(err.contains(want), "{err}");
    let rig = elevon_rig(&dir, "extreme-r", "bad.inp");
    for args in [
        &["check", rig.to_str().unwrap()][..],
        &[
            "run",
            rig.to_str().unwrap(),
            "--lockstep",
            "--duration",
            "0.01",
        ],
    ] {
        let err = bad_input(&dir, args);
        assert!(
            err.contains("actuator[0].model.title") || err.contains("rig.toml:"),
            "{err}"
        );
        assert!(err.contains("R is out of range"), "{args:?}: {err}");
    }
    // The same file with the printed arm works, and shows no NaN.
    write(&dir, "good.inp", &elevon_inp("0.7226"));
    let out = cmd()
        .current_dir(&dir)
        .args([
            "model",
            "show",
            "good.inp",
            "--title",
            "Shuttle Elevon Actuator (without filter)",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("stable") && !text.contains("NaN"), "{text}");
}

#[test]
fn a_tiny_moment_arm_never_prints_nan_in_model_show() {
    // 1e-300 ft: finite and valid alone; either the model builds with
    // finite numbers or it is refused naming R.
    let dir = temp_dir("model-tiny-r");
    write(&dir, "tiny.inp", &elevon_inp("1.0E-300"));
    let out = cmd()
        .current_dir(&dir)
        .args([
            "model",
            "show",
            "tiny.inp",
            "--title",
            "Shuttle Elevon Actuator (without filter)",
        ])
        .output()
        .unwrap();
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        !all.contains("NaN") && !all.contains("panicked"),
        "{}",
        describe(&out)
    );
    match out.status.code() {
        Some(0) => assert!(all.contains("Eigenvalues"), "{all}"),
        Some(2) => assert!(all.contains("tiny.inp:10:") && all.contains(" R "), "{all}"),
        _ => panic!("{}", describe(&out)),
    }
}

#[test]
fn model_list_refuses_a_title_of_65536_characters_without_a_panic() {
    let dir = temp_dir("model-long-title");
    let text = elevon_inp("0.7226").replace(
        "Shuttle Elevon Actuator (without filter)",
        &"T".repeat(65_536),
    );
    write(&dir, "long.inp", &text);
    let err = bad_input(&dir, &["model", "list", "long.inp"]);
    assert!(
        err.contains(
            "long.inp:2: title of 65536 characters is longer than the 256 a title may have"
        ),
        "{err}"
    );
    // The longest title allowed lists (its column overflows, it does not widen).
    let text =
        elevon_inp("0.7226").replace("Shuttle Elevon Actuator (without filter)", &"T".repeat(256));
    write(&dir, "ok.inp", &text);
    let out = cmd()
        .current_dir(&dir)
        .args(["model", "list", "ok.inp"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains(&"T".repeat(256)));
}

#[test]
fn an_inp_file_and_a_profile_with_a_utf8_bom_are_accepted() {
    let dir = temp_dir("model-bom");
    let inp = format!("\u{feff}{}", elevon_inp("0.7226"));
    write(&dir, "bom.inp", &inp);
    let out = cmd()
        .current_dir(&dir)
        .args(["model", "list", "bom.inp"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("Shuttle Elevon Actuator (without filter)")
    );
    let rig = elevon_rig(&dir, "bom", "bom.inp");
    let profile = write(&dir, "p.csv", "\u{feff}t, elevon.cmd\n0, 0.01\n");
    let out = cmd()
        .current_dir(&dir)
        .arg("sim")
        .arg(&rig)
        .arg("--profile")
        .arg(&profile)
        .arg("--duration=0.005")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", describe(&out));
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).lines().count(),
        1 + 5,
        "{}",
        describe(&out)
    );
}

#[test]
fn a_model_path_naming_a_device_a_fifo_or_a_directory_is_refused() {
    let dir = temp_dir("model-special");
    let fifo = dir.join("model.fifo");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    std::fs::create_dir(dir.join("a-dir.inp")).unwrap();
    for (path, what) in [
        ("/dev/zero", "a character device"),
        ("model.fifo", "a FIFO"),
        ("a-dir.inp", "a directory"),
    ] {
        let err = bad_input(&dir, &["model", "list", path]);
        assert!(
            err.contains(&format!(
                "{path}:0: cannot read file: not a regular file (it is {what})"
            )),
            "{err}"
        );
        let rig = elevon_rig(&dir, "special", path);
        let err = bad_input(&dir, &["check", rig.to_str().unwrap()]);
        assert!(
            err.contains(&format!("not a regular file (it is {what})")),
            "{err}"
        );
        // A rig file or profile that is one is refused the same way.
        let err = bad_input(&dir, &["check", path]);
        assert!(
            err.contains(&format!("not a regular file (it is {what})")),
            "{err}"
        );
        let rig = elevon_rig(&dir, "special", "good.inp");
        write(&dir, "good.inp", &elevon_inp("0.7226"));
        let err = bad_input(&dir, &["sim", rig.to_str().unwrap(), "--profile", path]);
        assert!(
            err.contains(&format!("not a regular file (it is {what})")),
            "{err}"
        );
    }
}

#[test]
fn a_missing_file_is_reported_with_the_os_message_exactly_once() {
    let os = std::io::Error::from_raw_os_error(libc::ENOENT).to_string();
    let dir = temp_dir("model-missing");
    let rig = elevon_rig(&dir, "missing", "nope.inp");
    write(&dir, "good.inp", &elevon_inp("0.7226"));
    let good = elevon_rig(&dir, "missing-good", "good.inp");
    let cases: Vec<Vec<String>> = vec![
        vec!["model".into(), "list".into(), "/nonexistent/x.inp".into()],
        vec!["check".into(), "/nonexistent/x.toml".into()],
        vec!["check".into(), rig.display().to_string()],
        vec![
            "sim".into(),
            good.display().to_string(),
            "--profile".into(),
            "/nonexistent/p.csv".into(),
        ],
        vec!["log".into(), "info".into(), "/nonexistent/x.mcap".into()],
    ];
    for args in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = cmd().current_dir(&dir).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}: {}", describe(&out));
        assert_eq!(stderr.matches(&os).count(), 1, "{args:?}: {stderr}");
    }
}
