//! The `.Inp` reader on the shipped file and on every class of mistake.

mod common;

use actemu_models::{
    ActuatorKind, ActuatorParams, BatchOp, Compensator, InpErrorKind, parse_inp, parse_number,
};

const ELEVON: &str = "\
ACTUATOR INPUT DATA ............ HYDRAULIC TYPE B
Shuttle Elevon Actuator (without filter)
! Hydraulic Actuator Type (B) for the Space Shuttle Elevon,
! Without a Filter Compensator C(s)
Symbol Parameter Description (Units) Value
C(s) Order of Compensat:(0,1,2), Coefficients (---) 0
Kav Total Gain of Amplifier + Torque Motor (ft-lb/rad) 198.329
Kact Actuator Gain ........................(ft/s/ft-lb) 0.09438
Kt Piston Ram Stiffness ................... (lb/ft) 0.16020E+07
R Moment Arm of Actuator Ram from Gimbal (feet) 0.7226
Ie Elevon Inertia about Gimbal ............(ft-lb-s^2) 268.67
Be Elevon Viscous Damping ................(ft-lb-sec) 1250.0
Kb Elevon Gimbal Bearing Spring Constant (ft-lb/rad) 0.0
Kl Elevon Mount Structural Stiffness ...... (lb/ft) 0.204E+07
Tc Different. Pressure Feedbk Time Constant (seconds) 0.12
Kdpf Differ Pressure Feedbk Linearizat. Gain (ft-lb/lb) 0.26E-03
Kfb Position Feedback Gain ................ (rad/feet) 1.38396
";

fn err(text: &str) -> (usize, InpErrorKind, String) {
    let e = parse_inp(text, "bad.inp").expect_err("must be rejected");
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("bad.inp:{}: ", e.line)), "{msg}");
    (e.line, e.kind, msg)
}

