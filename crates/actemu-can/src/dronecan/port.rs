//! The DroneCAN node's I/O: an RX task (frames → staged commands, GetNodeInfo
//! answers) on the port's tokio runtime and a TX thread (output ring →
//! actuator.Status; NodeStatus at 1 Hz).

use super::config::{DroneCanConfig, MappedActuator};
use super::dsdl::{
    self, ActuatorStatus, NodeHealth, NodeInfo, NodeMode, NodeStatus, ParamInfo, ParamValue,
};
use super::node::{CommandReject, NodeDecoder, NodeEvent};
use super::transport::{CanId, Frame8, Malformed, TransferKind, split_transfer};
use crate::link::{self, FrameRx, Received, send_frames};
use crate::port::{CanOpenError, signal_stop, stop_tasks};
use actemu_core::{Flags, InputWriter, OutputReceiver, TickBuf};
use socketcan::CanFilter;
use std::os::fd::OwnedFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::Notify;

/// Priority of actuator.Status transfers (0 highest … 31 lowest).
pub const STATUS_PRIORITY: u8 = 20;
/// Priority of NodeStatus transfers.
pub const NODE_STATUS_PRIORITY: u8 = 24;

/// What the node was resolved to: the section, its channels, its identity.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSetup {
    /// The section.
    pub cfg: DroneCanConfig,
    /// The channels on the bus, channel order.
    pub actuators: Vec<MappedActuator>,
    /// The GetNodeInfo name.
    pub name: String,
    /// The GetNodeInfo unique id.
    pub unique_id: [u8; 16],
    /// Ticks between Status publications.
    pub status_every_n_ticks: u32,
}

/// Counters of one channel on the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DroneCanActuatorStats {
    /// Commands staged.
    pub commands: u64,
    /// Commands refused, by [`CommandReject::index`].
    pub rejected: [u64; CommandReject::ALL.len()],
}

/// The node's counters.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DroneCanStats {
    /// Frames read (after the kernel filter).
    pub frames_rx: u64,
    /// Frames not for this node.
    pub ignored: u64,
    /// Repeated transfers dropped.
    pub duplicates: u64,
    /// Malformed frames, by [`Malformed::index`].
    pub malformed: [u64; Malformed::ALL.len()],
    /// Incomplete transfers dropped after the timeout.
    pub timed_out: u64,
    /// Incomplete transfers dropped by a new start from the same source.
    pub interrupted: u64,
    /// Commands for actuator ids this node does not have.
    pub unmapped: u64,
    /// GetNodeInfo requests answered.
    pub node_info_requests: u64,
    /// param.GetSet requests answered.
    pub param_requests: u64,
    /// param.GetSet requests that tried to set a value (refused: the
    /// parameters are read-only; answered with the current value).
    pub param_sets_refused: u64,
    /// Frames sent.
    pub frames_tx: u64,
    /// actuator.Status transfers sent.
    pub status_tx: u64,
    /// NodeStatus transfers sent.
    pub node_status_tx: u64,
    /// Frames dropped on a full TX queue.
    pub tx_nobufs: u64,
    /// Other send errors.
    pub tx_errors: u64,
    /// Receive errors.
    pub rx_errors: u64,
    /// Ticks the output ring dropped.
    pub dropped_ticks: u64,
    /// The health of the last NodeStatus.
    pub health: u8,
    /// Per channel on the bus, in [`NodeSetup::actuators`] order.
    pub actuators: Vec<DroneCanActuatorStats>,
}

impl DroneCanStats {
    /// Malformed frames, all classes.
    pub fn malformed_total(&self) -> u64 {
        self.malformed.iter().sum()
    }

    /// Refused commands, all channels and classes.
    pub fn rejected_total(&self) -> u64 {
        self.actuators.iter().flat_map(|a| a.rejected).sum()
    }
}

#[derive(Default)]
struct ActCounters {
    commands: AtomicU64,
    rejected: [AtomicU64; CommandReject::ALL.len()],
}

