//! Scenarios: a timeline of failure commands, limit changes
//! ([`Rig::set_limits`]) and command overrides, each
//! due at a tick or on a condition, applied by the tick itself so that a
//! real-time run, a lockstep run and `sim` apply them identically.
//!
//! A [`Scenario`] is built once, before the run, from [`ScenarioAction`]s
//! (the runtime crate reads them from a TOML file); building sorts the
//! timed actions by tick and sizes every buffer, so the tick never
//! allocates. The executive ([`Executive::scenario`](crate::Executive::scenario))
//! calls it three times per tick k:
//!
//! 1. at the start, after the failure queue: every action due at k (timed
//!    at k, or whose condition was met at k − 1) takes effect; a failure
//!    command is applied to the rig and logged in the failure log like an
//!    on-demand one (so replay re-applies it), a limits change is applied
//!    to the rig, an override or release changes the override table;
//! 2. after sampling (or the replayed inputs): the overridden channels'
//!    commands or load torques are replaced, so the tick's recorded inputs
//!    are what the rig was driven with;
//! 3. after the step: every condition not yet met is evaluated on the
//!    tick's outputs; one met at k acts at k + 1.
//!
//! Every action that takes effect is also pushed as a [`ScenarioEvent`]
//! to a wait-free ring ([`Scenario::events`]) for the log's events topic.

use crate::io::{AppliedFailure, FailureCommand, FailureLogSink, InputFrame, Sample};
use crate::rig::{LimitsCommand, Rig};
use crate::status::ChannelStatus;

/// The arrival stamp of an overriding sample: no clock gives it, so an
/// override is never mistaken for a transport's sample (the command guard
/// takes a sample once per new `(seq, stamp)`).
pub const OVERRIDE_STAMP_NS: u64 = u64::MAX;

/// When an action acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum When {
    /// At the start of this tick.
    Tick(u64),
    /// At the tick after the first tick whose outputs meet the condition.
    Met(Condition),
}

/// A condition on one tick's outputs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Condition {
    /// |δ| of `channel` (as published) is greater than `rad`.
    AbsDeltaAbove {
        /// Channel index.
        channel: u32,
        /// Threshold, rad.
        rad: f64,
    },
}

impl Condition {
    fn is_met(&self, status: &[ChannelStatus]) -> bool {
        match *self {
            Condition::AbsDeltaAbove { channel, rad } => status
                .get(channel as usize)
                .is_some_and(|s| s.delta.abs() > rad),
        }
    }
}

/// What an action does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Effect {
    /// Applies a failure command (as the failure queue would).
    Failure(FailureCommand),
    /// From this tick on, drives `channel` with these values instead of its
    /// sampled ones (`None` leaves that input alone), until a
    /// [`Effect::Release`] or another override of the channel.
    Override {
        /// Channel index.
        channel: u32,
        /// The command δc, rad.
        cmd_rad: Option<f64>,
        /// The hinge load torque TL, the model's torque unit.
        load: Option<f64>,
    },
    /// Ends the override of `channel`: its sampled inputs drive it again.
    Release {
        /// Channel index.
        channel: u32,
    },
    /// Changes a channel's rate and/or position limits
    /// ([`Rig::set_limits`]); a refusal is counted
    /// ([`Scenario::refused_limits`]).
    Limits(LimitsCommand),
}

/// One action of a scenario: a trigger and the effects it fires (one
/// failure request for `*` becomes one command per channel).
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioAction {
    /// When.
    pub when: When,
    /// What, in order.
    pub effects: Vec<Effect>,
}

/// An action that took effect: its index in the scenario and the tick it
/// acted at (for a condition, the tick after the one that met it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ScenarioEvent {
    /// The tick.
    pub tick: u64,
    /// The action's index, in the order given to [`Scenario::new`].
    pub action: u32,
}

/// The consumer side of [`Scenario::events`] (the log's thread or the
/// lockstep driver).
pub struct ScenarioEvents(rtrb::Consumer<ScenarioEvent>);

