//! Modes, DC gain, frequency response, bandwidth and step metrics against
//! their analytic values.

mod common;

use std::f64::consts::PI;

use actemu_lti::{
    BandwidthError, Complex, DMatrix, DcGainError, FreqResponseError, StateSpace, StepInfoError,
    StepOptions,
};

/// ωn²/(s² + 2ζωn s + ωn²) with states [y, ẏ] and outputs [y, ẏ].
fn second_order(wn: f64, zeta: f64) -> StateSpace {
    StateSpace::new(
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -wn * wn, -2.0 * zeta * wn]),
        DMatrix::from_row_slice(2, 1, &[0.0, wn * wn]),
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
    )
    .unwrap()
}

/// k/(τs + 1).
fn lag(tau: f64, k: f64) -> StateSpace {
    StateSpace::new(
        DMatrix::from_element(1, 1, -1.0 / tau),
        DMatrix::from_element(1, 1, k / tau),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 0.0),
    )
    .unwrap()
}

fn rel(x: f64, want: f64) -> f64 {
    (x - want).abs() / want.abs()
}

#[test]
fn modes_of_second_order_system_give_wn_zeta_and_hz() {
    let (wn, zeta) = (125.0, 0.3);
    let modes = second_order(wn, zeta).modes().unwrap();
    assert_eq!(modes.len(), 2, "both conjugates are reported");
    assert_eq!(modes[0].eigenvalue, modes[1].eigenvalue.conj());
    for m in &modes {
        assert!(rel(m.wn_rad_s, wn) < 1e-14);
        assert!(rel(m.zeta, zeta) < 1e-14);
        assert!(rel(m.hz, wn / (2.0 * PI)) < 1e-14);
        assert!(rel(m.eigenvalue.im.abs(), wn * (1.0 - zeta * zeta).sqrt()) < 1e-14);
        assert!(m.is_stable());
    }
}

#[test]
fn modes_follow_matlab_damp_conventions_for_real_and_zero_poles() {
    let sys = StateSpace::new(
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, -4.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    let modes = sys.modes().unwrap();
    assert_eq!(modes[0].eigenvalue, Complex::new(0.0, 0.0));
    assert_eq!((modes[0].wn_rad_s, modes[0].zeta), (0.0, -1.0));
    assert!(rel(modes[1].wn_rad_s, 4.0) < 1e-15 && modes[1].zeta == 1.0);
    // An integrator is not stable, and it makes A singular.
    assert!(!sys.is_stable().unwrap());
    assert_eq!(sys.unstable_modes().unwrap().len(), 1);
    assert!(matches!(sys.dc_gain(), Err(DcGainError::Singular { .. })));
}

#[test]
fn unstable_oscillatory_pair_is_reported_as_unstable() {
    // Like the seed's TVC example: a pair near +11 ± 169.6j (negative ζ).
    let (re, im) = (11.0, 169.6);
    let wn2 = re * re + im * im;
    let sys = StateSpace::new(
        DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -wn2, 2.0 * re, 0.0, 1.0, 0.0, -48.2]),
        DMatrix::from_row_slice(3, 1, &[0.0, 1.0, 0.0]),
        DMatrix::from_row_slice(1, 3, &[0.0, 0.0, 1.0]),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    assert!(!sys.is_stable().unwrap());
    let bad = sys.unstable_modes().unwrap();
    assert_eq!(bad.len(), 2);
    for m in bad {
        assert!((m.eigenvalue.re - re).abs() < 1e-10 && (m.eigenvalue.im.abs() - im).abs() < 1e-10);
        assert!(m.zeta < 0.0);
    }
    assert!(matches!(
        sys.step_info(0, 0, StepOptions::default()),
        Err(StepInfoError::Unstable { .. })
    ));
}

#[test]
fn dc_gain_of_lag_and_second_order_are_their_static_gains() {
    assert!(rel(lag(0.2, -3.5).dc_gain().unwrap()[(0, 0)], -3.5) < 1e-15);
    let g = second_order(40.0, 0.2).dc_gain().unwrap();
    assert!(rel(g[(0, 0)], 1.0) < 1e-14);
    assert!(
        g[(1, 0)].abs() < 1e-14,
        "rate output settles at 0: {}",
        g[(1, 0)]
    );
}

