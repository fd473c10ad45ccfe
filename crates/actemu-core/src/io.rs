//! The hand-off between transports and the real-time tick.
//!
//! Inputs: each transport thread owns an [`InputWriter`], a latest-value slot
//! (a triple buffer holding the whole per-channel command/TL vector), and
//! publishes whenever it likes; the tick's [`InputSampler`] takes the newest
//! published vector of every writer once per tick and merges them channel by
//! channel, field by field, keeping the freshest arrival. Both sides are
//! wait-free and a torn read is impossible (the tick only ever sees whole
//! published vectors).
//!
//! Polled transports (iceoryx2, whose ports are not `Send`) implement
//! [`TickHook`] instead; the hook runs inside the tick on the real-time
//! thread.
//!
//! Outputs: one wait-free [`rtrb`] ring per consumer ([`output_ring`]), fed
//! whole ticks at a time with optional decimation; a full ring drops the tick
//! and counts it, never waits. Consumers take whole ticks back out with
//! [`OutputReceiver::pop_tick`] into a [`TickBuf`] they allocated once. Every
//! ring obeys one memory cap, [`OUTPUT_RING_MAX_BYTES`] (see
//! [`output_ring_capacity`]).

use crate::channel::{FailureError, LimitsError};
use crate::clock;
use crate::config::{Failure, FailureKind};
use crate::rig::LimitsCommand;
use crate::status::{ChannelStatus, TickTiming};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// One input value with its sequence number and arrival stamp.
///
/// `seq == 0` means "never written". Stamps are CLOCK_MONOTONIC ns when the
/// writer stamps them ([`InputWriter::stage_cmd`]) or whatever the caller
/// gives ([`InputWriter::stage_cmd_with`], lockstep, replay).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Sample {
    /// The value (rad for commands, model torque unit for TL).
    pub value: f64,
    /// The writer's sequence number (≥ 1 once written).
    pub seq: u64,
    /// Arrival stamp, ns.
    pub stamp_ns: u64,
}

impl Sample {
    /// True if `self` should replace `current` when merging writers: it was
    /// written, and it arrived later (or at the same stamp with a higher
    /// sequence number).
    pub fn is_fresher_than(&self, current: &Sample) -> bool {
        self.seq != 0
            && (current.seq == 0
                || self.stamp_ns > current.stamp_ns
                || (self.stamp_ns == current.stamp_ns && self.seq > current.seq))
    }
}

/// One channel's sampled inputs: the command δc and the load torque TL, each
/// with its own sequence number and stamp (they usually come from different
/// writers: flight software and vehicle simulation).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct ChannelInput {
    /// The deflection command δc, rad.
    pub cmd: Sample,
    /// The hinge load torque TL, model torque unit.
    pub load: Sample,
}

/// The sampled inputs of every channel for one tick (sample & hold: a
/// channel nobody wrote keeps its previous value).
#[derive(Debug, Clone, PartialEq)]
pub struct InputFrame {
    channels: Vec<ChannelInput>,
}

impl InputFrame {
    /// A frame of `n_channels` never-written inputs.
    pub fn new(n_channels: usize) -> InputFrame {
        InputFrame {
            channels: vec![ChannelInput::default(); n_channels],
        }
    }
    /// Number of channels.
    pub fn len(&self) -> usize {
        self.channels.len()
    }
    /// True if there are no channels.
    pub fn is_empty(&self) -> bool {
        self.channels.is_empty()
    }
    /// The inputs, by channel index.
    pub fn channels(&self) -> &[ChannelInput] {
        &self.channels
    }
    /// The inputs, writable.
    pub fn channels_mut(&mut self) -> &mut [ChannelInput] {
        &mut self.channels
    }
    /// Replaces channel `ch`'s command if `s` is fresher; false if `ch` is
    /// out of range or `s` is not fresher.
    pub fn offer_cmd(&mut self, ch: usize, s: Sample) -> bool {
        match self.channels.get_mut(ch) {
            Some(c) if s.is_fresher_than(&c.cmd) => {
                c.cmd = s;
                true
            }
            _ => false,
        }
    }
    /// Replaces channel `ch`'s load torque if `s` is fresher.
    pub fn offer_load(&mut self, ch: usize, s: Sample) -> bool {
        match self.channels.get_mut(ch) {
            Some(c) if s.is_fresher_than(&c.load) => {
                c.load = s;
                true
            }
            _ => false,
        }
    }
    /// Sets channel `ch`'s command unconditionally (lockstep drivers, tests).
    pub fn set_cmd(&mut self, ch: usize, value: f64, seq: u64, stamp_ns: u64) {
        if let Some(c) = self.channels.get_mut(ch) {
            c.cmd = Sample {
                value,
                seq,
                stamp_ns,
            };
        }
    }
    /// Sets channel `ch`'s load torque unconditionally.
    pub fn set_load(&mut self, ch: usize, value: f64, seq: u64, stamp_ns: u64) {
        if let Some(c) = self.channels.get_mut(ch) {
            c.load = Sample {
                value,
                seq,
                stamp_ns,
            };
        }
    }
    /// Copies `other` into `self` without allocating (same length required;
    /// extra channels are ignored).
    pub fn copy_from(&mut self, other: &[ChannelInput]) {
        let n = self.channels.len().min(other.len());
        self.channels[..n].copy_from_slice(&other[..n]);
    }
}

