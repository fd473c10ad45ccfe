//! The SocketCAN port: an RX task (frames → staged commands and load
//! torques) and a TX task (output ring → state frames) on the runner's
//! tokio runtime.

use crate::config::{CanConfig, CanConfigError, CanMode};
use crate::link::{self, FrameRx, Received, send_frames};
use crate::rx::{FrameKind, RxAction, RxDecoder, RxFrame};
use crate::wire::{
    self, CounterTracker, FD_ACTUATORS_PER_FRAME, RejectClass, STATE_RECORD_LEN, StateValues,
    WireFlags,
};
use actemu_core::{ChannelStatus, Flags, InputWriter, OutputReceiver, TickBuf};
use socketcan::CanFilter;
use std::io;
use std::os::fd::OwnedFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::Notify;

/// Why the port could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CanOpenError {
    /// The `[can]` section is invalid.
    #[error(transparent)]
    Config(#[from] CanConfigError),
    /// `names` does not match the input writer's channels.
    #[error("{names} actuator names for {channels} input channels")]
    Names {
        /// Names given.
        names: usize,
        /// Channels of the input writer.
        channels: usize,
    },
    /// `dt_s` is not finite and > 0.
    #[error("dt_s must be finite and > 0 (got {0})")]
    Dt(f64),
    /// The interface does not exist.
    #[error("can interface {interface:?} does not exist")]
    NoSuchInterface {
        /// The interface.
        interface: String,
    },
    /// This kernel has no SocketCAN (`socket(AF_CAN)` fails with EAFNOSUPPORT).
    #[error("can interface {interface:?}: this kernel has no SocketCAN (AF_CAN unsupported)")]
    NoSocketCan {
        /// The interface.
        interface: String,
    },
    /// Any other socket error.
    #[error("can interface {interface:?}: {what}: os error {errno}")]
    Socket {
        /// The interface.
        interface: String,
        /// What failed.
        what: &'static str,
        /// errno.
        errno: i32,
    },
}

/// Rejected frames of one actuator, by class.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RejectCounts {
    /// [`RejectClass::Dlc`].
    pub dlc: u64,
    /// [`RejectClass::Counter`].
    pub counter: u64,
    /// [`RejectClass::OutOfRange`].
    pub out_of_range: u64,
    /// [`RejectClass::Invalid`].
    pub invalid: u64,
    /// [`RejectClass::Fd`].
    pub fd: u64,
}

impl RejectCounts {
    /// All classes.
    pub fn total(&self) -> u64 {
        self.dlc + self.counter + self.out_of_range + self.invalid + self.fd
    }

    /// The count of one class.
    pub fn get(&self, class: RejectClass) -> u64 {
        match class {
            RejectClass::Dlc => self.dlc,
            RejectClass::Counter => self.counter,
            RejectClass::OutOfRange => self.out_of_range,
            RejectClass::Invalid => self.invalid,
            RejectClass::Fd => self.fd,
        }
    }
}

/// Counters of one actuator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ActuatorStats {
    /// Command frames staged (mode ACTIVE).
    pub commands: u64,
    /// Load-torque frames staged.
    pub loads: u64,
    /// Command frames accepted in mode HOLD (the last command staged again).
    pub holds: u64,
    /// Command and load frames lost: rolling-counter steps that never
    /// arrived ([`crate::Accepted::lost`]).
    pub lost: u64,
    /// Rejected command and load frames, by class.
    pub rejected: RejectCounts,
}

/// The port's counters, for the status line and the log.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CanStats {
    /// Frames read (after the kernel's id filter).
    pub frames_rx: u64,
    /// Frames with ids the protocol does not use, or remote/error frames.
    pub ignored: u64,
    /// State frames sent.
    pub frames_tx: u64,
    /// State frames dropped on a full TX queue (ENOBUFS / EAGAIN).
    pub tx_nobufs: u64,
    /// Other send errors (e.g. ENETDOWN).
    pub tx_errors: u64,
    /// Receive errors (e.g. ENETDOWN when the interface goes down).
    pub rx_errors: u64,
    /// Times the interface was seen going down (RX or TX side).
    pub iface_down: u64,
    /// Whether the interface currently works (last RX/TX succeeded).
    pub iface_up: bool,
    /// Ticks the output ring dropped (the TX task fell behind).
    pub dropped_ticks: u64,
    /// Ticks published (state frames built).
    pub ticks_published: u64,
    /// Per actuator, config order.
    pub actuators: Vec<ActuatorStats>,
}

