//! The matrix exponential by scaling and squaring with a diagonal Padé
//! approximant of degree 3, 5, 7, 9 or 13, after N. J. Higham, "The scaling
//! and squaring method for the matrix exponential revisited", SIAM J. Matrix
//! Anal. Appl. 26(4), 2005, Algorithm 2.3 (the method of MATLAB's `expm`
//! up to R2015 and of SciPy's `expm` without the 2009 `ell` correction).

use nalgebra::{DMatrix, DVector};

/// θ_m of Higham 2005, Table 2.3: the largest 1-norm for which the Padé
/// approximant r_m has backward error ≤ u = 2⁻⁵³; here θ3, θ5, θ7, θ9.
const THETA: [f64; 4] = [
    1.495_585_217_958_292e-2,
    2.539_398_330_063_23e-1,
    9.504_178_996_162_932e-1,
    2.097_847_961_257_068e0,
];
/// Higham 2005's θ13 (kept for the measurement in the zoh tests).
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) const THETA_13: f64 = 5.371_920_351_148_152;

/// Coefficients b_k of the numerator p_m(x) = Σ b_k x^k (the denominator is
/// p_m(−x)), Higham 2005 eq. (2.5)–(2.6).
const B3: [f64; 4] = [120.0, 60.0, 12.0, 1.0];
const B5: [f64; 6] = [30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0];
const B7: [f64; 8] = [
    17_297_280.0,
    8_648_640.0,
    1_995_840.0,
    277_200.0,
    25_200.0,
    1_512.0,
    56.0,
    1.0,
];
const B9: [f64; 10] = [
    17_643_225_600.0,
    8_821_612_800.0,
    2_075_673_600.0,
    302_702_400.0,
    30_270_240.0,
    2_162_160.0,
    110_880.0,
    3_960.0,
    90.0,
    1.0,
];
const B13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// e^a by Padé scaling and squaring. Returns `None` if `a` is not finite
/// or the Padé denominator is singular (it cannot be for a finite `a`
/// within the θ bounds, but a `None` is cheaper than a proof).
///
/// This is Algorithm 6.1 of A. H. Al-Mohy & N. J. Higham, "A new scaling
/// and squaring algorithm for the matrix exponential", SIAM J. Matrix
/// Anal. Appl. 31(3), 2009 (MATLAB's `expm` since R2015b, SciPy's
/// `expm`): Higham 2005's Padé degrees 3–13, with ‖A‖₁ replaced by the
/// sharper η = max(‖A^p‖^{1/p}, ‖A^{p+1}‖^{1/(p+1)}), which avoids
/// over-scaling non-normal matrices such as the augmented
/// `[[A, B], [0, 0]]`, and the `ell` correction that adds squarings where
/// rounding in the Padé evaluation would dominate. The norms of powers are
/// computed exactly (n is small, start-up only), not estimated.
pub(crate) fn expm_pade13(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    expm_pade13_theta(a, THETA_13_USED)
}

/// θ13 actually used: 4.25, the value SciPy's and nalgebra's `expm` use,
/// not Higham 2005's 5.37. Near the boundary it adds one squaring;
/// measured against the double-double reference (zoh.rs `accuracy` test)
/// this takes e^{-10} from 40 ulp to 11 ulp (the Padé numerator of a stable
/// matrix alternates in sign and cancels more at larger norm) and changes
/// none of the hydraulic-like cases by more than rounding noise.
const THETA_13_USED: f64 = 4.25;

/// Upper bound on the squarings `ell` may add: with a finite power norm it
/// returns at most ⌈(1024 + 53)/6⌉ = 180 for m = 3, so this only caps the
/// overflow case.
const ELL_CAP: i32 = 200;