/// Why a writer could not stage a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WriteError {
    /// The channel index is out of range.
    #[error("input channel {channel} is out of range (rig has {n_channels} channels)")]
    NoSuchChannel {
        /// The index given.
        channel: usize,
        /// Channels in the rig.
        n_channels: usize,
    },
}

/// Creates input writers (before the run) and turns into the tick's sampler.
#[derive(Debug)]
pub struct InputBus {
    n_channels: usize,
    outputs: Vec<triple_buffer::Output<Vec<ChannelInput>>>,
}

impl InputBus {
    /// A bus for `n_channels` channels and no writer yet.
    pub fn new(n_channels: usize) -> InputBus {
        InputBus {
            n_channels,
            outputs: Vec::new(),
        }
    }
    /// A new writer (one per transport thread). Writers are merged by
    /// freshest arrival per channel and field.
    pub fn writer(&mut self) -> InputWriter {
        let init = vec![ChannelInput::default(); self.n_channels];
        let (input, output) = triple_buffer::triple_buffer(&init);
        self.outputs.push(output);
        InputWriter {
            input,
            master: init,
            next_seq: 1,
        }
    }
    /// The sampler for the real-time thread.
    pub fn into_sampler(self) -> InputSampler {
        InputSampler {
            outputs: self.outputs,
        }
    }
}

/// One transport's latest-value input slot (owned by its thread).
///
/// Stage any number of values, then [`publish`](InputWriter::publish) them
/// all at once; the tick sees either none or all of one publish.
///
/// # Real-time
/// Wait-free and allocation-free (one copy of the channel vector per publish).
pub struct InputWriter {
    input: triple_buffer::Input<Vec<ChannelInput>>,
    master: Vec<ChannelInput>,
    next_seq: u64,
}

impl core::fmt::Debug for InputWriter {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("InputWriter")
            .field("n_channels", &self.master.len())
            .field("next_seq", &self.next_seq)
            .finish()
    }
}

impl InputWriter {
    fn slot(&mut self, ch: usize) -> Result<&mut ChannelInput, WriteError> {
        let n_channels = self.master.len();
        self.master.get_mut(ch).ok_or(WriteError::NoSuchChannel {
            channel: ch,
            n_channels,
        })
    }
    /// Number of channels.
    pub fn n_channels(&self) -> usize {
        self.master.len()
    }
    /// Stages a command for channel `ch`, numbered by this writer and stamped
    /// with CLOCK_MONOTONIC now. Returns the sequence number used.
    pub fn stage_cmd(&mut self, ch: usize, value: f64) -> Result<u64, WriteError> {
        let seq = self.next_seq;
        self.stage_cmd_with(ch, value, seq, clock::now_ns())?;
        Ok(seq)
    }
    /// Stages a load torque for channel `ch`, numbered and stamped now.
    pub fn stage_load(&mut self, ch: usize, value: f64) -> Result<u64, WriteError> {
        let seq = self.next_seq;
        self.stage_load_with(ch, value, seq, clock::now_ns())?;
        Ok(seq)
    }
    /// Stages a command with an explicit sequence number (≥ 1, e.g. from the
    /// wire) and arrival stamp.
    pub fn stage_cmd_with(
        &mut self,
        ch: usize,
        value: f64,
        seq: u64,
        stamp_ns: u64,
    ) -> Result<(), WriteError> {
        self.slot(ch)?.cmd = Sample {
            value,
            seq,
            stamp_ns,
        };
        self.next_seq = self.next_seq.max(seq.saturating_add(1));
        Ok(())
    }
    /// Stages a load torque with an explicit sequence number and stamp.
    pub fn stage_load_with(
        &mut self,
        ch: usize,
        value: f64,
        seq: u64,
        stamp_ns: u64,
    ) -> Result<(), WriteError> {
        self.slot(ch)?.load = Sample {
            value,
            seq,
            stamp_ns,
        };
        self.next_seq = self.next_seq.max(seq.saturating_add(1));
        Ok(())
    }
    /// Makes everything staged so far visible to the tick, atomically.
    pub fn publish(&mut self) {
        self.input.input_buffer_mut().copy_from_slice(&self.master);
        self.input.publish();
    }
}

/// The tick's side of the [`InputBus`]: samples every writer once per tick.
pub struct InputSampler {
    outputs: Vec<triple_buffer::Output<Vec<ChannelInput>>>,
}

impl core::fmt::Debug for InputSampler {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("InputSampler")
            .field("writers", &self.outputs.len())
            .finish()
    }
}

impl InputSampler {
    /// Merges the newest published vector of every writer into `frame`,
    /// keeping per channel and field the freshest sample (sample & hold).
    ///
    /// # Real-time
    /// Wait-free, allocation-free, O(writers × channels).
    pub fn sample(&mut self, frame: &mut InputFrame) {
        for out in &mut self.outputs {
            out.update();
            let buf = out.output_buffer();
            for (ch, s) in buf.iter().enumerate() {
                frame.offer_cmd(ch, s.cmd);
                frame.offer_load(ch, s.load);
            }
        }
    }
}

