//! Each non-linearity of the physical mode, through [`physical_plant`] on
//! a shipped data set (or, for EMA-A, which the seed prints none of, on
//! made-up parameters that say so): its effect, and that with every
//! non-linearity a model type offers configured but inactive the mode is
//! still the exact ZOH linear model.

use actemu_core::{NonlinearPlant, Nonlinearities, Plant, PlantSpec};
use actemu_models::testing::{shipped_model, shipped_models};
use actemu_models::{ActuatorModel, ActuatorParams, PhysicalPoint};
use actemu_runtime::rig::{offers, physical_plant};

const DT: f64 = 1e-3;

/// Made-up EMA A parameters, built (the seed prints no EMA A data set).
fn made_up_ema_a(imd: f64) -> ActuatorModel {
    actemu_models::testing::made_up_ema_a(imd, 0.0)
        .build()
        .unwrap()
}

fn nl(pairs: &[(&str, f64)]) -> Nonlinearities {
    Nonlinearities::from_pairs(pairs).unwrap()
}

/// The value of a model's physical signal at `point` for the state `x`
/// and input `u` (without its own correction).
fn signal(m: &ActuatorModel, point: PhysicalPoint, x: &[f64], u: [f64; 2]) -> f64 {
    let s = m.physical.iter().find(|s| s.point == point).unwrap();
    x.iter()
        .zip(&s.signal_state)
        .map(|(a, b)| a * b)
        .sum::<f64>()
        + s.signal_input[0] * u[0]
        + s.signal_input[1] * u[1]
}

/// Runs `steps` rig steps of the constant input `u`, returning the
/// outputs and the states.
fn run(p: &mut NonlinearPlant, u: [f64; 2], steps: usize) -> (Vec<[f64; 3]>, Vec<Vec<f64>>) {
    (0..steps).map(|_| (p.step(u), p.state().to_vec())).unzip()
}

fn plant(m: &ActuatorModel, nl: &Nonlinearities) -> NonlinearPlant {
    physical_plant(m, false, DT, nl).unwrap_or_else(|e| panic!("{}: {e}", m.title()))
}

fn peak(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |a, b| a.max(b.abs()))
}

/// The linear-limit profile of actemu-core's tests/nonlinear.rs: a 1°
/// command step, a load step at 0.2 s, a 7 Hz command sine from 0.35 s.
fn input(k: usize) -> [f64; 2] {
    let t = k as f64 * DT;
    let sine = if t >= 0.35 {
        (2.0 * std::f64::consts::PI * 7.0 * t).sin()
    } else {
        0.0
    };
    [
        1f64.to_radians() * (1.0 + sine),
        if t >= 0.2 { 100.0 } else { 0.0 },
    ]
}

/// Every non-linearity the model type offers, configured but inactive:
/// the limits 1e12 away (never reached), the frictions and the backlash
/// at 1e-12 of their unit (on, but 12 orders below any torque or angle of
/// the run). The qualifiers (bands, Kamp) are set as a user would.
fn configured_but_inactive(m: &ActuatorModel) -> (Nonlinearities, Vec<&'static str>) {
    let mut out = nl(&[
        ("hinge_coulomb_band", 1e-3),
        ("motor_coulomb_band_rad_s", 1e-2),
        ("amp_gain_a_per_v", 5.0),
    ]);
    let mut on = Vec::new();
    for (key, value) in [
        ("hinge_coulomb", 1e-12),
        ("gimbal_static_friction_ft_lb", 1e-12),
        ("current_limit_a", 1e12),
        ("voltage_limit_v", 1e12),
        ("motor_coulomb_ft_lb", 1e-12),
        ("screw_static_friction_ft_lb", 1e-12),
        ("gear_backlash_rad", 1e-12),
        ("valve_max_flow_ft3_s", 1e12),
        ("relief_pressure_lb_ft2", 1e12),
        ("ram_max_rate_ft_s", 1e12),
        ("relief_force_lb", 1e12),
        ("piston_max_rate_ft_s", 1e12),
    ] {
        if offers(m, key) {
            out.set(key, value).unwrap();
            on.push(key);
        }
    }
    if let Err(e) = physical_plant(m, false, DT, &out) {
        panic!("{}: {on:?}: {e}", m.title());
    }
    (out, on)
}

