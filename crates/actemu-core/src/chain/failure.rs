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
    /// The command after the overrides stays within ±this (the reach): a
    /// drift keeps growing, the command does not.
    bound: f64,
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
        bound: f64,
    ) -> FailureOverrides {
        let range = match (stops, limits) {
            (Some(s), _) => Some((s.min_rad, s.max_rad)),
            (None, Some(l)) => Some((l.min_rad, l.max_rad)),
            (None, None) => None,
        };
        FailureOverrides {
            range,
            dt_s,
            bound,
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

    /// Starts (or redirects) a hardover; false if there is no stop to go to.
    pub(crate) fn set_hardover(&mut self, dir: HardoverDir) -> bool {
        let Some((lo, hi)) = self.range else {
            return false;
        };
        let target = match dir {
            HardoverDir::Max => hi,
            HardoverDir::Min => lo,
        };
        self.hardover = Some((dir, target));
        self.refresh();
        true
    }

    /// Ends the hardover.
    pub(crate) fn clear_hardover(&mut self) {
        self.hardover = None;
        self.refresh();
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
        cmd.clamp(-self.bound, self.bound)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Trigger;

    fn at(failure: Failure, start: u64, end: Option<u64>) -> ScheduledFailure {
        ScheduledFailure {
            failure,
            start: Trigger::Tick(start),
            end: end.map(Trigger::Tick),
        }
    }

    /// Every (tick, event) the schedule fires over ticks 0..n, run like the
    /// rig runs it.
    fn fired(s: &mut FailureSchedule, n: u64) -> Vec<(u64, String)> {
        let mut out = Vec::new();
        for k in 0..n {
            if s.is_due(k) {
                for i in 0..s.len() {
                    if let Some(d) = s.event(i, k) {
                        out.push((k, format!("{d:?}")));
                    }
                }
                s.advance(k);
            }
        }
        out
    }

    #[test]
    fn schedule_fires_each_start_and_end_at_its_tick_and_nothing_between() {
        let mut s = FailureSchedule::new(
            &[
                at(Failure::Stuck, 0, Some(5)),
                at(Failure::Float, 5, None),
                at(Failure::Drift { rate_rad_s: 1.0 }, 7, Some(7)),
            ],
            1e-3,
        );
        assert_eq!(
            fired(&mut s, 20),
            [
                (0, "Set(Stuck)".to_string()),
                (5, "Clear(Stuck)".to_string()),
                (5, "Set(Float)".to_string()),
                // An end at the start's tick wins.
                (7, "Clear(Drift)".to_string()),
            ]
        );
        assert!(!s.is_due(u64::MAX - 1));
        assert!(FailureSchedule::new(&[], 1e-3).len() == 0);
    }

    #[test]
    fn overrides_are_inert_until_a_failure_is_set() {
        let mut o = FailureOverrides::new(
            None,
            Some(PositionLimits {
                min_rad: -0.3,
                max_rad: 0.2,
            }),
            1e-3,
            1.0,
        );
        assert_eq!(o.apply(0.1, 9), 0.1);
        assert!(o.set_hardover(HardoverDir::Min));
        assert_eq!(o.apply(0.1, 9), -0.3);
        o.clear_hardover();
        o.set_drift(Some((1.0, 4)));
        assert_eq!(o.apply(0.0, 4), 0.0);
        assert!(!FailureOverrides::new(None, None, 1e-3, 1.0).set_hardover(HardoverDir::Max));
    }
}
