//! The failure stages on the command path — overrides and additive failures
//! (stage 3) and intermittent drop-outs (stage 10) — and the schedule that
//! sets and clears failures at their ticks.

use crate::config::{Failure, FailureKind, HardoverDir, PositionLimits, ScheduledFailure, Stops};
use crate::rng::Rng;
use crate::status::Flags;

/// Stage 3: `hardover` replaces the command by a stop; `drift` and
/// `oscillatory` add to it.
#[derive(Debug, Clone)]
pub(crate) struct FailureOverrides {
    /// Where a hardover drives to, (min, max): the mechanical stops if
    /// configured, else the position limits.
    range: Option<(f64, f64)>,
    dt_s: f64,
    /// Any of the three is active (checked once per tick).
    active: bool,
    hardover: Option<(HardoverDir, f64)>,
    pub(crate) drift: Option<(f64, u64)>,
    pub(crate) oscillatory: Option<(f64, f64, u64)>,
}

impl FailureOverrides {
    pub(crate) fn new(
        stops: Option<Stops>,
        limits: Option<PositionLimits>,
        dt_s: f64,
    ) -> FailureOverrides {
        let range = match (stops, limits) {
            (Some(s), _) => Some((s.min_rad, s.max_rad)),
            (None, Some(l)) => Some((l.min_rad, l.max_rad)),
            (None, None) => None,
        };
        FailureOverrides {
            range,
            dt_s,
            active: false,
            hardover: None,
            drift: None,
            oscillatory: None,
        }
    }

    /// The active hardover's direction.
    pub(crate) fn hardover(&self) -> Option<HardoverDir> {
        self.hardover.map(|(dir, _)| dir)
    }

    /// Starts (or redirects) a hardover; `Err` if there is no stop to go to.
    pub(crate) fn set_hardover(&mut self, dir: Option<HardoverDir>) -> Result<(), ()> {
        self.hardover = match dir {
            None => None,
            Some(dir) => {
                let (lo, hi) = self.range.ok_or(())?;
                let target = match dir {
                    HardoverDir::Max => hi,
                    HardoverDir::Min => lo,
                };
                Some((dir, target))
            }
        };
        self.refresh();
        Ok(())
    }

    /// Sets or clears the drift (rate rad/s, onset tick).
    pub(crate) fn set_drift(&mut self, drift: Option<(f64, u64)>) {
        self.drift = drift;
        self.refresh();
    }

    /// Sets or clears the oscillation (amplitude rad, frequency Hz, onset tick).
    pub(crate) fn set_oscillatory(&mut self, osc: Option<(f64, f64, u64)>) {
        self.oscillatory = osc;
        self.refresh();
    }

    fn refresh(&mut self) {
        self.active = self.hardover.is_some() || self.drift.is_some() || self.oscillatory.is_some();
    }

    /// The command at tick `k` after the active overrides.
    #[inline]
    pub(crate) fn apply(&self, cmd: f64, k: u64) -> f64 {
        if !self.active {
            return cmd;
        }
        let dt = self.dt_s;
        let mut cmd = match self.hardover {
            Some((_, target)) => target,
            None => cmd,
        };
        if let Some((rate, onset)) = self.drift {
            cmd += rate * (k - onset) as f64 * dt;
        }
        if let Some((amp, freq, onset)) = self.oscillatory {
            cmd += amp * (core::f64::consts::TAU * freq * (k - onset) as f64 * dt).sin();
        }
        cmd
    }
}

/// Stage 10: seeded intermittent drop-outs; during one the servo keeps the
/// last applied command ([`Flags::DROPOUT`]).
#[derive(Debug, Clone)]
pub(crate) struct Dropout {
    /// The active failure: (start probability, min ticks, max ticks).
    pub(crate) params: Option<(f64, u32, u32)>,
    left: u32,
    prev: f64,
    rng: Rng,
    pub(crate) dropouts: u64,
}

impl Dropout {
    /// `initial` is the command applied before the first tick.
    pub(crate) fn new(initial: f64, rng: Rng) -> Dropout {
        Dropout {
            params: None,
            left: 0,
            prev: initial,
            rng,
            dropouts: 0,
        }
    }

    /// Sets or clears the failure; clearing ends a drop-out in progress.
    pub(crate) fn set(&mut self, params: Option<(f64, u32, u32)>) {
        if params.is_none() {
            self.left = 0;
        }
        self.params = params;
    }

    /// The command the servo applies this tick.
    #[inline]
    pub(crate) fn apply(&mut self, cmd: f64, flags: &mut Flags) -> f64 {
        let mut applied = cmd;
        if let Some((p, lo, hi)) = self.params {
            if self.left == 0 && self.rng.uniform() < p {
                self.left = self.rng.range_u32(lo, hi);
                self.dropouts += 1;
            }
            if self.left > 0 {
                self.left -= 1;
                flags.insert(Flags::DROPOUT);
                applied = self.prev;
            }
        }
        self.prev = applied;
        applied
    }
}

#[derive(Debug, Clone, Copy)]
struct Scheduled {
    failure: Failure,
    start_tick: u64,
    end_tick: Option<u64>,
}

/// Failures that start and end at given ticks.
#[derive(Debug, Clone)]
pub(crate) struct FailureSchedule {
    events: Vec<Scheduled>,
    /// The first tick at which an event may be due (`u64::MAX` = none left):
    /// a tick before it costs one compare.
    next: u64,
}

/// What a scheduled event does at its tick.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Due {
    Set(Failure),
    Clear(FailureKind),
}

impl FailureSchedule {
    pub(crate) fn new(failures: &[ScheduledFailure], dt_s: f64) -> FailureSchedule {
        let events: Vec<Scheduled> = failures
            .iter()
            .map(|s| Scheduled {
                failure: s.failure,
                start_tick: s.start.tick(dt_s),
                end_tick: s.end.map(|e| e.tick(dt_s)),
            })
            .collect();
        let next = first_after(&events, None);
        FailureSchedule { events, next }
    }

    /// True if an event may fire at tick `k`.
    #[inline(always)]
    pub(crate) fn is_due(&self, k: u64) -> bool {
        k >= self.next
    }

    /// Number of scheduled failures.
    pub(crate) fn len(&self) -> usize {
        self.events.len()
    }

    /// What scheduled failure `i` does at tick `k`; its end wins over its
    /// start at the same tick.
    pub(crate) fn event(&self, i: usize, k: u64) -> Option<Due> {
        let s = &self.events[i];
        if s.end_tick == Some(k) {
            Some(Due::Clear(s.failure.kind()))
        } else if s.start_tick == k {
            Some(Due::Set(s.failure))
        } else {
            None
        }
    }

    /// Marks the events of tick `k` done.
    pub(crate) fn advance(&mut self, k: u64) {
        self.next = first_after(&self.events, Some(k));
    }
}

/// The earliest trigger tick after `k` (of all of them if `None`).
fn first_after(events: &[Scheduled], k: Option<u64>) -> u64 {
    events
        .iter()
        .flat_map(|s| [Some(s.start_tick), s.end_tick])
        .flatten()
        .filter(|&t| k.is_none_or(|k| t > k))
        .min()
        .unwrap_or(u64::MAX)
}