#[test]
fn dc_gain_of_the_hydraulic_model_matches_its_physics() {
    // The integrator of e = δc − δ forces δ → δc and δ̇ → 0; the
    // steady-state pressure holds the spring: c·PL = ks·δ ⇒ PL = 1000 Pa
    // per rad, 1e-3 MPa. Hinge torque needs PL = −inv_j·TL/c.
    let (a, b, c, d) = common::hydraulic_like();
    let g = StateSpace::new(a, b, c, d).unwrap().dc_gain().unwrap();
    assert!(rel(g[(0, 0)], 1.0) < 1e-12, "{g}");
    assert!(g[(1, 0)].abs() < 1e-12, "{g}");
    assert!(rel(g[(2, 0)], 1e-3) < 1e-12, "{g}");
    assert!(g[(0, 1)].abs() < 1e-12, "{g}");
    assert!(rel(g[(2, 1)], -1e-3 * 1e-6) < 1e-10, "{g}");
}

#[test]
fn frequency_response_of_second_order_matches_analytic_formula() {
    let (wn, zeta) = (80.0, 0.15);
    let sys = second_order(wn, zeta);
    let w: Vec<f64> = (0..=400)
        .map(|k| 10f64.powf(-1.0 + 4.0 * k as f64 / 400.0))
        .collect();
    let pts = sys.frequency_response(0, 0, &w).unwrap();
    for p in &pts {
        let s = Complex::new(0.0, p.w_rad_s);
        let g = Complex::new(wn * wn, 0.0) / (s * s + s * (2.0 * zeta * wn) + wn * wn);
        assert!(
            (p.response - g).norm() <= 1e-13 * g.norm(),
            "w={}",
            p.w_rad_s
        );
        assert!((p.mag_db - 20.0 * g.norm().log10()).abs() < 1e-11);
        // Phase falls continuously from 0 to −180° (atan2 of −(2ζωnω, ωn²−ω²)).
        let phase = -(2.0 * zeta * wn * p.w_rad_s).atan2(wn * wn - p.w_rad_s * p.w_rad_s);
        assert!(
            (p.phase_deg - phase.to_degrees()).abs() < 1e-9,
            "w={}",
            p.w_rad_s
        );
    }
    // Resonant peak 1/(2ζ√(1−ζ²)) at ωn√(1−2ζ²).
    let wr = wn * (1.0 - 2.0 * zeta * zeta).sqrt();
    let peak = sys.freq_response_at(0, 0, wr).unwrap().norm();
    assert!(rel(peak, 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt())) < 1e-13);
}

#[test]
fn phase_is_unwrapped_past_minus_180_degrees() {
    // Two cascaded second-order sections: the phase goes to −360°.
    let (wn, z) = (10.0, 0.2);
    let a = DMatrix::from_row_slice(
        4,
        4,
        &[
            0.0,
            1.0,
            0.0,
            0.0, //
            -wn * wn,
            -2.0 * z * wn,
            0.0,
            0.0, //
            0.0,
            0.0,
            0.0,
            1.0, //
            wn * wn,
            0.0,
            -wn * wn,
            -2.0 * z * wn,
        ],
    );
    let sys = StateSpace::new(
        a,
        DMatrix::from_row_slice(4, 1, &[0.0, wn * wn, 0.0, 0.0]),
        DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]),
        DMatrix::zeros(1, 1),
    )
    .unwrap();
    let w: Vec<f64> = (0..=300)
        .map(|k| 10f64.powf(-1.0 + 4.0 * k as f64 / 300.0))
        .collect();
    let pts = sys.frequency_response(0, 0, &w).unwrap();
    for pair in pts.windows(2) {
        assert!(
            pair[1].phase_deg <= pair[0].phase_deg + 1e-9,
            "phase must fall monotonically"
        );
        assert!((pair[1].phase_deg - pair[0].phase_deg).abs() < 90.0);
    }
    let last = pts.last().unwrap().phase_deg;
    assert!(last < -355.0 && last > -360.0, "{last}");
    // Exactly −180° at ω = ωn (each section contributes −90°).
    let at_wn = sys.frequency_response(0, 0, &[1.0, wn]).unwrap()[1].phase_deg;
    assert!((at_wn + 180.0).abs() < 1e-9, "{at_wn}");
}

