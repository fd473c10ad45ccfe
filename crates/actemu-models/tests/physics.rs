//! The physical statements of the manual's text that hold for the linear
//! models (the physical statements of Flixan chapter 4). Statements that only the
//! non-linear Simulink runs show (current limits, friction) are not here.

mod common;

use actemu_lti::{DMatrix, StepOptions};
use common::model;

/// Steady state x = −A⁻¹·B·u of the coupled system for a constant input.
fn steady_state(m: &actemu_models::ActuatorModel, u: [f64; 2]) -> Vec<f64> {
    let sys = m.coupled_system();
    let u = DMatrix::from_column_slice(2, 1, &u);
    let x = sys
        .a()
        .clone()
        .lu()
        .solve(&(sys.b() * u))
        .expect("regular A");
    x.iter().map(|v| -v).collect()
}

#[test]
fn shuttle_elevon_with_notch_has_about_40_rad_s_bandwidth() {
    let m = model("Shuttle Elevon Actuator (with 2nd order filter)");
    let w = m.ss.bandwidth_rad_s(0, 0, 0.1, 1e4).unwrap().unwrap();
    assert!((35.0..48.0).contains(&w), "bandwidth {w} rad/s");
}

#[test]
fn shuttle_elevon_notch_is_visible_at_65_rad_s() {
    let with = model("Shuttle Elevon Actuator (with 2nd order filter)");
    let without = model("Shuttle Elevon Actuator (without filter)");
    let w: Vec<f64> = (0..=400)
        .map(|k| 30.0 * 4f64.powf(k as f64 / 400.0))
        .collect();
    let a = with.ss.frequency_response(0, 0, &w).unwrap();
    let b = without.ss.frequency_response(0, 0, &w).unwrap();
    let (w_min, ratio) = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p.w_rad_s, p.response.norm() / q.response.norm()))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .unwrap();
    assert!(
        (60.0..70.0).contains(&w_min),
        "deepest attenuation at {w_min} rad/s"
    );
    assert!(ratio < 0.5, "attenuation at the notch only {ratio}");
}

#[test]
fn ema_rudder_structural_resonance_is_near_20_hz() {
    let m = model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    let modes = m.ss.modes().unwrap();
    let res: Vec<_> = modes
        .iter()
        .filter(|md| md.eigenvalue.im > 0.0 && md.zeta < 0.2 && (15.0..25.0).contains(&md.hz))
        .collect();
    assert_eq!(res.len(), 1, "{modes:?}");
    assert!((18.0..23.0).contains(&res[0].hz), "{:?}", res[0]);
}

#[test]
fn ema_rudder_step_settles_in_about_0_15_s() {
    let m = model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    let info = m
        .coupled_system()
        .step_info(0, 0, StepOptions::default())
        .unwrap();
    // The manual's non-linear run: "response time is 0.15 (sec) and there
    // is no steady-state error".
    assert!((0.1..0.2).contains(&info.settling_time_s), "{info:?}");
    assert!((info.final_value - 1.0).abs() < 1e-9, "{info:?}");
}

#[test]
fn ema_rudder_5000_ft_lb_load_compresses_the_shaft_about_0_1_in() {
    let m = model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    let x = steady_state(&m, [0.0, 5000.0]);
    let p = match m.data.params {
        actemu_models::ActuatorParams::EmaB(p) => p,
        _ => unreachable!(),
    };
    let shaft_in = (p.nscr * x[0]).abs() * 12.0;
    assert!(
        (0.05..0.15).contains(&shaft_in),
        "shaft displacement {shaft_in} in"
    );
}

#[test]
fn stage1_ema_has_its_twd_and_gear_modes() {
    let m = model("Electro-Mechanical Stage-1 Actuator");
    let modes = m.ss.modes().unwrap();
    let osc: Vec<f64> = modes
        .iter()
        .filter(|md| md.eigenvalue.im > 0.0)
        .map(|md| md.wn_rad_s)
        .collect();
    assert!(
        osc.iter().any(|w| (110.0..135.0).contains(w)),
        "gimbal TWD mode near 120 rad/s: {osc:?}"
    );
    assert!(
        osc.iter().any(|w| (1000.0..1300.0).contains(w)),
        "gear mode near 1200 rad/s: {osc:?}"
    );
}

#[test]
fn stage1_ema_2_degree_command_extends_the_shaft_about_0_35_in() {
    let m = model("Electro-Mechanical Stage-1 Actuator");
    let x = steady_state(&m, [2f64.to_radians(), 0.0]);
    let p = match m.data.params {
        actemu_models::ActuatorParams::EmaB(p) => p,
        _ => unreachable!(),
    };
    let shaft_in = p.nscr * x[0] * 12.0;
    assert!(
        (0.33..0.37).contains(&shaft_in),
        "shaft extension {shaft_in} in"
    );
    assert!(
        (x[2] - 2f64.to_radians()).abs() < 1e-9,
        "no steady-state error with the integral"
    );
}

/// Not a statement of the manual, a sanity check of the data: every servo
/// tracks a static command to within 10 %. (The missile sets come out at
/// 1.056: their Kc/(Kf·R) = 1.165 is offset by the gimbal spring Ksp.)
#[test]
fn every_stable_shipped_model_follows_a_static_command() {
    for d in &common::shipped().data_sets {
        let m = d.build().unwrap();
        if !m.is_stable() {
            continue;
        }
        let g = m.coupled_system().dc_gain().unwrap()[(0, 0)];
        assert!((g - 1.0).abs() < 0.1, "{}: delta/delta_c = {g}", m.title());
    }
}