#[derive(Default)]
struct Shared {
    frames_rx: AtomicU64,
    ignored: AtomicU64,
    duplicates: AtomicU64,
    malformed: [AtomicU64; Malformed::ALL.len()],
    timed_out: AtomicU64,
    interrupted: AtomicU64,
    unmapped: AtomicU64,
    node_info_requests: AtomicU64,
    param_requests: AtomicU64,
    param_sets_refused: AtomicU64,
    frames_tx: AtomicU64,
    status_tx: AtomicU64,
    node_status_tx: AtomicU64,
    tx_nobufs: AtomicU64,
    tx_errors: AtomicU64,
    rx_errors: AtomicU64,
    dropped_ticks: AtomicU64,
    health: AtomicU8,
    operational: AtomicBool,
    /// `clock::now_ns` at start (uptime).
    start_ns: u64,
    /// Per channel of the rig; only mapped ones count.
    acts: Vec<ActCounters>,
    stop: AtomicBool,
    notify: Notify,
}

impl Shared {
    fn uptime_s(&self) -> u32 {
        (actemu_core::clock::now_ns().saturating_sub(self.start_ns) / 1_000_000_000) as u32
    }

    fn node_status(&self) -> NodeStatus {
        let health = match self.health.load(Ordering::Relaxed) {
            0 => NodeHealth::Ok,
            1 => NodeHealth::Warning,
            2 => NodeHealth::Error,
            _ => NodeHealth::Critical,
        };
        let problems = self
            .malformed
            .iter()
            .map(|m| m.load(Ordering::Relaxed))
            .sum::<u64>()
            + self
                .acts
                .iter()
                .flat_map(|a| &a.rejected)
                .map(|r| r.load(Ordering::Relaxed))
                .sum::<u64>();
        NodeStatus {
            uptime_sec: self.uptime_s(),
            health,
            mode: if self.operational.load(Ordering::Relaxed) {
                NodeMode::Operational
            } else {
                NodeMode::Initialization
            },
            sub_mode: 0,
            // The refused input so far, saturated: visible in any DroneCAN
            // GUI tool without a custom data type.
            vendor_specific_status_code: problems.min(u16::MAX as u64) as u16,
        }
    }

    /// Sends `frames` (classic, in `canfd_frame` layout), counting.
    fn send(&self, sock: &OwnedFd, frames: &[libc::canfd_frame], iface: &str) {
        let mut done = 0;
        while done < frames.len() {
            match send_frames(sock, &frames[done..], libc::CAN_MTU) {
                Ok(n) => {
                    done += n;
                    self.frames_tx.fetch_add(n as u64, Ordering::Relaxed);
                }
                Err(e) => {
                    let left = (frames.len() - done) as u64;
                    if e.raw_os_error() == Some(libc::ENOBUFS)
                        || e.kind() == std::io::ErrorKind::WouldBlock
                    {
                        self.tx_nobufs.fetch_add(left, Ordering::Relaxed);
                    } else if self.tx_errors.fetch_add(left, Ordering::Relaxed) == 0 {
                        tracing::warn!(interface = %iface, error = %e, "dronecan send failed (later failures are counted)");
                    }
                    return;
                }
            }
        }
    }
}

/// The running node. Dropping it stops the tasks.
pub struct DroneCanHandle {
    shared: Arc<Shared>,
    mapped: Vec<usize>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
}

impl core::fmt::Debug for DroneCanHandle {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("DroneCanHandle")
            .field("actuators", &self.mapped.len())
            .finish()
    }
}

impl DroneCanHandle {
    /// A snapshot of the counters.
    pub fn stats(&self) -> DroneCanStats {
        let s = &self.shared;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        DroneCanStats {
            frames_rx: l(&s.frames_rx),
            ignored: l(&s.ignored),
            duplicates: l(&s.duplicates),
            malformed: s.malformed.each_ref().map(l),
            timed_out: l(&s.timed_out),
            interrupted: l(&s.interrupted),
            unmapped: l(&s.unmapped),
            node_info_requests: l(&s.node_info_requests),
            param_requests: l(&s.param_requests),
            param_sets_refused: l(&s.param_sets_refused),
            frames_tx: l(&s.frames_tx),
            status_tx: l(&s.status_tx),
            node_status_tx: l(&s.node_status_tx),
            tx_nobufs: l(&s.tx_nobufs),
            tx_errors: l(&s.tx_errors),
            rx_errors: l(&s.rx_errors),
            dropped_ticks: l(&s.dropped_ticks),
            health: s.health.load(Ordering::Relaxed),
            actuators: self
                .mapped
                .iter()
                .map(|&ch| DroneCanActuatorStats {
                    commands: l(&s.acts[ch].commands),
                    rejected: s.acts[ch].rejected.each_ref().map(l),
                })
                .collect(),
        }
    }

