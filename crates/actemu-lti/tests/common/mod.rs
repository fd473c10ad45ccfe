//! Test support shared by the integration tests (and included by the
//! crate's unit tests through `#[path]`): a double-double (≈106-bit)
//! reference matrix exponential and the test systems.
#![allow(dead_code)]

use nalgebra::DMatrix;

/// A double-double number hi + lo with |lo| ≤ ulp(hi)/2 (Dekker 1971;
/// Hida, Li & Bailey, "QD" library, 2001). Unit roundoff ≈ 2⁻¹⁰⁶ ≈ 1.2e-32.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dd {
    pub hi: f64,
    pub lo: f64,
}

fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

impl Dd {
    pub const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };
    pub fn from(x: f64) -> Dd {
        Dd { hi: x, lo: 0.0 }
    }
    pub fn add(self, o: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, o.hi);
        let (t, f) = two_sum(self.lo, o.lo);
        let (s, e) = quick_two_sum(s, e + t);
        let (hi, lo) = quick_two_sum(s, e + f);
        Dd { hi, lo }
    }
    pub fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
    pub fn sub(self, o: Dd) -> Dd {
        self.add(o.neg())
    }
    pub fn mul(self, o: Dd) -> Dd {
        let p = self.hi * o.hi;
        // Exact error of the product by fused multiply-add.
        let e = self.hi.mul_add(o.hi, -p);
        let e = e + (self.hi * o.lo + self.lo * o.hi);
        let (hi, lo) = quick_two_sum(p, e);
        Dd { hi, lo }
    }
    pub fn div_f64(self, d: f64) -> Dd {
        let q1 = self.hi / d;
        let r = self.sub(Dd::from(q1).mul(Dd::from(d)));
        let q2 = r.hi / d;
        let r = r.sub(Dd::from(q2).mul(Dd::from(d)));
        let q3 = r.hi / d;
        let (hi, lo) = quick_two_sum(q1, q2);
        Dd { hi, lo }.add(Dd::from(q3))
    }
    pub fn scale_pow2(self, f: f64) -> Dd {
        Dd {
            hi: self.hi * f,
            lo: self.lo * f,
        }
    }
    pub fn abs(self) -> f64 {
        self.hi.abs()
    }
}

/// A square double-double matrix, row-major.
#[derive(Debug, Clone)]
pub struct DdMat {
    pub n: usize,
    pub v: Vec<Dd>,
}

