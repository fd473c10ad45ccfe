//! Stage 13: the sensor path on what is published.

use crate::config::{Sensor, SensorStage};
use crate::rng::Rng;

/// Bias, then seeded Gaussian noise, then quantization, on δ, δ̇ and δ̈.
#[derive(Debug, Clone)]
pub(crate) struct SensorPath {
    cfg: Sensor,
    rng: Rng,
    /// Only the biases are on (no output has noise or a quantum): the
    /// tick is three adds, without testing each output's stages.
    bias_only: bool,
}

#[inline]
fn measure(st: &SensorStage, v: f64, rng: &mut Rng) -> f64 {
    let mut v = v + st.bias;
    if st.noise_std > 0.0 {
        v += st.noise_std * rng.gaussian();
    }
    if st.quantum > 0.0 {
        v = (v / st.quantum).round() * st.quantum;
    }
    v
}

impl SensorPath {
    /// `rng` is the channel's noise stream, drawn δ, δ̇, δ̈ in that order.
    pub(crate) fn new(cfg: Sensor, rng: Rng) -> SensorPath {
        // The very tests `measure` makes (a NaN counts as off there too).
        let on = |v: f64| v > 0.0;
        let off = |st: &SensorStage| !on(st.noise_std) && !on(st.quantum);
        let bias_only = off(&cfg.delta) && off(&cfg.delta_dot) && off(&cfg.delta_ddot);
        SensorPath {
            cfg,
            rng,
            bias_only,
        }
    }

    /// (δ, δ̇, δ̈) as published.
    ///
    /// Always inlined: as a call (its libm calls made it too large for the
    /// inliner) the caller read the returned array back from the stack
    /// with wider loads than the callee's stores, a store-forwarding stall
    /// that was the hottest instruction of the tick in `perf`.
    #[inline(always)]
    pub(crate) fn apply(&mut self, y: [f64; 3]) -> [f64; 3] {
        let s = &self.cfg;
        if self.bias_only {
            // What `measure` computes when both tests fail.
            return [
                y[0] + s.delta.bias,
                y[1] + s.delta_dot.bias,
                y[2] + s.delta_ddot.bias,
            ];
        }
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

    /// The bias-only shortcut publishes what the stage-by-stage path does,
    /// bit for bit (−0.0 and NaN included), and is taken only when no
    /// output has noise or a quantum.
    #[test]
    fn bias_only_shortcut_matches_measure_bit_for_bit() {
        let stage = |bias| SensorStage {
            bias,
            ..Default::default()
        };
        let cfg = Sensor {
            delta: stage(1e-3),
            delta_dot: stage(0.0),
            delta_ddot: stage(-2.5),
        };
        let mut fast = SensorPath::new(cfg, Rng::seed_from(1));
        assert!(fast.bias_only);
        let mut rng = Rng::seed_from(1);
        for y in [
            [0.0, -0.0, 1.0],
            [-0.0, 0.0, -0.0],
            [f64::NAN, f64::INFINITY, -1e300],
            [0.123, -4.5, 7e-9],
        ] {
            let want = [
                measure(&cfg.delta, y[0], &mut rng),
                measure(&cfg.delta_dot, y[1], &mut rng),
                measure(&cfg.delta_ddot, y[2], &mut rng),
            ];
            let got = fast.apply(y);
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "y = {y:?}");
        }
        for st in [
            SensorStage {
                noise_std: 1e-4,
                ..Default::default()
            },
            SensorStage {
                quantum: 1e-5,
                ..Default::default()
            },
        ] {
            let cfg = Sensor {
                delta_ddot: st,
                ..Default::default()
            };
            assert!(!SensorPath::new(cfg, Rng::seed_from(1)).bias_only);
        }
    }
}