/// What one tick hands to hooks: the sampled inputs and the statuses.
#[derive(Debug, Clone, Copy)]
pub struct TickFrame<'a> {
    /// Tick index k.
    pub tick: u64,
    /// Model time k·dt, s.
    pub t_s: f64,
    /// Wake latency of this tick, ns (0 in lockstep).
    pub wake_latency_ns: i64,
    /// The sampled inputs, by channel.
    pub inputs: &'a [ChannelInput],
    /// The channel statuses after the step, by channel.
    pub status: &'a [ChannelStatus],
}

/// A transport polled inside the tick on the real-time thread (iceoryx2).
///
/// Hooks are built on the real-time thread by a factory closure, so they need
/// not be `Send`. Both methods must be wait-free and allocation-free.
pub trait TickHook {
    /// Called after the input sampler, before the step: offer fresh inputs
    /// (prefer [`InputFrame::offer_cmd`] so writers merge by freshness).
    fn sample(&mut self, tick: u64, inputs: &mut InputFrame) {
        let _ = (tick, inputs);
    }
    /// Called after the step with the tick's result.
    fn publish(&mut self, frame: &TickFrame<'_>) {
        let _ = frame;
    }
}

/// One item of an output ring: a tick header followed by one record per
/// channel, always pushed together (a consumer never sees half a tick).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OutputRecord {
    /// Starts tick `tick`; `n_channels` channel records follow.
    Tick {
        /// Tick index k.
        tick: u64,
        /// Model time k·dt, s.
        t_s: f64,
        /// Timing of this tick (TET measured up to the hooks' publish).
        timing: TickTiming,
        /// Number of channel records that follow.
        n_channels: u32,
    },
    /// One channel of tick `tick`.
    Channel {
        /// Tick index k.
        tick: u64,
        /// Channel index.
        channel: u32,
        /// The sampled inputs.
        input: ChannelInput,
        /// The status after the step.
        status: ChannelStatus,
    },
}

/// Bytes one [`OutputRecord`] takes in an output ring; a tick of
/// `n` channels takes `n + 1` of them.
pub const OUTPUT_RECORD_BYTES: usize = core::mem::size_of::<OutputRecord>();

/// The most memory one output ring may take, bytes: 64 MiB.
///
/// Rings are allocated at start-up and, under `mlockall`, all of them stay
/// locked in RAM for the whole run, one per consumer (monitor, recorder,
/// ROS 2, CAN). A request sized in seconds of ticks grows with rate ×
/// channels (2 s of a 64-channel 10 kHz rig would be ≈ 160 MB), so
/// [`output_ring`] clamps every request to this cap instead: at 64 channels
/// the cap still holds ≈ 8 600 ticks (0.86 s at 10 kHz), at 8 channels
/// ≈ 62 000 ticks.
pub const OUTPUT_RING_MAX_BYTES: usize = 64 << 20;

/// The capacity, in ticks, that [`output_ring`] gives a request for
/// `want_ticks` ticks of `n_channels` channels: `want_ticks`, raised to 1
/// and lowered so the ring stays within [`OUTPUT_RING_MAX_BYTES`]
/// (`n_channels + 1` records of [`OUTPUT_RECORD_BYTES`] per tick), but never
/// below one tick.
///
/// This is the one sizing rule of every output ring; size requests in ticks
/// (e.g. `ceil(rate_hz · seconds)`) and let this clamp them.
pub fn output_ring_capacity(want_ticks: usize, n_channels: usize) -> usize {
    let tick_bytes = n_channels
        .saturating_add(1)
        .saturating_mul(OUTPUT_RECORD_BYTES);
    let max_ticks = (OUTPUT_RING_MAX_BYTES / tick_bytes).max(1);
    want_ticks.clamp(1, max_ticks)
}

/// The real-time side of an output ring.
pub struct OutputSink {
    producer: rtrb::Producer<OutputRecord>,
    every: u64,
    capacity_ticks: usize,
    dropped: Arc<AtomicU64>,
}

impl core::fmt::Debug for OutputSink {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("OutputSink")
            .field("every", &self.every)
            .field("capacity_ticks", &self.capacity_ticks)
            .finish()
    }
}

/// The consumer side of an output ring (ROS 2, CAN, MCAP recorder threads).
///
/// Take whole ticks with [`pop_tick`](OutputReceiver::pop_tick); the
/// record-by-record [`pop`](OutputReceiver::pop) remains for consumers not
/// yet moved to it (do not mix the two on one ring: `pop_tick` skips the
/// rest of a tick whose header `pop` took).
pub struct OutputReceiver {
    consumer: rtrb::Consumer<OutputRecord>,
    n_channels: usize,
    capacity_ticks: usize,
    dropped: Arc<AtomicU64>,
}

impl core::fmt::Debug for OutputReceiver {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("OutputReceiver")
            .field("n_channels", &self.n_channels)
            .field("capacity_ticks", &self.capacity_ticks)
            .finish()
    }
}