impl CanStats {
    /// Rejected frames of all actuators.
    pub fn rejected(&self) -> u64 {
        self.actuators.iter().map(|a| a.rejected.total()).sum()
    }
}

#[derive(Default)]
struct ActCounters {
    commands: AtomicU64,
    loads: AtomicU64,
    holds: AtomicU64,
    lost: AtomicU64,
    rejected: [AtomicU64; RejectClass::ALL.len()],
    reject_flag: AtomicU32,
}

#[derive(Default)]
struct Shared {
    frames_rx: AtomicU64,
    ignored: AtomicU64,
    frames_tx: AtomicU64,
    tx_nobufs: AtomicU64,
    tx_errors: AtomicU64,
    rx_errors: AtomicU64,
    iface_down: AtomicU64,
    rx_down: AtomicBool,
    tx_down: AtomicBool,
    dropped_ticks: AtomicU64,
    ticks_published: AtomicU64,
    acts: Vec<ActCounters>,
    stop: AtomicBool,
    notify: Notify,
}

/// The running port. Dropping it stops the tasks (as [`CanPortHandle::shutdown`]).
#[derive(Debug)]
pub struct CanPortHandle {
    shared: Arc<Shared>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl core::fmt::Debug for Shared {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Shared")
            .field("actuators", &self.acts.len())
            .finish()
    }
}

impl CanPortHandle {
    /// A snapshot of the counters.
    pub fn stats(&self) -> CanStats {
        let s = &self.shared;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        CanStats {
            frames_rx: l(&s.frames_rx),
            ignored: l(&s.ignored),
            frames_tx: l(&s.frames_tx),
            tx_nobufs: l(&s.tx_nobufs),
            tx_errors: l(&s.tx_errors),
            rx_errors: l(&s.rx_errors),
            iface_down: l(&s.iface_down),
            iface_up: !s.rx_down.load(Ordering::Relaxed) && !s.tx_down.load(Ordering::Relaxed),
            dropped_ticks: l(&s.dropped_ticks),
            ticks_published: l(&s.ticks_published),
            actuators: s
                .acts
                .iter()
                .map(|a| ActuatorStats {
                    commands: l(&a.commands),
                    loads: l(&a.loads),
                    holds: l(&a.holds),
                    lost: l(&a.lost),
                    rejected: RejectCounts {
                        dlc: l(&a.rejected[RejectClass::Dlc.index()]),
                        counter: l(&a.rejected[RejectClass::Counter.index()]),
                        out_of_range: l(&a.rejected[RejectClass::OutOfRange.index()]),
                        invalid: l(&a.rejected[RejectClass::Invalid.index()]),
                        fd: l(&a.rejected[RejectClass::Fd.index()]),
                    },
                })
                .collect(),
        }
    }

    /// Whether both tasks have ended (after shutdown, or when the output
    /// ring was abandoned: the TX task ends then, and stops the RX task).
    pub fn is_finished(&self) -> bool {
        self.tasks.iter().all(|t| t.is_finished())
    }

    /// Stops both tasks (they end at their next wake-up, within one tick
    /// period or 100 ms) and returns the final counters. Does not block
    /// the runtime; waits up to 1 s for the tasks.
    pub fn shutdown(self) -> CanStats {
        stop_tasks(&self.shared.stop, &self.shared.notify, &self.tasks);
        self.stats()
    }
}

impl Drop for CanPortHandle {
    fn drop(&mut self) {
        signal_stop(&self.shared.stop, &self.shared.notify);
    }
}

/// Raises a port's stop flag and wakes its tasks (they end at their next
/// wake-up).
pub(crate) fn signal_stop(stop: &AtomicBool, notify: &Notify) {
    stop.store(true, Ordering::Relaxed);
    notify.notify_waiters();
}

