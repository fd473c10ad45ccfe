//! Offline analysis of a [`StateSpace`] (and the DC gain of a [`Discrete`]):
//! modes, stability, DC gains, frequency response, bandwidth and step
//! metrics. Everything here allocates; none of it is for the real-time loop.
//!
//! Every computation that involves `A` first applies the exact
//! powers-of-two balancing `A_b = T⁻¹ A T` (with `B_b = T⁻¹ B`,
//! `C_b = C T`), which leaves eigenvalues and transfer functions unchanged
//! but keeps the arithmetic well scaled for models whose entries span many
//! decades.

use std::f64::consts::PI;

use nalgebra::{Complex, DMatrix, DVector, linalg::Schur};

use crate::balance::balance_in_place;
use crate::ss::{Discrete, StateSpace};
use crate::zoh::{ZohError, zoh};

/// One eigenvalue λ of `A` with the quantities a control engineer reads
/// off it (the conventions of MATLAB's `damp`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mode {
    /// The eigenvalue λ, in rad/s.
    pub eigenvalue: Complex<f64>,
    /// Natural frequency ωn = |λ|, in rad/s.
    pub wn_rad_s: f64,
    /// Damping ratio ζ = −Re λ / |λ|: 1 for a stable real pole, in (0, 1)
    /// for a damped oscillatory pair, negative for an unstable mode. For
    /// λ = 0 it is −1 (MATLAB's `damp`: ζ = −cos ∠λ with ∠0 = 0).
    pub zeta: f64,
    /// Natural frequency in hertz, ωn / 2π (not the damped frequency;
    /// that is `eigenvalue.im.abs() / 2π`).
    pub hz: f64,
}

impl Mode {
    /// The mode of the eigenvalue `eigenvalue` (rad/s).
    pub fn from_eigenvalue(eigenvalue: Complex<f64>) -> Mode {
        let wn_rad_s = eigenvalue.norm();
        let zeta = if wn_rad_s > 0.0 {
            -eigenvalue.re / wn_rad_s
        } else {
            -1.0
        };
        Mode {
            eigenvalue,
            wn_rad_s,
            zeta,
            hz: wn_rad_s / (2.0 * PI),
        }
    }

    /// Whether the mode decays: Re λ < 0.
    pub fn is_stable(&self) -> bool {
        self.eigenvalue.re < 0.0
    }
}

/// Why the eigenvalues could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EigenError {
    /// The real Schur (QR) iteration did not converge within its bound of
    /// iterations.
    #[error("eigenvalues: QR iteration did not converge for a {n}x{n} matrix")]
    NoConvergence {
        /// Size of the matrix.
        n: usize,
    },
}

/// Why a DC gain could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DcGainError {
    /// `A` (continuous) or `I − Φ` (discrete) is singular to working
    /// precision: the system has a pole at s = 0 (z = 1), e.g. an
    /// integrator, and its DC gain is infinite or undefined.
    #[error(
        "dc gain: matrix is singular (pivot ratio {pivot_ratio:e}), the system has a pole at dc"
    )]
    Singular {
        /// Smallest over largest |pivot| of the LU factorization (0 if a
        /// pivot vanished exactly).
        pivot_ratio: f64,
    },
}

/// Why a frequency response could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FreqResponseError {
    /// The input index is out of range.
    #[error("frequency response: input {index} out of range (system has {count} inputs)")]
    InputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of inputs.
        count: usize,
    },
    /// The output index is out of range.
    #[error("frequency response: output {index} out of range (system has {count} outputs)")]
    OutputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of outputs.
        count: usize,
    },
    /// A frequency is NaN or infinite.
    #[error("frequency response: frequency must be finite (got {w_rad_s} rad/s)")]
    NonFiniteFrequency {
        /// The frequency given, rad/s.
        w_rad_s: f64,
    },
    /// `jωI − A` is singular: jω is an eigenvalue of `A`.
    #[error("frequency response: j*{w_rad_s} rad/s is a pole of the system")]
    Singular {
        /// The frequency, rad/s.
        w_rad_s: f64,
    },
}