/// A wait-free output ring of `n_channels` channels holding
/// [`output_ring_capacity`]`(capacity_ticks, n_channels)` whole ticks: the
/// request, clamped to the memory cap [`OUTPUT_RING_MAX_BYTES`]. The
/// effective capacity is [`OutputSink::capacity_ticks`] /
/// [`OutputReceiver::capacity_ticks`]. The sink pushes every `every`-th
/// tick (`every` 0 is taken as 1).
///
/// Allocates the ring once, here; pushing and popping never allocate.
pub fn output_ring(
    capacity_ticks: usize,
    n_channels: usize,
    every: u32,
) -> (OutputSink, OutputReceiver) {
    let capacity_ticks = output_ring_capacity(capacity_ticks, n_channels);
    let (producer, consumer) = rtrb::RingBuffer::new(capacity_ticks * (n_channels + 1));
    let dropped = Arc::new(AtomicU64::new(0));
    (
        OutputSink {
            producer,
            every: every.max(1) as u64,
            capacity_ticks,
            dropped: dropped.clone(),
        },
        OutputReceiver {
            consumer,
            n_channels,
            capacity_ticks,
            dropped,
        },
    )
}

impl OutputSink {
    /// Pushes one tick if it is due under the decimation; returns false if
    /// the ring was full (the tick is dropped and counted).
    ///
    /// # Real-time
    /// Wait-free and allocation-free.
    pub fn push_tick(&mut self, frame: &TickFrame<'_>, timing: TickTiming) -> bool {
        if !frame.tick.is_multiple_of(self.every) {
            return true;
        }
        let n = frame.status.len();
        let Ok(chunk) = self.producer.write_chunk_uninit(n + 1) else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        };
        let tick = frame.tick;
        let header = OutputRecord::Tick {
            tick,
            t_s: frame.t_s,
            timing,
            n_channels: n as u32,
        };
        let body = frame
            .inputs
            .iter()
            .zip(frame.status)
            .enumerate()
            .map(|(i, (input, status))| OutputRecord::Channel {
                tick,
                channel: i as u32,
                input: *input,
                status: *status,
            });
        // One commit for header and channels: the consumer sees the whole
        // tick or none of it.
        chunk.fill_from_iter(core::iter::once(header).chain(body));
        true
    }
    /// Ticks dropped so far because the ring was full.
    pub fn dropped_ticks(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
    /// Whole ticks the ring holds (after the memory cap).
    pub fn capacity_ticks(&self) -> usize {
        self.capacity_ticks
    }
}

/// One whole tick taken out of an output ring by
/// [`OutputReceiver::pop_tick`]: the tick index, model time and timing, and
/// every channel's sampled inputs and status after the step.
///
/// The caller owns it and sizes it once with [`TickBuf::new`] (the ring's
/// channel count, [`OutputReceiver::n_channels`]), so draining a ring
/// allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct TickBuf {
    tick: u64,
    t_s: f64,
    timing: TickTiming,
    inputs: Vec<ChannelInput>,
    status: Vec<ChannelStatus>,
}

impl TickBuf {
    /// A buffer for ticks of `n_channels` channels (tick 0, all zero until
    /// the first [`pop_tick`](OutputReceiver::pop_tick)).
    pub fn new(n_channels: usize) -> TickBuf {
        TickBuf {
            tick: 0,
            t_s: 0.0,
            timing: TickTiming::default(),
            inputs: vec![ChannelInput::default(); n_channels],
            status: vec![ChannelStatus::default(); n_channels],
        }
    }
    /// Tick index k.
    pub fn tick(&self) -> u64 {
        self.tick
    }
    /// Model time k·dt, s.
    pub fn t_s(&self) -> f64 {
        self.t_s
    }
    /// Timing of the tick (TET measured up to the hooks' publish).
    pub fn timing(&self) -> TickTiming {
        self.timing
    }
    /// Number of channels of the tick.
    pub fn n_channels(&self) -> usize {
        self.status.len()
    }
    /// The sampled inputs, by channel.
    pub fn inputs(&self) -> &[ChannelInput] {
        &self.inputs
    }
    /// The channel statuses after the step, by channel.
    pub fn status(&self) -> &[ChannelStatus] {
        &self.status
    }
    /// The tick as a [`TickFrame`] (what hooks see), e.g. to push it on.
    pub fn frame(&self) -> TickFrame<'_> {
        TickFrame {
            tick: self.tick,
            t_s: self.t_s,
            wake_latency_ns: self.timing.wake_latency_ns,
            inputs: &self.inputs,
            status: &self.status,
        }
    }
}