#[test]
fn shipped_file_holds_every_printed_data_set() {
    let f = common::shipped();
    let titles = f.titles();
    for t in [
        "TVC Engine Actuator Example ...",
        "Missile Actuator-A",
        "Missile Actuator",
        "Shuttle Main Engine Hydraulic Actuator (Type-B)",
        "Shuttle Main Engine Actuator (with 1st order filter)",
        "Shuttle Elevon Actuator (without filter)",
        "Shuttle Elevon Actuator (with 2nd order filter)",
        "Electro-Mechanical Rudder Actuator, Type-B (feet)",
        "Electro-Mechanical Actuator for an Elevator",
        "Electro-Mechanical Actuator with an Extendable Push Rod Simplified",
        "Electro-Mechanical Stage-1 Actuator",
    ] {
        assert!(titles.contains(&t), "missing {t:?} in {titles:?}");
    }
    assert_eq!(titles.len(), 11);
    let batch = f.batch.as_ref().expect("batch block");
    assert_eq!(
        batch
            .entries
            .iter()
            .filter(|e| e.op == BatchOp::ActuatorModel)
            .count(),
        11
    );
    assert!(batch.entries.iter().any(|e| e.op == BatchOp::ToMatlab));
    assert_eq!(f.matlab.len(), 1);
    assert_eq!(f.matlab[0].m_file, "EMA_Stg1");
    // The two missile variants really differ (4.4 dialog vs 4.6 listing).
    let bm = |t| match f.get(t).unwrap().params {
        ActuatorParams::HydraulicA(p) => (p.bm, p.km),
        _ => panic!("not hydraulic A"),
    };
    assert_eq!(bm("Missile Actuator-A"), (0.2280e8, 0.1330e8));
    assert_eq!(bm("Missile Actuator"), (0.288e8, 0.13333e8));
    // Comments are kept.
    let e = f
        .get("Shuttle Elevon Actuator (with 2nd order filter)")
        .unwrap();
    assert_eq!(
        e.comments[1],
        "a second order notch filter in the control loop at 65 (rad/sec)"
    );
    assert_eq!(
        e.compensator,
        Compensator::SecondOrder {
            zeta_n: 0.015,
            wn_rad_s: 65.0,
            zeta_d: 0.6,
            wd_rad_s: 65.0
        }
    );
    for d in &f.data_sets {
        d.build().unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn fortran_numbers_in_every_printed_form_parse() {
    for (text, v) in [
        ("0.16020E+07", 0.1602e7),
        ("1.0 e 7", 1.0e7),
        ("0.11100e+06", 0.111e6),
        ("2.652 e6", 2.652e6),
        ("1. 2e+9", 1.2e9),
        ("16500.", 16500.0),
        ("6.1947e-5", 6.1947e-5),
        ("1.0D+07", 1.0e7),
        ("-0.5", -0.5),
    ] {
        assert_eq!(parse_number(text), Some(v), "{text}");
    }
    for text in ["", "abc", "1.2.3", "inf", "NaN", "1e999", "e", "--1"] {
        assert_eq!(parse_number(text), None, "{text}");
    }
}

#[test]
fn a_row_without_units_keeps_a_spaced_number_whole() {
    let text = ELEVON.replace(
        "Kt Piston Ram Stiffness ................... (lb/ft) 0.16020E+07",
        "Kt 1.602 e 6",
    );
    let f = parse_inp(&text, "x.inp").unwrap();
    match f.data_sets[0].params {
        ActuatorParams::HydraulicB(p) => assert_eq!(p.kt, 1.602e6),
        _ => unreachable!(),
    }
}

#[test]
fn unknown_parameter_names_line_and_symbol() {
    let text = ELEVON.replace("Kb Elevon", "Kx Elevon");
    let (line, kind, msg) = err(&text);
    assert_eq!(line, 13);
    assert!(
        matches!(kind, InpErrorKind::UnknownParameter { ref symbol, kind: ActuatorKind::HydraulicB } if symbol == "Kx")
    );
    assert!(msg.contains("\"Kx\""), "{msg}");
}

#[test]
fn duplicate_parameter_names_both_lines() {
    let text = ELEVON.replace(
        "Kl Elevon Mount",
        "R Moment Arm again (feet) 0.8\nKl Elevon Mount",
    );
    let (line, kind, _) = err(&text);
    assert_eq!(line, 14);
    assert_eq!(
        kind,
        InpErrorKind::DuplicateParameter {
            symbol: "R".into(),
            first_line: 10
        }
    );
}

#[test]
fn missing_parameter_names_the_data_set() {
    let text = ELEVON.replace(
        "Kdpf Differ Pressure Feedbk Linearizat. Gain (ft-lb/lb) 0.26E-03\n",
        "",
    );
    let (line, kind, msg) = err(&text);
    assert_eq!(line, 1);
    assert!(matches!(
        kind,
        InpErrorKind::MissingParameter { symbol: "Kdpf", .. }
    ));
    assert!(
        msg.contains("Shuttle Elevon Actuator (without filter)") && msg.contains("Kdpf"),
        "{msg}"
    );
    let (_, kind, _) = err(&ELEVON.replace(
        "C(s) Order of Compensat:(0,1,2), Coefficients (---) 0\n",
        "",
    ));
    assert!(matches!(
        kind,
        InpErrorKind::MissingParameter { symbol: "C(s)", .. }
    ));
}

#[test]
fn bad_number_names_line_and_parameter() {
    let text = ELEVON.replace("(seconds) 0.12", "(seconds) 0.1x2");
    let (line, kind, _) = err(&text);
    assert_eq!(line, 15);
    assert_eq!(
        kind,
        InpErrorKind::BadNumber {
            symbol: "Tc".into(),
            text: "0.1x2".into()
        }
    );
    let (line, kind, _) = err(&ELEVON.replace("(rad/feet) 1.38396", "(rad/feet)"));
    assert_eq!(line, 17);
    assert_eq!(
        kind,
        InpErrorKind::MissingValue {
            symbol: "Kfb".into()
        }
    );
}

#[test]
fn bad_compensator_rows_are_rejected() {
    for (row, why) in [
        ("3", "order 3"),
        ("1, 0.0", "takes 2 coefficients, found 1"),
        ("2, 0.015, 65.0, 0.6", "takes 4 coefficients, found 3"),
        ("1, 0.0, 0.0", "tau_d must be > 0"),
        ("2, 0.015, 65.0, 0.6, -65.0", "wd must be > 0"),
        ("1, a, 0.1", "\"a\" is not a number"),
    ] {
        let text = ELEVON.replace("Coefficients (---) 0", &format!("Coefficients (---) {row}"));
        let (line, kind, msg) = err(&text);
        assert_eq!(line, 6, "{row}");
        assert!(matches!(kind, InpErrorKind::BadCompensator { .. }), "{row}");
        assert!(msg.contains(why), "{row}: {msg}");
    }
}

#[test]
fn unknown_type_and_missing_title_are_rejected() {
    let (line, kind, _) = err(&ELEVON.replace("HYDRAULIC TYPE B", "PNEUMATIC TYPE C"));
    assert_eq!(
        (line, kind),
        (1, InpErrorKind::UnknownType("PNEUMATIC TYPE C".into()))
    );
    let (line, kind, _) = err("ACTUATOR INPUT DATA ....... HYDRAULIC TYPE B\n! only a comment\n");
    assert_eq!((line, kind), (1, InpErrorKind::MissingTitle));
}

#[test]
fn duplicate_titles_and_unknown_batch_titles_are_rejected() {
    let (line, kind, _) = err(&format!("{ELEVON}\n{ELEVON}"));
    assert_eq!(line, 19);
    assert!(matches!(
        kind,
        InpErrorKind::DuplicateTitle { first_line: 1, .. }
    ));
    let batch = "BATCH MODE INSTRUCTIONS .....\nBatch set\nActuator Model : No Such Actuator\n";
    let (line, kind, _) = err(&format!("{batch}{ELEVON}"));
    assert_eq!(
        (line, kind),
        (
            3,
            InpErrorKind::BatchTitleNotFound {
                title: "No Such Actuator".into()
            }
        )
    );
    let (line, kind, _) = err("BATCH MODE INSTRUCTIONS .....\nBatch set\nBuild Everything : x\n");
    assert_eq!(line, 3);
    assert!(matches!(kind, InpErrorKind::BadBatchLine(_)));
}

#[test]
fn stray_lines_outside_blocks_are_rejected() {
    let (line, kind, _) = err(&format!("hello\n{ELEVON}"));
    assert_eq!(
        (line, kind),
        (1, InpErrorKind::UnexpectedLine("hello".into()))
    );
}

#[test]
fn symbols_match_without_regard_to_case_and_c_s_may_have_a_space() {
    let text = ELEVON
        .replace("Kfb Position", "KFB Position")
        .replace("C(s) Order", "C (s) Order");
    assert!(parse_inp(&text, "x.inp").is_ok());
}

#[test]
fn missing_file_is_an_io_error_naming_the_file() {
    let e = actemu_models::read_inp("/nonexistent/x.inp").unwrap_err();
    assert!(matches!(e.kind, InpErrorKind::Io(_)));
    assert!(
        e.to_string()
            .starts_with("/nonexistent/x.inp:0: cannot read file")
    );
}
