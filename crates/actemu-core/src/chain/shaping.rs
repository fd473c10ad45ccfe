//! Stages 4–8: the command-shaping stages between the failures and the
//! transport delay.

use super::CommandStage;
use crate::config::{self, PositionLimits, RateLimit};
use crate::status::Flags;

/// Stage 4: JSBSim's `FGActuator::Deadband` — zero inside ±w/2, shifted
/// toward zero by w/2 outside.
#[derive(Debug, Clone)]
pub(crate) struct Deadband {
    half_width: f64,
}

impl Deadband {
    pub(crate) fn new(cfg: config::Deadband) -> Deadband {
        Deadband {
            half_width: 0.5 * cfg.width_rad,
        }
    }
}

impl CommandStage for Deadband {
    #[inline]
    fn apply(&mut self, cmd: f64, _: &mut Flags) -> f64 {
        let half = self.half_width;
        if cmd < -half {
            cmd + half
        } else if cmd > half {
            cmd - half
        } else {
            0.0
        }
    }
}

/// Stage 5: hysteresis / backlash, JSBSim's `FGActuator::Hysteresis`: the
/// output only moves once the input is w/2 past it.
#[derive(Debug, Clone)]
pub(crate) struct Backlash {
    half_width: f64,
    prev: f64,
}

impl Backlash {
    /// Starts at `initial`, the channel's initial command after the clip.
    pub(crate) fn new(cfg: config::Hysteresis, initial: f64) -> Backlash {
        Backlash {
            half_width: 0.5 * cfg.width_rad,
            prev: initial,
        }
    }
}

impl CommandStage for Backlash {
    #[inline]
    fn apply(&mut self, cmd: f64, _: &mut Flags) -> f64 {
        let half = self.half_width;
        let out = if cmd > self.prev {
            self.prev.max(cmd - half)
        } else if cmd < self.prev {
            self.prev.min(cmd + half)
        } else {
            cmd
        };
        self.prev = out;
        out
    }
}

/// Stage 6: a constant command bias. Always on: adding 0.0 is as cheap as
/// testing for it, and it keeps the sign of a zero command exactly as
/// before (−0 + 0 = +0).
#[derive(Debug, Clone)]
pub(crate) struct Bias {
    rad: f64,
}

impl Bias {
    pub(crate) fn new(rad: f64) -> Bias {
        Bias { rad }
    }
}

impl CommandStage for Bias {
    #[inline(always)]
    fn apply(&mut self, cmd: f64, _: &mut Flags) -> f64 {
        cmd + self.rad
    }
}

/// Stage 7: the position limits, a clip; [`Flags::POSITION_LIMITED`].
#[derive(Debug, Clone)]
pub(crate) struct PositionClip {
    limits: PositionLimits,
    pub(crate) limited_ticks: u64,
}

impl PositionClip {
    pub(crate) fn new(limits: PositionLimits) -> PositionClip {
        PositionClip {
            limits,
            limited_ticks: 0,
        }
    }
}

impl PositionClip {
    /// New limits from the next tick on (the count goes on).
    pub(crate) fn set(&mut self, limits: PositionLimits) {
        self.limits = limits;
    }
}

impl CommandStage for PositionClip {
    #[inline]
    fn apply(&mut self, cmd: f64, flags: &mut Flags) -> f64 {
        let clipped = cmd.clamp(self.limits.min_rad, self.limits.max_rad);
        if clipped != cmd {
            flags.insert(Flags::POSITION_LIMITED);
            self.limited_ticks += 1;
        }
        clipped
    }
}

/// Stage 8: the asymmetric rate limit, after the clip so that its state
/// never leaves travel; [`Flags::RATE_LIMITED`].
#[derive(Debug, Clone)]
pub(crate) struct RateLimiter {
    /// Largest rise per tick, rad.
    up: f64,
    /// Largest fall per tick (a magnitude), rad.
    down: f64,
    prev: f64,
    pub(crate) limited_ticks: u64,
}

impl RateLimiter {
    /// Starts at `initial`; the per-tick steps are `rate·dt_s`, the same
    /// products the limiter formed every tick before they were hoisted.
    pub(crate) fn new(cfg: RateLimit, dt_s: f64, initial: f64) -> RateLimiter {
        RateLimiter {
            up: cfg.up_rad_s * dt_s,
            down: cfg.down_rad_s * dt_s,
            prev: initial,
            limited_ticks: 0,
        }
    }
}

impl RateLimiter {
    /// New rates from the next tick on; the limiter goes on from where it
    /// is (no jump), its per-tick steps formed as in [`RateLimiter::new`].
    pub(crate) fn set(&mut self, cfg: RateLimit, dt_s: f64) {
        self.up = cfg.up_rad_s * dt_s;
        self.down = cfg.down_rad_s * dt_s;
    }
}

impl CommandStage for RateLimiter {
    #[inline]
    fn apply(&mut self, cmd: f64, flags: &mut Flags) -> f64 {
        let lo = self.prev - self.down;
        let hi = self.prev + self.up;
        let mut out = cmd;
        if cmd > hi || cmd < lo {
            flags.insert(Flags::RATE_LIMITED);
            self.limited_ticks += 1;
            out = cmd.clamp(lo, hi);
        }
        self.prev = out;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deadband_is_zero_inside_and_shifted_outside() {
        let mut d = Deadband::new(config::Deadband { width_rad: 0.2 });
        let mut flags = Flags::NONE;
        let f = &mut flags;
        assert_eq!(d.apply(0.05, f), 0.0);
        assert_eq!(d.apply(-0.1, f), 0.0);
        assert!((d.apply(0.3, f) - 0.2).abs() < 1e-15);
        assert!((d.apply(-0.3, f) + 0.2).abs() < 1e-15);
    }

    #[test]
    fn backlash_moves_only_past_half_the_width() {
        let mut b = Backlash::new(config::Hysteresis { width_rad: 0.2 }, 0.0);
        let mut flags = Flags::NONE;
        let f = &mut flags;
        assert_eq!(b.apply(0.1, f), 0.0);
        assert!((b.apply(0.3, f) - 0.2).abs() < 1e-15);
        // Reversing inside the gap leaves the output where it is.
        assert!((b.apply(0.25, f) - 0.2).abs() < 1e-15);
    }

    #[test]
    fn an_absent_stage_passes_the_command_through() {
        let mut none: Option<PositionClip> = None;
        let mut f = Flags::NONE;
        assert_eq!(none.apply(7.0, &mut f), 7.0);
        assert_eq!(f, Flags::NONE);
    }

    #[test]
    fn rate_limiter_flags_and_counts_the_ticks_it_acts() {
        let cfg = RateLimit {
            up_rad_s: 1.0,
            down_rad_s: 2.0,
        };
        let mut r = RateLimiter::new(cfg, 0.1, 0.0);
        let mut f = Flags::NONE;
        assert_eq!(r.apply(1.0, &mut f), 0.1);
        assert!(f.contains(Flags::RATE_LIMITED));
        let mut f = Flags::NONE;
        assert_eq!(r.apply(0.05, &mut f), 0.05);
        assert_eq!(f, Flags::NONE);
        assert_eq!(r.limited_ticks, 1);
    }
}