impl DdMat {
    pub fn from_f64(m: &DMatrix<f64>) -> DdMat {
        let n = m.nrows();
        let mut v = vec![Dd::ZERO; n * n];
        for i in 0..n {
            for j in 0..n {
                v[i * n + j] = Dd::from(m[(i, j)]);
            }
        }
        DdMat { n, v }
    }
    pub fn identity(n: usize) -> DdMat {
        let mut v = vec![Dd::ZERO; n * n];
        for i in 0..n {
            v[i * n + i] = Dd::from(1.0);
        }
        DdMat { n, v }
    }
    pub fn get(&self, i: usize, j: usize) -> Dd {
        self.v[i * self.n + j]
    }
    pub fn mul(&self, o: &DdMat) -> DdMat {
        let n = self.n;
        let mut v = vec![Dd::ZERO; n * n];
        for i in 0..n {
            for j in 0..n {
                let mut s = Dd::ZERO;
                for k in 0..n {
                    s = s.add(self.get(i, k).mul(o.get(k, j)));
                }
                v[i * n + j] = s;
            }
        }
        DdMat { n, v }
    }
    pub fn norm1(&self) -> f64 {
        (0..self.n)
            .map(|j| (0..self.n).map(|i| self.get(i, j).abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }
    pub fn to_f64(&self) -> DMatrix<f64> {
        DMatrix::from_fn(self.n, self.n, |i, j| self.get(i, j).hi)
    }
}

/// e^m in double-double: scale by 2^-s until ‖m/2^s‖₁ ≤ 2⁻⁴, sum the Taylor
/// series until a term is below 2⁻¹¹⁰ of the running 1-norm (at most 60
/// terms), then square s times. Truncation error ≤ (1/16)^k/k! — far below
/// the 1e-32 roundoff — and the rounding of each step is at 2⁻¹⁰⁶, so the
/// result is good to well beyond f64 even after ~30 squarings of a badly
/// scaled matrix. It is independent of the crate's code (no Padé, no
/// balancing, no LU).
pub fn expm_dd(m: &DMatrix<f64>) -> DdMat {
    expm_dd_split(m, &DMatrix::zeros(m.nrows(), m.ncols()))
}

/// Reference (Φ, Γ) for a ZOH of (A, B) over dt: the augmented exponential
/// in double-double, rounded to f64 at the end.
pub fn zoh_reference(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    // A·dt and B·dt are formed exactly in double-double before the
    // exponential, so the reference sees the model, not rounded products.
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    let mut lo = DMatrix::<f64>::zeros(n + m, n + m);
    for i in 0..n {
        for j in 0..n + m {
            let x = if j < n { a[(i, j)] } else { b[(i, j - n)] };
            let p = x * dt;
            aug[(i, j)] = p;
            lo[(i, j)] = x.mul_add(dt, -p);
        }
    }
    let e = expm_dd_split(&aug, &lo);
    let full = e.to_f64();
    (
        full.view((0, 0), (n, n)).into_owned(),
        full.view((0, n), (n, m)).into_owned(),
    )
}

/// [`expm_dd`] of the double-double matrix hi + lo.
pub fn expm_dd_split(hi: &DMatrix<f64>, lo: &DMatrix<f64>) -> DdMat {
    let n = hi.nrows();
    let mut a = DdMat::from_f64(hi);
    for i in 0..n {
        for j in 0..n {
            a.v[i * n + j] = a.v[i * n + j].add(Dd::from(lo[(i, j)]));
        }
    }
    let norm = a.norm1();
    let mut s = 0;
    if norm > 1.0 / 16.0 {
        s = ((norm * 16.0).log2().ceil()) as i32;
    }
    let f = 2.0_f64.powi(-s);
    for x in a.v.iter_mut() {
        *x = x.scale_pow2(f);
    }
    let mut sum = DdMat::identity(n);
    let mut term = DdMat::identity(n);
    for k in 1..=60 {
        term = term.mul(&a);
        for x in term.v.iter_mut() {
            *x = x.div_f64(k as f64);
        }
        for (acc, t) in sum.v.iter_mut().zip(term.v.iter()) {
            *acc = acc.add(*t);
        }
        if term.norm1() <= 2.0_f64.powi(-110) * sum.norm1() {
            break;
        }
    }
    for _ in 0..s {
        sum = sum.mul(&sum);
    }
    sum
}

/// Largest componentwise relative error max |x−r|/|r| over entries with
/// r ≠ 0; an entry with r = 0 must be |x| ≤ 1e-300 or it counts as 1.
pub fn max_rel_err(x: &DMatrix<f64>, r: &DMatrix<f64>) -> f64 {
    x.iter()
        .zip(r.iter())
        .map(|(&x, &r)| {
            if r != 0.0 {
                (x - r).abs() / r.abs()
            } else if x.abs() <= 1e-300 {
                0.0
            } else {
                1.0
            }
        })
        .fold(0.0, f64::max)
}

/// Normwise relative error ‖x−r‖₁/‖r‖₁.
pub fn norm_rel_err(x: &DMatrix<f64>, r: &DMatrix<f64>) -> f64 {
    let n1 = |m: &DMatrix<f64>| m.column_iter().map(|c| c.lp_norm(1)).fold(0.0, f64::max);
    n1(&(x - r)) / n1(r)
}

/// A made-up, hydraulic-like servo (not a seed data set): states
/// [xv spool fraction, PL (Pa), δ (rad), δ̇ (rad/s), ∫e (rad·s),
/// TD slow filter]; inputs [δc (rad), TL (N·m)]; outputs [δ, δ̇, PL (MPa)].
/// Entries span 1e-5 (pressure feedback into the spool, slow filter
/// pickup) to 3e9 (flow gain into pressure): a pressure/load mode near
/// 1e4 rad/s, a 30 rad/s position loop, a slow pole at −0.5 rad/s.
pub fn hydraulic_like() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let wv = 600.0; // spool bandwidth, rad/s
    let kv = 10.0; // spool fraction per rad of error
    let kp = 2e-8; // spool fraction per Pa (pressure feedback)
    let ki = 0.5; // integral gain, spool fraction per rad·s
    let kq = 3e9; // Pa/s per spool fraction
    let ka = 1e9; // Pa per rad/s (piston area × arm × bulk stiffness)
    let kl = 30.0; // leakage, 1/s
    let c = 0.1; // rad/s² per Pa (area × arm / inertia)
    let ks = 100.0; // (rad/s)²
    let bd = 2.0; // 1/s
    let inv_j = 1e-4; // 1/(kg·m²)
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(6, 6, &[
        -wv,  -wv * kp, -wv * kv, 0.0,  wv * ki, 0.0,
        kq,   -kl,      0.0,      -ka,  0.0,     0.0,
        0.0,  0.0,      0.0,      1.0,  0.0,     0.0,
        0.0,  c,        -ks,      -bd,  0.0,     0.0,
        0.0,  0.0,      -1.0,     0.0,  0.0,     0.0,
        0.0,  1e-5,     0.0,      0.0,  0.0,     -0.5,
    ]);
    #[rustfmt::skip]
    let b = DMatrix::from_row_slice(6, 2, &[
        wv * kv, 0.0,
        0.0,     0.0,
        0.0,     0.0,
        0.0,     inv_j,
        1.0,     0.0,
        0.0,     0.0,
    ]);
    #[rustfmt::skip]
    let cm = DMatrix::from_row_slice(3, 6, &[
        0.0, 0.0,  1.0, 0.0, 0.0, 0.0,
        0.0, 0.0,  0.0, 1.0, 0.0, 0.0,
        0.0, 1e-6, 0.0, 0.0, 0.0, 0.0,
    ]);
    (a, b, cm, DMatrix::zeros(3, 2))
}