impl core::fmt::Debug for ScenarioEvents {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ScenarioEvents").finish()
    }
}

impl ScenarioEvents {
    /// The next event, if any.
    pub fn pop(&mut self) -> Option<ScenarioEvent> {
        self.0.pop().ok()
    }
    /// True once the scenario (the tick) is gone.
    pub fn is_abandoned(&self) -> bool {
        self.0.is_abandoned()
    }
}

/// Why a scenario cannot run on a rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ScenarioError {
    /// An effect or condition names a channel the rig does not have.
    #[error("scenario action {action}: channel {channel} is out of range ({n_channels} channels)")]
    NoSuchChannel {
        /// The action's index.
        action: u32,
        /// The channel.
        channel: u32,
        /// Channels in the rig.
        n_channels: usize,
    },
}

#[derive(Debug, Clone, Copy, Default)]
struct Overridden {
    cmd_rad: Option<f64>,
    load: Option<f64>,
}

/// A compiled scenario, run by the tick ([`crate::scenario`] module docs).
///
/// # Real-time
/// Every per-tick method is allocation-free and wait-free: O(due actions
/// + conditions not yet met + channels).
pub struct Scenario {
    actions: Vec<ScenarioAction>,
    /// (tick, action) of the timed actions, sorted by tick (stable: file
    /// order within a tick).
    timed: Vec<(u64, u32)>,
    next_timed: usize,
    /// (condition, action) not yet met; met ones are swapped out.
    waiting: Vec<(Condition, u32)>,
    /// Actions whose condition was met last tick, in the order listed.
    armed: Vec<u32>,
    overrides: Vec<Overridden>,
    events: Option<rtrb::Producer<ScenarioEvent>>,
    dropped_events: u64,
    refused_limits: u64,
}

impl core::fmt::Debug for Scenario {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Scenario")
            .field("actions", &self.actions.len())
            .field("next_timed", &self.next_timed)
            .field("waiting", &self.waiting.len())
            .finish()
    }
}

impl Scenario {
    /// Compiles `actions` for a rig of `n_channels` channels.
    pub fn new(actions: Vec<ScenarioAction>, n_channels: usize) -> Result<Scenario, ScenarioError> {
        let check = |action: usize, channel: u32| {
            if channel as usize >= n_channels {
                Err(ScenarioError::NoSuchChannel {
                    action: action as u32,
                    channel,
                    n_channels,
                })
            } else {
                Ok(())
            }
        };
        let mut timed = Vec::new();
        let mut waiting = Vec::new();
        for (i, a) in actions.iter().enumerate() {
            for e in &a.effects {
                match *e {
                    Effect::Failure(c) => check(i, c.channel)?,
                    Effect::Limits(c) => check(i, c.channel)?,
                    Effect::Override { channel, .. } | Effect::Release { channel } => {
                        check(i, channel)?
                    }
                }
            }
            match a.when {
                When::Tick(k) => timed.push((k, i as u32)),
                When::Met(c) => {
                    let Condition::AbsDeltaAbove { channel, .. } = c;
                    check(i, channel)?;
                    waiting.push((c, i as u32));
                }
            }
        }
        timed.sort_by_key(|&(k, _)| k);
        let armed = Vec::with_capacity(waiting.len());
        Ok(Scenario {
            actions,
            timed,
            next_timed: 0,
            waiting,
            armed,
            overrides: vec![Overridden::default(); n_channels],
            events: None,
            dropped_events: 0,
            refused_limits: 0,
        })
    }

    /// The actions, in the order given.
    pub fn actions(&self) -> &[ScenarioAction] {
        &self.actions
    }

    /// A ring of every action that takes effect from now on; room for every
    /// action once, so it fills only if nobody drains it and actions repeat
    /// (they do not: each acts once), and a full ring counts the event as
    /// dropped ([`Scenario::dropped_events`]).
    pub fn events(&mut self) -> ScenarioEvents {
        let (p, c) = rtrb::RingBuffer::new(self.actions.len().max(1));
        self.events = Some(p);
        ScenarioEvents(c)
    }

