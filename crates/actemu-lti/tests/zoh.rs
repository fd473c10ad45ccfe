//! Exact ZOH against closed forms, the eigenvalue map z = e^{λ·dt}, the DC
//! gain, and a double-double reference on a badly scaled model.

mod common;

use actemu_lti::{Balancing, Complex, DMatrix, StateSpace, ZohError, zoh, zoh_with};
use common::{expm_dd, hydraulic_like, max_rel_err, norm_rel_err, zoh_reference};

fn ss(a: DMatrix<f64>, b: DMatrix<f64>) -> StateSpace {
    let n = a.nrows();
    let m = b.ncols();
    StateSpace::new(a, b, DMatrix::identity(n, n), DMatrix::zeros(n, m)).unwrap()
}

fn second_order(wn: f64, zeta: f64) -> StateSpace {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -wn * wn, -2.0 * zeta * wn]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, wn * wn]);
    ss(a, b)
}

/// A stiff upper-triangular chain with entries from 1e-5 to 1e8.
fn stiff_chain() -> StateSpace {
    let a = DMatrix::from_row_slice(3, 3, &[-1.0, 1e8, 0.0, 0.0, -1e4, 1e-5, 0.0, 0.0, -0.1]);
    ss(a, DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1e3]))
}

fn hydraulic() -> StateSpace {
    let (a, b, c, d) = hydraulic_like();
    StateSpace::new(a, b, c, d).unwrap()
}

#[test]
fn zoh_of_first_order_lag_matches_closed_form() {
    let tau = 0.05;
    let lag = StateSpace::new(
        DMatrix::from_element(1, 1, -1.0 / tau),
        DMatrix::from_element(1, 1, 2.0 / tau),
        DMatrix::from_element(1, 1, 1.0),
        DMatrix::from_element(1, 1, 0.0),
    )
    .unwrap();
    for dt in [1e-4, 1e-3, 0.01, 0.2] {
        let d = lag.discretize(dt).unwrap();
        let phi = (-dt / tau).exp();
        let gamma = -2.0 * (-dt / tau).exp_m1();
        assert!(
            (d.phi()[(0, 0)] - phi).abs() <= 8.0 * f64::EPSILON * phi,
            "dt={dt}"
        );
        assert!(
            (d.gamma()[(0, 0)] - gamma).abs() <= 8.0 * f64::EPSILON * gamma,
            "dt={dt}"
        );
        assert_eq!(d.dt_s(), dt);
    }
}

#[test]
fn zoh_of_double_integrator_matches_closed_form() {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    for dt in [1e-6, 1e-3, 0.5, 30.0] {
        let d = zoh(&ss(a.clone(), b.clone()), dt).unwrap();
        let want_phi = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
        let want_gamma = DMatrix::from_row_slice(2, 1, &[dt * dt / 2.0, dt]);
        assert!(
            max_rel_err(d.phi(), &want_phi) <= 4.0 * f64::EPSILON,
            "dt={dt}"
        );
        assert!(
            max_rel_err(d.gamma(), &want_gamma) <= 4.0 * f64::EPSILON,
            "dt={dt}"
        );
    }
}

#[test]
fn zoh_carries_names_c_and_d_over() {
    let (a, b, c, d) = hydraulic_like();
    let names = |p: &str, k: usize| (0..k).map(|i| format!("{p}{i}")).collect::<Vec<_>>();
    let sys = StateSpace::new(a, b, c.clone(), d.clone())
        .unwrap()
        .with_names(names("s", 6), names("in", 2), names("out", 3))
        .unwrap();
    let disc = sys.discretize(1e-3).unwrap();
    assert_eq!(disc.state_names(), sys.state_names());
    assert_eq!(disc.input_names(), sys.input_names());
    assert_eq!(disc.output_names(), sys.output_names());
    assert_eq!(disc.c(), &c);
    assert_eq!(disc.d(), &d);
}

#[test]
fn zoh_rejects_non_finite_and_non_positive_dt() {
    let sys = second_order(10.0, 0.5);
    assert!(matches!(
        sys.discretize(f64::NAN),
        Err(ZohError::NonFiniteDt { dt_s }) if dt_s.is_nan()
    ));
    assert_eq!(
        sys.discretize(f64::INFINITY),
        Err(ZohError::NonFiniteDt {
            dt_s: f64::INFINITY
        })
    );
    assert_eq!(
        sys.discretize(0.0),
        Err(ZohError::NonPositiveDt { dt_s: 0.0 })
    );
    assert_eq!(
        sys.discretize(-0.001),
        Err(ZohError::NonPositiveDt { dt_s: -0.001 })
    );
    assert_eq!(
        ZohError::NonFiniteDt { dt_s: f64::NAN }.to_string(),
        "zoh: sample time dt_s must be finite (got NaN)"
    );
}

