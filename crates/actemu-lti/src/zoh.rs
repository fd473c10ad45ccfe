//! Exact zero-order-hold discretization through the exponential of the
//! augmented matrix (C. Van Loan, "Computing integrals involving the matrix
//! exponential", IEEE TAC 23(3), 1978):
//!
//! ```text
//! exp([[A, B], [0, 0]]·dt) = [[Φ, Γ], [0, I]]
//! ```

use nalgebra::DMatrix;

use crate::balance::balance_in_place;
use crate::expm::expm_pade13;
use crate::ss::{Discrete, StateSpace};

/// Why [`zoh`] refused or failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ZohError {
    /// The sample time is NaN or infinite.
    #[error("zoh: sample time dt_s must be finite (got {dt_s})")]
    NonFiniteDt {
        /// The sample time given, in seconds.
        dt_s: f64,
    },
    /// The sample time is zero or negative.
    #[error("zoh: sample time dt_s must be > 0 (got {dt_s})")]
    NonPositiveDt {
        /// The sample time given, in seconds.
        dt_s: f64,
    },
    /// Φ or Γ came out with a NaN or infinite entry: `A·dt` or `B·dt`
    /// overflowed, or the system grows beyond `f64` over one sample
    /// (an unstable mode with `Re λ · dt ≳ 709`).
    #[error("zoh: discretization with dt_s = {dt_s} gave a non-finite Φ or Γ")]
    NonFiniteResult {
        /// The sample time given, in seconds.
        dt_s: f64,
    },
}

/// Whether [`zoh_with`] balances the augmented matrix before the
/// exponential.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Balancing {
    /// Diagonal scaling by powers of two (Parlett–Reinsch, LAPACK
    /// `dgebal` `JOB='S'`): exact, and the default.
    #[default]
    PowersOfTwo,
    /// No scaling: the exponential of `[[A, B], [0, 0]]·dt` as given. Kept
    /// for comparison and regression tests.
    Off,
}

/// Discretizes `sys` exactly for a zero-order hold of `dt_s` seconds:
/// `Φ = e^{A·dt}`, `Γ = ∫₀^dt e^{Aτ} dτ · B`; `C`, `D` and the names carry
/// over. Same as [`zoh_with`] with [`Balancing::PowersOfTwo`].
///
/// The augmented matrix `M = [[A, B], [0, 0]]·dt` is first balanced,
/// `M_b = D⁻¹ M D` with `D` diagonal of powers of two, then
/// `e^M = D · e^{M_b} · D⁻¹` with `e^{M_b}` by Padé (degree ≤ 13) scaling
/// and squaring (Al-Mohy & Higham 2009, the algorithm of MATLAB's and
/// SciPy's `expm`). Balancing is exact in floating point and keeps the
/// relative accuracy of the small entries of a badly scaled model (a
/// hydraulic actuator's matrices span 1e-5 to 1e9): on the test suite's
/// hydraulic-like model the largest componentwise relative error of Φ and
/// Γ is 6e-16 at 10 kHz and 2e-15 at 1 kHz (1e-11 and 1e-12 without
/// balancing).
///
/// # Errors
/// If `dt_s` is not finite, returns [`ZohError::NonFiniteDt`]; if it is
/// `≤ 0`, [`ZohError::NonPositiveDt`]; if the result has a non-finite entry,
/// [`ZohError::NonFiniteResult`]. Never loops: balancing and squaring are
/// bounded.
///
/// # Real-time
/// Allocates and costs O((n+m)³·log ‖A·dt‖): call it once at start-up,
/// never on the real-time loop. Stepping the returned [`Discrete`] is the
/// real-time part.
///
/// # Example
/// ```
/// use actemu_lti::{zoh, DMatrix, StateSpace};
/// // A first-order lag 1/(τs + 1), τ = 0.1 s.
/// let lag = StateSpace::new(
///     DMatrix::from_element(1, 1, -10.0),
///     DMatrix::from_element(1, 1, 10.0),
///     DMatrix::from_element(1, 1, 1.0),
///     DMatrix::from_element(1, 1, 0.0),
/// )?;
/// let d = zoh(&lag, 0.01)?;
/// assert!((d.phi()[(0, 0)] - (-0.1f64).exp()).abs() < 1e-15);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn zoh(sys: &StateSpace, dt_s: f64) -> Result<Discrete, ZohError> {
    zoh_with(sys, dt_s, Balancing::PowersOfTwo)
}