#[test]
fn frequency_response_reports_bad_indices_frequencies_and_poles() {
    let sys = second_order(10.0, 0.0);
    assert_eq!(
        sys.frequency_response(1, 0, &[1.0]),
        Err(FreqResponseError::InputIndex { index: 1, count: 1 })
    );
    assert_eq!(
        sys.frequency_response(0, 2, &[1.0]),
        Err(FreqResponseError::OutputIndex { index: 2, count: 2 })
    );
    assert!(matches!(
        sys.frequency_response(0, 0, &[f64::NAN]),
        Err(FreqResponseError::NonFiniteFrequency { .. })
    ));
    // ζ = 0: the poles are ±10j exactly.
    assert_eq!(
        sys.frequency_response(0, 0, &[1.0, 10.0]),
        Err(FreqResponseError::Singular { w_rad_s: 10.0 })
    );
}

#[test]
fn bandwidth_of_first_order_lag_is_one_over_tau() {
    for tau in [1e-3, 0.05, 2.0] {
        let bw = lag(tau, 4.0)
            .bandwidth_rad_s(0, 0, 1e-3, 1e6)
            .unwrap()
            .unwrap();
        assert!(rel(bw, 1.0 / tau) < 1e-10, "tau={tau}: {bw}");
    }
    // Starting the search above the bandwidth still finds it.
    let bw = lag(0.1, 1.0)
        .bandwidth_rad_s(0, 0, 50.0, 1e3)
        .unwrap()
        .unwrap();
    assert!(rel(bw, 10.0) < 1e-10, "{bw}");
}

#[test]
fn bandwidth_of_second_order_matches_closed_form() {
    // |G| = 1/√2 at ω = ωn·√(1 − 2ζ² + √((1 − 2ζ²)² + 1)).
    let (wn, zeta): (f64, f64) = (30.0, 0.4);
    let x = 1.0 - 2.0 * zeta * zeta;
    let want = wn * (x + (x * x + 1.0).sqrt()).sqrt();
    let bw = second_order(wn, zeta)
        .bandwidth_rad_s(0, 0, 0.01, 1e4)
        .unwrap()
        .unwrap();
    assert!(rel(bw, want) < 1e-10, "{bw} vs {want}");
}

#[test]
fn bandwidth_is_none_above_the_range_and_errors_are_typed() {
    let l = lag(0.1, 1.0);
    assert_eq!(l.bandwidth_rad_s(0, 0, 0.01, 5.0), Ok(None));
    assert!(matches!(
        l.bandwidth_rad_s(0, 0, 5.0, 1.0),
        Err(BandwidthError::InvalidRange { .. })
    ));
    assert!(matches!(
        l.bandwidth_rad_s(0, 0, 0.0, 1.0),
        Err(BandwidthError::InvalidRange { .. })
    ));
    assert!(matches!(
        l.bandwidth_rad_s(3, 0, 0.1, 1.0),
        Err(BandwidthError::Response(
            FreqResponseError::InputIndex { .. }
        ))
    ));
    // The rate output of a second-order system has zero DC gain.
    assert_eq!(
        second_order(10.0, 0.5).bandwidth_rad_s(0, 1, 0.1, 100.0),
        Err(BandwidthError::ZeroDcGain {
            input: 0,
            output: 1
        })
    );
}

