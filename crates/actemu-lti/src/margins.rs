//! The transmission zeros of one input/output pair and the stability
//! margins of a loop read off a frequency sweep: what a pole-zero map and
//! an annotated Bode plot show beside the poles and the bandwidth.

use nalgebra::{Complex, DMatrix, SymmetricEigen};

use crate::analysis::{EigenError, FreqPoint, balanced, eigenvalues_of, unwrap_deg};
use crate::ss::StateSpace;

/// Why the zeros of a pair could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ZerosError {
    /// The input index is out of range.
    #[error("zeros: input {index} out of range (system has {count} inputs)")]
    InputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of inputs.
        count: usize,
    },
    /// The output index is out of range.
    #[error("zeros: output {index} out of range (system has {count} outputs)")]
    OutputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of outputs.
        count: usize,
    },
    /// The eigenvalue solve failed.
    #[error("zeros: {0}")]
    Eigen(#[from] EigenError),
}

/// A Markov parameter `c Aᵏ⁻¹ b` below this fraction of `‖c‖·‖Aᵏ⁻¹b‖` is
/// taken as zero (the models' zero Markov parameters are structural, so
/// exactly 0 or roundoff of the balanced matrices).
const MARKOV_ZERO: f64 = 1e-12;

impl StateSpace {
    /// The finite transmission zeros of the pair `input → output` (rad/s),
    /// sorted as eigenvalues are (by |z|, then imaginary part); empty if the
    /// pair's transfer function is identically zero.
    ///
    /// On the balanced system, with `d = D[output, input]`: if `d ≠ 0` the
    /// zeros are the eigenvalues of `A − b c / d`. Otherwise, with the
    /// relative degree `r` (the first `k` with `c Aᵏ⁻¹ b ≠ 0`), they are
    /// the eigenvalues of the zero dynamics: `A − b (c Aʳ⁻¹ b)⁻¹ c Aʳ`
    /// restricted to its invariant subspace `ker [c; cA; …; cAʳ⁻¹]` (an
    /// orthonormal basis of it), `n − r` of them. Zeros cancelled by an
    /// uncontrollable or unobservable pole are among them, as in MATLAB's
    /// `tzero` of a non-minimal realization.
    ///
    /// # Errors
    /// An index out of range, or an eigenvalue solve that fails.
    pub fn zeros(&self, input: usize, output: usize) -> Result<Vec<Complex<f64>>, ZerosError> {
        if input >= self.n_inputs() {
            return Err(ZerosError::InputIndex {
                index: input,
                count: self.n_inputs(),
            });
        }
        if output >= self.n_outputs() {
            return Err(ZerosError::OutputIndex {
                index: output,
                count: self.n_outputs(),
            });
        }
        let n = self.n_states();
        let (a, bm, cm) = balanced(self.a(), self.b(), self.c());
        let b = bm.column(input).into_owned();
        let c = cm.row(output).into_owned();
        let d = self.d()[(output, input)];
        if d != 0.0 {
            return Ok(eigenvalues_of(&(&a - &b * &c / d))?);
        }
        // The relative degree: rows c Aᵏ (k < r) span what the output sees
        // of the first r − 1 derivatives.
        let mut rows: Vec<nalgebra::RowDVector<f64>> = Vec::new();
        let mut ca = c.clone();
        for _ in 0..n {
            let markov = (&ca * &b)[(0, 0)];
            let scale = ca.norm() * b.norm();
            rows.push(ca.clone());
            if markov.abs() > MARKOV_ZERO * scale.max(f64::MIN_POSITIVE) {
                let r = rows.len();
                let k = (&ca * &a) / markov;
                let acl = &a - &b * &k;
                if r == n {
                    return Ok(Vec::new());
                }
                let basis = kernel_basis(&rows, n, n - r);
                let reduced = basis.transpose() * acl * &basis;
                return Ok(eigenvalues_of(&reduced)?);
            }
            ca = &ca * &a;
        }
        // Every Markov parameter is zero: G(s) ≡ 0 has no finite zeros to
        // show.
        Ok(Vec::new())
    }
}

/// An orthonormal basis (n × dim, as columns) of the common kernel of
/// `rows`: the eigenvectors of `Σ r̂ᵀr̂` (unit rows, so the rows' very
/// different scales do not hide one) with the `dim` smallest eigenvalues.
fn kernel_basis(rows: &[nalgebra::RowDVector<f64>], n: usize, dim: usize) -> DMatrix<f64> {
    let mut gram = DMatrix::<f64>::zeros(n, n);
    for r in rows {
        let u = r / r.norm();
        gram += u.transpose() * &u;
    }
    let eig = SymmetricEigen::new(gram);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    DMatrix::from_fn(n, dim, |i, j| eig.eigenvectors[(i, order[j])])
}

