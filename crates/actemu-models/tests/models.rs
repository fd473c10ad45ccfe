//! Builders beyond the printed systems: validation, stability, compensators,
//! EMA A (on made-up data), the float variant, the `.Qdr` and Matlab writers.

mod common;

use actemu_lti::DMatrix;
use actemu_models::{ActuatorParams, Compensator, QdrSystem, parse_qdr, to_matlab};

/// δ/δc and δ/TL at DC: −C·A⁻¹·B + D, first output row.
fn dc(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>, d: &DMatrix<f64>) -> (f64, f64) {
    let x = a.clone().lu().solve(b).expect("A is regular");
    let g = d - c * x;
    (g[(0, 0)], g[(0, 1)])
}

#[test]
fn the_seeds_tvc_example_is_reported_unstable() {
    let m = common::model("TVC Engine Actuator Example ...");
    let e = m.require_stable().unwrap_err();
    assert_eq!(e.eigenvalues.len(), 2);
    for ev in &e.eigenvalues {
        assert!(
            (ev.re - 10.96).abs() < 0.01 && (ev.im.abs() - 169.56).abs() < 0.01,
            "{ev}"
        );
    }
    let msg = e.to_string();
    assert!(
        msg.contains("TVC Engine Actuator Example") && msg.contains("unstable"),
        "{msg}"
    );
    // The third eigenvalue of the note: about −48.2.
    assert!(
        m.eigenvalues()
            .iter()
            .any(|e| (e.re + 48.15).abs() < 0.01 && e.im == 0.0)
    );
}

#[test]
fn every_other_shipped_data_set_is_stable() {
    for d in &common::shipped().data_sets {
        let m = d.build().unwrap();
        if m.title().starts_with("TVC Engine") {
            continue;
        }
        m.require_stable().unwrap_or_else(|e| panic!("{e}"));
    }
}

#[test]
fn an_unused_integrator_is_decoupled_not_unstable() {
    // The rudder set has Ki = 0: its error integral feeds nothing.
    let m = common::model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    assert_eq!(m.decoupled_states(), vec![6]);
    assert!(
        m.eigenvalues().iter().any(|e| e.norm() < 1e-9),
        "{:?}",
        m.eigenvalues()
    );
    assert!(m.coupled_eigenvalues().iter().all(|e| e.re < 0.0));
    // The Stage-1 set uses its integral (Ki = 4.8): nothing is decoupled.
    assert!(
        common::model("Electro-Mechanical Stage-1 Actuator")
            .decoupled_states()
            .is_empty()
    );
}

#[test]
fn non_physical_data_is_rejected_with_file_line_and_symbol() {
    let f = common::shipped();
    let mut d = f
        .get("Shuttle Elevon Actuator (without filter)")
        .unwrap()
        .clone();
    let ActuatorParams::HydraulicB(ref mut p) = d.params else {
        unreachable!()
    };
    p.ie = -268.67;
    let e = d.build().unwrap_err();
    let line = d.source.as_ref().unwrap().param_lines[4];
    assert_eq!(e.what, "Ie");
    assert!(e.to_string().ends_with(&format!(
        "actor_models.inp:{line}: Shuttle Elevon Actuator (without filter): Ie must be > 0 (got -268.67)"
    )), "{e}");
    for (field, v) in [
        ("kt", 0.0),
        ("r", 0.0),
        ("tc", 0.0),
        ("be", -1.0),
        ("kfb", f64::NAN),
    ] {
        let mut d = d.clone();
        let ActuatorParams::HydraulicB(ref mut p) = d.params else {
            unreachable!()
        };
        p.ie = 268.67;
        match field {
            "kt" => p.kt = v,
            "r" => p.r = v,
            "tc" => p.tc = v,
            "be" => p.be = v,
            _ => p.kfb = v,
        }
        let e = d.validate().unwrap_err();
        assert_eq!(e.what.to_lowercase(), field, "{e}");
    }
    let mut d = f
        .get("Electro-Mechanical Stage-1 Actuator")
        .unwrap()
        .clone();
    let ActuatorParams::EmaB(ref mut p) = d.params else {
        unreachable!()
    };
    p.ngr = 0.0;
    assert!(
        d.validate()
            .unwrap_err()
            .to_string()
            .contains("Ngr must be > 0 (got 0)")
    );
    let mut d = f
        .get("Electro-Mechanical Stage-1 Actuator")
        .unwrap()
        .clone();
    d.compensator = Compensator::FirstOrder {
        tau_n_s: 0.0,
        tau_d_s: -0.1,
    };
    assert!(
        d.validate()
            .unwrap_err()
            .to_string()
            .contains("C(s) tau_d must be > 0 (got -0.1)")
    );
}