/// The tolerance of the all-off linear limit (actemu-core's
/// tests/nonlinear.rs: 1e-9 of each output's peak): the inactive
/// non-linearities add at most 1e-12 of a unit torque or angle, far below.
#[test]
fn with_every_nonlinearity_configured_but_inactive_the_physical_mode_is_the_zoh_linear_model() {
    let mut models = shipped_models();
    assert!(models.len() >= 11, "{} data sets", models.len());
    models.push(made_up_ema_a(0.0));
    models.push(made_up_ema_a(1.0));
    for m in &models {
        let (nl, on) = configured_but_inactive(m);
        // Every type has at least the two hinge frictions and one of its own.
        assert!(on.len() >= 3, "{}: {on:?}", m.title());
        let mut lin = Plant::new(&PlantSpec {
            nominal: m.ss.discretize(DT).unwrap(),
            float: None,
            delta_state: m.delta_state,
            delta_dot_state: m.delta_dot_state,
        })
        .unwrap();
        let mut p = plant(m, &nl);
        // EMA-B's voltage and current limits are one saturation of vi.
        assert!(p.site_names().len() + 1 >= on.len(), "{}", m.title());
        let (mut pk, mut err) = ([0.0f64; 3], [0.0f64; 3]);
        for k in 0..600 {
            let (yl, yn) = (lin.step(false, input(k)), p.step(input(k)));
            for r in 0..3 {
                pk[r] = pk[r].max(yl[r].abs());
                err[r] = err[r].max((yl[r] - yn[r]).abs());
            }
        }
        let worst = (0..3).map(|r| err[r] / pk[r]).fold(0.0, f64::max);
        eprintln!(
            "{:<70} {} sites, n = {:>2}: {worst:.2e} of peak",
            m.title(),
            on.len(),
            p.substeps()
        );
        assert!(worst < 1e-9, "{}: {worst:e} of peak with {on:?}", m.title());
    }
}

#[test]
fn hydraulic_a_valve_flow_limit_caps_the_flow_and_slows_the_step() {
    let m = shipped_model("Missile Actuator-A");
    let u = [5f64.to_radians(), 0.0];
    let (y_lin, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 1500);
    let q_lin = peak(
        x_lin
            .iter()
            .map(|x| signal(&m, PhysicalPoint::ValveFlow, x, u)),
    );
    let qmax = 0.3 * q_lin;
    let (y, _) = run(
        &mut plant(&m, &nl(&[("valve_max_flow_ft3_s", qmax)])),
        u,
        1500,
    );
    let (r_lin, r) = (
        peak(y_lin.iter().map(|y| y[1])),
        peak(y.iter().map(|y| y[1])),
    );
    eprintln!(
        "valve flow peak {q_lin:.3e} ft³/s, limit {qmax:.3e}: peak δ̇ {r_lin:.3} → {r:.3} rad/s"
    );
    // The slew rate follows the flow: at most ~30 % of the linear peak
    // (compressibility lets it overshoot a little), and it still arrives.
    assert!(r < 0.4 * r_lin, "peak δ̇ {r} vs {r_lin}");
    let end = y[y.len() - 1][0];
    assert!(
        (end - y_lin[y_lin.len() - 1][0]).abs() < 0.02 * u[0],
        "δ = {end}"
    );
}

#[test]
fn hydraulic_a_relief_pressure_bounds_the_load_pressure() {
    let m = shipped_model("Missile Actuator-A");
    let u = [0.0, 2.0e4];
    let pl = |x: &Vec<f64>| x[1];
    let (_, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 300);
    let p_lin = peak(x_lin.iter().map(pl));
    let relief = 0.5 * p_lin;
    let (y, x) = run(
        &mut plant(&m, &nl(&[("relief_pressure_lb_ft2", relief)])),
        u,
        300,
    );
    let p = peak(x.iter().map(pl));
    eprintln!("load pressure peak {p_lin:.4e} → {p:.4e} lb/ft² (relief {relief:.4e})");
    assert!(p <= relief * (1.0 + 1e-12), "PL {p} > {relief}");
    // The pressure cannot hold the load: it is back-driven further.
    let (y_lin, _) = run(&mut plant(&m, &Nonlinearities::default()), u, 300);
    assert!(y[299][0].abs() > 1.5 * y_lin[299][0].abs());
}

