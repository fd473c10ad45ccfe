//! Diagonal balancing by powers of two (Parlett & Reinsch 1969, as in
//! LAPACK `dgebal` with `JOB = 'S'`): find `D` with `D⁻¹ A D` having row and
//! column norms of similar size. Every factor is a power of two, so the
//! similarity and its inverse are exact in binary floating point.

use nalgebra::{DMatrix, DVector};

/// Sweeps are bounded so balancing always terminates; in practice it
/// converges in a handful (LAPACK has no explicit bound, it relies on the
/// 0.95 test below).
const MAX_SWEEPS: usize = 64;

/// Factors stay within 2^±500 so no product of finite entries overflows
/// because of the scaling alone (LAPACK bounds them by `sfmin`/`sfmax`).
const MAX_EXPONENT: i32 = 500;

/// Balances the square matrix `a` in place and returns the diagonal `d`
/// (powers of two) such that the new `a` equals `D⁻¹ · a_old · D`.
pub(crate) fn balance_in_place(a: &mut DMatrix<f64>) -> DVector<f64> {
    let n = a.nrows();
    let mut exponent = vec![0_i32; n];
    for _ in 0..MAX_SWEEPS {
        let mut converged = true;
        for i in 0..n {
            // Off-diagonal norms: the diagonal is invariant under the
            // similarity, so it must not steer the scaling.
            let mut c2 = 0.0;
            let mut r2 = 0.0;
            for k in 0..n {
                if k != i {
                    c2 += a[(k, i)] * a[(k, i)];
                    r2 += a[(i, k)] * a[(i, k)];
                }
            }
            if c2 == 0.0 || r2 == 0.0 || !c2.is_finite() || !r2.is_finite() {
                // A zero row or column isolates an eigenvalue; LAPACK would
                // permute it away, scaling cannot help.
                continue;
            }
            let (c, r) = (c2.sqrt(), r2.sqrt());
            // Choose f = 2^e with c·f ≈ r/f, i.e. e ≈ log2(r/c)/2.
            let mut e = ((r / c).log2() / 2.0).round() as i32;
            let total = exponent[i] + e;
            if total > MAX_EXPONENT {
                e = MAX_EXPONENT - exponent[i];
            } else if total < -MAX_EXPONENT {
                e = -MAX_EXPONENT - exponent[i];
            }
            if e == 0 {
                continue;
            }
            let f = 2.0_f64.powi(e);
            let (cf, rf) = (c * f, r / f);
            // Accept only a clear decrease of the combined norm (the 0.95
            // test of Parlett & Reinsch and LAPACK), which guarantees
            // convergence.
            if cf * cf + rf * rf < 0.95 * (c2 + r2) {
                converged = false;
                exponent[i] += e;
                for k in 0..n {
                    a[(k, i)] *= f;
                    a[(i, k)] /= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    DVector::from_iterator(n, exponent.iter().map(|&e| 2.0_f64.powi(e)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balancing_is_an_exact_similarity_with_power_of_two_factors() {
        let a0 = DMatrix::from_row_slice(3, 3, &[-1.0, 1e9, 0.0, 1e-7, -2.0, 3e4, 0.0, 1e-3, -5.0]);
        let mut a = a0.clone();
        let d = balance_in_place(&mut a);
        for &di in d.iter() {
            assert_eq!(di.log2().fract(), 0.0, "factor {di} is not a power of two");
        }
        // D · A_b · D⁻¹ must give back A exactly.
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(d[i] * a[(i, j)] / d[j], a0[(i, j)]);
            }
        }
        // And the balanced matrix is far better scaled than the original.
        let spread = |m: &DMatrix<f64>| {
            let nz: Vec<f64> = m.iter().filter(|v| **v != 0.0).map(|v| v.abs()).collect();
            nz.iter().cloned().fold(0.0, f64::max) / nz.iter().cloned().fold(f64::MAX, f64::min)
        };
        assert!(
            spread(&a) < 1e-6 * spread(&a0),
            "{} vs {}",
            spread(&a),
            spread(&a0)
        );
    }

    #[test]
    fn balancing_leaves_zero_rows_and_columns_alone() {
        let mut a = DMatrix::from_row_slice(2, 2, &[0.0, 1e8, 0.0, 0.0]);
        let d = balance_in_place(&mut a);
        assert_eq!(d.as_slice(), &[1.0, 1.0]);
        assert_eq!(a[(0, 1)], 1e8);
    }
}