#[test]
fn step_overshoot_and_peak_time_of_second_order_match_closed_form() {
    for (wn, zeta) in [(10.0, 0.1), (60.0, 0.3), (200.0, 0.6)] {
        let info = second_order(wn, zeta)
            .step_info(0, 0, StepOptions::default())
            .unwrap();
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let os = 100.0 * (-zeta * PI / (1.0 - zeta * zeta).sqrt()).exp();
        assert!(
            (info.overshoot_pct - os).abs() < 1e-5 * os,
            "ζ={zeta}: {} vs {os}",
            info.overshoot_pct
        );
        assert!(
            rel(info.peak_time_s, PI / wd) < 1e-4,
            "ζ={zeta}: {}",
            info.peak_time_s
        );
        assert!(rel(info.peak, 1.0 + os / 100.0) < 1e-6);
        assert!(rel(info.final_value, 1.0) < 1e-14);
    }
}

#[test]
fn step_metrics_of_first_order_lag_match_closed_form() {
    // y = k(1 − e^{−t/τ}): rise τ·ln 9, 2 % settling τ·ln 50, no overshoot.
    let tau = 0.05;
    let info = lag(tau, -2.0)
        .step_info(0, 0, StepOptions::default())
        .unwrap();
    assert!(
        rel(info.rise_time_s, tau * 9f64.ln()) < 1e-5,
        "{}",
        info.rise_time_s
    );
    assert!(
        rel(info.settling_time_s, tau * 50f64.ln()) < 1e-5,
        "{}",
        info.settling_time_s
    );
    assert_eq!(info.overshoot_pct, 0.0);
    assert!(rel(info.final_value, -2.0) < 1e-15);
    // Given dt and horizon are used as given.
    let opts = StepOptions {
        dt_s: Some(1e-4),
        horizon_s: Some(1.0),
    };
    let info = lag(tau, 1.0).step_info(0, 0, opts).unwrap();
    assert_eq!((info.dt_s, info.horizon_s), (1e-4, 1.0));
    assert!(rel(info.rise_time_s, tau * 9f64.ln()) < 1e-6);
}

#[test]
fn step_info_refuses_bad_options_and_unsettled_horizons() {
    let l = lag(0.5, 1.0);
    let short = StepOptions {
        dt_s: None,
        horizon_s: Some(0.5),
    };
    assert_eq!(
        l.step_info(0, 0, short),
        Err(StepInfoError::NotSettled { horizon_s: 0.5 })
    );
    let bad = StepOptions {
        dt_s: Some(-1.0),
        horizon_s: None,
    };
    assert!(matches!(
        l.step_info(0, 0, bad),
        Err(StepInfoError::InvalidOptions { .. })
    ));
    let too_many = StepOptions {
        dt_s: Some(1e-9),
        horizon_s: Some(10.0),
    };
    assert!(matches!(
        l.step_info(0, 0, too_many),
        Err(StepInfoError::InvalidOptions { .. })
    ));
    assert!(matches!(
        second_order(10.0, 0.5).step_info(0, 1, StepOptions::default()),
        Err(StepInfoError::ZeroStepChange { .. })
    ));
}

#[test]
fn step_info_of_the_stiff_hydraulic_model_settles_at_the_dc_gain() {
    let (a, b, c, d) = common::hydraulic_like();
    let sys = StateSpace::new(a, b, c, d).unwrap();
    let info = sys.step_info(0, 0, StepOptions::default()).unwrap();
    assert!(rel(info.final_value, 1.0) < 1e-12);
    // The slowest pole (−0.05 rad/s) sets the horizon: 10/0.05 = 200 s,
    // sampled at the MAX_SAMPLES limit.
    assert!(
        rel(info.horizon_s, 10.0 / 0.050_083_454_752_791_55) < 1e-9,
        "{}",
        info.horizon_s
    );
    assert!(info.horizon_s / info.dt_s <= StepOptions::MAX_SAMPLES as f64 * (1.0 + 1e-12));
    // The 30 rad/s position loop dominates the rise: ln 9/31.6 ≈ 0.07 s.
    assert!(
        info.rise_time_s > 0.03 && info.rise_time_s < 0.2,
        "{info:?}"
    );
}