/// [`expm_pade13`] with a given θ13 (the measurement compares values).
pub(crate) fn expm_pade13_theta(a: &DMatrix<f64>, theta_13: f64) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    if n == 0 {
        return Some(DMatrix::zeros(0, 0));
    }
    // f64::max ignores NaN, so finiteness is checked entry by entry first.
    if !a.iter().all(|v| v.is_finite()) {
        return None;
    }
    let ident = DMatrix::<f64>::identity(n, n);
    let a2 = a * a;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let d = |m: &DMatrix<f64>, p: i32| norm1(m).powf(1.0 / p as f64);
    let (d4, d6) = (d(&a4, 4), d(&a6, 6));
    let eta = if d4.is_finite() && d6.is_finite() {
        let eta1 = d4.max(d6);
        if eta1 <= THETA[0] && ell(a, 3) == 0 {
            return pade_low(a, &a2, &ident, &B3);
        }
        if eta1 <= THETA[1] && ell(a, 5) == 0 {
            return pade_low(a, &a2, &ident, &B5);
        }
        let a8 = &a4 * &a4;
        let d8 = d(&a8, 8);
        let eta3 = d6.max(d8);
        if eta3 <= THETA[2] && ell(a, 7) == 0 {
            return pade_low(a, &a2, &ident, &B7);
        }
        if eta3 <= THETA[3] && ell(a, 9) == 0 {
            return pade_low(a, &a2, &ident, &B9);
        }
        let d10 = d(&(&a4 * &a6), 10);
        eta3.min(d8.max(d10))
    } else {
        // A power overflowed: fall back to the (larger, still valid) bound
        // ‖A‖₁ of Higham 2005.
        norm1(a)
    };
    if !eta.is_finite() {
        return None;
    }
    // s = ⌈log2(η/θ13)⌉ + ell; η finite ⇒ s ≤ ~1030 + ELL_CAP, so the
    // squaring loop is bounded.
    let mut s = (eta / theta_13).log2().ceil().max(0.0) as i32;
    s += ell(&(a * 2.0_f64.powi(-s)), 13);
    // Powers of the scaled matrix are formed afresh: scaling the unscaled
    // powers by 2^{-ks} could underflow or start from an overflow.
    let scaled = a * 2.0_f64.powi(-s);
    let a2 = &scaled * &scaled;
    let a4 = &a2 * &a2;
    let a6 = &a4 * &a2;
    let b = &B13;
    let u_inner = &a6 * (&a6 * b[13] + &a4 * b[11] + &a2 * b[9]);
    let u = &scaled * (u_inner + &a6 * b[7] + &a4 * b[5] + &a2 * b[3] + &ident * b[1]);
    let v = &a6 * (&a6 * b[12] + &a4 * b[10] + &a2 * b[8])
        + &a6 * b[6]
        + &a4 * b[4]
        + &a2 * b[2]
        + &ident * b[0];
    let mut x = solve_pq(u, v)?;
    for _ in 0..s {
        x = &x * &x;
    }
    Some(x)
}

fn norm1(m: &DMatrix<f64>) -> f64 {
    m.column_iter().map(|c| c.lp_norm(1)).fold(0.0, f64::max)
}

/// Al-Mohy & Higham 2009, eq. (5.5): the number of extra squarings that
/// keeps the relative backward error of r_m(A) from rounding below u,
/// `max(⌈log2(α/u)/(2m)⌉, 0)` with
/// `α = |c_{2m+1}| · ‖|A|^{2m+1}‖₁ / ‖A‖₁`,
/// `c_{2m+1} = (m!)² / ((2m)! (2m+1)!)`.
fn ell(a: &DMatrix<f64>, m: usize) -> i32 {
    let norm_a = norm1(a);
    if norm_a == 0.0 {
        return 0;
    }
    // ‖|A|^p‖₁ is the largest entry of 1ᵀ|A|^p: p products of |A|ᵀ with a
    // vector.
    let abs_t = a.map(f64::abs).transpose();
    let mut v = DVector::<f64>::from_element(a.nrows(), 1.0);
    for _ in 0..2 * m + 1 {
        v = &abs_t * v;
    }
    let power_norm = v.max();
    if !power_norm.is_finite() {
        return ELL_CAP;
    }
    let fact = |k: usize| (1..=k).map(|i| i as f64).product::<f64>();
    let c = fact(m) * fact(m) / (fact(2 * m) * fact(2 * m + 1));
    let alpha = c * power_norm / norm_a;
    let u = 2.0_f64.powi(-53);
    let value = ((alpha / u).log2() / (2 * m) as f64).ceil();
    if value > 0.0 {
        (value as i32).min(ELL_CAP)
    } else {
        0
    }
}

