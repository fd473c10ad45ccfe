//! The non-linear physical mode against the exact ZOH linear model (the
//! runtime's [`Plant`]) for every data set shipped in
//! `launch-configs/models/*.inp`, and one non-linearity's effect on a
//! shipped model.

use actemu_core::{NonlinearPlant, Nonlinearities, Plant, PlantSpec};
use actemu_models::ActuatorModel;
use actemu_models::testing::shipped_models;

const DT: f64 = 1e-3;
const STEPS: usize = 600;

/// The profile: a 1° command step, a load-torque step at 0.2 s and a 7 Hz
/// command sine from 0.35 s, so δ, δ̇ and δ̈ and both inputs all move.
fn input(k: usize) -> [f64; 2] {
    let t = k as f64 * DT;
    let dc = 1f64.to_radians()
        * (1.0
            + if t >= 0.35 {
                (2.0 * std::f64::consts::PI * 7.0 * t).sin()
            } else {
                0.0
            });
    let tl = if t >= 0.2 { 100.0 } else { 0.0 };
    [dc, tl]
}

fn linear_plant(m: &ActuatorModel) -> Plant {
    Plant::new(&PlantSpec {
        nominal: m.ss.discretize(DT).unwrap(),
        float: None,
        delta_state: m.delta_state,
        delta_dot_state: m.delta_dot_state,
    })
    .unwrap()
}

fn nonlinear_plant(m: &ActuatorModel, nl: Nonlinearities) -> NonlinearPlant {
    NonlinearPlant::new(&m.ss, DT, m.delta_state, m.delta_dot_state, nl).unwrap()
}

/// Tolerance: each sub-step matrix is an expm good to a few ulps, so `n`
/// sub-steps differ from one `e^{A·dt}` by about n·1e-15 per step,
/// accumulated over the run's 600 steps and amplified by the model's
/// condition (the worst shipped model, the unstable TVC example, reaches a
/// few 1e-12): 1e-9 of each output's peak leaves a margin of ~100×.
#[test]
fn with_every_nonlinearity_off_the_physical_mode_is_the_zoh_linear_model() {
    let models = shipped_models();
    assert!(models.len() >= 10, "{} data sets", models.len());
    for m in &models {
        let mut lin = linear_plant(m);
        let mut nl = nonlinear_plant(m, Nonlinearities::default());
        let mut peak = [0.0f64; 3];
        let mut err = [0.0f64; 3];
        for k in 0..STEPS {
            let u = input(k);
            let yl = lin.step(false, u);
            let yn = nl.step(u);
            for r in 0..3 {
                peak[r] = peak[r].max(yl[r].abs());
                err[r] = err[r].max((yl[r] - yn[r]).abs());
            }
        }
        for r in 0..3 {
            let rel = err[r] / peak[r];
            eprintln!(
                "{:<70} n = {:>3}  |λ|max = {:>9.1}  output {r}: {rel:.2e} of peak",
                m.title(),
                nl.substeps(),
                nl.lambda_max()
            );
            assert!(peak[r] > 0.0, "{}: output {r} never moved", m.title());
            assert!(
                rel < 1e-9,
                "{}: output {r} off by {rel:e} of peak",
                m.title()
            );
        }
    }
}

/// Hinge Coulomb friction on a shipped servo: it slows the load (lower
/// peak δ̇), leaves the result deterministic, and a load torque below the
/// friction back-drives the load only at the band's creep rate.
#[test]
fn hinge_coulomb_friction_slows_a_shipped_servo() {
    let models = shipped_models();
    let m = models
        .iter()
        .find(|m| m.title() == "Shuttle Elevon Actuator (without filter)")
        .unwrap();
    let friction = Nonlinearities {
        hinge_coulomb: 2000.0,
        hinge_coulomb_band: 1e-3,
        ..Default::default()
    };
    let run = |nl| {
        let mut p = nonlinear_plant(m, nl);
        let mut peak_rate = 0.0f64;
        let mut ys = Vec::with_capacity(STEPS);
        for _ in 0..STEPS {
            let y = p.step([1f64.to_radians(), 0.0]);
            peak_rate = peak_rate.max(y[1].abs());
            ys.push(y);
        }
        (peak_rate, ys, p.substeps())
    };
    let (rate_off, ys_off, n_off) = run(Nonlinearities::default());
    let (rate_on, ys_on, n_on) = run(friction);
    let (_, ys_again, _) = run(friction);
    eprintln!(
        "peak δ̇ {rate_off:.4} → {rate_on:.4} rad/s, sub-steps {n_off} → {n_on}, final δ {:.6} → {:.6} rad",
        ys_off[STEPS - 1][0],
        ys_on[STEPS - 1][0]
    );
    assert!(rate_on < 0.95 * rate_off, "{rate_on} vs {rate_off}");
    assert!(n_on > n_off);
    assert_eq!(
        ys_on
            .iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        ys_again
            .iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        "not deterministic"
    );
    // Back-driving by a load torque below the friction: the load holds
    // (creeps at most band·TL/Tc rad/s) where the linear model moves.
    let mut held = nonlinear_plant(m, friction);
    let mut free = nonlinear_plant(m, Nonlinearities::default());
    let (mut yh, mut yf) = ([0.0; 3], [0.0; 3]);
    for _ in 0..STEPS {
        yh = held.step([0.0, 1000.0]);
        yf = free.step([0.0, 1000.0]);
    }
    eprintln!(
        "back-driven δ: linear {:.3e}, with friction {:.3e} rad",
        yf[0], yh[0]
    );
    // Inside the band the friction is a damper Tc/v, so the load creeps
    // at no more than v·TL/Tc (less, since the servo pushes back).
    let creep = friction.hinge_coulomb_band * 1000.0 / friction.hinge_coulomb * STEPS as f64 * DT;
    assert!(yh[0].abs() <= creep, "{} > {creep}", yh[0]);
    assert!(yh[0].abs() < 0.5 * yf[0].abs(), "{} vs {}", yh[0], yf[0]);
}
