//! The rig's tick with the plants of one kernel size stepped together.
//!
//! [`Lanes::build`] groups the channels whose plants share a fixed-size
//! kernel into [`PlantBatch`]es once, when the rig is built; [`Lanes::step`]
//! then runs a tick in three passes: every channel's command path (stages
//! 1–10, or the whole step for a channel in no batch), one batched plant
//! step per kernel size, and every batched channel's stages after the plant.
//! Each channel keeps its own [`Plant`] with its state (the first pass
//! copies it into the batch's lanes, the last one back), so the stops,
//! `stuck`, the plant guard and [`crate::Rig::state`] work on it exactly as
//! without batching, and every
//! output bit is the one-by-one step's (`PlantBatch` forms each lane's sums
//! in [`Plant::step`]'s order). A `stuck` channel's lane is stepped but its
//! result dropped, so its state stays latched; the `float` variant is a
//! per-lane switch of coefficients inside the batch. A physical-mode
//! channel, a flat (more than 12 states) one and one whose kernel size has
//! too few channels step alone, as every channel did before batching.
//!
//! Measured in `bench/plant_step.rs` ("Rig scaling").

use crate::channel::Channel;
use crate::io::{ChannelInput, InputFrame};
use crate::plant::{LaneIo, Plant, PlantBatch};
use crate::status::ChannelStatus;

/// The fewest channels of one kernel size that are batched: one full
/// chunk of lanes. A batch of two pays for four lanes of work and the
/// copies in and out, and was slower than stepping the two alone in
/// `bench/plant_step.rs` (mixed rig of 2 channels: 17.0 against 13.1 ns per
/// bare channel-step); from four lanes on the full-chain channel was level
/// or faster (a bare 4-state channel up to 2.2 ns slower; leaving the
/// 4-state kernel out removed that but cost the full chain 1–6 % on the
/// 256-channel mixed rig, the case batching is for).
const MIN_BATCH: usize = 4;

/// The channels of one kernel size and the per-lane buffers of their
/// batched step (allocated at build, reused every tick).
#[derive(Debug, Clone)]
struct ChannelBatch {
    plants: PlantBatch,
    /// Lane `i` is channel `members[i]`.
    members: Vec<usize>,
    io: LaneIo,
    float: Vec<bool>,
    stepped: Vec<bool>,
}

/// A channel's place in a batch.
#[derive(Debug, Clone, Copy)]
struct Lane {
    batch: u32,
    lane: u32,
}

/// Which channels are stepped in which batch.
#[derive(Debug, Clone)]
pub(crate) struct Lanes {
    batches: Vec<ChannelBatch>,
    /// Per channel: its lane, or `None` to step it alone.
    lane_of: Vec<Option<Lane>>,
}

impl Lanes {
    /// Groups `channels` by kernel size (a 3-state plant runs the 4-state
    /// kernel, so 3 and 4 states share a batch). A channel with no
    /// fixed-size kernel, or whose size has fewer than [`MIN_BATCH`]
    /// channels, steps alone; with `batching` off, every channel does.
    pub(crate) fn build(channels: &[Channel], batching: bool) -> Lanes {
        let mut lane_of = vec![None; channels.len()];
        let mut batches = Vec::new();
        if !batching {
            return Lanes { batches, lane_of };
        }
        let sizes = |ch: &Channel| ch.batchable_plant().and_then(Plant::kernel_states);
        let mut done = vec![false; channels.len()];
        for first in 0..channels.len() {
            let Some(size) = sizes(&channels[first]).filter(|_| !done[first]) else {
                continue;
            };
            let members: Vec<usize> = (first..channels.len())
                .filter(|&i| !done[i] && sizes(&channels[i]) == Some(size))
                .collect();
            for &i in &members {
                done[i] = true;
            }
            if members.len() < MIN_BATCH {
                continue;
            }
            let plants: Vec<&Plant> = members
                .iter()
                .filter_map(|&i| channels[i].batchable_plant())
                .collect();
            let Ok(plants) = PlantBatch::of(&plants) else {
                // Same kernel size by construction; stepping alone is the
                // safe answer should that ever not hold.
                continue;
            };
            for (lane, &i) in members.iter().enumerate() {
                lane_of[i] = Some(Lane {
                    batch: batches.len() as u32,
                    lane: lane as u32,
                });
            }
            let n = members.len();
            batches.push(ChannelBatch {
                io: LaneIo::new(&plants),
                plants,
                members,
                float: vec![false; n],
                stepped: vec![false; n],
            });
        }
        Lanes { batches, lane_of }
    }