/// The stability margins of a loop `L(jω)`, read off an ascending sweep by
/// linear interpolation (in log ω) between its points, so they are as fine
/// as the sweep. `None` where the sweep has no such crossing.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Margins {
    /// Gain margin, dB: `−20·log10|L|` where ∠L first crosses −180°
    /// (mod 360°).
    pub gain_margin_db: Option<f64>,
    /// The frequency of that phase crossover, rad/s.
    pub phase_crossover_rad_s: Option<f64>,
    /// Phase margin, degrees in (−180, 180]: `180° + ∠L` where |L| first
    /// falls through 1 (0 dB).
    pub phase_margin_deg: Option<f64>,
    /// The frequency of that gain crossover, rad/s.
    pub gain_crossover_rad_s: Option<f64>,
}

impl Margins {
    /// The margins of the loop whose response `loop_response` is (an
    /// ascending sweep, as [`StateSpace::frequency_response`] gives).
    pub fn of_loop(loop_response: &[FreqPoint]) -> Margins {
        let mut m = Margins::default();
        for w in loop_response.windows(2) {
            let (p, q) = (&w[0], &w[1]);
            let at = |f: f64| p.w_rad_s * (q.w_rad_s / p.w_rad_s).powf(f);
            if m.gain_crossover_rad_s.is_none() && p.mag_db >= 0.0 && q.mag_db < 0.0 {
                let f = p.mag_db / (p.mag_db - q.mag_db);
                let phase = p.phase_deg + f * (q.phase_deg - p.phase_deg);
                m.gain_crossover_rad_s = Some(at(f));
                m.phase_margin_deg = Some(wrap_deg(180.0 + phase));
            }
            // −180° + 360°·n lies between the two phases.
            let (qp, qq) = ((p.phase_deg + 180.0) / 360.0, (q.phase_deg + 180.0) / 360.0);
            if m.phase_crossover_rad_s.is_none() && qp.floor() != qq.floor() {
                let level = qp.max(qq).floor();
                let f = (level - qp) / (qq - qp);
                m.phase_crossover_rad_s = Some(at(f));
                m.gain_margin_db = Some(-(p.mag_db + f * (q.mag_db - p.mag_db)));
            }
        }
        m
    }

    /// The margins of the unity negative-feedback loop `L = T / (1 − T)`
    /// whose closed loop `T(jω)` is `closed_loop` (an ascending sweep): the
    /// equivalent open loop of a servo known by its command response δ/δc.
    pub fn of_unity_feedback(closed_loop: &[FreqPoint]) -> Margins {
        Margins::of_loop(&unity_feedback_loop(closed_loop))
    }
}

/// `L(jω) = T/(1 − T)` at every point of a closed-loop sweep, the phase
/// unwrapped along the sweep as [`FreqPoint::phase_deg`] says.
pub fn unity_feedback_loop(closed_loop: &[FreqPoint]) -> Vec<FreqPoint> {
    let one = Complex::new(1.0, 0.0);
    let mut prev = None;
    closed_loop
        .iter()
        .map(|p| {
            let l = p.response / (one - p.response);
            let phase = unwrap_deg(l.arg().to_degrees(), prev);
            prev = Some(phase);
            FreqPoint {
                w_rad_s: p.w_rad_s,
                response: l,
                mag_db: 20.0 * l.norm().log10(),
                phase_deg: phase,
            }
        })
        .collect()
}