#[test]
fn hydraulic_b_ram_rate_limit_and_relief_force_act_on_the_ram() {
    let m = shipped_model("Shuttle Elevon Actuator (without filter)");
    let ActuatorParams::HydraulicB(hp) = m.data.params else {
        panic!("hydraulic B")
    };
    let u = [5f64.to_radians(), 0.0];
    let (y_lin, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 400);
    let v_lin = peak(
        x_lin
            .iter()
            .map(|x| signal(&m, PhysicalPoint::RamRate, x, u)),
    );
    let vmax = 0.25 * v_lin;
    let (y, x) = run(&mut plant(&m, &nl(&[("ram_max_rate_ft_s", vmax)])), u, 400);
    // The ram position moves at most vmax per second, within 1 %: the
    // correction is held over a sub-step while the DPF torque in the
    // valve signal moves.
    let fastest = peak(x.windows(2).map(|w| (w[1][1] - w[0][1]) / DT));
    eprintln!("ram rate peak {v_lin:.4} ft/s, limit {vmax:.4}: measured {fastest:.4}");
    assert!(fastest <= vmax * 1.01, "{fastest} > {vmax}");
    // The load rate halves at least (its structural ringing stays).
    assert!(peak(y.iter().map(|y| y[1])) < 0.6 * peak(y_lin.iter().map(|y| y[1])));
    // Relief force: a large hinge load back-drives the ram at the bound.
    let u = [0.0, 5.0e4];
    let force = |x: &Vec<f64>| hp.kt * (x[1] - hp.r * x[2]);
    let (_, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 300);
    let f_lin = peak(x_lin.iter().map(force));
    let relief = 0.5 * f_lin;
    let (_, x) = run(&mut plant(&m, &nl(&[("relief_force_lb", relief)])), u, 300);
    let f = peak(x.iter().map(force));
    eprintln!("ram force peak {f_lin:.4e} → {f:.4e} lb (relief {relief:.4e})");
    assert!(f <= relief * (1.0 + 1e-9), "FL {f} > {relief}");
}

#[test]
fn ema_a_voltage_and_current_limits_cap_the_amplifier_and_the_motor() {
    for imd in [0.0, 1.0] {
        let m = made_up_ema_a(imd);
        let ActuatorParams::EmaA(ep) = m.data.params else {
            panic!("EMA A")
        };
        let u = [10f64.to_radians(), 0.0];
        let (y_lin, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 300);
        let volts = |x: &Vec<f64>| signal(&m, PhysicalPoint::AmplifierVoltage, x, u);
        let amps = |x: &Vec<f64>| signal(&m, PhysicalPoint::MotorCurrent, x, u);
        let (v_lin, i_lin) = (peak(x_lin.iter().map(volts)), peak(x_lin.iter().map(amps)));
        let (vmax, imax) = (0.3 * v_lin, 0.2 * i_lin);
        let limited = nl(&[("voltage_limit_v", vmax), ("current_limit_a", imax)]);
        let (y, x) = run(&mut plant(&m, &limited), u, 300);
        let rate = |y: &[[f64; 3]]| peak(y.iter().map(|y| y[1]));
        eprintln!(
            "EMA A Imd={imd}: voltage peak {v_lin:.2} V (limit {vmax:.2}), current {i_lin:.2} A (limit {imax:.2}): peak δ̇ {:.3} → {:.3} rad/s",
            rate(&y_lin),
            rate(&y)
        );
        assert!(rate(&y) < 0.7 * rate(&y_lin));
        if imd == 1.0 {
            // With the dynamics the rails limit what drives the amplifier
            // lag, so Vo stays within them, and the torque lag follows a
            // limited current, |Tm| ≤ Kt·I: both within 1 % (each
            // correction is held over a sub-step while its signal moves).
            let (vo, tm) = (peak(x.iter().map(|x| x[4])), peak(x.iter().map(|x| x[5])));
            eprintln!(
                "Vo {vo:.4} ≤ {vmax:.4} V, Tm {tm:.5} ≤ {:.5} ft-lb",
                ep.kt * imax
            );
            assert!(vo <= vmax * 1.01, "Vo {vo} > {vmax}");
            assert!(tm <= ep.kt * imax * 1.01, "Tm {tm}");
        } else {
            // Without, the motor torque is Kt·I with I limited: the motor
            // acceleration obeys |Jm·Θ̈ + Kmd·Θ̇ + load| ≤ Kt·I, so the
            // motor rate stays below the linear run's.
            assert!(peak(x.iter().map(|x| x[1])) < peak(x_lin.iter().map(|x| x[1])));
        }
    }
}

#[test]
fn simple_model_piston_rate_limit_caps_the_piston_rate() {
    // The TVC example is unstable as printed: a short window suffices.
    let m = shipped_model("TVC Engine Actuator Example ...");
    let u = [1f64.to_radians(), 0.0];
    let (_, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 30);
    let v_lin = peak(x_lin.windows(2).map(|w| (w[1][0] - w[0][0]) / DT));
    let vmax = 0.2 * v_lin;
    let (_, x) = run(
        &mut plant(&m, &nl(&[("piston_max_rate_ft_s", vmax)])),
        u,
        30,
    );
    let v = peak(x.windows(2).map(|w| (w[1][0] - w[0][0]) / DT));
    eprintln!("piston rate {v_lin:.4} → {v:.4} ft/s (limit {vmax:.4})");
    assert!(v <= vmax * (1.0 + 1e-9), "{v} > {vmax}");
}