    /// Channels stepped in a batch.
    pub(crate) fn batched(&self) -> usize {
        self.batches.iter().map(|b| b.members.len()).sum()
    }

    /// Steps every channel once at tick `k` (channel `i` with input `i`
    /// of `inputs`, or none beyond its length), status `i` to `status[i]`.
    ///
    /// # Real-time
    /// Allocation-free and lock-free.
    pub(crate) fn step(
        &mut self,
        channels: &mut [Channel],
        k: u64,
        inputs: &InputFrame,
        status: &mut [ChannelStatus],
    ) {
        let none = ChannelInput::default();
        for (i, (ch, st)) in channels.iter_mut().zip(status.iter_mut()).enumerate() {
            let input = inputs.channels().get(i).unwrap_or(&none);
            match self.lane_of[i] {
                None => ch.step(i, k, input, st),
                Some(Lane { batch, lane }) => {
                    let p = ch.step_before_batch(i, k, input, st);
                    let b = &mut self.batches[batch as usize];
                    let lane = lane as usize;
                    b.io.set(lane, p.u, ch.plant().kernel_state());
                    b.float[lane] = p.float;
                    b.stepped[lane] = ch.steps_plant();
                }
            }
        }
        for b in &mut self.batches {
            b.plants.step_plants(&mut b.io, &b.float);
            for (lane, &i) in b.members.iter().enumerate() {
                let ch = &mut channels[i];
                let y = if b.stepped[lane] {
                    b.io.get(lane, ch.plant_mut().kernel_state_mut())
                } else {
                    b.io.output(lane)
                };
                ch.step_after_batch(y, &mut status[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::{physical_servo, random_model, servo_with_float};
    use crate::*;

    const DT: f64 = 1e-3;
    const N: usize = 29;

    /// Every stage and every failure kind somewhere: stops tight enough to
    /// be hit (every other channel), sensor noise, a float timeout, and scheduled `stuck`,
    /// `float`, `hardover` and `intermittent` episodes that start and end.
    fn config(i: usize) -> ChannelConfig {
        let failure = match i % 6 {
            0 => Failure::Stuck,
            1 => Failure::Float,
            2 => Failure::Hardover(HardoverDir::Max),
            3 => Failure::Intermittent {
                start_probability: 0.05,
                min_ticks: 1,
                max_ticks: 4,
            },
            4 => Failure::Drift { rate_rad_s: 0.5 },
            _ => Failure::Delayed { extra_ticks: 1 },
        };
        ChannelConfig {
            name: format!("ch{i}"),
            deadband: Some(Deadband { width_rad: 1e-4 }),
            bias_rad: 1e-3,
            rate_limit: Some(RateLimit {
                up_rad_s: 20.0,
                down_rad_s: 15.0,
            }),
            delay: TransportDelay {
                ticks: (i % 3) as u32,
                max_extra_ticks: 1,
            },
            // On every other channel: the plant guard needs a δ the stops
            // do not hold.
            stops: i.is_multiple_of(2).then_some(Stops {
                min_rad: -0.05,
                max_rad: 0.05,
            }),
            sensor: Sensor {
                delta: SensorStage {
                    bias: 0.0,
                    noise_std: 1e-4,
                    quantum: 1e-5,
                },
                ..Default::default()
            },
            timeout: Some(CommandTimeout {
                after_s: 0.02,
                action: TimeoutAction::Float,
            }),
            failures: vec![ScheduledFailure {
                failure,
                start: Trigger::Tick(100 + 7 * i as u64),
                end: Some(Trigger::Tick(300 + 11 * i as u64)),
            }],
            ..Default::default()
        }
    }

    /// Mixed sizes: 3-state servos and random models with the 4-state ones
    /// (one kernel), 6, 8 and 12 states; stepped alone: a lone 5-state
    /// plant, flat 14-state ones and a physical-mode servo.
    fn spec(i: usize) -> ChannelPlantSpec {
        if i == 12 {
            return physical_servo(DT, 45.0, Nonlinearities::default()).into();
        }
        match i % 7 {
            0 => servo_with_float(DT, 40.0 + i as f64),
            1 => random_model(4, DT, i as u64),
            2 => random_model(6, DT, i as u64),
            3 => random_model(8, DT, i as u64),
            4 => random_model(12, DT, i as u64),
            5 if i == 5 => random_model(5, DT, i as u64),
            5 => random_model(14, DT, i as u64),
            _ => random_model(3, DT, i as u64),
        }
        .into()
    }

    fn rig(batching: bool) -> Rig {
        let mut b = RigBuilder::new(DT).seed(3).batching(batching);
        for i in 0..N {
            b = b.channel(config(i), spec(i));
        }
        b.build().unwrap()
    }

    fn bits(s: &ChannelStatus) -> [u64; 8] {
        [
            s.cmd_applied.to_bits(),
            s.load_torque.to_bits(),
            s.delta.to_bits(),
            s.delta_dot.to_bits(),
            s.delta_ddot.to_bits(),
            s.last_seq,
            s.flags.0 as u64,
            s._reserved as u64,
        ]
    }

    /// The batched tick against every channel stepped alone, bit for bit
    /// in every status and state, through saturation at the stops, the
    /// float timeout (gaps in the commands), scheduled and commanded
    /// failures, a plant-guard restart and a state set between ticks.
    #[test]
    fn batched_rig_is_bit_identical_to_every_channel_stepped_alone() {
        let (mut a, mut b) = (rig(true), rig(false));
        assert_eq!(b.batched_channels(), 0);
        // Kernel 4 (3 + 4 states), 6, 8 and 12; not the lone 5, the flat
        // 14 or the physical servo.
        assert_eq!(a.batched_channels(), N - 1 - 3);
        let mut f = InputFrame::new(N);
        let mut rng = crate::rng::Rng::seed_from(11);
        for k in 0..2000u64 {
            for ch in 0..N {
                // Commands stop for a while now and then (the float timeout).
                if !(400..440).contains(&((k + 13 * ch as u64) % 700)) {
                    f.set_cmd(ch, 0.2 * (2.0 * rng.uniform() - 1.0), k + 1, k);
                }
                // A load so large it sends δ beyond the guard once.
                let load = if k == 1200 && ch % 4 == 1 {
                    1e200
                } else {
                    rng.gaussian()
                };
                f.set_load(ch, load, k + 1, k);
            }
            if k == 500 {
                for r in [&mut a, &mut b] {
                    r.set_failure(16, Failure::Stuck).unwrap();
                    r.set_failure(9, Failure::Float).unwrap();
                }
            }
            if k == 700 {
                for r in [&mut a, &mut b] {
                    r.clear_all_failures(16).unwrap();
                    r.clear_all_failures(9).unwrap();
                    let x = vec![0.01; r.state(10).unwrap().len()];
                    assert!(r.set_state(10, &x));
                }
            }
            let (sa, sb) = (a.step(&f).to_vec(), b.step(&f).to_vec());
            for ch in 0..N {
                assert_eq!(bits(&sa[ch]), bits(&sb[ch]), "tick {k}, channel {ch}");
                let (xa, xb) = (a.state(ch).unwrap(), b.state(ch).unwrap());
                assert_eq!(
                    xa.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    xb.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                    "state, tick {k}, channel {ch}"
                );
            }
        }
        // The run went through what it is meant to cover.
        let total = |r: &Rig, f: fn(&ChannelCounters) -> u64| {
            (0..N).map(|ch| f(&r.counters(ch).unwrap())).sum::<u64>()
        };
        assert!(total(&a, |c| c.saturated_ticks) > 0);
        assert!(total(&a, |c| c.stale_ticks) > 0);
        assert!(total(&a, |c| c.plant_fault_ticks) > 0);
        assert!(total(&a, |c| c.failure_ticks) > 0);
        assert!(total(&a, |c| c.dropouts) > 0);
    }
}
