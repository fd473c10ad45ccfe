//! Stage 13: the sensor path on what is published.

use crate::config::{Sensor, SensorStage};
use crate::rng::Rng;

/// Bias, then seeded Gaussian noise, then quantization, on δ, δ̇ and δ̈.
#[derive(Debug, Clone)]
pub(crate) struct SensorPath {
    cfg: Sensor,
    rng: Rng,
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
        SensorPath { cfg, rng }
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
        let rng = &mut self.rng;
        [
            measure(&s.delta, y[0], rng),
            measure(&s.delta_dot, y[1], rng),
            measure(&s.delta_ddot, y[2], rng),
        ]
    }
}