#[test]
fn ema_b_motor_coulomb_friction_lowers_the_current_limited_motor_speed() {
    // Stage-1 at its ±2 A limit: Kv·(2 A / 5 A/V) = 808 ft-lb against
    // Wm·Jm = 1.2 gives 673 rad/s; a Kc of 120 ft-lb leaves
    // (808 − 120)/1.2 = 573 rad/s (the gear load is < 0.1 % of it).
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let base = [
        ("current_limit_a", 2.0),
        ("amp_gain_a_per_v", 5.0),
        ("motor_coulomb_band_rad_s", 0.01),
    ];
    let u = [2f64.to_radians(), 0.0];
    let speed = |nl: &Nonlinearities| {
        let (_, x) = run(&mut plant(&m, nl), u, 150);
        peak(x.iter().map(|x| x[5]))
    };
    let free = speed(&nl(&base));
    let mut with = base.to_vec();
    with.push(("motor_coulomb_ft_lb", 120.0));
    let rubbed = speed(&nl(&with));
    eprintln!("Stage-1 motor speed at 2 A: {free:.1} → {rubbed:.1} rad/s with Kc = 120 ft-lb");
    assert!((free - 673.3).abs() < 0.02 * 673.3, "{free}");
    assert!((rubbed - 573.3).abs() < 0.02 * 573.3, "{rubbed}");
}

#[test]
fn ema_b_gear_backlash_opens_a_dead_band_in_the_gear() {
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let ActuatorParams::EmaB(p) = m.data.params else {
        panic!("EMA B")
    };
    let play = 2e-3;
    let u = [2f64.to_radians(), 0.0];
    let eps = |x: &Vec<f64>| x[4] / p.ngr - x[0];
    let (_, x_lin) = run(&mut plant(&m, &Nonlinearities::default()), u, 600);
    let (y, x) = run(&mut plant(&m, &nl(&[("gear_backlash_rad", play)])), u, 600);
    let (e_lin, e) = (peak(x_lin.iter().map(eps)), peak(x.iter().map(eps)));
    eprintln!("gear deflection peak {e_lin:.3e} → {e:.3e} rad with {play} rad of play");
    // The gear carries the same torque across the band: its deflection
    // grows by the half play, and the gimbal still reaches the command.
    assert!(
        (e - (e_lin + play / 2.0)).abs() < 0.2 * e_lin,
        "{e} vs {e_lin}"
    );
    assert!((y[599][0] - u[0]).abs() < 0.05 * u[0], "δ = {}", y[599][0]);
}

#[test]
fn a_parameter_the_model_type_lacks_is_refused_naming_both() {
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let e = physical_plant(&m, false, DT, &nl(&[("relief_pressure_lb_ft2", 1e5)])).unwrap_err();
    assert_eq!(
        e.to_string(),
        "physical-mode parameter relief_pressure_lb_ft2 is not available for the ema-b model type"
    );
    let e = physical_plant(&m, false, DT, &nl(&[("current_limit_a", 2.0)])).unwrap_err();
    assert!(e.to_string().contains("amp_gain_a_per_v"), "{e}");
    let h = shipped_model("Shuttle Elevon Actuator (without filter)");
    let e = physical_plant(&h, false, DT, &nl(&[("gear_backlash_rad", 1e-3)])).unwrap_err();
    assert!(e.to_string().contains("hydraulic-b"), "{e}");
    // `offers` says the same beforehand.
    assert!(!offers(&m, "relief_pressure_lb_ft2"));
    assert!(offers(&m, "current_limit_a") && offers(&m, "hinge_coulomb"));
    assert!(!offers(&h, "gear_backlash_rad") && offers(&h, "relief_force_lb"));
}

#[test]
fn the_stage1_physical_run_is_bit_for_bit_repeatable_and_its_float_variant_sticks() {
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let full = nl(&[
        ("current_limit_a", 2.0),
        ("amp_gain_a_per_v", 5.0),
        ("gimbal_static_friction_ft_lb", 200.0),
        ("screw_static_friction_ft_lb", 2.0),
        ("motor_coulomb_ft_lb", 0.02),
        ("motor_coulomb_band_rad_s", 0.01),
        ("gear_backlash_rad", 1e-3),
    ]);
    let bits = || {
        let mut p = plant(&m, &full);
        (0..800)
            .flat_map(|k| p.step(input(k)))
            .map(f64::to_bits)
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(), bits(), "not deterministic");
    // The float variant (no actuator torque): a hinge load under the
    // 200 ft-lb static friction leaves the gimbal exactly at rest; above
    // it, it moves.
    let mut held = physical_plant(&m, true, DT, &full).unwrap();
    let mut moved = physical_plant(&m, true, DT, &full).unwrap();
    for _ in 0..300 {
        assert_eq!(held.step([0.0, 150.0]), [0.0; 3]);
        moved.step([0.0, 400.0]);
    }
    assert!(moved.delta() > 0.0 && moved.delta_dot() > 0.0);
}