    /// Limits changes the rig refused (a channel without that stage).
    pub fn refused_limits(&self) -> u64 {
        self.refused_limits
    }

    /// Events that a full ring dropped.
    pub fn dropped_events(&self) -> u64 {
        self.dropped_events
    }

    /// Step 1 of tick `k`: applies every action due at `k` to `rig` (failure
    /// commands also go to `log`, tagged with `k`).
    pub fn start_tick(&mut self, k: u64, rig: &mut Rig, mut log: Option<&mut FailureLogSink>) {
        // Conditions met at k − 1 act first: they were decided a tick ago.
        for j in 0..self.armed.len() {
            let a = self.armed[j];
            self.act(k, a, rig, log.as_deref_mut());
        }
        self.armed.clear();
        while let Some(&(due, a)) = self.timed.get(self.next_timed) {
            if due > k {
                break;
            }
            self.next_timed += 1;
            self.act(k, a, rig, log.as_deref_mut());
        }
    }

    fn act(&mut self, k: u64, a: u32, rig: &mut Rig, mut log: Option<&mut FailureLogSink>) {
        for j in 0..self.actions[a as usize].effects.len() {
            match self.actions[a as usize].effects[j] {
                Effect::Failure(command) => {
                    let result = rig.apply(command);
                    if let Some(l) = log.as_deref_mut() {
                        l.push(AppliedFailure {
                            tick: k,
                            command,
                            result,
                        });
                    }
                }
                Effect::Override {
                    channel,
                    cmd_rad,
                    load,
                } => self.overrides[channel as usize] = Overridden { cmd_rad, load },
                Effect::Release { channel } => {
                    self.overrides[channel as usize] = Overridden::default()
                }
                Effect::Limits(cmd) => {
                    if rig.set_limits(cmd).is_err() {
                        self.refused_limits += 1;
                    }
                }
            }
        }
        if let Some(p) = &mut self.events
            && p.push(ScenarioEvent { tick: k, action: a }).is_err()
        {
            self.dropped_events += 1;
        }
    }

    /// Step 2 of tick `k`: replaces the overridden inputs of `frame` with
    /// fresh samples (sequence number k + 1, stamp [`OVERRIDE_STAMP_NS`]),
    /// so the command timeout sees a live command.
    pub fn override_inputs(&self, k: u64, frame: &mut InputFrame) {
        for (c, o) in frame.channels_mut().iter_mut().zip(&self.overrides) {
            let fresh = |value| Sample {
                value,
                seq: k + 1,
                stamp_ns: OVERRIDE_STAMP_NS,
            };
            if let Some(v) = o.cmd_rad {
                c.cmd = fresh(v);
            }
            if let Some(v) = o.load {
                c.load = fresh(v);
            }
        }
    }