/// Why a bandwidth could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BandwidthError {
    /// The search range is not `0 < w_min_rad_s < w_max_rad_s < ∞`.
    #[error(
        "bandwidth: range must satisfy 0 < w_min < w_max < inf (got {w_min_rad_s}..{w_max_rad_s} rad/s)"
    )]
    InvalidRange {
        /// Lower end given, rad/s.
        w_min_rad_s: f64,
        /// Upper end given, rad/s.
        w_max_rad_s: f64,
    },
    /// The DC gain is infinite (a pole at s = 0), so no −3 dB point exists.
    #[error("bandwidth: {0}")]
    DcGain(#[from] DcGainError),
    /// The DC gain of the pair is zero, so "3 dB below it" means nothing.
    #[error("bandwidth: dc gain from input {input} to output {output} is zero")]
    ZeroDcGain {
        /// Input index.
        input: usize,
        /// Output index.
        output: usize,
    },
    /// An index was out of range or the sweep met a pole on the jω axis.
    #[error("bandwidth: {0}")]
    Response(#[from] FreqResponseError),
}

/// Why step metrics could not be computed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StepInfoError {
    /// The input index is out of range.
    #[error("step info: input {index} out of range (system has {count} inputs)")]
    InputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of inputs.
        count: usize,
    },
    /// The output index is out of range.
    #[error("step info: output {index} out of range (system has {count} outputs)")]
    OutputIndex {
        /// Index asked for (0-based).
        index: usize,
        /// Number of outputs.
        count: usize,
    },
    /// The eigenvalues could not be computed.
    #[error("step info: {0}")]
    Eigen(#[from] EigenError),
    /// The system has a mode with Re λ ≥ 0; a step never settles.
    #[error("step info: system is not stable (eigenvalue {re} + {im}j)")]
    Unstable {
        /// Real part of the first unstable eigenvalue, rad/s.
        re: f64,
        /// Imaginary part, rad/s.
        im: f64,
    },
    /// The DC gain could not be computed.
    #[error("step info: {0}")]
    DcGain(#[from] DcGainError),
    /// The final value equals the initial value `D[output, input]`, so
    /// rise time and overshoot are undefined.
    #[error("step info: output {output} does not move for a step on input {input}")]
    ZeroStepChange {
        /// Input index.
        input: usize,
        /// Output index.
        output: usize,
    },
    /// `dt_s` or `horizon_s` is not finite and > 0, or they ask for more
    /// than [`StepOptions::MAX_SAMPLES`] samples.
    #[error(
        "step info: invalid dt_s {dt_s} / horizon_s {horizon_s} (need finite, > 0, at most {} samples)",
        StepOptions::MAX_SAMPLES
    )]
    InvalidOptions {
        /// Sample time used, s.
        dt_s: f64,
        /// Horizon used, s.
        horizon_s: f64,
    },
    /// The discretization failed.
    #[error("step info: {0}")]
    Zoh(#[from] ZohError),
    /// The simulated response overflowed (an extreme, ill-conditioned
    /// system): no metric is returned rather than a NaN one.
    #[error("step info: the simulated response is not finite (ill-conditioned system)")]
    NonFiniteResponse,
    /// The response is still outside the 2 % band at the end of the
    /// horizon.
    #[error("step info: response not settled within the {horizon_s} s horizon")]
    NotSettled {
        /// Horizon used, s.
        horizon_s: f64,
    },
}

/// One point of a frequency response G(jω) from one input to one output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreqPoint {
    /// Frequency ω, rad/s.
    pub w_rad_s: f64,
    /// The complex response G(jω).
    pub response: Complex<f64>,
    /// Magnitude 20·log10|G(jω)| in dB (−∞ where G = 0).
    pub mag_db: f64,
    /// Phase ∠G(jω) in degrees. The first point of a sweep is in
    /// (−180, 180]; each next point is shifted by a multiple of 360 to lie
    /// within 180° of its predecessor (unwrapped over the sweep, so the
    /// sweep should be dense enough that the true phase moves < 180°
    /// between points).
    pub phase_deg: f64,
}

/// How [`StateSpace::step_info`] samples the step response. `None` means
/// chosen from the eigenvalues of `A` (see [`StateSpace::step_info`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOptions {
    /// Sample time of the exact ZOH simulation, s.
    pub dt_s: Option<f64>,
    /// Length of the simulation, s.
    pub horizon_s: Option<f64>,
}

impl StepOptions {
    /// Largest number of samples a step simulation may take (the automatic
    /// choice coarsens `dt_s` to stay within it).
    pub const MAX_SAMPLES: usize = 200_000;
}