/// Matches two eigenvalue lists as sets: every `want` has a distinct `got`
/// within `tol·max(|want|, 1e-300)`.
fn assert_same_set(got: &[Complex<f64>], want: &[Complex<f64>], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    let mut used = vec![false; got.len()];
    for w in want {
        let (k, dist) = got
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, g)| (k, (g - w).norm()))
            .min_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap();
        assert!(
            dist <= tol * w.norm().max(1e-300),
            "{what}: {w} unmatched (nearest off by {dist:e}) in {got:?}"
        );
        used[k] = true;
    }
}

#[test]
fn eigenvalues_of_phi_are_exp_of_eigenvalues_of_a_times_dt() {
    let systems = [
        ("2nd order", second_order(60.0, 0.05), 1e-3),
        ("2nd order coarse", second_order(60.0, 0.7), 0.02),
        ("stiff chain", stiff_chain(), 1e-4),
        ("hydraulic 1 kHz", hydraulic(), 1e-3),
        ("hydraulic 10 kHz", hydraulic(), 1e-4),
    ];
    for (name, sys, dt) in systems {
        let disc = sys.discretize(dt).unwrap();
        let want: Vec<Complex<f64>> = sys
            .eigenvalues()
            .unwrap()
            .iter()
            .map(|l| (l * dt).exp())
            .collect();
        assert_same_set(&disc.eigenvalues().unwrap(), &want, 1e-9, name);
    }
}

#[test]
fn discrete_dc_gain_equals_continuous_dc_gain() {
    for (name, sys, dt) in [
        ("2nd order", second_order(60.0, 0.3), 1e-3),
        ("stiff chain", stiff_chain(), 1e-3),
        ("hydraulic", hydraulic(), 1e-3),
        ("hydraulic coarse", hydraulic(), 0.05),
    ] {
        let g = sys.dc_gain().unwrap();
        let gd = sys.discretize(dt).unwrap().dc_gain().unwrap();
        let err = (&gd - &g).amax() / g.amax();
        // I − Φ ≈ −A·dt loses about log10(1/(|λ_min|·dt)) digits.
        assert!(err < 1e-8, "{name}: {err:e}\n{g}\n{gd}");
    }
}

#[test]
fn double_double_reference_is_invariant_under_an_exact_rescaling() {
    // The reference itself is checked: e^{T⁻¹MT} = T⁻¹e^{M}T for a diagonal
    // of powers of two must hold to double-double accuracy, even on the
    // badly scaled model where the f64 unbalanced expm is off by 1e-2.
    let (a, b, _, _) = hydraulic_like();
    let dt = 1e-3;
    let n = 6;
    let mut m = DMatrix::zeros(8, 8);
    m.view_mut((0, 0), (n, n)).copy_from(&(&a * dt));
    m.view_mut((0, n), (n, 2)).copy_from(&(&b * dt));
    // A hand-picked scaling near the balanced one (pressure state ×2^-16).
    let t = [1.0, 65536.0, 1.0, 2.0, 1.0, 0.5, 1.0, 1.0 / 1024.0];
    let mt = DMatrix::from_fn(8, 8, |i, j| m[(i, j)] * t[j] / t[i]);
    let e = expm_dd(&m);
    let et = expm_dd(&mt);
    let mut worst: f64 = 0.0;
    for i in 0..8 {
        for j in 0..8 {
            let x = e.get(i, j);
            let y = et.get(i, j).scale_pow2(t[i] / t[j]);
            let diff = x.sub(y);
            if x.hi != 0.0 {
                worst = worst.max(diff.abs() / x.abs());
            }
        }
    }
    assert!(worst < 1e-24, "reference not self-consistent: {worst:e}");
}