    /// Step 3 of tick `k`: evaluates the conditions not yet met on the
    /// tick's outputs; each met one is armed to act at the next tick.
    pub fn end_tick(&mut self, status: &[ChannelStatus]) {
        let mut i = 0;
        while i < self.waiting.len() {
            let (c, a) = self.waiting[i];
            if c.is_met(status) {
                // Keep the file order among conditions met at once.
                self.waiting.remove(i);
                self.armed.push(a);
            } else {
                i += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Failure;
    use crate::io::FailureAction;
    use crate::testing::servo_with_float;
    use crate::{ChannelConfig, Executive, RigBuilder, SchedConfig};

    fn runner(s: Scenario) -> crate::LockstepRunner {
        let rig = RigBuilder::new(1e-3)
            .channel(ChannelConfig::default(), servo_with_float(1e-3, 60.0))
            .build()
            .unwrap();
        Executive::new(rig, SchedConfig::new(1_000_000))
            .scenario(s)
            .into_lockstep()
    }

    #[test]
    fn a_condition_met_at_tick_k_acts_at_k_plus_1_and_only_once() {
        let s = Scenario::new(
            vec![
                ScenarioAction {
                    when: When::Tick(0),
                    effects: vec![Effect::Override {
                        channel: 0,
                        cmd_rad: Some(0.1),
                        load: None,
                    }],
                },
                ScenarioAction {
                    when: When::Met(Condition::AbsDeltaAbove {
                        channel: 0,
                        rad: 0.05,
                    }),
                    effects: vec![Effect::Failure(FailureCommand {
                        channel: 0,
                        action: FailureAction::Set(Failure::Stuck),
                    })],
                },
            ],
            1,
        )
        .unwrap();
        let mut r = runner(s);
        let mut met = None;
        for k in 0..2000u64 {
            let d = r.step()[0].delta;
            assert_eq!(r.inputs().channels()[0].cmd.value, 0.1);
            if met.is_none() && d.abs() > 0.05 {
                met = Some((k, d));
                assert!(!r.rig().failures(0).unwrap().any(), "not yet at {k}");
            } else if let Some((_, held)) = met {
                // Stuck from the next tick on: δ latched at the value it had
                // when the failure was applied.
                assert!(r.rig().failures(0).unwrap().stuck.is_some());
                assert_eq!(d, held, "tick {k}");
            }
        }
        assert!(met.is_some());
    }

    #[test]
    fn a_rate_limit_change_acts_from_its_tick_without_a_jump() {
        use crate::config::RateLimit;
        let rate = |r: f64| RateLimit {
            up_rad_s: r,
            down_rad_s: r,
        };
        let cfg = ChannelConfig {
            rate_limit: Some(rate(1.0)),
            ..ChannelConfig::default()
        };
        let rig = RigBuilder::new(1e-3)
            .channel(cfg, servo_with_float(1e-3, 60.0))
            .build()
            .unwrap();
        let s = Scenario::new(
            vec![
                ScenarioAction {
                    when: When::Tick(0),
                    effects: vec![Effect::Override {
                        channel: 0,
                        cmd_rad: Some(1.0),
                        load: None,
                    }],
                },
                ScenarioAction {
                    when: When::Tick(100),
                    effects: vec![Effect::Limits(LimitsCommand {
                        channel: 0,
                        rate_limit: Some(rate(0.5)),
                        position_limits: None,
                    })],
                },
            ],
            1,
        )
        .unwrap();
        let mut r = Executive::new(rig, SchedConfig::new(1_000_000))
            .scenario(s)
            .into_lockstep();
        let mut applied = Vec::new();
        for _ in 0..200 {
            applied.push(r.step()[0].cmd_applied);
        }
        // 1 rad/s = 1 mrad per tick up to tick 99, then 0.5 mrad per tick.
        assert!((applied[99] - 0.1).abs() < 1e-12, "{}", applied[99]);
        assert!((applied[100] - applied[99] - 0.5e-3).abs() < 1e-12);
        assert!((applied[199] - 0.15).abs() < 1e-12, "{}", applied[199]);
        assert_eq!(r.rig().config(0).unwrap().rate_limit, Some(rate(0.5)));
        // A channel built without position limits refuses a change of them.
        let e = r
            .rig_mut()
            .set_limits(LimitsCommand {
                channel: 0,
                rate_limit: None,
                position_limits: Some(crate::config::PositionLimits {
                    min_rad: -0.1,
                    max_rad: 0.1,
                }),
            })
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "channel 0: has no position limits to change (the rig file sets none)"
        );
    }

    #[test]
    fn out_of_range_channels_are_refused_at_build() {
        let e = Scenario::new(
            vec![ScenarioAction {
                when: When::Tick(3),
                effects: vec![Effect::Release { channel: 2 }],
            }],
            2,
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "scenario action 0: channel 2 is out of range (2 channels)"
        );
    }
}