    /// Whether both tasks have ended.
    pub fn is_finished(&self) -> bool {
        self.tasks.iter().all(|t| t.is_finished())
    }

    /// Stops the tasks (within a tick period or 100 ms; waits up to 1 s)
    /// and returns the final counters.
    pub fn shutdown(self) -> DroneCanStats {
        stop_tasks(&self.shared.stop, &self.shared.notify, &self.tasks);
        self.stats()
    }
}

impl Drop for DroneCanHandle {
    fn drop(&mut self) {
        signal_stop(&self.shared.stop, &self.shared.notify);
    }
}

/// The RX socket's kernel filter: ArrayCommand messages from any node, and
/// GetNodeInfo and param.GetSet requests to this node (29-bit data frames
/// only).
fn rx_filters(cfg: &DroneCanConfig) -> [CanFilter; 3] {
    let flags = libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG;
    let request = |t: &dsdl::DataType| {
        CanFilter::new(
            (t.id as u32) << 16 | 1 << 15 | (cfg.node_id as u32) << 8 | 0x80 | libc::CAN_EFF_FLAG,
            0xFF << 16 | 1 << 15 | 0x7F << 8 | 0x80 | flags,
        )
    };
    [
        CanFilter::new(
            (dsdl::ARRAY_COMMAND.id as u32) << 8 | libc::CAN_EFF_FLAG,
            0xFFFF << 8 | 0x80 | flags,
        ),
        request(&dsdl::GET_NODE_INFO),
        request(&dsdl::PARAM_GETSET),
    ]
}

/// The node's parameters for param.GetSet, read-only: `node_id`,
/// `status_rate_hz`, and per actuator `<name>.actuator_id`,
/// `<name>.travel_rad`, `<name>.moment_arm_m` (empty when not set).
pub fn param_table(setup: &NodeSetup) -> Vec<ParamInfo> {
    let real = |v: Option<f64>| v.map_or(ParamValue::Empty, |v| ParamValue::Real(v as f32));
    let mut t = vec![
        ParamInfo {
            name: "node_id".into(),
            value: ParamValue::Integer(setup.cfg.node_id as i64),
            max: ParamValue::Integer(127),
            min: ParamValue::Integer(1),
        },
        ParamInfo {
            name: "status_rate_hz".into(),
            value: ParamValue::Real(setup.cfg.status_rate_hz as f32),
            max: ParamValue::Empty,
            min: ParamValue::Empty,
        },
    ];
    for a in &setup.actuators {
        t.push(ParamInfo {
            name: format!("{}.actuator_id", a.name),
            value: ParamValue::Integer(a.actuator_id as i64),
            max: ParamValue::Integer(255),
            min: ParamValue::Integer(0),
        });
        for (key, v) in [
            ("travel_rad", a.travel_rad),
            ("moment_arm_m", a.moment_arm_m),
        ] {
            t.push(ParamInfo {
                name: format!("{}.{key}", a.name),
                value: real(v),
                max: ParamValue::Empty,
                min: ParamValue::Empty,
            });
        }
    }
    t
}

fn zero_frame() -> libc::canfd_frame {
    // SAFETY: canfd_frame is plain data; all-zero is a valid value.
    unsafe { std::mem::zeroed() }
}