/// r_m for m ∈ {3, 5, 7, 9}: U = A·Σ b_{2k+1} A^{2k}, V = Σ b_{2k} A^{2k}.
fn pade_low(
    a: &DMatrix<f64>,
    a2: &DMatrix<f64>,
    ident: &DMatrix<f64>,
    b: &[f64],
) -> Option<DMatrix<f64>> {
    let mut power = ident.clone();
    let mut u_sum = ident * b[1];
    let mut v = ident * b[0];
    for k in 1..b.len() / 2 {
        power = &power * a2;
        u_sum += &power * b[2 * k + 1];
        v += &power * b[2 * k];
    }
    solve_pq(a * u_sum, v)
}

/// r_m = (V − U)⁻¹ (V + U), by LU with partial pivoting.
fn solve_pq(u: DMatrix<f64>, v: DMatrix<f64>) -> Option<DMatrix<f64>> {
    let p = &v + &u;
    let q = v - u;
    q.lu().solve(&p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pade13_reproduces_scalar_exponentials_across_degrees() {
        // 1×1 matrices hit every branch: 0.01 (m=3) .. 50 (m=13, s>0).
        for x in [0.0, 0.01, -0.2, 0.9, -2.0, 5.0, -50.0, 30.0] {
            let e = expm_pade13(&DMatrix::from_element(1, 1, x)).unwrap()[(0, 0)];
            let rel = (e - x.exp()).abs() / x.exp();
            assert!(rel < 1e-13, "x={x}: {e} vs {} (rel {rel:e})", x.exp());
        }
    }

    #[test]
    fn pade13_of_a_rotation_generator_is_a_rotation() {
        for w in [0.1, 1.0, 3.0, 40.0] {
            let a = DMatrix::from_row_slice(2, 2, &[0.0, w, -w, 0.0]);
            let e = expm_pade13(&a).unwrap();
            let want = DMatrix::from_row_slice(2, 2, &[w.cos(), w.sin(), -w.sin(), w.cos()]);
            assert!((e - want).amax() < 1e-13 * w.max(1.0), "w={w}");
        }
    }

    #[test]
    fn overflowing_powers_fall_back_to_the_norm_bound() {
        // (−1e60)^6 overflows; e^{−1e60·I} is 0 and must come out as 0,
        // not as a refusal. (Eigenvalues 1e60 apart, as diag(−1e60, −1),
        // defeat any scaling and squaring in f64: the small one is
        // over-scaled to 1.0.)
        let a = DMatrix::from_row_slice(2, 2, &[-1e60, 1e59, 0.0, -1e60]);
        let e = expm_pade13(&a).unwrap();
        assert_eq!(e, DMatrix::zeros(2, 2));
    }

    #[test]
    fn ell_adds_squarings_only_for_non_normal_matrices() {
        let normal = DMatrix::from_row_slice(2, 2, &[-3.0, 0.0, 0.0, -2.0]);
        assert_eq!(ell(&normal, 13), 0);
        // A large nilpotent part of degree 2 makes |A|^27 grow with the
        // square of the off-diagonal, ‖A‖ only linearly.
        let skewed =
            DMatrix::from_row_slice(3, 3, &[-3.0, 1e30, 0.0, 0.0, -2.0, 1e30, 0.0, 0.0, -1.0]);
        assert!(ell(&skewed, 13) > 0);
    }

    #[test]
    fn non_finite_input_gives_none() {
        assert!(expm_pade13(&DMatrix::from_element(2, 2, f64::INFINITY)).is_none());
        assert!(expm_pade13(&DMatrix::from_element(2, 2, f64::NAN)).is_none());
    }
}
