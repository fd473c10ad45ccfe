//! Stage 13: the sensor path on what is published.

use crate::config::{Sensor, SensorStage};
use crate::rng::Rng;

/// Bias, then seeded Gaussian noise, then quantization, on δ, δ̇ and δ̈.
#[derive(Debug, Clone)]
pub(crate) struct SensorPath {
    cfg: Sensor,
    rng: Rng,
}

#[inline(always)]
fn measure(st: &SensorStage, v: f64, rng: &mut Rng) -> f64 {
    let mut v = v + st.bias;
    if st.noise_std > 0.0 {
        v += st.noise_std * rng.gaussian();
    }
    if st.quantum > 0.0 {
        v = round_half_away(v / st.quantum) * st.quantum;
    }
    v
}

/// `x.round()` (half away from zero), bit for bit, inline: on the baseline
/// x86-64 target `f64::round` is a call into libm, a measurable share of a
/// full-chain tick (bench/plant_step.rs).
#[inline(always)]
fn round_half_away(x: f64) -> f64 {
    // At or beyond 2^52 every f64 is an integer; NaN and ±inf fail the
    // compare and pass through too.
    if !(x.abs() < 4_503_599_627_370_496.0) {
        return x;
    }
    // SAFETY: |x| < 2^52, so x truncated toward zero fits an i64.
    let t = unsafe { x.to_int_unchecked::<i64>() } as f64;
    // x − trunc(x) is exact: the fraction of a double is representable.
    let frac = x - t;
    // Branch-free: with noise on, which way a value rounds is a coin toss
    // that a branch predictor loses half the time. Integers below 2^53, so
    // the sum is exact.
    let step = ((frac >= 0.5) as i64 - (frac <= -0.5) as i64) as f64;
    // A result of zero keeps x's sign, as libm's round does (−0.3 → −0).
    (t + step).copysign(x)
}

impl SensorPath {
    /// `rng` is the channel's noise stream, drawn δ, δ̇, δ̈ in that order.
    pub(crate) fn new(cfg: Sensor, rng: Rng) -> SensorPath {
        SensorPath { cfg, rng }
    }

    /// (δ, δ̇, δ̈) as published.
    #[inline]
    pub(crate) fn apply(&mut self, y: [f64; 3]) -> [f64; 3] {
        let s = &self.cfg;
        let rng = &mut self.rng;
        [
            measure(&s.delta, y[0], rng),
            measure(&s.delta_dot, y[1], rng),
            measure(&s.delta_ddot, y[2], rng),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_round_equals_libm_round_bit_for_bit() {
        let two52 = 4_503_599_627_370_496.0f64;
        let mut edge = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            0.49999999999999994,
            -0.49999999999999994,
            1.5,
            2.5,
            -2.5,
            two52 - 0.5,
            -(two52 - 0.5),
            two52,
            two52 + 1.0,
            f64::MIN_POSITIVE,
            -5e-324,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut rng = Rng::seed_from(5);
        for _ in 0..200_000 {
            // Random magnitudes from 2^-60 to 2^60, both signs, and values
            // right at the halves.
            let m = (rng.uniform() * 120.0 - 60.0).exp2();
            let v = (2.0 * rng.uniform() - 1.0) * m;
            edge.push(v);
            edge.push(v.trunc() + 0.5);
        }
        for v in edge {
            assert_eq!(
                round_half_away(v).to_bits(),
                v.round().to_bits(),
                "round({v:e})"
            );
        }
        assert!(round_half_away(f64::NAN).is_nan());
    }
}