/// Fills `out` with the frames of one transfer; returns how many.
fn transfer_frames(
    id: &CanId,
    transfer_id: u8,
    crc_seed: u16,
    payload: &[u8],
    scratch: &mut [Frame8],
    out: &mut [libc::canfd_frame],
) -> usize {
    let n = split_transfer(payload, transfer_id, crc_seed, scratch)
        .unwrap_or(0)
        .min(out.len());
    for (f, o) in scratch[..n].iter().zip(out.iter_mut()) {
        o.can_id = id.raw() | libc::CAN_EFF_FLAG;
        o.len = f.len;
        o.flags = 0;
        o.data[..8].copy_from_slice(&f.data);
    }
    n
}

/// Starts the node on `handle`'s runtime: opens the interface (an RX socket
/// filtered to ArrayCommand and to GetNodeInfo and param.GetSet requests to
/// this node, and two send-only sockets; or one stand-in connection), then
/// spawns the RX task and the TX thread.
///
/// `n_channels` is the rig's channel count (the input writer's and the
/// output ring's); the ring should deliver every
/// [`NodeSetup::status_every_n_ticks`]-th tick.
///
/// # RX
/// Each frame goes through [`NodeDecoder::on_frame`]: a command is staged
/// with a per-channel sequence number and published at once; refused
/// commands, malformed frames, duplicates, unmapped ids and other traffic
/// are counted (the first refusal of a class logged at warn). A GetNodeInfo
/// request is answered at once with the current NodeStatus, a param.GetSet
/// request from [`param_table`] (a set is refused and counted). Incomplete
/// transfers expire every 100 ms.
///
/// # TX
/// A blocking thread polls the ring `tx_polls_per_tick` times per tick and
/// sends, per tick on the Status grid, one actuator.Status per channel on
/// the bus (position δ, speed δ̇, force TL or TL / moment arm, power rating
/// unknown) with one `sendmmsg`; every second a NodeStatus: health ERROR
/// while a channel has a failure, WARNING when input was refused, ticks
/// overran, or frames or ticks were dropped in the last second, else OK;
/// mode INITIALIZATION until the first tick, then OPERATIONAL.
///
/// # Errors
/// A missing interface, a kernel without SocketCAN, or another socket error.
pub fn spawn(
    handle: &tokio::runtime::Handle,
    setup: &NodeSetup,
    n_channels: usize,
    dt_s: f64,
    inputs: InputWriter,
    outputs: OutputReceiver,
) -> Result<DroneCanHandle, CanOpenError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(CanOpenError::Dt(dt_s));
    }
    let cfg = &setup.cfg;
    let _guard = handle.enter();
    let mut link = link::open(&cfg.interface, &rx_filters(cfg), 2)?;
    let (tx_sock, reply_sock) = (link.tx.pop().expect("2"), link.tx.pop().expect("2"));
    let rx_sock = link.rx;
    let shared = Arc::new(Shared {
        acts: (0..n_channels).map(|_| ActCounters::default()).collect(),
        start_ns: actemu_core::clock::now_ns(),
        ..Default::default()
    });
    let timeout_ns = cfg.transfer_timeout_ms as u64 * 1_000_000;
    let rx = RxTask {
        decoder: NodeDecoder::new(cfg.node_id, &setup.actuators, timeout_ns),
        setup: setup.clone(),
        shared: shared.clone(),
        inputs,
        seq: vec![0; n_channels],
        info: NodeInfo {
            software_version: software_version(),
            hardware_version: (0, 0),
            unique_id: setup.unique_id,
            name: setup.name.clone(),
        },
        params: param_table(setup),
        scratch: [Frame8::default(); 32],
        frames: [zero_frame(); 32],
    };
    let n = setup.actuators.len();
    let tx = TxTask {
        setup: setup.clone(),
        shared: shared.clone(),
        outputs,
        poll_ns: ((dt_s * 1e9) / cfg.tx_polls_per_tick.max(1) as f64).max(20_000.0) as u64,
        tick: TickBuf::new(n_channels),
        frames: vec![zero_frame(); 2 * n],
        scratch: [Frame8::default(); 2],
        status_tid: 0,
        node_status_tid: 0,
    };
    let tasks = vec![
        handle.spawn(rx.run(rx_sock, reply_sock)),
        handle.spawn_blocking(move || tx.run(tx_sock)),
    ];
    Ok(DroneCanHandle {
        shared,
        mapped: setup.actuators.iter().map(|a| a.ch).collect(),
        tasks,
    })
}