#[test]
fn zoh_agrees_with_double_double_reference_on_stiff_badly_scaled_systems() {
    // (system, dt, componentwise tolerance). The tolerance grows with the
    // conditioning of e^{A·dt}: at dt = 1e-2 the 1e4 rad/s mode turns
    // 16 times per sample.
    let cases = [
        ("hydraulic 10 kHz", hydraulic(), 1e-4, 4e-15),
        ("hydraulic 1 kHz", hydraulic(), 1e-3, 1e-14),
        ("hydraulic 100 Hz", hydraulic(), 1e-2, 2e-13),
        ("stiff chain", stiff_chain(), 1e-3, 2e-14),
        ("2nd order", second_order(60.0, 0.05), 1e-3, 4e-15),
    ];
    for (name, sys, dt, tol) in cases {
        let (phi_ref, gamma_ref) = zoh_reference(sys.a(), sys.b(), dt);
        let d = sys.discretize(dt).unwrap();
        let e_phi = max_rel_err(d.phi(), &phi_ref);
        let e_gamma = max_rel_err(d.gamma(), &gamma_ref);
        println!("{name}: max componentwise rel err Φ {e_phi:.2e}, Γ {e_gamma:.2e}");
        assert!(
            e_phi <= tol && e_gamma <= tol,
            "{name}: Φ {e_phi:e}, Γ {e_gamma:e} > {tol:e}"
        );
    }
}

#[test]
fn balancing_improves_accuracy_on_the_badly_scaled_hydraulic_model() {
    // Regression: without balancing the small entries of Φ and Γ lose 2 to
    // 5 digits (measured componentwise 1.4e-11 / 1.1e-12 / 1.5e-12 at
    // dt = 1e-4 / 1e-3 / 1e-2, against 5.9e-16 / 1.7e-15 / 2.8e-14
    // balanced). With the plain ‖A‖₁ scaling of Higham 2005 instead of the
    // η bound, the unbalanced error was 4e-3 / 2e-2 / 8e-3.
    let sys = hydraulic();
    for dt in [1e-4, 1e-3, 1e-2] {
        let (phi_ref, gamma_ref) = zoh_reference(sys.a(), sys.b(), dt);
        let on = zoh_with(&sys, dt, Balancing::PowersOfTwo).unwrap();
        let off = zoh_with(&sys, dt, Balancing::Off).unwrap();
        let err = |d: &actemu_lti::Discrete| {
            (
                max_rel_err(d.phi(), &phi_ref).max(max_rel_err(d.gamma(), &gamma_ref)),
                norm_rel_err(d.phi(), &phi_ref).max(norm_rel_err(d.gamma(), &gamma_ref)),
            )
        };
        let (on_c, on_n) = err(&on);
        let (off_c, off_n) = err(&off);
        println!(
            "dt={dt:e}: balanced {on_c:.2e} (normwise {on_n:.2e}), \
             unbalanced {off_c:.2e} (normwise {off_n:.2e})"
        );
        // Componentwise the gain is 50× (dt = 1e-2) to 20000× (1e-4);
        // normwise both are at rounding level, so only the former is a
        // regression guard.
        assert!(
            off_c > 20.0 * on_c,
            "dt={dt}: componentwise {off_c:e} vs {on_c:e}"
        );
        assert!(on_n < 1e-13, "dt={dt}: normwise {on_n:e}");
    }
}

#[test]
fn zoh_of_a_system_without_states_or_inputs_is_empty() {
    let sys = StateSpace::new(
        DMatrix::zeros(0, 0),
        DMatrix::zeros(0, 1),
        DMatrix::zeros(1, 0),
        DMatrix::from_element(1, 1, 2.0),
    )
    .unwrap();
    let d = sys.discretize(1e-3).unwrap();
    assert_eq!(d.n_states(), 0);
    assert_eq!(d.dc_gain().unwrap()[(0, 0)], 2.0);
}

#[test]
fn zoh_over_a_long_sample_of_a_stable_stiff_model_stays_accurate() {
    // dt = 10 s spans 1e5 periods of the pressure mode: many squarings, and
    // Γ → (I − Φ)·(−A⁻¹B), so the DC gain must still come out right.
    let sys = hydraulic();
    let dt = 10.0;
    let d = sys.discretize(dt).unwrap();
    let (phi_ref, gamma_ref) = zoh_reference(sys.a(), sys.b(), dt);
    let e = norm_rel_err(d.phi(), &phi_ref).max(norm_rel_err(d.gamma(), &gamma_ref));
    println!("dt = 10 s: normwise {e:.2e}");
    assert!(e < 1e-9, "normwise {e:e}");
    let g = sys.dc_gain().unwrap();
    assert!((d.dc_gain().unwrap() - &g).amax() < 1e-9 * g.amax());
}
