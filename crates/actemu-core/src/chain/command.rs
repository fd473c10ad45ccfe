//! The front of the command path: input sanitation and the command timeout.

use crate::config::{CommandTimeout, TimeoutAction};
use crate::io::ChannelInput;
use crate::status::Flags;

/// Stage 1: rejection of non-finite and out-of-reach commands and of
/// non-finite load torques, sample & hold of δc and TL, and freshness.
/// Each sample (a new sequence number or stamp) is judged once: a bad one
/// held in the frame for many ticks is rejected and counted once.
#[derive(Debug, Clone)]
pub(crate) struct CommandGuard {
    last_cmd: f64,
    last_load: f64,
    /// Largest |δc| accepted, rad (the channel's reach).
    bound: f64,
    pub(crate) last_seq: u64,
    last_stamp: u64,
    last_load_seq: u64,
    last_load_stamp: u64,
    /// The tick of the last fresh, finite command (0 before the first).
    pub(crate) fresh_tick: u64,
    pub(crate) rejected_cmds: u64,
    pub(crate) rejected_loads: u64,
}

impl CommandGuard {
    /// Holds `initial_cmd` until the first valid command arrives; accepts
    /// commands of |δc| <= `bound` rad.
    pub(crate) fn new(initial_cmd: f64, bound: f64) -> CommandGuard {
        CommandGuard {
            last_cmd: initial_cmd,
            last_load: 0.0,
            bound,
            last_seq: 0,
            last_stamp: 0,
            last_load_seq: 0,
            last_load_stamp: 0,
            fresh_tick: 0,
            rejected_cmds: 0,
            rejected_loads: 0,
        }
    }

    /// The held (command, load torque) after sampling `input` at tick `k`.
    #[inline]
    pub(crate) fn apply(&mut self, input: &ChannelInput, k: u64, flags: &mut Flags) -> (f64, f64) {
        let c = input.cmd;
        if c.seq != 0 && (c.seq != self.last_seq || c.stamp_ns != self.last_stamp) {
            self.last_seq = c.seq;
            self.last_stamp = c.stamp_ns;
            // One compare rejects NaN, ±inf and a finite command beyond
            // the reach alike (NaN compares false).
            if c.value.abs() <= self.bound {
                self.last_cmd = c.value;
                self.fresh_tick = k;
            } else {
                // A rejected command is not fresh: it does not hold off the timeout.
                flags.insert(Flags::REJECTED);
                self.rejected_cmds += 1;
            }
        }
        let l = input.load;
        if l.seq != 0 && (l.seq != self.last_load_seq || l.stamp_ns != self.last_load_stamp) {
            self.last_load_seq = l.seq;
            self.last_load_stamp = l.stamp_ns;
            if l.value.is_finite() {
                self.last_load = l.value;
            } else {
                flags.insert(Flags::REJECTED);
                self.rejected_loads += 1;
            }
        }
        (self.last_cmd, self.last_load)
    }
}

/// Stage 2: the command timeout.
#[derive(Debug, Clone)]
pub(crate) struct TimeoutWatch {
    /// `None` when the channel has no timeout.
    after: Option<(u64, TimeoutAction)>,
    pub(crate) stale_ticks: u64,
}

impl TimeoutWatch {
    /// `after_s` rounded up to whole ticks of `dt_s` (at least one); a time
    /// that is a whole number of ticks up to rounding is that many ticks.
    pub(crate) fn new(cfg: Option<CommandTimeout>, dt_s: f64) -> TimeoutWatch {
        let after = cfg.map(|t| {
            let k = t.after_s / dt_s;
            let r = k.round();
            let ticks = if (k - r).abs() <= 1e-9 * r.max(1.0) {
                (r as u64).max(1)
            } else {
                (k.ceil() as u64).max(1)
            };
            (ticks, t.action)
        });
        TimeoutWatch {
            after,
            stale_ticks: 0,
        }
    }

    /// The command after the timeout action, and whether the action asks
    /// for the plant's float variant, given the tick of the last fresh
    /// command.
    #[inline]
    pub(crate) fn apply(
        &mut self,
        cmd: f64,
        k: u64,
        fresh_tick: u64,
        flags: &mut Flags,
    ) -> (f64, bool) {
        let Some((after, action)) = self.after else {
            return (cmd, false);
        };
        if k.saturating_sub(fresh_tick) < after {
            return (cmd, false);
        }
        flags.insert(Flags::STALE);
        self.stale_ticks += 1;
        match action {
            TimeoutAction::Hold => (cmd, false),
            TimeoutAction::Neutral { position_rad } => (position_rad, false),
            TimeoutAction::Float => (cmd, true),
        }
    }
}