/// This build's version as GetNodeInfo's software version (major, minor).
fn software_version() -> (u8, u8) {
    let v = env!("CARGO_PKG_VERSION");
    let mut parts = v.split('.').map(|p| p.parse::<u8>().unwrap_or(0));
    (parts.next().unwrap_or(0), parts.next().unwrap_or(0))
}

struct RxTask {
    setup: NodeSetup,
    shared: Arc<Shared>,
    inputs: InputWriter,
    decoder: NodeDecoder,
    /// Per channel, the sequence number of the last staged command.
    seq: Vec<u64>,
    info: NodeInfo,
    params: Vec<ParamInfo>,
    scratch: [Frame8; 32],
    frames: [libc::canfd_frame; 32],
}

impl RxTask {
    async fn run(mut self, mut sock: FrameRx, reply: OwnedFd) {
        let s = self.shared.clone();
        let mut consecutive = 0u32;
        let mut buf = zero_frame();
        while !s.stop.load(Ordering::Relaxed) {
            let r = tokio::select! {
                r = sock.recv(&mut buf) => r,
                _ = s.notify.notified() => continue,
                _ = tokio::time::sleep(Duration::from_millis(100)) => {
                    self.decoder.expire(actemu_core::clock::now_ns());
                    self.store_dropped();
                    continue;
                }
            };
            match r {
                Ok(n) => {
                    consecutive = 0;
                    s.frames_rx.fetch_add(1, Ordering::Relaxed);
                    self.on_frame(link::view(&buf, n), &reply);
                }
                Err(e) => {
                    s.rx_errors.fetch_add(1, Ordering::Relaxed);
                    consecutive += 1;
                    if consecutive == 1 {
                        tracing::warn!(interface = %self.setup.cfg.interface, error = %e, "dronecan receive failed");
                    }
                    if consecutive >= 3 {
                        // The interface went away: reopen every 100 ms.
                        tokio::time::sleep(Duration::from_millis(100)).await;
                        if let Ok(new) =
                            link::reopen_rx(&self.setup.cfg.interface, &rx_filters(&self.setup.cfg))
                        {
                            sock = new;
                            consecutive = 0;
                        }
                    }
                }
            }
        }
    }

    fn store_dropped(&self) {
        let d = self.decoder.dropped();
        self.shared.timed_out.store(d.timed_out, Ordering::Relaxed);
        self.shared
            .interrupted
            .store(d.interrupted, Ordering::Relaxed);
    }