/// Step-response metrics of one input/output pair, for a unit step on the
/// input at t = 0 from rest. Times are in seconds. Levels are measured from
/// the initial value `y(0) = D[output, input]` to the final value (the DC
/// gain), as MATLAB's `stepinfo` does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepInfo {
    /// Time from 10 % to 90 % of the way to the final value.
    pub rise_time_s: f64,
    /// Peak overshoot beyond the final value, in percent of the step
    /// change (0 if the response never passes the final value).
    pub overshoot_pct: f64,
    /// Time of the largest excursion (parabolic fit through the three
    /// samples around the sampled peak).
    pub peak_time_s: f64,
    /// Output value at the peak (same fit).
    pub peak: f64,
    /// Time after which the response stays within 2 % of the step change
    /// around the final value.
    pub settling_time_s: f64,
    /// Final value: the DC gain `−C A⁻¹ B + D` for this pair.
    pub final_value: f64,
    /// Sample time used.
    pub dt_s: f64,
    /// Horizon used.
    pub horizon_s: f64,
}

/// A sampled unit-step response from rest ([`StateSpace::step_response`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StepResponse {
    /// Sample time, s: sample `k` is at t = k·dt_s.
    pub dt_s: f64,
    /// The output at each sample, from `y(0) = D[output, input]`.
    pub y: Vec<f64>,
    /// The final value (the DC gain of the pair).
    pub final_value: f64,
}

/// The normalized samples `z = (y − y0)/(yf − y0)` of a step simulation.
struct StepSamples {
    z: Vec<f64>,
    dt_s: f64,
    horizon_s: f64,
    final_value: f64,
    y0: f64,
    change: f64,
}

/// Balances `a` and carries the similarity to `b` (rows) and `c` (columns).
pub(crate) fn balanced(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let mut ab = a.clone();
    let t = balance_in_place(&mut ab);
    let bb = DMatrix::from_fn(b.nrows(), b.ncols(), |i, j| b[(i, j)] / t[i]);
    let cb = DMatrix::from_fn(c.nrows(), c.ncols(), |i, j| c[(i, j)] * t[j]);
    (ab, bb, cb)
}