impl OutputReceiver {
    /// Takes the oldest whole tick out of the ring into `buf`; false (and
    /// `buf` untouched) if the ring holds no tick.
    ///
    /// A tick is pushed in one commit, so a tick that is visible at all is
    /// complete. If `buf` was made for a different channel count than the
    /// tick's, it is resized to it (the only case that allocates). Channel
    /// records without their header (left behind by [`pop`](Self::pop))
    /// are skipped.
    ///
    /// Wait-free; O(channels).
    pub fn pop_tick(&mut self, buf: &mut TickBuf) -> bool {
        loop {
            let (tick, t_s, timing, n) = match self.consumer.peek() {
                Err(_) => return false,
                Ok(&OutputRecord::Tick {
                    tick,
                    t_s,
                    timing,
                    n_channels,
                }) => (tick, t_s, timing, n_channels as usize),
                Ok(OutputRecord::Channel { .. }) => {
                    let _ = self.consumer.pop();
                    continue;
                }
            };
            // Cannot fail for a tick pushed by `push_tick` (one commit);
            // if it ever did, the header stays and the next call retries.
            let Ok(chunk) = self.consumer.read_chunk(n + 1) else {
                return false;
            };
            if buf.status.len() != n {
                buf.inputs.resize(n, ChannelInput::default());
                buf.status.resize(n, ChannelStatus::default());
            }
            buf.tick = tick;
            buf.t_s = t_s;
            buf.timing = timing;
            let (a, b) = chunk.as_slices();
            for (i, r) in a.iter().chain(b).skip(1).enumerate() {
                if let OutputRecord::Channel { input, status, .. } = r {
                    buf.inputs[i] = *input;
                    buf.status[i] = *status;
                }
            }
            chunk.commit_all();
            return true;
        }
    }
    /// The next record, if any (record by record; prefer
    /// [`pop_tick`](Self::pop_tick)).
    pub fn pop(&mut self) -> Option<OutputRecord> {
        self.consumer.pop().ok()
    }
    /// Channels per tick this ring was made for.
    pub fn n_channels(&self) -> usize {
        self.n_channels
    }
    /// Whole ticks the ring holds (after the memory cap).
    pub fn capacity_ticks(&self) -> usize {
        self.capacity_ticks
    }
    /// Ticks the real-time side dropped because this ring was full.
    pub fn dropped_ticks(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
    /// Whole ticks waiting in the ring now (a consumer's backlog, e.g. to
    /// switch to a cheaper codec before the ring is full). Wait-free.
    pub fn backlog_ticks(&self) -> usize {
        self.consumer.slots() / (self.n_channels + 1)
    }
    /// True once the real-time side is gone.
    pub fn is_abandoned(&self) -> bool {
        self.consumer.is_abandoned()
    }
}

/// What to do to a channel's failures.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum FailureAction {
    /// Activate (or re-parameterise) a failure; onset is the tick it is applied.
    Set(Failure),
    /// Clear one kind of failure.
    Clear(FailureKind),
    /// Clear every failure of the channel.
    ClearAll,
}

/// A failure command for one channel, sent from any thread.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FailureCommand {
    /// Channel index.
    pub channel: u32,
    /// What to do.
    pub action: FailureAction,
}

/// A command for the tick from another thread: a failure command or a
/// run-time limits change ([`crate::Rig::set_limits`]). Both go through
/// the one command queue ([`failure_queue`]), are applied at the start of
/// the next tick and are reported in the failure log and acknowledgements
/// as an [`Applied`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickCommand {
    /// Set or clear a failure.
    Failure(FailureCommand),
    /// Change a channel's rate and/or position limits.
    Limits(LimitsCommand),
}

/// Sends commands to the tick from another thread (wait-free): failure
/// commands ([`send`](Self::send)) and limits changes
/// ([`send_limits`](Self::send_limits)), applied in the order sent.
pub struct FailureSender {
    producer: rtrb::Producer<TickCommand>,
}

impl core::fmt::Debug for FailureSender {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FailureSender").finish()
    }
}

/// The tick's side of the command queue; drained at the start of every tick.
pub struct FailureReceiver {
    pub(crate) consumer: rtrb::Consumer<TickCommand>,
    /// Where the tick reports each command it applied, for a sender that
    /// acknowledges requests with their tick ([`failure_queue_acked`]).
    pub(crate) acks: Option<rtrb::Producer<Applied>>,
}

impl core::fmt::Debug for FailureReceiver {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FailureReceiver").finish()
    }
}

/// A command queue (failure commands and limits changes) of `capacity`
/// commands.
pub fn failure_queue(capacity: usize) -> (FailureSender, FailureReceiver) {
    let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
    (
        FailureSender { producer },
        FailureReceiver {
            consumer,
            acks: None,
        },
    )
}

/// The sender's side of the acknowledgements of a [`failure_queue_acked`]:
/// one [`Applied`] per command the tick applied, in order.
pub struct FailureAcks {
    consumer: rtrb::Consumer<Applied>,
}

impl core::fmt::Debug for FailureAcks {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FailureAcks").finish()
    }
}

impl FailureAcks {
    /// The next acknowledgement, if the tick applied another command.
    pub fn pop(&mut self) -> Option<Applied> {
        self.consumer.pop().ok()
    }
}

/// A command queue of `capacity` commands whose tick reports back the tick
/// each command acted at and the rig's verdict (a control service answers
/// with it). The acknowledgement ring has the same capacity: a sender that
/// waits for its acks before sending more never loses one (the tick drops
/// an ack it has no room for rather than wait).
pub fn failure_queue_acked(capacity: usize) -> (FailureSender, FailureReceiver, FailureAcks) {
    let (tx, mut rx) = failure_queue(capacity);
    let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
    rx.acks = Some(producer);
    (tx, rx, FailureAcks { consumer })
}

impl FailureSender {
    /// Queues a failure command; it takes effect at the next tick that
    /// starts after this call. Gives the command back if the queue is full.
    pub fn send(&mut self, cmd: FailureCommand) -> Result<(), FailureCommand> {
        self.producer
            .push(TickCommand::Failure(cmd))
            .map_err(|_| cmd)
    }
    /// Queues a limits change; it takes effect at the next tick that starts
    /// after this call ([`crate::Rig::set_limits`]). Gives the command back
    /// if the queue is full.
    pub fn send_limits(&mut self, cmd: LimitsCommand) -> Result<(), LimitsCommand> {
        self.producer
            .push(TickCommand::Limits(cmd))
            .map_err(|_| cmd)
    }
}