    fn on_frame(&mut self, frame: Received<'_>, reply: &OwnedFd) {
        let Received::Data {
            id: raw,
            extended,
            fd,
            data,
        } = frame
        else {
            self.shared.ignored.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let now = actemu_core::clock::now_ns();
        let mut request = None;
        let mut param = None;
        let RxTask {
            decoder,
            shared: s,
            inputs,
            seq,
            setup,
            ..
        } = self;
        decoder.on_frame(raw, extended, fd, data, now, |e| match e {
            NodeEvent::Command { ch, cmd_rad } => {
                let next = seq[ch] + 1;
                if inputs.stage_cmd_with(ch, cmd_rad, next, now).is_ok() {
                    seq[ch] = next;
                    inputs.publish();
                    s.acts[ch].commands.fetch_add(1, Ordering::Relaxed);
                }
            }
            NodeEvent::Rejected { ch, class } => {
                if s.acts[ch].rejected[class.index()].fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!(interface = %setup.cfg.interface, channel = ch, %class, "dronecan command refused (first of its class; later ones are counted)");
                }
            }
            NodeEvent::Unmapped { .. } => {
                s.unmapped.fetch_add(1, Ordering::Relaxed);
            }
            NodeEvent::ParamRequest {
                source,
                transfer_id,
                priority,
                index,
                name,
                name_len,
                set,
            } => {
                param = Some((source, transfer_id, priority, index, name, name_len, set));
            }
            NodeEvent::NodeInfoRequest { source, transfer_id, priority } => {
                request = Some((source, transfer_id, priority));
            }
            NodeEvent::Malformed(m) => {
                if s.malformed[m.index()].fetch_add(1, Ordering::Relaxed) == 0 {
                    tracing::warn!(interface = %setup.cfg.interface, class = %m, "dronecan frame malformed (first of its class; later ones are counted)");
                }
            }
            NodeEvent::Duplicate => {
                s.duplicates.fetch_add(1, Ordering::Relaxed);
            }
            NodeEvent::Pending => {}
            NodeEvent::Ignored => {
                s.ignored.fetch_add(1, Ordering::Relaxed);
            }
        });
        self.store_dropped();
        if let Some((source, transfer_id, priority)) = request {
            self.answer_node_info(source, transfer_id, priority, reply);
        }
        if let Some((source, transfer_id, priority, index, name, name_len, set)) = param {
            let name = &name[..name_len as usize];
            let p = if name.is_empty() {
                self.params.get(index as usize)
            } else {
                self.params.iter().find(|p| p.name.as_bytes() == name)
            };
            if set
                && self
                    .shared
                    .param_sets_refused
                    .fetch_add(1, Ordering::Relaxed)
                    == 0
            {
                tracing::warn!(interface = %self.setup.cfg.interface, "dronecan param.GetSet: a set refused (the parameters are read-only; later ones are counted)");
            }
            let mut payload = [0; dsdl::MAX_PARAM_RESPONSE];
            let len = dsdl::encode_param_response(p, &mut payload);
            self.respond(
                &dsdl::PARAM_GETSET,
                source,
                transfer_id,
                priority,
                len,
                &payload,
                reply,
            );
            self.shared.param_requests.fetch_add(1, Ordering::Relaxed);
        }
    }

    fn answer_node_info(&mut self, source: u8, transfer_id: u8, priority: u8, reply: &OwnedFd) {
        let mut payload = [0; dsdl::NODE_INFO_FIXED_LEN + dsdl::MAX_NAME_LEN];
        let len = self.info.encode(&self.shared.node_status(), &mut payload);
        self.respond(
            &dsdl::GET_NODE_INFO,
            source,
            transfer_id,
            priority,
            len,
            &payload,
            reply,
        );
        self.shared
            .node_info_requests
            .fetch_add(1, Ordering::Relaxed);
    }

    /// Sends the first `len` bytes of `payload` as the response of type `t`
    /// to `source`'s request `transfer_id`.
    #[allow(clippy::too_many_arguments)]
    fn respond(
        &mut self,
        t: &dsdl::DataType,
        source: u8,
        transfer_id: u8,
        priority: u8,
        len: usize,
        payload: &[u8],
        reply: &OwnedFd,
    ) {
        let id = CanId {
            priority,
            kind: TransferKind::Response,
            data_type_id: t.id,
            source: self.setup.cfg.node_id,
            dest: source,
        };
        let n = transfer_frames(
            &id,
            transfer_id,
            t.crc_seed,
            &payload[..len],
            &mut self.scratch,
            &mut self.frames,
        );
        self.shared
            .send(reply, &self.frames[..n], &self.setup.cfg.interface);
    }
}

struct TxTask {
    setup: NodeSetup,
    shared: Arc<Shared>,
    outputs: OutputReceiver,
    poll_ns: u64,
    tick: TickBuf,
    frames: Vec<libc::canfd_frame>,
    scratch: [Frame8; 2],
    status_tid: u8,
    node_status_tid: u8,
}

/// What the last second looked like, for NodeStatus health.
#[derive(Default, Clone, Copy, PartialEq, Eq)]
struct Marks {
    refused: u64,
    overruns: u64,
    dropped: u64,
}