#[test]
fn compensators_are_unit_gain_at_dc_and_add_their_states_last() {
    for (plain, filtered, extra) in [
        (
            "Shuttle Main Engine Hydraulic Actuator (Type-B)",
            "Shuttle Main Engine Actuator (with 1st order filter)",
            1,
        ),
        (
            "Shuttle Elevon Actuator (without filter)",
            "Shuttle Elevon Actuator (with 2nd order filter)",
            2,
        ),
    ] {
        let (p, f) = (common::model(plain), common::model(filtered));
        assert_eq!(f.ss.n_states(), p.ss.n_states() + extra);
        let (g0, t0) = dc(p.ss.a(), p.ss.b(), p.ss.c(), p.ss.d());
        let (g1, t1) = dc(f.ss.a(), f.ss.b(), f.ss.c(), f.ss.d());
        assert!((g0 - g1).abs() < 1e-9 * g0.abs(), "{plain}: {g0} vs {g1}");
        assert!(
            (t0 - t1).abs() < 1e-9 * t0.abs().max(1e-12),
            "{plain}: {t0} vs {t1}"
        );
        // The first states are the same physics.
        let n = p.ss.n_states();
        assert_eq!(&f.ss.state_names()[..n], p.ss.state_names());
    }
}

#[test]
fn second_order_compensator_realizes_its_transfer_function() {
    // The notch alone: C(jω) from the builder's realization (a 1-state
    // "plant" is not needed: read the compensator block of the elevon's A).
    let m = common::model("Shuttle Elevon Actuator (with 2nd order filter)");
    let a = m.ss.a();
    // States 4 and 5 are x1, x2: [[0, −ωd²], [1, −2ζdωd]].
    assert_eq!(a[(4, 5)], -65.0f64 * 65.0);
    assert_eq!(a[(5, 4)], 1.0);
    assert!((a[(5, 5)] + 2.0 * 0.6 * 65.0).abs() < 1e-12);
}

use actemu_models::testing::made_up_ema_a;

#[test]
fn ema_a_on_made_up_data_has_the_printed_equations_dc_gain() {
    // With Ksp = 0 the spring xf settles to 0, Θ = N·δ, and the loop nulls
    // Ve: δ/δc = Gp/(Kpl + Kpm·N), with or without motor/amplifier lags.
    for imd in [0.0, 1.0] {
        let m = made_up_ema_a(imd, 0.0).build().unwrap();
        assert_eq!(m.ss.n_states(), if imd == 1.0 { 6 } else { 4 });
        m.require_stable().unwrap_or_else(|e| panic!("{e}"));
        let (g, _) = dc(m.ss.a(), m.ss.b(), m.ss.c(), m.ss.d());
        let expected = 1000.0 / (800.0 + 4.0 * 50.0);
        assert!((g - expected).abs() < 1e-9, "imd={imd}: {g} vs {expected}");
        assert_eq!(m.delta_state, 2);
        assert_eq!(m.delta_dot_state, 3);
    }
    // The two variants agree at low frequency even with a bearing spring.
    let g: Vec<f64> = [0.0, 1.0]
        .map(|imd| {
            let m = made_up_ema_a(imd, 500.0).build().unwrap();
            dc(m.ss.a(), m.ss.b(), m.ss.c(), m.ss.d()).0
        })
        .to_vec();
    assert!((g[0] - g[1]).abs() < 1e-9 * g[0].abs());
}

