//! Small models for tests and benches (feature `testing`): a tiny ZOH by
//! Taylor series with scaling and squaring, a 3-state servo with its float
//! variant (linear, or in the physical mode), and random stable discrete
//! models of any size.
//!
//! These are fixtures, not the project's models (those come from
//! `actemu-models` and `actemu-lti`'s ZOH).

use crate::plant::{NonlinearPlant, Nonlinearities, PhysicalSpec, PlantSpec};
use crate::rng::Rng;
use actemu_lti::{DMatrix, Discrete, StateSpace};

/// `expm(M)` by scaling and squaring a 20-term Taylor series; accurate to
/// about 1e-15 relative for the small, well-scaled matrices used in tests.
pub fn expm(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let norm = m.iter().fold(0.0f64, |a, v| a.max(v.abs())) * n as f64;
    let mut s = 0;
    while norm / f64::powi(2.0, s) > 0.5 {
        s += 1;
    }
    let a = m / f64::powi(2.0, s);
    let mut term = DMatrix::<f64>::identity(n, n);
    let mut sum = term.clone();
    for k in 1..=20 {
        term = &term * &a / k as f64;
        sum += &term;
    }
    for _ in 0..s {
        sum = &sum * &sum;
    }
    sum
}

/// The exact ZOH discretization of `ẋ = Ax + Bu, y = Cx + Du` from the
/// augmented exponential `expm([[A, B], [0, 0]]·dt)`.
pub fn zoh(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    dt_s: f64,
) -> Discrete {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, m)).copy_from(b);
    let e = expm(&(aug * dt_s));
    let phi = e.view((0, 0), (n, n)).into_owned();
    let gamma = e.view((0, n), (n, m)).into_owned();
    Discrete::from_parts(phi, gamma, c.clone(), d.clone(), dt_s)
        .expect("fixture sizes are consistent")
}

/// A 3-state servo, states `[xp, δ, δ̇]`: a first-order command prefilter
/// `ẋp = (δc − xp)/τ` (τ = 5 ms) driving a second-order position loop
/// `δ̈ = ωn²(xp − δ) − 2ζωn δ̇ + TL/J` (ζ = 0.7, J = 1), outputs δ, δ̇, δ̈.
///
/// The float variant opens the servo loop (ωn² term zero) and leaves the
/// load on a hinge spring and damper: `δ̈ = −k_h δ − c_h δ̇ + TL/J` with
/// k_h = 400 (rad/s)², c_h = 8 1/s.
pub fn servo_with_float(dt_s: f64, omega_n: f64) -> PlantSpec {
    let [(a, b, c, d), (af, _, cf, _)] = servo_matrices(omega_n);
    PlantSpec {
        nominal: zoh(&a, &b, &c, &d, dt_s),
        float: Some(zoh(&af, &b, &cf, &d, dt_s)),
        delta_state: 1,
        delta_dot_state: 2,
    }
}

/// [`servo_with_float`]'s continuous models (nominal, float) in the
/// non-linear physical mode at `dt_s` with the non-linearities `nl`.
pub fn physical_servo(dt_s: f64, omega_n: f64, nl: Nonlinearities) -> PhysicalSpec {
    let plant = |ss: &StateSpace| NonlinearPlant::new(ss, dt_s, 1, 2, nl).expect("a valid fixture");
    let [nominal, float] = servo_continuous(omega_n);
    PhysicalSpec {
        nominal: plant(&nominal),
        float: Some(plant(&float)),
    }
}

/// [`servo_with_float`]'s continuous models, nominal then float (δ at
/// state 1, δ̇ at state 2).
pub fn servo_continuous(omega_n: f64) -> [StateSpace; 2] {
    servo_matrices(omega_n)
        .map(|(a, b, c, d)| StateSpace::new(a, b, c, d).expect("fixture sizes are consistent"))
}

type Abcd = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>);

/// The servo's continuous `(A, B, C, D)`, nominal then float.
fn servo_matrices(omega_n: f64) -> [Abcd; 2] {
    let (tau, zeta, j) = (0.005, 0.7, 1.0);
    let (kh, ch) = (400.0, 8.0);
    let w2 = omega_n * omega_n;
    let a = DMatrix::from_row_slice(
        3,
        3,
        &[
            -1.0 / tau,
            0.0,
            0.0,
            0.0,
            0.0,
            1.0,
            w2,
            -w2,
            -2.0 * zeta * omega_n,
        ],
    );
    let b = DMatrix::from_row_slice(3, 2, &[1.0 / tau, 0.0, 0.0, 0.0, 0.0, 1.0 / j]);
    let c = DMatrix::from_row_slice(
        3,
        3,
        &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, w2, -w2, -2.0 * zeta * omega_n],
    );
    let d = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0 / j]);
    let af = DMatrix::from_row_slice(3, 3, &[-1.0 / tau, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -kh, -ch]);
    let cf = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -kh, -ch]);
    [(a, b.clone(), c, d.clone()), (af, b, cf, d)]
}

/// A random stable discrete model with `n` states (every row of Φ sums in
/// magnitude to below 0.95, so the spectral radius is below 0.95), δ at state
/// 0 and δ̇ at state 1, deterministic in `seed`. For kernels and benches.
pub fn random_model(n: usize, dt_s: f64, seed: u64) -> PlantSpec {
    let mut rng = Rng::seed_from(seed);
    let mut r = || 2.0 * rng.uniform() - 1.0;
    let phi = DMatrix::from_fn(n, n, |_, _| r() * 0.95 / n as f64);
    let gamma = DMatrix::from_fn(n, 2, |_, _| r());
    let c = DMatrix::from_fn(3, n, |_, _| r());
    let d = DMatrix::from_fn(3, 2, |_, _| r());
    PlantSpec {
        nominal: Discrete::from_parts(phi.clone(), gamma.clone(), c.clone(), d.clone(), dt_s)
            .expect("sizes"),
        float: Some(Discrete::from_parts(phi * 0.5, gamma * 0.0, c, d, dt_s).expect("sizes")),
        delta_state: 0,
        delta_dot_state: 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_of_first_order_lag_matches_closed_form() {
        let a = DMatrix::from_element(1, 1, -20.0);
        let b = DMatrix::from_element(1, 1, 20.0);
        let c = DMatrix::from_element(1, 1, 1.0);
        let d = DMatrix::from_element(1, 1, 0.0);
        let z = zoh(&a, &b, &c, &d, 1e-3);
        let phi = (-20.0f64 * 1e-3).exp();
        assert!((z.phi()[(0, 0)] - phi).abs() < 1e-15);
        assert!((z.gamma()[(0, 0)] - (1.0 - phi)).abs() < 1e-15);
    }
}