impl TxTask {
    fn run(mut self, sock: OwnedFd) {
        let s = self.shared.clone();
        let mut next = actemu_core::clock::now_ns();
        let mut next_node_status = next;
        let mut failure = false;
        let mut overruns = 0;
        let mut last = Marks::default();
        let every = self.setup.status_every_n_ticks.max(1) as u64;
        while !s.stop.load(Ordering::Relaxed) {
            next += self.poll_ns;
            let now = actemu_core::clock::now_ns();
            if next < now {
                next = now;
            }
            actemu_core::clock::sleep_until_ns(next);
            while self.outputs.pop_tick(&mut self.tick) {
                if self.tick.n_channels() != s.acts.len() || !self.tick.tick().is_multiple_of(every)
                {
                    continue;
                }
                s.operational.store(true, Ordering::Relaxed);
                overruns = self.tick.timing().overruns;
                failure = self
                    .setup
                    .actuators
                    .iter()
                    .any(|a| self.tick.status()[a.ch].flags.contains(Flags::FAILURE));
                self.publish(&sock);
            }
            s.dropped_ticks
                .store(self.outputs.dropped_ticks(), Ordering::Relaxed);
            let now = actemu_core::clock::now_ns();
            if now >= next_node_status {
                next_node_status =
                    next_node_status.max(now.saturating_sub(1_000_000_000)) + 1_000_000_000;
                let marks = Marks {
                    refused: s
                        .malformed
                        .iter()
                        .chain(s.acts.iter().flat_map(|a| &a.rejected))
                        .map(|c| c.load(Ordering::Relaxed))
                        .sum(),
                    overruns,
                    dropped: s.dropped_ticks.load(Ordering::Relaxed)
                        + s.tx_nobufs.load(Ordering::Relaxed)
                        + s.tx_errors.load(Ordering::Relaxed),
                };
                let health = if failure {
                    NodeHealth::Error
                } else if marks != last {
                    NodeHealth::Warning
                } else {
                    NodeHealth::Ok
                };
                last = marks;
                s.health.store(health as u8, Ordering::Relaxed);
                self.send_node_status(&sock);
            }
            if self.outputs.is_abandoned() {
                break;
            }
        }
        s.stop.store(true, Ordering::Relaxed);
        s.notify.notify_waiters();
    }

    fn send_node_status(&mut self, sock: &OwnedFd) {
        let id = CanId {
            priority: NODE_STATUS_PRIORITY,
            kind: TransferKind::Message,
            data_type_id: dsdl::NODE_STATUS.id,
            source: self.setup.cfg.node_id,
            dest: 0,
        };
        let payload = self.shared.node_status().encode();
        let mut frame = [zero_frame()];
        let mut scratch = [Frame8::default()];
        let n = transfer_frames(
            &id,
            self.node_status_tid,
            dsdl::NODE_STATUS.crc_seed,
            &payload,
            &mut scratch,
            &mut frame,
        );
        self.node_status_tid = (self.node_status_tid + 1) & 0x1F;
        self.shared
            .send(sock, &frame[..n], &self.setup.cfg.interface);
        self.shared.node_status_tx.fetch_add(1, Ordering::Relaxed);
    }

    fn publish(&mut self, sock: &OwnedFd) {
        let id = CanId {
            priority: STATUS_PRIORITY,
            kind: TransferKind::Message,
            data_type_id: dsdl::ACTUATOR_STATUS.id,
            source: self.setup.cfg.node_id,
            dest: 0,
        };
        let mut used = 0;
        for a in &self.setup.actuators {
            let st = &self.tick.status()[a.ch];
            let status = ActuatorStatus {
                actuator_id: a.actuator_id,
                position: st.delta as f32,
                force: a
                    .moment_arm_m
                    .map_or(st.load_torque, |arm| st.load_torque / arm)
                    as f32,
                speed: st.delta_dot as f32,
                power_rating_pct: dsdl::POWER_RATING_UNKNOWN,
            };
            used += transfer_frames(
                &id,
                self.status_tid,
                dsdl::ACTUATOR_STATUS.crc_seed,
                &status.encode(),
                &mut self.scratch,
                &mut self.frames[used..],
            );
            self.status_tid = (self.status_tid + 1) & 0x1F;
        }
        self.shared
            .status_tx
            .fetch_add(self.setup.actuators.len() as u64, Ordering::Relaxed);
        self.shared
            .send(sock, &self.frames[..used], &self.setup.cfg.interface);
    }
}