/// A failure command as the tick applied it: the tick index it acted at
/// (onset) and whether the rig accepted it. Recorders log these so that a
/// replay re-applies on-demand failures at exactly the same tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedFailure {
    /// The tick at whose start the command was applied (it acts from this
    /// tick on).
    pub tick: u64,
    /// The command.
    pub command: FailureCommand,
    /// `Err` if the rig refused it (counted by the rig as well).
    pub result: Result<(), FailureError>,
}

/// A limits change as the tick applied it (like [`AppliedFailure`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedLimits {
    /// The tick at whose start the change was applied.
    pub tick: u64,
    /// The change.
    pub command: LimitsCommand,
    /// `Err` if the rig refused it (nothing changed).
    pub result: Result<(), LimitsError>,
}

/// A command of the command queue (or a scenario's failure command) as the
/// tick applied it: what the failure log and the acknowledgements carry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Applied {
    /// A failure command.
    Failure(AppliedFailure),
    /// A limits change.
    Limits(AppliedLimits),
}

impl Applied {
    /// The tick it acted at.
    pub fn tick(&self) -> u64 {
        match self {
            Applied::Failure(a) => a.tick,
            Applied::Limits(a) => a.tick,
        }
    }
}

impl From<AppliedFailure> for Applied {
    fn from(a: AppliedFailure) -> Applied {
        Applied::Failure(a)
    }
}

impl From<AppliedLimits> for Applied {
    fn from(a: AppliedLimits) -> Applied {
        Applied::Limits(a)
    }
}

/// The real-time side of a failure log ([`failure_log`]).
pub struct FailureLogSink {
    producer: rtrb::Producer<Applied>,
    dropped: Arc<AtomicU64>,
}

impl core::fmt::Debug for FailureLogSink {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FailureLogSink").finish()
    }
}

/// The consumer side of a failure log (the MCAP recorder's thread).
pub struct FailureLogReceiver {
    consumer: rtrb::Consumer<Applied>,
    dropped: Arc<AtomicU64>,
}

impl core::fmt::Debug for FailureLogReceiver {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("FailureLogReceiver").finish()
    }
}

/// A wait-free log of `capacity` applied commands (failure commands and
/// limits changes): the executive pushes every command it drains from its
/// command queues
/// ([`Executive::failure_log`](crate::Executive::failure_log)); a full log
/// drops the entry and counts it.
pub fn failure_log(capacity: usize) -> (FailureLogSink, FailureLogReceiver) {
    let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
    let dropped = Arc::new(AtomicU64::new(0));
    (
        FailureLogSink {
            producer,
            dropped: dropped.clone(),
        },
        FailureLogReceiver { consumer, dropped },
    )
}

impl FailureLogSink {
    /// Pushes one entry; false (and counted) if the log is full.
    ///
    /// # Real-time
    /// Wait-free and allocation-free.
    pub fn push(&mut self, entry: impl Into<Applied>) -> bool {
        if self.producer.push(entry.into()).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        true
    }
}

