//! The step metrics of a run, per channel, as `actemu sweep` tabulates
//! them: a [`TickSink`] that keeps δ and what it needs of each tick, and
//! [`RunMetrics::finish`] to read the metrics off at the end.
//!
//! A run is taken as a step from where δ starts (tick 0) to the last
//! applied command (the target), so the metrics mean what their names say
//! for a step profile; for any other profile they are still defined.

use actemu_core::{ChannelInput, ChannelStatus, Flags, SinkError, TickSink};

/// The metrics of one channel over a run. Times are model time, s, from
/// t = 0; a crossing never reached is NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChannelMetrics {
    /// δ of the largest |δ|, rad (signed).
    pub peak_delta: f64,
    /// How far δ went beyond the target, % of the step (0 if never).
    pub overshoot_pct: f64,
    /// From 10 % to 90 % of the way to the target (first crossings), s.
    pub rise_time_s: f64,
    /// The time after which δ stays within 2 % of the step around the
    /// target, s (NaN if the last tick is outside).
    pub settling_time_s: f64,
    /// Time spent saturated: ticks with any of SATURATED, RATE_LIMITED or
    /// POSITION_LIMITED set, times dt, s.
    pub saturation_time_s: f64,
    /// The largest |δ̇|, rad/s.
    pub max_rate_rad_s: f64,
}

impl ChannelMetrics {
    /// The column names, in the order of [`ChannelMetrics::values`].
    pub const COLUMNS: [&'static str; 6] = [
        "peak_delta",
        "overshoot_pct",
        "rise_time_s",
        "settling_time_s",
        "saturation_time_s",
        "max_rate_rad_s",
    ];

    /// The values, in the order of [`ChannelMetrics::COLUMNS`].
    pub fn values(&self) -> [f64; 6] {
        [
            self.peak_delta,
            self.overshoot_pct,
            self.rise_time_s,
            self.settling_time_s,
            self.saturation_time_s,
            self.max_rate_rad_s,
        ]
    }
}

/// Keeps, per channel, δ at every tick and running peaks, for
/// [`RunMetrics::finish`].
#[derive(Debug, Clone)]
pub struct RunMetrics {
    dt_s: f64,
    delta: Vec<Vec<f64>>,
    target: Vec<f64>,
    max_rate: Vec<f64>,
    saturated_ticks: Vec<u64>,
}

impl RunMetrics {
    /// For `n_channels` channels ticking every `dt_s`.
    pub fn new(n_channels: usize, dt_s: f64) -> RunMetrics {
        RunMetrics {
            dt_s,
            delta: vec![Vec::new(); n_channels],
            target: vec![0.0; n_channels],
            max_rate: vec![0.0; n_channels],
            saturated_ticks: vec![0; n_channels],
        }
    }

    /// The metrics of each channel.
    pub fn finish(&self) -> Vec<ChannelMetrics> {
        (0..self.delta.len())
            .map(|i| {
                metrics(
                    &self.delta[i],
                    self.target[i],
                    self.dt_s,
                    self.max_rate[i],
                    self.saturated_ticks[i],
                )
            })
            .collect()
    }
}

const SATURATING: Flags =
    Flags(Flags::SATURATED.0 | Flags::RATE_LIMITED.0 | Flags::POSITION_LIMITED.0);

impl TickSink for RunMetrics {
    fn tick(
        &mut self,
        _k: u64,
        _inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), SinkError> {
        for (i, s) in status.iter().enumerate().take(self.delta.len()) {
            self.delta[i].push(s.delta);
            self.target[i] = s.cmd_applied;
            self.max_rate[i] = self.max_rate[i].max(s.delta_dot.abs());
            if s.flags.0 & SATURATING.0 != 0 {
                self.saturated_ticks[i] += 1;
            }
        }
        Ok(())
    }
}

fn metrics(delta: &[f64], target: f64, dt: f64, max_rate: f64, saturated: u64) -> ChannelMetrics {
    let peak_delta = delta
        .iter()
        .copied()
        .fold(0.0f64, |p, d| if d.abs() > p.abs() { d } else { p });
    let start = delta.first().copied().unwrap_or(0.0);
    let step = target - start;
    let nan = f64::NAN;
    let mut m = ChannelMetrics {
        peak_delta,
        overshoot_pct: 0.0,
        rise_time_s: nan,
        settling_time_s: nan,
        saturation_time_s: saturated as f64 * dt,
        max_rate_rad_s: max_rate,
    };
    if step == 0.0 || delta.is_empty() {
        return m;
    }
    // z: the normalized response, 0 at the start, 1 at the target.
    let z: Vec<f64> = delta.iter().map(|d| (d - start) / step).collect();
    let zmax = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    m.overshoot_pct = ((zmax - 1.0) * 100.0).max(0.0);
    let first = |level: f64| z.iter().position(|&v| v >= level).map(|k| k as f64 * dt);
    if let (Some(a), Some(b)) = (first(0.1), first(0.9)) {
        m.rise_time_s = b - a;
    }
    m.settling_time_s = match z.iter().rposition(|v| (v - 1.0).abs() > 0.02) {
        None => 0.0,
        Some(k) if k + 1 == z.len() => nan,
        Some(k) => (k + 1) as f64 * dt,
    };
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_first_order_step_has_its_textbook_metrics() {
        // δ = 1 − e^(−t/τ), τ = 0.1 s, dt = 1 ms: rise 10→90 % = τ·ln 9,
        // settling (2 %) = τ·ln 50, no overshoot.
        let dt = 1e-3;
        let delta: Vec<f64> = (0..2000)
            .map(|k| 1.0 - (-(k as f64) * dt / 0.1).exp())
            .collect();
        let m = metrics(&delta, 1.0, dt, 10.0, 5);
        assert!((m.rise_time_s - 0.1 * 9f64.ln()).abs() <= 1.5 * dt, "{m:?}");
        assert!(
            (m.settling_time_s - 0.1 * 50f64.ln()).abs() <= 1.5 * dt,
            "{m:?}"
        );
        assert_eq!(m.overshoot_pct, 0.0);
        assert_eq!(m.saturation_time_s, 5.0 * dt);
        assert_eq!(m.peak_delta, delta[1999]);
    }

    #[test]
    fn overshoot_is_measured_against_the_step_and_an_unsettled_run_says_nan() {
        let m = metrics(&[0.0, 0.5, 1.2, 0.9, 1.0], 1.0, 1.0, 0.0, 0);
        assert!((m.overshoot_pct - 20.0).abs() < 1e-12);
        assert_eq!(m.settling_time_s, 4.0);
        let m = metrics(&[0.0, 0.5, 0.7], 1.0, 1.0, 0.0, 0);
        assert!(m.settling_time_s.is_nan() && m.rise_time_s.is_nan());
        // A negative step.
        let m = metrics(&[0.0, -0.5, -1.1, -1.0], -1.0, 1.0, 0.0, 0);
        assert!((m.overshoot_pct - 10.0).abs() < 1e-9);
        assert_eq!(m.peak_delta, -1.1);
    }
}
