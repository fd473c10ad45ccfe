//! `actemu model …` end to end.

use crate::util::{fails, models_inp, ok};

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