/// An angle in degrees brought into (−180, 180].
fn wrap_deg(deg: f64) -> f64 {
    let w = deg - 360.0 * (deg / 360.0).round();
    if w <= -180.0 { w + 360.0 } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ss(a: &[f64], b: &[f64], c: &[f64], d: f64) -> StateSpace {
        let n = b.len();
        StateSpace::new(
            DMatrix::from_row_slice(n, n, a),
            DMatrix::from_column_slice(n, 1, b),
            DMatrix::from_row_slice(1, n, c),
            DMatrix::from_element(1, 1, d),
        )
        .unwrap()
    }

    fn close(z: &[Complex<f64>], want: &[(f64, f64)]) {
        assert_eq!(z.len(), want.len(), "{z:?}");
        for (z, w) in z.iter().zip(want) {
            assert!(
                (z.re - w.0).abs() < 1e-9 * (1.0 + w.0.abs())
                    && (z.im - w.1).abs() < 1e-9 * (1.0 + w.1.abs()),
                "{z} vs {w:?}"
            );
        }
    }

    #[test]
    fn zero_of_a_lead_over_two_lags_is_its_numerator_root() {
        // (s + 2) / ((s + 1)(s + 3)), controllable canonical form.
        let g = ss(&[0.0, 1.0, -3.0, -4.0], &[0.0, 1.0], &[2.0, 1.0], 0.0);
        close(&g.zeros(0, 0).unwrap(), &[(-2.0, 0.0)]);
    }

    #[test]
    fn zeros_of_a_notch_with_feed_through_are_on_the_imaginary_axis() {
        // (s² + 65²) / (s² + 2·0.5·65 s + 65²) = 1 + (−65 s)/(…).
        let w = 65.0;
        let g = ss(&[0.0, 1.0, -w * w, -w], &[0.0, 1.0], &[0.0, -w], 1.0);
        close(&g.zeros(0, 0).unwrap(), &[(0.0, -w), (0.0, w)]);
    }

    #[test]
    fn relative_degree_two_leaves_n_minus_two_zeros() {
        // (s + 5) / ((s + 1)(s + 2)(s + 3)): s³ + 6s² + 11s + 6.
        let g = ss(
            &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -6.0, -11.0, -6.0],
            &[0.0, 0.0, 1.0],
            &[5.0, 1.0, 0.0],
            0.0,
        );
        close(&g.zeros(0, 0).unwrap(), &[(-5.0, 0.0)]);
        // 1 / (…): no finite zero.
        let g = ss(
            &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -6.0, -11.0, -6.0],
            &[0.0, 0.0, 1.0],
            &[1.0, 0.0, 0.0],
            0.0,
        );
        assert!(g.zeros(0, 0).unwrap().is_empty());
    }

    #[test]
    fn margins_of_k_over_s_cubed_plus_lags_match_the_closed_form() {
        // L = K / (s + 1)³ with K = 4: phase −180° at ω = √3, |L| = K/8
        // there, so GM = 20·log10(2); |L| = 1 at ω = √(K^(2/3) − 1).
        let k = 4.0f64;
        let grid: Vec<f64> = (0..=4000)
            .map(|i| 1e-2 * 10f64.powf(i as f64 / 1000.0))
            .collect();
        let pts: Vec<FreqPoint> = {
            let mut prev = None;
            grid.iter()
                .map(|&w| {
                    let s = Complex::new(0.0, w);
                    let l = Complex::new(k, 0.0) / ((s + 1.0) * (s + 1.0) * (s + 1.0));
                    let ph = unwrap_deg(l.arg().to_degrees(), prev);
                    prev = Some(ph);
                    FreqPoint {
                        w_rad_s: w,
                        response: l,
                        mag_db: 20.0 * l.norm().log10(),
                        phase_deg: ph,
                    }
                })
                .collect()
        };
        let m = Margins::of_loop(&pts);
        assert!((m.phase_crossover_rad_s.unwrap() - 3f64.sqrt()).abs() < 1e-4);
        assert!((m.gain_margin_db.unwrap() - 20.0 * 2f64.log10()).abs() < 1e-3);
        let wc = (k.powf(2.0 / 3.0) - 1.0).sqrt();
        assert!((m.gain_crossover_rad_s.unwrap() - wc).abs() < 1e-4);
        let pm = 180.0 - 3.0 * wc.atan().to_degrees();
        assert!((m.phase_margin_deg.unwrap() - pm).abs() < 1e-2);
        // The same loop seen through its closed loop T = L/(1 + L).
        let t: Vec<FreqPoint> = pts
            .iter()
            .map(|p| {
                let r = p.response / (p.response + 1.0);
                FreqPoint {
                    response: r,
                    mag_db: 20.0 * r.norm().log10(),
                    phase_deg: r.arg().to_degrees(),
                    ..*p
                }
            })
            .collect();
        let m2 = Margins::of_unity_feedback(&t);
        assert!((m2.gain_margin_db.unwrap() - m.gain_margin_db.unwrap()).abs() < 1e-6);
        assert!((m2.phase_margin_deg.unwrap() - pm).abs() < 1e-2);
    }

    #[test]
    fn wrap_brings_angles_into_the_half_open_turn() {
        assert_eq!(wrap_deg(180.0), 180.0);
        assert_eq!(wrap_deg(-180.0), 180.0);
        assert_eq!(wrap_deg(370.0), 10.0);
        assert_eq!(wrap_deg(-190.0), 170.0);
    }
}