#[test]
fn float_variant_leaves_the_load_to_tl_spring_and_damping() {
    let m = common::model("Shuttle Elevon Actuator (without filter)");
    let (a, b) = (m.float_ss.a(), m.float_ss.b());
    let dd = m.delta_dot_state;
    for j in 0..a.ncols() {
        let expected = if j == m.delta_dot_state {
            -1250.0 / 268.67
        } else {
            0.0
        };
        assert!((a[(dd, j)] - expected).abs() < 1e-12, "A({dd},{j})");
    }
    assert_eq!(b[(dd, 0)], 0.0);
    assert!((b[(dd, 1)] - 1.0 / 268.67).abs() < 1e-15);
    // Same state vector and the same servo rows as the nominal model.
    assert_eq!(m.float_ss.state_names(), m.ss.state_names());
    assert_eq!(a.row(1), m.ss.a().row(1));
    assert_eq!(m.float_ss.c().row(2), a.row(dd));
}

#[test]
fn qdr_written_for_every_data_set_reads_back() {
    let f = common::shipped();
    let mut text = String::new();
    let mut models = Vec::new();
    for d in &f.data_sets {
        let m = d.build().unwrap();
        text.push_str(&QdrSystem::continuous(m.title(), &d.comments, &m.ss).to_qdr());
        models.push(m);
    }
    let back = parse_qdr(&text, "all.qdr").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back.len(), models.len());
    for (s, m) in back.iter().zip(&models) {
        assert_eq!(s.title, m.title());
        assert_eq!(s.comments, m.data.comments);
        assert_eq!(s.dt_s, 0.0);
        assert_eq!(s.states, m.ss.state_names());
        assert_eq!(s.inputs, m.ss.input_names());
        assert_eq!(s.outputs, m.ss.output_names());
        for (x, y) in [
            (&s.a, m.ss.a()),
            (&s.b, m.ss.b()),
            (&s.c, m.ss.c()),
            (&s.d, m.ss.d()),
        ] {
            assert_eq!(x.shape(), y.shape());
            for (u, v) in x.iter().zip(y.iter()) {
                assert!((u - v).abs() <= 5e-12 * v.abs(), "{}: {u} vs {v}", s.title);
            }
        }
    }
    // Wide matrices are written in column groups.
    let ema = &text[text.find("Electro-Mechanical Rudder").unwrap()..];
    assert!(ema.contains("7-Column"));
}

#[test]
fn qdr_reader_reports_the_line_of_a_malformed_entry() {
    let m = common::model("TVC Engine Actuator Example ...");
    let text = QdrSystem::continuous(m.title(), &[], &m.ss)
        .to_qdr()
        .replace("0.146803800000E+02", "0.1468x3800000E+02");
    let e = parse_qdr(&text, "x.qdr").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("x.qdr:13: bad number in row 1 of Matrix B"),
        "{e}"
    );
}

#[test]
fn matlab_function_holds_the_exact_matrices() {
    let m = common::model("Electro-Mechanical Stage-1 Actuator");
    let q = QdrSystem::continuous(m.title(), &m.data.comments, &m.ss);
    let text = to_matlab(&q, &actemu_models::function_name("EMA_Stg1"));
    assert!(
        text.starts_with("function [a,b,c,d] = ema_stg1\n% Electro-Mechanical Stage-1 Actuator\n")
    );
    let a_block = &text[text.find("a = [").unwrap()..text.find("b = [").unwrap()];
    let nums: Vec<f64> = a_block
        .split(|c: char| c.is_whitespace() || c == ';' || c == ']')
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(nums.len(), 64);
    let expected: Vec<f64> = (0..8)
        .flat_map(|i| (0..8).map(move |j| (i, j)))
        .map(|(i, j)| m.ss.a()[(i, j)])
        .collect();
    assert_eq!(nums, expected);
}