/// Eigenvalues of a real square matrix, via balancing and the real Schur
/// form, sorted by |λ| then by imaginary part.
pub(crate) fn eigenvalues_of(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>, EigenError> {
    let n = a.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    let mut ab = a.clone();
    balance_in_place(&mut ab);
    // LAPACK's dhseqr allows 30 iterations per eigenvalue; be generous.
    let schur =
        Schur::try_new(ab, f64::EPSILON, 100 * n.max(10)).ok_or(EigenError::NoConvergence { n })?;
    let mut eig: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    if eig.iter().any(|l| !l.re.is_finite() || !l.im.is_finite()) {
        return Err(EigenError::NoConvergence { n });
    }
    eig.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
    Ok(eig)
}

/// `C M⁻¹ B + D` by LU of the balanced `M`; singular if a pivot vanishes or
/// the smallest/largest pivot ratio is below n·ε.
fn gain_through(
    m: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
) -> Result<DMatrix<f64>, DcGainError> {
    let n = m.nrows();
    if n == 0 {
        return Ok(d.clone());
    }
    let (mb, bb, cb) = balanced(m, b, c);
    let lu = mb.lu();
    let u = lu.u();
    let pivots: Vec<f64> = (0..n).map(|i| u[(i, i)].abs()).collect();
    let pmax = pivots.iter().copied().fold(0.0, f64::max);
    let pmin = pivots.iter().copied().fold(f64::INFINITY, f64::min);
    let pivot_ratio = if pmax > 0.0 { pmin / pmax } else { 0.0 };
    if pivot_ratio.is_nan() || pivot_ratio <= n as f64 * f64::EPSILON {
        return Err(DcGainError::Singular { pivot_ratio });
    }
    let x = lu.solve(&bb).ok_or(DcGainError::Singular { pivot_ratio })?;
    let g = cb * x + d;
    if g.iter().all(|v| v.is_finite()) {
        Ok(g)
    } else {
        Err(DcGainError::Singular { pivot_ratio })
    }
}

/// Phase in degrees, shifted by multiples of 360 to within 180 of `prev`.
pub(crate) fn unwrap_deg(raw_deg: f64, prev: Option<f64>) -> f64 {
    match prev {
        None => raw_deg,
        Some(p) => raw_deg + 360.0 * ((p - raw_deg) / 360.0).round(),
    }
}

impl StateSpace {
    /// The eigenvalues of `A` (rad/s), sorted by |λ| then imaginary part;
    /// a complex pair appears as both conjugates.
    ///
    /// # Errors
    /// [`EigenError::NoConvergence`] if the QR iteration fails.
    pub fn eigenvalues(&self) -> Result<Vec<Complex<f64>>, EigenError> {
        eigenvalues_of(self.a())
    }

    /// One [`Mode`] per eigenvalue of `A` (n of them): a complex pair is
    /// reported as **both** conjugates, so the list lines up with the
    /// eigenvalues; keep `eigenvalue.im >= 0.0` to list each pair once.
    /// Sorted by ωn, then imaginary part.
    ///
    /// # Errors
    /// [`EigenError::NoConvergence`] if the QR iteration fails.
    pub fn modes(&self) -> Result<Vec<Mode>, EigenError> {
        Ok(self
            .eigenvalues()?
            .into_iter()
            .map(Mode::from_eigenvalue)
            .collect())
    }

    /// Whether every eigenvalue of `A` has Re λ < 0 (true for n = 0). A
    /// mode on the imaginary axis (an integrator) counts as not stable.
    ///
    /// # Errors
    /// [`EigenError::NoConvergence`] if the QR iteration fails.
    pub fn is_stable(&self) -> Result<bool, EigenError> {
        Ok(self.unstable_modes()?.is_empty())
    }

    /// The modes with Re λ ≥ 0, both conjugates of a pair.
    ///
    /// # Errors
    /// [`EigenError::NoConvergence`] if the QR iteration fails.
    pub fn unstable_modes(&self) -> Result<Vec<Mode>, EigenError> {
        Ok(self
            .modes()?
            .into_iter()
            .filter(|m| !m.is_stable())
            .collect())
    }

    /// The DC gain matrix `−C A⁻¹ B + D` (p×m), from an LU solve of the
    /// balanced `A` (no inverse is formed).
    ///
    /// # Errors
    /// [`DcGainError::Singular`] if `A` is singular to working precision.
    pub fn dc_gain(&self) -> Result<DMatrix<f64>, DcGainError> {
        gain_through(&(-self.a()), self.b(), self.c(), self.d())
    }

    /// The complex response `G(jω) = C (jωI − A)⁻¹ B_j + D_ij` from input
    /// `input` to output `output` at one frequency (rad/s), by a complex LU
    /// solve of `(jωI − A_b) x = B_b,j` on the balanced system.
    ///
    /// # Errors
    /// Out-of-range indices, a non-finite `w_rad_s`, or jω on a pole.
    pub fn freq_response_at(
        &self,
        input: usize,
        output: usize,
        w_rad_s: f64,
    ) -> Result<Complex<f64>, FreqResponseError> {
        let pts = self.frequency_response(input, output, &[w_rad_s])?;
        Ok(pts[0].response)
    }

    /// The frequency response from `input` to `output` at each frequency of
    /// `w_rad_s` (rad/s, any order; a log-spaced ascending sweep is usual),
    /// with magnitude in dB and phase in degrees unwrapped along the sweep
    /// (see [`FreqPoint::phase_deg`]). Balancing is done once per call.
    ///
    /// # Errors
    /// Out-of-range indices, a non-finite frequency, or a frequency at which
    /// jω is a pole ([`FreqResponseError::Singular`]).
    pub fn frequency_response(
        &self,
        input: usize,
        output: usize,
        w_rad_s: &[f64],
    ) -> Result<Vec<FreqPoint>, FreqResponseError> {
        if input >= self.n_inputs() {
            return Err(FreqResponseError::InputIndex {
                index: input,
                count: self.n_inputs(),
            });
        }
        if output >= self.n_outputs() {
            return Err(FreqResponseError::OutputIndex {
                index: output,
                count: self.n_outputs(),
            });
        }
        let n = self.n_states();
        let (ab, bb, cb) = balanced(self.a(), self.b(), self.c());
        let d = self.d()[(output, input)];
        let rhs: DVector<Complex<f64>> =
            DVector::from_fn(n, |i, _| Complex::new(bb[(i, input)], 0.0));
        let c_row: Vec<f64> = (0..n).map(|k| cb[(output, k)]).collect();
        let mut out = Vec::with_capacity(w_rad_s.len());
        let mut prev_phase = None;
        for &w in w_rad_s {
            if !w.is_finite() {
                return Err(FreqResponseError::NonFiniteFrequency { w_rad_s: w });
            }
            let m = DMatrix::from_fn(n, n, |i, j| {
                let diag = if i == j { w } else { 0.0 };
                Complex::new(-ab[(i, j)], diag)
            });
            let x = if n == 0 {
                DVector::zeros(0)
            } else {
                m.lu()
                    .solve(&rhs)
                    .ok_or(FreqResponseError::Singular { w_rad_s: w })?
            };
            let mut g = Complex::new(d, 0.0);
            for k in 0..n {
                g += x[k] * c_row[k];
            }
            if !g.re.is_finite() || !g.im.is_finite() {
                return Err(FreqResponseError::Singular { w_rad_s: w });
            }
            let phase = unwrap_deg(g.arg().to_degrees(), prev_phase);
            prev_phase = Some(phase);
            out.push(FreqPoint {
                w_rad_s: w,
                response: g,
                mag_db: 20.0 * g.norm().log10(),
                phase_deg: phase,
            });
        }
        Ok(out)
    }

    /// The bandwidth of the pair `input → output`: the first frequency in
    /// `[w_min_rad_s, w_max_rad_s]` at which |G(jω)| falls below
    /// |G(0)|/√2, the half-power (−10·log10 2 ≈ −3.0103 dB) point, so a
    /// first-order lag 1/(τs+1) gives exactly 1/τ. (MATLAB's `bandwidth`
    /// uses −3.000 dB, 0.24 % lower for a lag.) Found by a sweep of 100
    /// log-spaced points per decade, then bisection in log ω to 1e-13
    /// relative. Returns `Ok(None)` if |G| stays above the threshold over
    /// the whole range. If it is already below at `w_min_rad_s`, the
    /// crossing is searched in `(0, w_min_rad_s]`.
    ///
    /// # Errors
    /// An invalid range, a pole at dc ([`BandwidthError::DcGain`]), a zero
    /// DC gain, an index out of range or a pole on the jω axis.
    pub fn bandwidth_rad_s(
        &self,
        input: usize,
        output: usize,
        w_min_rad_s: f64,
        w_max_rad_s: f64,
    ) -> Result<Option<f64>, BandwidthError> {
        if !(w_min_rad_s > 0.0 && w_min_rad_s < w_max_rad_s && w_max_rad_s.is_finite()) {
            return Err(BandwidthError::InvalidRange {
                w_min_rad_s,
                w_max_rad_s,
            });
        }
        // Index errors first, so they are not masked by a dc-gain error.
        self.frequency_response(input, output, &[])?;
        let g0 = self.dc_gain()?[(output, input)].abs();
        if g0 == 0.0 {
            return Err(BandwidthError::ZeroDcGain { input, output });
        }
        let threshold = g0 / 2.0_f64.sqrt();
        let mag = |w: f64| -> Result<f64, FreqResponseError> {
            Ok(self.freq_response_at(input, output, w)?.norm())
        };
        let decades = (w_max_rad_s / w_min_rad_s).log10();
        let n_pts = ((decades * 100.0).ceil() as usize).max(2);
        let grid: Vec<f64> = (0..=n_pts)
            .map(|k| w_min_rad_s * 10f64.powf(decades * k as f64 / n_pts as f64))
            .collect();
        // One balanced sweep for the grid, point-wise calls for bisection.
        let sweep = self.frequency_response(input, output, &grid)?;
        let mut lo = 0.0;
        for p in &sweep {
            if p.response.norm() < threshold {
                let mut hi = p.w_rad_s;
                for _ in 0..200 {
                    if hi - lo <= 1e-13 * hi {
                        break;
                    }
                    let mid = if lo > 0.0 { (lo * hi).sqrt() } else { 0.5 * hi };
                    if mag(mid)? < threshold {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Ok(Some(0.5 * (lo + hi)));
            }
            lo = p.w_rad_s;
        }
        Ok(None)
    }

    /// Step metrics of the pair `input → output` from the exact ZOH
    /// simulation of a unit step from rest (so every sample is exact; only
    /// the time resolution depends on `dt_s`). Crossing times are linearly
    /// interpolated between samples.
    ///
    /// If `opts` leaves them `None`: `horizon_s = 10 / min|Re λ|` (the
    /// slowest mode decays by e⁻¹⁰), and `dt_s = min(horizon_s / 2000,
    /// 0.05 / max|λ|)`, coarsened to `horizon_s / MAX_SAMPLES` if finer
    /// (stiff models: the fastest mode is then not resolved in time, though
    /// the samples stay exact). With no states: 1 s and 1 ms.
    ///
    /// # Errors
    /// Index out of range, an unstable system, a singular `A`, a step that
    /// does not move the output, invalid options, a ZOH failure, or a
    /// response not settled within the horizon.
    pub fn step_info(
        &self,
        input: usize,
        output: usize,
        opts: StepOptions,
    ) -> Result<StepInfo, StepInfoError> {
        let StepSamples {
            z,
            dt_s,
            horizon_s,
            final_value,
            y0,
            change,
        } = self.step_samples(input, output, opts)?;
        // f64::max and the crossings skip NaN: check the samples themselves.
        if !z.iter().all(|v| v.is_finite()) {
            return Err(StepInfoError::NonFiniteResponse);
        }
        let t_at = |k: usize| k as f64 * dt_s;
        let crossing = |level: f64| -> Option<f64> {
            if z[0] >= level {
                return Some(0.0);
            }
            z.windows(2).position(|w| w[1] >= level).map(|k| {
                let f = (level - z[k]) / (z[k + 1] - z[k]);
                t_at(k) + f * dt_s
            })
        };
        // Never reaching 10 % or 90 % within the horizon also means the
        // response has not settled.
        let not_settled = StepInfoError::NotSettled { horizon_s };
        let t10 = crossing(0.1).ok_or(not_settled)?;
        let t90 = crossing(0.9).ok_or(not_settled)?;
        let band = 0.02;
        let last_out = z.iter().rposition(|v| (v - 1.0).abs() > band);
        let settling_time_s = match last_out {
            None => 0.0,
            Some(k) if k + 1 >= z.len() => return Err(not_settled),
            Some(k) => {
                // Interpolate where |z − 1| re-enters the band between k, k+1.
                let edge = if z[k] > 1.0 { 1.0 + band } else { 1.0 - band };
                let f = (edge - z[k]) / (z[k + 1] - z[k]);
                t_at(k) + f.clamp(0.0, 1.0) * dt_s
            }
        };
        let (kpk, _) =
            z.iter().enumerate().fold(
                (0, f64::NEG_INFINITY),
                |acc, (k, &v)| if v > acc.1 { (k, v) } else { acc },
            );
        let (mut peak_time_s, mut zpk) = (t_at(kpk), z[kpk]);
        if kpk > 0 && kpk + 1 < z.len() {
            // Vertex of the parabola through the three samples around the
            // sampled maximum.
            let (a, b, c) = (z[kpk - 1], z[kpk], z[kpk + 1]);
            let denom = a - 2.0 * b + c;
            if denom < 0.0 {
                let off = 0.5 * (a - c) / denom;
                peak_time_s += off * dt_s;
                zpk = b - 0.25 * (a - c) * off;
            }
        }
        let info = StepInfo {
            rise_time_s: t90 - t10,
            overshoot_pct: ((zpk - 1.0) * 100.0).max(0.0),
            peak_time_s,
            peak: y0 + zpk * change,
            settling_time_s,
            final_value,
            dt_s,
            horizon_s,
        };
        let fields = [
            info.rise_time_s,
            info.overshoot_pct,
            info.peak_time_s,
            info.peak,
            info.settling_time_s,
            info.final_value,
        ];
        if fields.iter().all(|v| v.is_finite()) {
            Ok(info)
        } else {
            Err(StepInfoError::NonFiniteResponse)
        }
    }
    /// The step response of the pair `input → output` itself, sampled at
    /// `dt_s` from t = 0 to the horizon, both chosen as
    /// [`StateSpace::step_info`] chooses them (its metrics come from these
    /// very samples): what a step plot draws.
    ///
    /// # Errors
    /// As [`StateSpace::step_info`], less the settling checks.
    pub fn step_response(
        &self,
        input: usize,
        output: usize,
        opts: StepOptions,
    ) -> Result<StepResponse, StepInfoError> {
        let s = self.step_samples(input, output, opts)?;
        if !s.z.iter().all(|v| v.is_finite()) {
            return Err(StepInfoError::NonFiniteResponse);
        }
        Ok(StepResponse {
            dt_s: s.dt_s,
            y: s.z.iter().map(|z| s.y0 + z * s.change).collect(),
            final_value: s.final_value,
        })
    }

    /// The exact ZOH simulation of a unit step behind [`StateSpace::step_info`]
    /// and [`StateSpace::step_response`], normalized.
    fn step_samples(
        &self,
        input: usize,
        output: usize,
        opts: StepOptions,
    ) -> Result<StepSamples, StepInfoError> {
        if input >= self.n_inputs() {
            return Err(StepInfoError::InputIndex {
                index: input,
                count: self.n_inputs(),
            });
        }
        if output >= self.n_outputs() {
            return Err(StepInfoError::OutputIndex {
                index: output,
                count: self.n_outputs(),
            });
        }
        let eig = self.eigenvalues()?;
        if let Some(l) = eig.iter().find(|l| l.re >= 0.0) {
            return Err(StepInfoError::Unstable { re: l.re, im: l.im });
        }
        let final_value = self.dc_gain()?[(output, input)];
        let y0 = self.d()[(output, input)];
        let change = final_value - y0;
        if change == 0.0 {
            return Err(StepInfoError::ZeroStepChange { input, output });
        }
        let max_samples = StepOptions::MAX_SAMPLES as f64;
        let (auto_horizon, auto_dt) = if eig.is_empty() {
            (1.0, 1e-3)
        } else {
            let sigma_min = eig.iter().map(|l| -l.re).fold(f64::INFINITY, f64::min);
            let w_max = eig.iter().map(|l| l.norm()).fold(0.0, f64::max);
            let h = 10.0 / sigma_min;
            let dt = (h / 2000.0).min(0.05 / w_max).max(h / max_samples);
            (h, dt)
        };
        let horizon_s = opts.horizon_s.unwrap_or(auto_horizon);
        let dt_s = opts
            .dt_s
            .unwrap_or(auto_dt.min(horizon_s / 2000.0).max(horizon_s / max_samples));
        let valid = dt_s.is_finite()
            && dt_s > 0.0
            && horizon_s.is_finite()
            && horizon_s > 0.0
            && horizon_s / dt_s <= max_samples;
        if !valid {
            return Err(StepInfoError::InvalidOptions { dt_s, horizon_s });
        }
        let disc = zoh(self, dt_s)?;
        let steps = (horizon_s / dt_s).ceil() as usize;
        let n = self.n_states();
        // z = normalized response (y − y0)/(yf − y0): 0 → 1 for any sign.
        let mut z = Vec::with_capacity(steps + 1);
        let mut x = DVector::<f64>::zeros(n);
        let mut next = DVector::<f64>::zeros(n);
        let gamma = disc.gamma().column(input).into_owned();
        let c_row = self.c().row(output).transpose();
        for _ in 0..=steps {
            // y − y0 = C x: the feed-through D·1 is the initial value.
            z.push(c_row.dot(&x) / change);
            next.copy_from(&gamma);
            next.gemv(1.0, disc.phi(), &x, 1.0);
            std::mem::swap(&mut x, &mut next);
        }
        Ok(StepSamples {
            z,
            dt_s,
            horizon_s,
            final_value,
            y0,
            change,
        })
    }
}

impl Discrete {
    /// The discrete DC gain `C (I − Φ)⁻¹ Γ + D` (p×m), by an LU solve.
    /// For an exact ZOH of a stable system it equals the continuous
    /// [`StateSpace::dc_gain`].
    ///
    /// # Errors
    /// [`DcGainError::Singular`] if `I − Φ` is singular (a pole at z = 1).
    pub fn dc_gain(&self) -> Result<DMatrix<f64>, DcGainError> {
        let n = self.n_states();
        let m = DMatrix::<f64>::identity(n, n) - self.phi();
        gain_through(&m, self.gamma(), self.c(), self.d())
    }

    /// The eigenvalues of `Φ`, sorted by |z| then imaginary part.
    ///
    /// # Errors
    /// [`EigenError::NoConvergence`] if the QR iteration fails.
    pub fn eigenvalues(&self) -> Result<Vec<Complex<f64>>, EigenError> {
        eigenvalues_of(self.phi())
    }
}