/// [`zoh`] with an explicit choice of [`Balancing`].
///
/// # Errors
/// As [`zoh`].
///
/// # Real-time
/// Start-up only, as [`zoh`].
pub fn zoh_with(sys: &StateSpace, dt_s: f64, balancing: Balancing) -> Result<Discrete, ZohError> {
    if !dt_s.is_finite() {
        return Err(ZohError::NonFiniteDt { dt_s });
    }
    if dt_s <= 0.0 {
        return Err(ZohError::NonPositiveDt { dt_s });
    }
    let (phi, gamma) = phi_gamma(sys.a(), sys.b(), dt_s, balancing, Expm::Pade13)
        .ok_or(ZohError::NonFiniteResult { dt_s })?;
    if !phi.iter().chain(gamma.iter()).all(|v| v.is_finite()) {
        return Err(ZohError::NonFiniteResult { dt_s });
    }
    Ok(Discrete {
        phi,
        gamma,
        c: sys.c().clone(),
        d: sys.d().clone(),
        dt_s,
        states: sys.state_names().to_vec(),
        inputs: sys.input_names().to_vec(),
        outputs: sys.output_names().to_vec(),
    })
}

/// Which matrix exponential [`phi_gamma`] uses; the unit tests compare
/// them against a double-double reference.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Expm {
    /// Padé scaling and squaring, degree ≤ 13 (this crate's Al-Mohy &
    /// Higham 2009, θ13 = 4.25).
    Pade13,
    /// Padé-13 with a given θ13 (measurement only).
    #[cfg_attr(not(test), allow(dead_code))]
    Theta(f64),
    /// nalgebra's `Matrix::exp` (Al-Mohy & Higham 2009 with `ell`).
    #[cfg_attr(not(test), allow(dead_code))]
    Nalgebra,
}

/// Φ and Γ from the balanced augmented exponential; `None` if anything
/// overflowed.
fn phi_gamma(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt_s: f64,
    balancing: Balancing,
    expm: Expm,
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let n = a.nrows();
    let m = b.ncols();
    let mut a_dt = a * dt_s;
    let mut b_dt = b * dt_s;
    if !a_dt.iter().chain(b_dt.iter()).all(|v| v.is_finite()) {
        return None;
    }
    // D = diag(D_x, D_u). D_x balances A·dt. The input block has zero rows
    // in M, so any D_u gives an exact similarity; it is chosen so that each
    // column of D_x⁻¹·B·dt·D_u has about the 1-norm of the balanced A·dt,
    // which keeps a large or tiny B from changing the number of squarings.
    let (dx, du) = match balancing {
        Balancing::Off => (vec![1.0; n], vec![1.0; m]),
        Balancing::PowersOfTwo => {
            let dx = balance_in_place(&mut a_dt);
            let dx: Vec<f64> = dx.iter().copied().collect();
            for j in 0..m {
                for i in 0..n {
                    b_dt[(i, j)] /= dx[i];
                }
            }
            let a_norm = a_dt.column_iter().map(|c| c.lp_norm(1)).fold(0.0, f64::max);
            let target = if a_norm > 0.0 { a_norm } else { 1.0 };
            let du: Vec<f64> = (0..m)
                .map(|j| {
                    let col = b_dt.column(j).lp_norm(1);
                    if col > 0.0 {
                        let e = (target / col).log2().round().clamp(-500.0, 500.0);
                        2.0_f64.powi(e as i32)
                    } else {
                        1.0
                    }
                })
                .collect();
            for (j, &s) in du.iter().enumerate() {
                b_dt.column_mut(j).scale_mut(s);
            }
            (dx, du)
        }
    };
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&a_dt);
    aug.view_mut((0, n), (n, m)).copy_from(&b_dt);
    let e = match expm {
        Expm::Pade13 => expm_pade13(&aug)?,
        Expm::Theta(t) => crate::expm::expm_pade13_theta(&aug, t)?,
        Expm::Nalgebra => aug.exp(),
    };
    // Undo the similarity: Φ = D_x Φ_b D_x⁻¹, Γ = D_x Γ_b D_u⁻¹. Powers of
    // two, so this is exact.
    let phi = DMatrix::from_fn(n, n, |i, j| dx[i] * e[(i, j)] / dx[j]);
    let gamma = DMatrix::from_fn(n, m, |i, j| dx[i] * e[(i, n + j)] / du[j]);
    Some((phi, gamma))
}