impl FailureLogReceiver {
    /// The next entry, if any.
    pub fn pop(&mut self) -> Option<Applied> {
        self.consumer.pop().ok()
    }
    /// Entries dropped because the log was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
    /// True once the real-time side is gone.
    pub fn is_abandoned(&self) -> bool {
        self.consumer.is_abandoned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writers_merge_by_freshest_arrival_per_field() {
        let mut bus = InputBus::new(2);
        let mut fsw = bus.writer();
        let mut sim = bus.writer();
        let mut sampler = bus.into_sampler();
        let mut frame = InputFrame::new(2);
        fsw.stage_cmd_with(0, 0.1, 1, 100).unwrap();
        sim.stage_load_with(0, 5.0, 1, 90).unwrap();
        sim.stage_cmd_with(1, 0.2, 1, 50).unwrap();
        fsw.publish();
        sim.publish();
        sampler.sample(&mut frame);
        assert_eq!(frame.channels()[0].cmd.value, 0.1);
        assert_eq!(frame.channels()[0].load.value, 5.0);
        assert_eq!(frame.channels()[1].cmd.value, 0.2);
        // An older arrival from another writer does not override.
        sim.stage_cmd_with(0, 9.0, 2, 80).unwrap();
        sim.publish();
        sampler.sample(&mut frame);
        assert_eq!(frame.channels()[0].cmd.value, 0.1);
        // A newer one does.
        sim.stage_cmd_with(0, 0.3, 3, 120).unwrap();
        sim.publish();
        sampler.sample(&mut frame);
        assert_eq!(frame.channels()[0].cmd.value, 0.3);
        assert_eq!(frame.channels()[0].cmd.seq, 3);
    }

    #[test]
    fn unpublished_stages_are_not_seen() {
        let mut bus = InputBus::new(1);
        let mut w = bus.writer();
        let mut sampler = bus.into_sampler();
        let mut frame = InputFrame::new(1);
        w.stage_cmd(0, 0.5).unwrap();
        sampler.sample(&mut frame);
        assert_eq!(frame.channels()[0].cmd.seq, 0);
        w.publish();
        sampler.sample(&mut frame);
        assert_eq!(frame.channels()[0].cmd.value, 0.5);
        assert_eq!(
            w.stage_cmd(3, 0.0),
            Err(WriteError::NoSuchChannel {
                channel: 3,
                n_channels: 1
            })
        );
    }

    #[test]
    fn full_output_ring_drops_whole_ticks_and_counts_them() {
        let (mut sink, mut rx) = output_ring(2, 3, 1);
        let inputs = [ChannelInput::default(); 3];
        let status = [ChannelStatus::default(); 3];
        for tick in 0..5 {
            let f = TickFrame {
                tick,
                t_s: 0.0,
                wake_latency_ns: 0,
                inputs: &inputs,
                status: &status,
            };
            sink.push_tick(&f, TickTiming::default());
        }
        assert_eq!(rx.dropped_ticks(), 3);
        let mut headers = 0;
        let mut channels = 0;
        while let Some(r) = rx.pop() {
            match r {
                OutputRecord::Tick { .. } => headers += 1,
                OutputRecord::Channel { .. } => channels += 1,
            }
        }
        assert_eq!((headers, channels), (2, 6));
    }

    #[test]
    fn failure_log_records_each_applied_command_with_its_tick_and_result() {
        use crate::testing::servo_with_float;
        use crate::{ChannelConfig, Executive, RigBuilder, SchedConfig};
        let rig = RigBuilder::new(1e-3)
            .channel(ChannelConfig::default(), servo_with_float(1e-3, 60.0))
            .build()
            .unwrap();
        let (mut tx, rx) = failure_queue(4);
        let (sink, mut log) = failure_log(4);
        let mut ls = Executive::new(rig, SchedConfig::new(1_000_000))
            .failures(rx)
            .failure_log(sink)
            .into_lockstep();
        ls.run(3);
        tx.send(FailureCommand {
            channel: 0,
            action: FailureAction::Set(Failure::Stuck),
        })
        .unwrap();
        tx.send(FailureCommand {
            channel: 5,
            action: FailureAction::ClearAll,
        })
        .unwrap();
        ls.run(2);
        let Some(Applied::Failure(a)) = log.pop() else {
            panic!("a failure first")
        };
        assert_eq!((a.tick, a.command.channel, a.result), (3, 0, Ok(())));
        let Some(Applied::Failure(b)) = log.pop() else {
            panic!("then the second")
        };
        assert_eq!(b.tick, 3);
        assert!(b.result.is_err());
        assert!(log.pop().is_none());
        assert_eq!(log.dropped(), 0);
    }

    #[test]
    fn decimation_pushes_every_nth_tick() {
        let (mut sink, mut rx) = output_ring(16, 1, 4);
        let inputs = [ChannelInput::default(); 1];
        let status = [ChannelStatus::default(); 1];
        for tick in 0..12 {
            let f = TickFrame {
                tick,
                t_s: 0.0,
                wake_latency_ns: 0,
                inputs: &inputs,
                status: &status,
            };
            sink.push_tick(&f, TickTiming::default());
        }
        let mut ticks = Vec::new();
        while let Some(r) = rx.pop() {
            if let OutputRecord::Tick { tick, .. } = r {
                ticks.push(tick);
            }
        }
        assert_eq!(ticks, [0, 4, 8]);
    }

    #[test]
    fn backlog_counts_the_whole_ticks_waiting_in_the_ring() {
        let (mut sink, mut rx) = output_ring(16, 3, 1);
        assert_eq!(rx.backlog_ticks(), 0);
        for k in 0..5 {
            assert!(push(&mut sink, k, 3));
        }
        assert_eq!(rx.backlog_ticks(), 5);
        let mut buf = TickBuf::new(3);
        assert!(rx.pop_tick(&mut buf));
        assert_eq!(rx.backlog_ticks(), 4);
    }

    fn push(sink: &mut OutputSink, k: u64, n: usize) -> bool {
        let (inputs, status) = tick_of(k, n);
        let f = TickFrame {
            tick: k,
            t_s: k as f64 * 1e-3,
            wake_latency_ns: k as i64,
            inputs: &inputs,
            status: &status,
        };
        sink.push_tick(&f, timing_of(k))
    }

    fn timing_of(k: u64) -> TickTiming {
        TickTiming {
            wake_latency_ns: k as i64,
            tet_ns: 10 * k,
            overruns: k / 2,
            stamp_ns: 0,
        }
    }

    /// Tick `k` of `n` channels, distinct in every field.
    fn tick_of(k: u64, n: usize) -> (Vec<ChannelInput>, Vec<ChannelStatus>) {
        (0..n)
            .map(|ch| {
                let x = (k * 10 + ch as u64) as f64;
                let input = ChannelInput {
                    cmd: Sample {
                        value: x,
                        seq: k + 1,
                        stamp_ns: 100 * k,
                    },
                    load: Sample {
                        value: -x,
                        seq: k + 2,
                        stamp_ns: 100 * k + 1,
                    },
                };
                let status = ChannelStatus {
                    cmd_applied: x,
                    load_torque: -x,
                    delta: x + 0.5,
                    delta_dot: x + 0.25,
                    delta_ddot: x + 0.125,
                    last_seq: k + 1,
                    flags: crate::Flags(ch as u32),
                    _reserved: 0,
                };
                (input, status)
            })
            .unzip()
    }

    fn assert_tick(buf: &TickBuf, k: u64, n: usize) {
        let (inputs, status) = tick_of(k, n);
        assert_eq!(buf.tick(), k);
        assert_eq!(buf.t_s(), k as f64 * 1e-3);
        assert_eq!(buf.timing(), timing_of(k));
        assert_eq!(buf.inputs(), inputs.as_slice(), "inputs of tick {k}");
        assert_eq!(buf.status(), status.as_slice(), "status of tick {k}");
    }

    #[test]
    fn pop_tick_returns_every_tick_whole_and_in_order_across_ring_wraps() {
        let n = 3;
        let (mut sink, mut rx) = output_ring(4, n, 1);
        assert_eq!((rx.n_channels(), rx.capacity_ticks()), (n, 4));
        let mut buf = TickBuf::new(n);
        assert!(!rx.pop_tick(&mut buf), "an empty ring has no tick");
        // A one-channel tick first shifts every later tick by two records,
        // so that some of them straddle the ring's end.
        assert!(push(&mut sink, 100, 1));
        assert!(rx.pop_tick(&mut buf));
        assert_tick(&buf, 100, 1);
        let mut next = 0;
        for k in 0..30u64 {
            assert!(push(&mut sink, k, n));
            if k % 2 == 1 {
                for _ in 0..2 {
                    assert!(rx.pop_tick(&mut buf));
                    assert_tick(&buf, next, n);
                    next += 1;
                }
            }
        }
        while rx.pop_tick(&mut buf) {
            assert_tick(&buf, next, n);
            next += 1;
        }
        assert_eq!((next, rx.dropped_ticks()), (30, 0));
        let f = buf.frame();
        assert_eq!((f.tick, f.wake_latency_ns, f.status.len()), (29, 29, n));
    }

    #[test]
    fn full_ring_drops_whole_ticks_counts_them_and_pop_tick_sees_only_whole_ones() {
        let n = 2;
        let (mut sink, mut rx) = output_ring(3, n, 1);
        // No consumer: the push returns at once with false, never waits.
        let pushed: Vec<bool> = (0..6).map(|k| push(&mut sink, k, n)).collect();
        assert_eq!(pushed, [true, true, true, false, false, false]);
        assert_eq!((sink.dropped_ticks(), rx.dropped_ticks()), (3, 3));
        let mut buf = TickBuf::new(n);
        for k in 0..3 {
            assert!(rx.pop_tick(&mut buf));
            assert_tick(&buf, k, n);
        }
        assert!(!rx.pop_tick(&mut buf));
        // Room again: the next tick goes in whole.
        assert!(push(&mut sink, 6, n));
        assert!(rx.pop_tick(&mut buf));
        assert_tick(&buf, 6, n);
    }

    #[test]
    fn pop_tick_honours_decimation_and_skips_records_left_by_pop() {
        let n = 2;
        let (mut sink, mut rx) = output_ring(16, n, 3);
        for k in 0..10 {
            push(&mut sink, k, n);
        }
        // A header taken record by record leaves its channels behind;
        // pop_tick skips them to the next whole tick.
        assert!(matches!(rx.pop(), Some(OutputRecord::Tick { tick: 0, .. })));
        let mut buf = TickBuf::new(n);
        let mut ticks = Vec::new();
        while rx.pop_tick(&mut buf) {
            assert_tick(&buf, buf.tick(), n);
            ticks.push(buf.tick());
        }
        assert_eq!(ticks, [3, 6, 9]);
    }

    #[test]
    fn pop_tick_resizes_a_buffer_made_for_another_channel_count() {
        let (mut sink, mut rx) = output_ring(4, 3, 1);
        push(&mut sink, 5, 3);
        let mut buf = TickBuf::new(1);
        assert!(rx.pop_tick(&mut buf));
        assert_eq!(buf.n_channels(), 3);
        assert_tick(&buf, 5, 3);
    }

    #[test]
    fn ring_capacity_is_the_request_clamped_to_the_memory_cap() {
        let tick_bytes = |n: usize| (n + 1) * OUTPUT_RECORD_BYTES;
        assert_eq!(output_ring_capacity(0, 4), 1);
        assert_eq!(output_ring_capacity(1000, 4), 1000);
        // 2 s of a 64-channel 10 kHz rig does not fit; the cap's worth does.
        let cap = output_ring_capacity(20_000, 64);
        assert!(cap < 20_000);
        assert!(cap * tick_bytes(64) <= OUTPUT_RING_MAX_BYTES);
        assert!((cap + 1) * tick_bytes(64) > OUTPUT_RING_MAX_BYTES);
        // A tick bigger than the cap still gets one slot.
        let huge = OUTPUT_RING_MAX_BYTES / OUTPUT_RECORD_BYTES;
        assert_eq!(output_ring_capacity(10, huge), 1);
        // The ring itself is made with, and reports, the clamped capacity
        // (the allocation is never touched here, so it costs no memory).
        let (sink, rx) = output_ring(usize::MAX / 2, 64, 1);
        assert_eq!((sink.capacity_ticks(), rx.capacity_ticks()), (cap, cap));
    }
}