/// [`signal_stop`], then waits up to 1 s (without blocking the runtime)
/// for `tasks` to end.
pub(crate) fn stop_tasks(
    stop: &AtomicBool,
    notify: &Notify,
    tasks: &[tokio::task::JoinHandle<()>],
) {
    signal_stop(stop, notify);
    for _ in 0..100 {
        if tasks.iter().all(|t| t.is_finished()) {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

pub(crate) fn open_error(interface: &str, what: &'static str, e: &io::Error) -> CanOpenError {
    match e.raw_os_error() {
        Some(libc::ENODEV) | Some(libc::ENXIO) => CanOpenError::NoSuchInterface {
            interface: interface.into(),
        },
        Some(libc::EAFNOSUPPORT) => CanOpenError::NoSocketCan {
            interface: interface.into(),
        },
        errno => CanOpenError::Socket {
            interface: interface.into(),
            what,
            errno: errno.unwrap_or(0),
        },
    }
}

fn id_filter(cfg: &CanConfig, id: u32) -> CanFilter {
    // Exact match on id, frame format (EFF) and data (not remote) frames.
    if cfg.extended() {
        CanFilter::new(
            id | libc::CAN_EFF_FLAG,
            libc::CAN_EFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG,
        )
    } else {
        CanFilter::new(
            id,
            libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG,
        )
    }
}

/// The kernel filter of the RX socket: the command and load ids.
fn rx_filters(cfg: &CanConfig, n: usize) -> Vec<CanFilter> {
    let mut filters = Vec::with_capacity(2 * n);
    for i in 0..n as u32 {
        filters.push(id_filter(cfg, cfg.command_base_id + i));
        filters.push(id_filter(cfg, cfg.load_base_id + i));
    }
    filters
}

/// Starts the port on `handle`'s runtime: opens the interface (two raw
/// sockets: RX with a kernel filter on the command and load ids, TX), then
/// spawns the RX and TX tasks.
///
/// `names` are the actuators in config order (one per input channel);
/// `dt_s` is the tick period (the TX task polls `outputs` at it, at
/// tokio's 1 ms timer resolution at best). The runner should create the
/// output ring with `every_n_ticks = cfg.state_every_n_ticks` (the port
/// also skips ticks not on that grid).
///
/// # RX
/// Per frame, the verdict of [`RxDecoder::on_frame`] (other ids are ignored
/// and counted; the checks and the counter resynchronisation are there). A
/// rejected frame is counted per actuator and class, logged (warn on the
/// first of a class, debug after), never staged, and raises the REJECTED
/// flag in that actuator's next `reject_flag_frames` state frames. Lost
/// frames (counter jumps) are counted per actuator. An accepted command is
/// staged with `stage_cmd_with(ch, δc, seq, now)` (seq from the counter, so
/// the state frame's echo names it) and published at once. A HOLD stages
/// this port's last accepted command again with the HOLD's seq and stamp: a
/// fresh command to the core, so it refreshes the command timeout (with two
/// ports on one channel, it wins the freshness merge like any new command).
/// A HOLD before any accepted command has nothing to keep: it is counted
/// and stages nothing.
///
/// # TX
/// A blocking task (`spawn_blocking`: its own thread of the runtime's
/// blocking pool, since tokio's timer is too coarse) polls the ring
/// `tx_polls_per_tick` times per tick with absolute sleeps, and for every complete tick on the decimation grid it
/// sends the state frames. ENOBUFS/EAGAIN (a full TX queue) is counted and
/// the frame dropped; other errors are counted, the interface is reported
/// down (warn, once per episode) and every following tick tries again.
///
/// # Interface down
/// The TX side sees a link going down first (ENETDOWN on every send:
/// counted, reported once per episode, retried every tick; `iface_up`
/// turns true at the first send that works). A receive error is counted
/// and reported; the RX task keeps its socket (a downed link keeps the
/// binding) unless errors repeat 3 times in a row, then reopens it every
/// 100 ms until that works. Meanwhile the real-time loop keeps running and
/// the channels go stale through the core's command timeout.
///
/// # Errors
/// [`CanOpenError`] for an invalid config, mismatched names, a bad `dt_s`,
/// a missing interface, or a kernel without SocketCAN.
pub fn spawn(
    handle: &tokio::runtime::Handle,
    cfg: &CanConfig,
    names: &[String],
    dt_s: f64,
    inputs: InputWriter,
    outputs: OutputReceiver,
) -> Result<CanPortHandle, CanOpenError> {
    cfg.validate(names.len())?;
    if names.len() != inputs.n_channels() {
        return Err(CanOpenError::Names {
            names: names.len(),
            channels: inputs.n_channels(),
        });
    }
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(CanOpenError::Dt(dt_s));
    }
    let n = names.len();
    let _guard = handle.enter();
    let filters = rx_filters(cfg, n);
    let mut link = link::open(&cfg.interface, &filters, 1)?;
    let tx_sock = link.tx.pop().expect("one send socket");
    let rx_sock = link.rx;
    let shared = Arc::new(Shared {
        acts: (0..n).map(|_| ActCounters::default()).collect(),
        ..Default::default()
    });
    let rx = RxTask {
        cfg: cfg.clone(),
        names: names.to_vec(),
        shared: shared.clone(),
        inputs,
        decoder: RxDecoder::new(cfg, n),
        last_cmd: vec![None; n],
        filters,
    };
    let tx = TxTask {
        cfg: cfg.clone(),
        names: names.to_vec(),
        shared: shared.clone(),
        outputs,
        poll_ns: ((dt_s * 1e9) / cfg.tx_polls_per_tick.max(1) as f64).max(20_000.0) as u64,
        tick: TickBuf::new(n),
        frames: vec![zero_frame(); n],
        frames_cap: n,
    };
    let tasks = vec![
        handle.spawn(rx.run(rx_sock)),
        handle.spawn_blocking(move || tx.run(tx_sock)),
    ];
    Ok(CanPortHandle { shared, tasks })
}

struct RxTask {
    cfg: CanConfig,
    names: Vec<String>,
    shared: Arc<Shared>,
    inputs: InputWriter,
    decoder: RxDecoder,
    /// Per actuator, the last command staged (what a HOLD keeps).
    last_cmd: Vec<Option<f64>>,
    /// The RX socket's kernel filter (for a reopen).
    filters: Vec<CanFilter>,
}

impl RxTask {
    async fn run(mut self, mut sock: FrameRx) {
        let s = self.shared.clone();
        let mut consecutive = 0u32;
        let mut buf = zero_frame();
        while !s.stop.load(Ordering::Relaxed) {
            let r = tokio::select! {
                r = sock.recv(&mut buf) => r,
                _ = s.notify.notified() => continue,
            };
            match r {
                Ok(n) => {
                    consecutive = 0;
                    s.frames_rx.fetch_add(1, Ordering::Relaxed);
                    self.on_frame(link::view(&buf, n));
                }
                Err(e) => {
                    s.rx_errors.fetch_add(1, Ordering::Relaxed);
                    consecutive += 1;
                    if consecutive == 1 {
                        s.iface_down.fetch_add(1, Ordering::Relaxed);
                        tracing::warn!(interface = %self.cfg.interface, error = %e, "can receive failed");
                    }
                    // A link going down reports ENETDOWN once and keeps the
                    // binding (frames flow again when it is up), so read on.
                    // Errors that persist (the interface was removed) need
                    // a new socket: reopen every 100 ms until that works.
                    if consecutive < 3 {
                        continue;
                    }
                    s.rx_down.store(true, Ordering::Relaxed);
                    loop {
                        if s.stop.load(Ordering::Relaxed) {
                            return;
                        }
                        tokio::time::sleep(Duration::from_millis(100)).await;
                        if let Ok(new) = link::reopen_rx(&self.cfg.interface, &self.filters) {
                            sock = new;
                            break;
                        }
                    }
                    s.rx_down.store(false, Ordering::Relaxed);
                    consecutive = 0;
                    tracing::info!(interface = %self.cfg.interface, "can receive socket reopened");
                }
            }
        }
    }

    fn reject(&self, ch: usize, kind: FrameKind, class: RejectClass) {
        let a = &self.shared.acts[ch];
        let prev = a.rejected[class.index()].fetch_add(1, Ordering::Relaxed);
        a.reject_flag
            .store(self.cfg.reject_flag_frames, Ordering::Relaxed);
        let what = match kind {
            FrameKind::Command => "command",
            FrameKind::Load => "load torque",
        };
        if prev == 0 {
            tracing::warn!(actuator = %self.names[ch], %class, "can {what} frame rejected (first of its class; later ones are counted)");
        } else {
            tracing::debug!(actuator = %self.names[ch], %class, "can {what} frame rejected");
        }
    }

    fn on_frame(&mut self, frame: Received<'_>) {
        let Received::Data {
            id,
            extended,
            fd,
            data,
        } = frame
        else {
            // Remote and error frames (the kernel filter passes neither).
            self.shared.ignored.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let f = RxFrame {
            id,
            extended,
            fd,
            data,
        };
        let Some(e) = self.decoder.on_frame(&f) else {
            self.shared.ignored.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let ch = e.ch;
        let a = &self.shared.acts[ch];
        if e.lost > 0 {
            a.lost.fetch_add(e.lost, Ordering::Relaxed);
        }
        let now = actemu_core::clock::now_ns();
        match e.action {
            RxAction::Command { cmd_rad, seq } => {
                if self.inputs.stage_cmd_with(ch, cmd_rad, seq, now).is_ok() {
                    self.inputs.publish();
                    self.last_cmd[ch] = Some(cmd_rad);
                    a.commands.fetch_add(1, Ordering::Relaxed);
                }
            }
            RxAction::Hold { seq } => {
                if let Some(v) = self.last_cmd[ch]
                    && self.inputs.stage_cmd_with(ch, v, seq, now).is_ok()
                {
                    self.inputs.publish();
                }
                a.holds.fetch_add(1, Ordering::Relaxed);
            }
            RxAction::Load { load, seq } => {
                if self.inputs.stage_load_with(ch, load, seq, now).is_ok() {
                    self.inputs.publish();
                    a.loads.fetch_add(1, Ordering::Relaxed);
                }
            }
            RxAction::Reject(class) => self.reject(ch, e.kind, class),
        }
    }
}

struct TxTask {
    cfg: CanConfig,
    names: Vec<String>,
    shared: Arc<Shared>,
    outputs: OutputReceiver,
    poll_ns: u64,
    /// The tick being sent, taken whole from `outputs`.
    tick: TickBuf,
    frames: Vec<libc::canfd_frame>,
    frames_cap: usize,
}

fn zero_frame() -> libc::canfd_frame {
    // SAFETY: canfd_frame is plain data; all-zero is a valid value.
    unsafe { std::mem::zeroed() }
}

/// The wire flags of a core status (SATURATED, STALE, FAILURE, REJECTED;
/// the core's RATE_LIMITED, POSITION_LIMITED and DROPOUT are not sent).
pub fn wire_flags(f: Flags) -> WireFlags {
    let mut w = WireFlags::default();
    for (core, wire) in [
        (Flags::SATURATED, WireFlags::SATURATED),
        (Flags::STALE, WireFlags::STALE),
        (Flags::FAILURE, WireFlags::FAILURE),
        (Flags::REJECTED, WireFlags::REJECTED),
    ] {
        if f.contains(core) {
            w |= wire;
        }
    }
    w
}

/// The state record the port sends for one channel status at `tick`
/// (before the port's own REJECTED hold is added).
pub fn state_values(cfg: &CanConfig, tick: u64, status: &ChannelStatus) -> StateValues {
    StateValues {
        delta: status.delta,
        delta_dot: status.delta_dot,
        delta_ddot: status.delta_ddot,
        flags: wire_flags(status.flags),
        counter: ((tick / cfg.state_every_n_ticks.max(1) as u64) % 16) as u8,
        echo: CounterTracker::echo_of(cfg.counter_bits, status.last_seq),
    }
}

impl TxTask {
    fn run(mut self, sock: OwnedFd) {
        let s = self.shared.clone();
        let mut next = actemu_core::clock::now_ns();
        while !s.stop.load(Ordering::Relaxed) {
            // Absolute sleeps (clock_nanosleep): tokio's timer has 1 ms
            // resolution, and 10 ms on a HZ=100 kernel such as the UML
            // guest's; a poll at a fraction of the tick bounds the latency.
            next += self.poll_ns;
            let now = actemu_core::clock::now_ns();
            if next < now {
                next = now;
            }
            actemu_core::clock::sleep_until_ns(next);
            while self.outputs.pop_tick(&mut self.tick) {
                let tick = self.tick.tick();
                // A tick of another size than the rig cannot come from the
                // rig's own ring; it is not sent rather than half sent.
                if self.tick.n_channels() == self.names.len()
                    && tick.is_multiple_of(self.cfg.state_every_n_ticks.max(1) as u64)
                {
                    self.publish(&sock, tick);
                }
            }
            s.dropped_ticks
                .store(self.outputs.dropped_ticks(), Ordering::Relaxed);
            if self.outputs.is_abandoned() {
                break;
            }
        }
        // The run ended (or shutdown): stop the RX task too.
        s.stop.store(true, Ordering::Relaxed);
        s.notify.notify_waiters();
    }

    fn record(&self, tick: u64, ch: usize, out: &mut [u8]) {
        let mut v = state_values(&self.cfg, tick, &self.tick.status()[ch]);
        let flag = &self.shared.acts[ch].reject_flag;
        let left = flag.load(Ordering::Relaxed);
        if left > 0 {
            v.flags |= WireFlags::REJECTED;
            let _ = flag.compare_exchange(left, left - 1, Ordering::Relaxed, Ordering::Relaxed);
        }
        wire::encode_state(&self.cfg, &v, out);
    }

    fn raw_id(&self, offset: usize) -> u32 {
        let raw = self.cfg.state_base_id + offset as u32;
        if self.cfg.extended() {
            raw | libc::CAN_EFF_FLAG
        } else {
            raw
        }
    }

    fn publish(&mut self, sock: &OwnedFd, tick: u64) {
        self.shared.ticks_published.fetch_add(1, Ordering::Relaxed);
        let n = self.names.len();
        let mut frames = std::mem::take(&mut self.frames);
        let mtu = match self.cfg.mode {
            CanMode::Classic => {
                for (ch, f) in frames.iter_mut().enumerate().take(n) {
                    f.can_id = self.raw_id(ch);
                    f.len = STATE_RECORD_LEN as u8;
                    f.flags = 0;
                    self.record(tick, ch, &mut f.data[..STATE_RECORD_LEN]);
                }
                frames.truncate(n);
                libc::CAN_MTU
            }
            CanMode::Fd => {
                let m = n.div_ceil(FD_ACTUATORS_PER_FRAME);
                for (j, f) in frames.iter_mut().enumerate().take(m) {
                    let first = j * FD_ACTUATORS_PER_FRAME;
                    let last = (first + FD_ACTUATORS_PER_FRAME).min(n);
                    f.data = [0; 64];
                    for ch in first..last {
                        let o = (ch - first) * STATE_RECORD_LEN;
                        self.record(tick, ch, &mut f.data[o..o + STATE_RECORD_LEN]);
                    }
                    f.can_id = self.raw_id(j);
                    f.len = wire::fd_len((last - first) * STATE_RECORD_LEN).unwrap_or(64) as u8;
                    f.flags = if self.cfg.brs {
                        libc::CANFD_BRS as u8
                    } else {
                        0
                    };
                }
                frames.truncate(m);
                libc::CANFD_MTU
            }
        };
        self.send_all(sock, &frames, mtu);
        frames.resize(self.frames_cap, zero_frame());
        self.frames = frames;
    }

    /// Sends all frames ([`send_frames`]: one syscall per tick).
    fn send_all(&mut self, sock: &OwnedFd, frames: &[libc::canfd_frame], mtu: usize) {
        let s = &self.shared;
        let mut done = 0usize;
        while done < frames.len() {
            let e = match send_frames(sock, &frames[done..], mtu) {
                Ok(r) => {
                    done += r;
                    s.frames_tx.fetch_add(r as u64, Ordering::Relaxed);
                    if s.tx_down.swap(false, Ordering::Relaxed) {
                        tracing::info!(interface = %self.cfg.interface, "can interface sends again");
                    }
                    continue;
                }
                Err(e) => e,
            };
            let left = (frames.len() - done) as u64;
            if e.raw_os_error() == Some(libc::ENOBUFS) || e.kind() == io::ErrorKind::WouldBlock {
                // A full TX queue: drop this tick's remaining frames.
                s.tx_nobufs.fetch_add(left, Ordering::Relaxed);
            } else {
                s.tx_errors.fetch_add(left, Ordering::Relaxed);
                if !s.tx_down.swap(true, Ordering::Relaxed) {
                    s.iface_down.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(interface = %self.cfg.interface, error = %e, "can send failed; retrying every tick");
                }
            }
            break;
        }
    }
}