impl StateSpace {
    /// The exact zero-order-hold discretization for `dt_s` seconds; the same
    /// as [`zoh`]`(self, dt_s)`.
    ///
    /// # Errors
    /// As [`zoh`].
    ///
    /// # Real-time
    /// Start-up only, as [`zoh`].
    pub fn discretize(&self, dt_s: f64) -> Result<Discrete, ZohError> {
        zoh(self, dt_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lag(tau: f64) -> StateSpace {
        StateSpace::new(
            DMatrix::from_element(1, 1, -1.0 / tau),
            DMatrix::from_element(1, 1, 1.0 / tau),
            DMatrix::from_element(1, 1, 1.0),
            DMatrix::from_element(1, 1, 0.0),
        )
        .unwrap()
    }

    #[test]
    fn zoh_of_first_order_lag_matches_closed_form() {
        for (tau, dt) in [(0.1, 0.001), (0.02, 0.5), (5.0, 1e-4), (1e-4, 1e-3)] {
            let d = zoh(&lag(tau), dt).unwrap();
            let phi = (-dt / tau).exp();
            let gamma = -(-dt / tau).exp_m1();
            let e_phi = (d.phi()[(0, 0)] - phi).abs() / phi;
            let e_gamma = (d.gamma()[(0, 0)] - gamma).abs() / gamma;
            // Squaring s times amplifies the rounding of e^{x/2^s} by about
            // |x| (e^x has relative condition |x|): allow 4|x|·u.
            let tol = 4.0 * f64::EPSILON * (dt / tau).max(1.0);
            assert!(e_phi <= tol, "tau={tau} dt={dt}: phi rel err {e_phi:e}");
            assert!(
                e_gamma <= tol,
                "tau={tau} dt={dt}: gamma rel err {e_gamma:e}"
            );
        }
    }

    #[test]
    fn zoh_rejects_non_finite_and_non_positive_dt() {
        let s = lag(0.1);
        for dt in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(
                matches!(zoh(&s, dt), Err(ZohError::NonFiniteDt { .. })),
                "{dt}"
            );
        }
        assert_eq!(zoh(&s, 0.0), Err(ZohError::NonPositiveDt { dt_s: 0.0 }));
        assert_eq!(zoh(&s, -1e-3), Err(ZohError::NonPositiveDt { dt_s: -1e-3 }));
    }

    #[test]
    fn zoh_reports_overflow_of_an_unstable_system_as_non_finite_result() {
        let mut s = lag(0.1);
        s = StateSpace::new(-s.a().clone(), s.b().clone(), s.c().clone(), s.d().clone()).unwrap();
        assert_eq!(
            zoh(&s, 100.0),
            Err(ZohError::NonFiniteResult { dt_s: 100.0 })
        );
        assert_eq!(
            zoh(&s, 1e308),
            Err(ZohError::NonFiniteResult { dt_s: 1e308 })
        );
    }

    #[test]
    fn zoh_of_huge_or_tiny_entries_is_an_error_or_finite_never_nan() {
        let sys = |a: [f64; 4], b: [f64; 2]| {
            StateSpace::new(
                DMatrix::from_row_slice(2, 2, &a),
                DMatrix::from_row_slice(2, 1, &b),
                DMatrix::identity(2, 2),
                DMatrix::zeros(2, 1),
            )
            .unwrap()
        };
        let cases = [
            // A·dt overflows.
            sys([-1e308, 1e308, -1e308, -1e308], [1.0, 1.0]),
            // Finite A·dt, e^{A·dt} overflows (an unstable mode).
            sys([1e300, 0.0, 0.0, -1.0], [1.0, 1.0]),
            // B·dt overflows.
            sys([-1.0, 0.0, 0.0, -1.0], [f64::MAX, 1.0]),
            // Stiff: a fast stable mode of 1e300 rad/s next to a slow one.
            sys([-1e300, 1e-300, 0.0, -1.0], [1e300, 1.0]),
            // Subnormal entries.
            sys([-1e-320, 5e-324, 0.0, -1e-310], [1e-320, 5e-324]),
        ];
        let mut errors = 0;
        for (k, s) in cases.iter().enumerate() {
            for dt in [1e-3, 1.0, 1e-300] {
                match zoh(s, dt) {
                    Ok(d) => assert!(
                        d.phi()
                            .iter()
                            .chain(d.gamma().iter())
                            .all(|v| v.is_finite()),
                        "case {k} dt {dt}: {} {}",
                        d.phi(),
                        d.gamma()
                    ),
                    Err(e) => {
                        assert_eq!(e, ZohError::NonFiniteResult { dt_s: dt }, "case {k}");
                        errors += 1;
                    }
                }
            }
        }
        // The first three overflow at dt = 1 ms and 1 s at least.
        assert!(errors >= 6, "{errors}");
        // Subnormal entries discretize to (about) the identity.
        let d = zoh(&cases[4], 1e-3).unwrap();
        assert_eq!(d.phi()[(0, 0)], 1.0);
    }

    #[test]
    fn zoh_error_display_names_the_value() {
        let e = ZohError::NonPositiveDt { dt_s: -3.0 };
        assert_eq!(e.to_string(), "zoh: sample time dt_s must be > 0 (got -3)");
    }
}

#[cfg(test)]
mod accuracy {
    //! Which exponential to use: Padé-13 (Higham 2005) or nalgebra's
    //! `exp` (Al-Mohy & Higham 2009), both after balancing, measured
    //! against the double-double reference of `tests/common`.
    use super::*;

    use crate::test_common as common;

    fn cases() -> Vec<(&'static str, DMatrix<f64>, DMatrix<f64>, f64)> {
        let (ha, hb, _, _) = common::hydraulic_like();
        let wn: f64 = 60.0;
        let z = 0.05;
        let so_a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -wn * wn, -2.0 * z * wn]);
        let so_b = DMatrix::from_row_slice(2, 1, &[0.0, wn * wn]);
        let stiff_a =
            DMatrix::from_row_slice(3, 3, &[-1.0, 1e8, 0.0, 0.0, -1e4, 1e-5, 0.0, 0.0, -0.1]);
        let stiff_b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1e3]);
        vec![
            ("hydraulic dt=1e-4", ha.clone(), hb.clone(), 1e-4),
            ("hydraulic dt=1e-3", ha.clone(), hb.clone(), 1e-3),
            ("hydraulic dt=1e-2", ha.clone(), hb.clone(), 1e-2),
            ("hydraulic dt=1e-1", ha, hb, 1e-1),
            (
                "lag x=-10",
                DMatrix::from_element(1, 1, -1e4),
                DMatrix::from_element(1, 1, 1e4),
                1e-3,
            ),
            ("2nd order dt=1e-3", so_a.clone(), so_b.clone(), 1e-3),
            ("2nd order dt=0.2", so_a, so_b, 0.2),
            ("stiff chain dt=1e-3", stiff_a, stiff_b, 1e-3),
        ]
    }

    #[test]
    fn pade13_is_at_least_as_accurate_as_nalgebra_exp_on_the_hard_cases() {
        let mut worse = Vec::new();
        for (name, a, b, dt) in cases() {
            let (pr, gr) = common::zoh_reference(&a, &b, dt);
            let mut errs = Vec::new();
            let expms = [
                Expm::Pade13,
                Expm::Nalgebra,
                Expm::Theta(crate::expm::THETA_13),
            ];
            for expm in expms {
                let (p, g) = phi_gamma(&a, &b, dt, Balancing::PowersOfTwo, expm).unwrap();
                errs.push(common::max_rel_err(&p, &pr).max(common::max_rel_err(&g, &gr)));
            }
            let mut unbal = Vec::new();
            for expm in [Expm::Pade13, Expm::Nalgebra] {
                let (p, g) = phi_gamma(&a, &b, dt, Balancing::Off, expm).unwrap();
                unbal.push(common::max_rel_err(&p, &pr).max(common::max_rel_err(&g, &gr)));
            }
            println!(
                "{name:>22}: pade13(θ=4.25) {:.2e}  nalgebra exp {:.2e}  pade13(θ=5.37) {:.2e} \
                 | unbalanced: pade13 {:.2e} nalgebra {:.2e}",
                errs[0], errs[1], errs[2], unbal[0], unbal[1]
            );
            // Within a factor 4 (rounding noise) or better.
            if errs[0] > 4.0 * errs[1] + 1e-15 {
                worse.push(name);
            }
        }
        assert!(worse.is_empty(), "pade13 clearly worse on {worse:?}");
    }
}
