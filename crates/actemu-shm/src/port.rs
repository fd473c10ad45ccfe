//! The emulator side: one `ShmPort` per rig, created and driven on the
//! real-time thread.

use actemu_core::ChannelStatus;
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;

use crate::limits::ShmLimits;
use crate::names::{
    ServiceKind, channels_of, channels_verifier, create_node, is_valid_channel_count,
    is_valid_rig_name, monotonic_ns, to_service_name,
};
use crate::payload::{Command, LoadTorque, MAX_CHANNELS, State, StateChannel, channel_mask};

/// Why [`ShmPort::open_or_create`] failed. Nothing was left half-open: the
/// node and every port created so far are dropped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum PortOpenError {
    /// The rig name cannot be part of a service name.
    #[error("rig name {rig:?} is invalid: use 1 to 64 characters of A-Z a-z 0-9 _ - .")]
    InvalidRigName {
        /// The name given.
        rig: String,
    },
    /// The channel count is 0 or above [`MAX_CHANNELS`].
    #[error("channel count {n_channels} is out of range (1..={MAX_CHANNELS})")]
    InvalidChannelCount {
        /// The count given.
        n_channels: usize,
    },
    /// A limit is 0, or the state history does not fit the state buffer.
    #[error("shm limit {field} is invalid (got {value})")]
    InvalidLimits {
        /// The [`ShmLimits`] field.
        field: &'static str,
        /// Its value.
        value: usize,
    },
    /// Another emulator already publishes this rig's state.
    #[error(
        "rig {rig:?} is already running in another emulator instance ({}); stop that instance \
         or pick another rig name",
        pid.map_or_else(|| "its state service has a publisher".to_string(), |p| format!("pid {p}"))
    )]
    RigAlreadyRunning {
        /// The rig.
        rig: String,
        /// The process id of the running instance, if its iceoryx2 node
        /// could be found.
        pid: Option<i32>,
    },
    /// A service of this rig exists (held open by clients of an earlier run
    /// or by a differently sized rig) with another channel count.
    #[error(
        "rig {rig:?}: service actemu/{rig}/{service} exists with {} channels, this emulator has \
         {expected}; stop the clients holding it or pick another rig name",
        found.map_or_else(|| "an unknown number of".to_string(), |n| n.to_string())
    )]
    ChannelCountMismatch {
        /// The rig.
        rig: String,
        /// The service.
        service: ServiceKind,
        /// The emulator's channel count.
        expected: usize,
        /// The count the existing service declares.
        found: Option<usize>,
    },
    /// iceoryx2 could not create the node.
    #[error("rig {rig:?}: cannot create the iceoryx2 node ({source:?})")]
    Node {
        /// The rig.
        rig: String,
        /// The iceoryx2 failure.
        source: NodeCreationFailure,
    },
    /// iceoryx2 could not open or create a service (e.g. `IncompatibleTypes`
    /// when the payload layout version differs).
    #[error("rig {rig:?}: cannot open or create service actemu/{rig}/{service} ({source:?})")]
    Service {
        /// The rig.
        rig: String,
        /// The service.
        service: ServiceKind,
        /// The iceoryx2 failure.
        source: PublishSubscribeOpenOrCreateError,
    },
    /// iceoryx2 could not create the state publisher.
    #[error("rig {rig:?}: cannot create the state publisher ({source:?})")]
    Publisher {
        /// The rig.
        rig: String,
        /// The iceoryx2 failure.
        source: PublisherCreateError,
    },
    /// iceoryx2 could not create an input subscriber.
    #[error("rig {rig:?}: cannot create the {service} subscriber ({source:?})")]
    Subscriber {
        /// The rig.
        rig: String,
        /// The service.
        service: ServiceKind,
        /// The iceoryx2 failure.
        source: SubscriberCreateError,
    },
}

/// Why [`ShmPort::publish_state`] did not publish. Copy and allocation-free:
/// it is returned on the real-time path. Every failure is also counted in
/// [`ShmCounters::state_publish_failures`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PublishError {
    /// `channels.len()` is not the rig's channel count.
    #[error("publish_state got {got} channels, the rig has {expected}")]
    ChannelCountMismatch {
        /// The rig's channel count.
        expected: usize,
        /// `channels.len()`.
        got: usize,
    },
    /// No sample could be loaned from the state pool.
    #[error("cannot loan a state sample ({0:?})")]
    Loan(LoanError),
    /// The sample could not be delivered.
    #[error("cannot send the state sample ({0:?})")]
    Send(SendError),
}

/// One channel's value from one accepted input message, as
/// [`ShmPort::poll`] hands it over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// A deflection command δc.
    Command {
        /// Channel index, < the rig's channel count.
        channel: usize,
        /// δc, rad (may be NaN/Inf: the rig's input handling decides).
        value: f64,
        /// The message's sequence number (echo it as `last_seq`).
        seq: u64,
        /// The sender's CLOCK_MONOTONIC at publish, ns.
        t_ns: u64,
    },
    /// A hinge load torque TL.
    LoadTorque {
        /// Channel index.
        channel: usize,
        /// TL, model torque unit.
        value: f64,
        /// The message's sequence number.
        seq: u64,
        /// The sender's CLOCK_MONOTONIC at publish, ns.
        t_ns: u64,
    },
}

/// What one [`ShmPort::poll`] drained.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PollStats {
    /// Command messages accepted.
    pub commands: u32,
    /// Load-torque messages accepted.
    pub load_torques: u32,
    /// Messages rejected because their `n_channels` is not the rig's.
    pub rejected_channel_count: u32,
    /// Messages rejected because their mask names a channel ≥ `n_channels`.
    pub rejected_mask: u32,
    /// `receive()` errors (a broken connection to a dead publisher).
    pub receive_errors: u32,
}

impl PollStats {
    /// True if anything was rejected or failed.
    pub fn has_rejections(&self) -> bool {
        self.rejected_channel_count + self.rejected_mask + self.receive_errors > 0
    }
}

/// Totals since the port was opened. Read them from the tick and report
/// them off the real-time thread (the port never logs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ShmCounters {
    /// Command messages accepted.
    pub commands: u64,
    /// Load-torque messages accepted.
    pub load_torques: u64,
    /// Messages rejected for a wrong channel count.
    pub rejected_channel_count: u64,
    /// Messages rejected for a mask bit ≥ the channel count.
    pub rejected_mask: u64,
    /// `receive()` errors.
    pub receive_errors: u64,
    /// State samples published.
    pub states_published: u64,
    /// State samples that could not be published.
    pub state_publish_failures: u64,
}

/// How many client ports are attached to the rig's services right now.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConnectedClients {
    /// Publishers on `command`.
    pub command_publishers: usize,
    /// Publishers on `load_torque`.
    pub load_torque_publishers: usize,
    /// Subscribers on `state` (counts a dead client until
    /// [`cleanup_dead_nodes`](crate::cleanup_dead_nodes) ran).
    pub state_subscribers: usize,
}

/// The iceoryx2 port of one rig: subscribes to `actemu/<rig>/command` and
/// `actemu/<rig>/load_torque`, publishes `actemu/<rig>/state`.
///
/// # Real-time
/// Create it on the real-time thread (iceoryx2 `ipc` ports are not `Send`),
/// before the loop: opening allocates and touches the file system. In the
/// loop, [`poll`](Self::poll) and [`publish_state`](Self::publish_state)
/// never block and never wait on a subscriber (safe overflow: a full client
/// queue loses its oldest sample). Measured by the `rt_alloc` test:
/// `poll` does not allocate; `publish_state` makes exactly one 48 B heap
/// allocation per call, inside iceoryx2 0.10.0 (`Publisher::loan_uninit`
/// puts the sample's shared state in an `Rc`, freed at `send`; every
/// iceoryx2 publish path does this). A client connecting or leaving makes
/// iceoryx2 update its connection list, which may allocate too.
pub struct ShmPort {
    // Field order is drop order: ports, then services, then the node.
    state_pub: Publisher<ipc::Service, State, ()>,
    command_sub: Subscriber<ipc::Service, Command, ()>,
    load_sub: Subscriber<ipc::Service, LoadTorque, ()>,
    state_service: PortFactory<ipc::Service, State, ()>,
    command_service: PortFactory<ipc::Service, Command, ()>,
    load_service: PortFactory<ipc::Service, LoadTorque, ()>,
    _node: Node<ipc::Service>,
    rig: String,
    n_channels: usize,
    command_drain_limit: usize,
    load_drain_limit: usize,
    counters: ShmCounters,
}

impl core::fmt::Debug for ShmPort {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("ShmPort")
            .field("rig", &self.rig)
            .field("n_channels", &self.n_channels)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

fn check_limits(l: &ShmLimits) -> Result<(), PortOpenError> {
    l.validate()
        .map_err(|(field, value)| PortOpenError::InvalidLimits { field, value })
}

impl ShmPort {
    /// Opens (or creates) the three services of `rig` for `n_channels`
    /// channels with the QoS of `limits`, and creates the state publisher
    /// and the two input subscribers.
    ///
    /// The state publisher is created first and the state service allows one
    /// publisher, so a second emulator for the same rig fails here with
    /// [`PortOpenError::RigAlreadyRunning`] before it touches the inputs.
    /// Every service carries the channel count as the attribute
    /// [`CHANNELS_ATTRIBUTE`](crate::CHANNELS_ATTRIBUTE); an existing service
    /// with another count gives [`PortOpenError::ChannelCountMismatch`].
    ///
    /// Not real-time: allocates and touches `/dev/shm` and `/tmp/iceoryx2`.
    /// Creating the node also removes the resources of dead iceoryx2 nodes
    /// (iceoryx2's default `cleanup_dead_nodes_on_creation`).
    pub fn open_or_create(
        rig: &str,
        n_channels: usize,
        limits: &ShmLimits,
    ) -> Result<ShmPort, PortOpenError> {
        if !is_valid_rig_name(rig) {
            return Err(PortOpenError::InvalidRigName { rig: rig.into() });
        }
        if !is_valid_channel_count(n_channels) {
            return Err(PortOpenError::InvalidChannelCount { n_channels });
        }
        check_limits(limits)?;
        let rig_s = rig.to_string();
        let node = create_node(&emulator_node_name(rig)).map_err(|source| PortOpenError::Node {
            rig: rig_s.clone(),
            source,
        })?;
        let verifier = channels_verifier(n_channels)
            .ok_or(PortOpenError::InvalidChannelCount { n_channels })?;
        // Both names are valid once the rig name is (checked above).
        let name = |kind| {
            to_service_name(rig, kind)
                .ok_or_else(|| PortOpenError::InvalidRigName { rig: rig_s.clone() })
        };

        let service_err = |service: ServiceKind, source: PublishSubscribeOpenOrCreateError| {
            PortOpenError::Service {
                rig: rig_s.clone(),
                service,
                source,
            }
        };
        let is_attr_mismatch = |e: &PublishSubscribeOpenOrCreateError| {
            matches!(
                e,
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleAttributes
                )
            )
        };

        // state: exactly one publisher, the running emulator.
        let state_name = name(ServiceKind::State)?;
        let state_service = node
            .service_builder(&state_name)
            .publish_subscribe::<State>()
            .max_publishers(1)
            .max_subscribers(limits.max_state_subscribers)
            .max_nodes(limits.max_nodes)
            .subscriber_max_buffer_size(limits.state_buffer_size)
            .history_size(limits.state_history_size)
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verifier)
            .map_err(|e| {
                if is_attr_mismatch(&e) {
                    // Tell a running instance from leftovers of another size.
                    match node
                        .service_builder(&state_name)
                        .publish_subscribe::<State>()
                        .open()
                    {
                        Ok(s) if s.dynamic_config().number_of_publishers() > 0 => {
                            PortOpenError::RigAlreadyRunning {
                                rig: rig_s.clone(),
                                pid: running_instance_pid(rig),
                            }
                        }
                        Ok(s) => PortOpenError::ChannelCountMismatch {
                            rig: rig_s.clone(),
                            service: ServiceKind::State,
                            expected: n_channels,
                            found: channels_of(s.attributes()),
                        },
                        Err(_) => service_err(ServiceKind::State, e),
                    }
                } else {
                    service_err(ServiceKind::State, e)
                }
            })?;
        let state_pub = state_service
            .publisher_builder()
            // Only consulted with safe overflow off; set so a changed
            // default can never make the tick wait for a subscriber.
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(1)
            .create()
            .map_err(|source| match source {
                PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    PortOpenError::RigAlreadyRunning {
                        rig: rig_s.clone(),
                        pid: running_instance_pid(rig),
                    }
                }
                source => PortOpenError::Publisher {
                    rig: rig_s.clone(),
                    source,
                },
            })?;

        let mismatch =
            |service: ServiceKind, found: Option<usize>| PortOpenError::ChannelCountMismatch {
                rig: rig_s.clone(),
                service,
                expected: n_channels,
                found,
            };

        let command_name = name(ServiceKind::Command)?;
        let command_service = node
            .service_builder(&command_name)
            .publish_subscribe::<Command>()
            .max_publishers(limits.max_command_publishers)
            .max_subscribers(2) // the emulator and one monitor/recorder
            .max_nodes(limits.max_nodes)
            .subscriber_max_buffer_size(limits.input_buffer_size)
            .history_size(0) // a command from before the start is not replayed
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verifier)
            .map_err(|e| {
                if is_attr_mismatch(&e) {
                    let found = node
                        .service_builder(&command_name)
                        .publish_subscribe::<Command>()
                        .open()
                        .ok()
                        .and_then(|s| channels_of(s.attributes()));
                    mismatch(ServiceKind::Command, found)
                } else {
                    service_err(ServiceKind::Command, e)
                }
            })?;
        let load_name = name(ServiceKind::LoadTorque)?;
        let load_service = node
            .service_builder(&load_name)
            .publish_subscribe::<LoadTorque>()
            .max_publishers(limits.max_load_torque_publishers)
            .max_subscribers(2)
            .max_nodes(limits.max_nodes)
            .subscriber_max_buffer_size(limits.input_buffer_size)
            .history_size(0)
            .enable_safe_overflow(true)
            .open_or_create_with_attributes(&verifier)
            .map_err(|e| {
                if is_attr_mismatch(&e) {
                    let found = node
                        .service_builder(&load_name)
                        .publish_subscribe::<LoadTorque>()
                        .open()
                        .ok()
                        .and_then(|s| channels_of(s.attributes()));
                    mismatch(ServiceKind::LoadTorque, found)
                } else {
                    service_err(ServiceKind::LoadTorque, e)
                }
            })?;
        let sub_err = |service, source| PortOpenError::Subscriber {
            rig: rig_s.clone(),
            service,
            source,
        };
        let command_sub = command_service
            .subscriber_builder()
            .buffer_size(limits.input_buffer_size)
            .create()
            .map_err(|e| sub_err(ServiceKind::Command, e))?;
        let load_sub = load_service
            .subscriber_builder()
            .buffer_size(limits.input_buffer_size)
            .create()
            .map_err(|e| sub_err(ServiceKind::LoadTorque, e))?;

        Ok(ShmPort {
            state_pub,
            command_sub,
            load_sub,
            state_service,
            command_service,
            load_service,
            _node: node,
            rig: rig_s,
            n_channels,
            // Each publisher has its own queue to us; this bounds one poll's
            // work even if clients flood.
            command_drain_limit: limits.input_buffer_size * limits.max_command_publishers,
            load_drain_limit: limits.input_buffer_size * limits.max_load_torque_publishers,
            counters: ShmCounters::default(),
        })
    }

    /// The rig name.
    pub fn rig(&self) -> &str {
        &self.rig
    }

    /// The rig's channel count.
    pub fn n_channels(&self) -> usize {
        self.n_channels
    }

    /// Totals since open.
    pub fn counters(&self) -> ShmCounters {
        self.counters
    }

    /// The client ports attached right now (reads shared-memory counters;
    /// cheap, allocation-free).
    pub fn connected_clients(&self) -> ConnectedClients {
        ConnectedClients {
            command_publishers: self.command_service.dynamic_config().number_of_publishers(),
            load_torque_publishers: self.load_service.dynamic_config().number_of_publishers(),
            state_subscribers: self.state_service.dynamic_config().number_of_subscribers(),
        }
    }

    /// Drains both input services without blocking, in arrival order per
    /// publisher (commands first, then load torques), and calls `on_input`
    /// once for every valid channel of every accepted message. Call it once
    /// per tick before sampling the inputs; the last value per channel is the
    /// one to hold. (One callback, not two, so that it may mutate the same
    /// per-channel input storage for both kinds.)
    ///
    /// A message whose `n_channels` differs from the rig's, or whose mask
    /// names a channel ≥ `n_channels`, is skipped whole and counted. Values
    /// are passed on as they are (NaN included): range and finiteness checks
    /// belong to the rig's input handling, which flags `REJECTED`.
    ///
    /// # Real-time
    /// Non-blocking, allocation-free in steady state, at most
    /// `input_buffer_size × max_*_publishers` messages per service per call.
    pub fn poll(&mut self, mut on_input: impl FnMut(Input)) -> PollStats {
        let mut stats = PollStats::default();
        let n = self.n_channels;
        let commands = drain(
            &self.command_sub,
            self.command_drain_limit,
            n,
            &mut stats,
            &mut on_input,
        );
        stats.commands += commands;
        let loads = drain(
            &self.load_sub,
            self.load_drain_limit,
            n,
            &mut stats,
            &mut on_input,
        );
        stats.load_torques += loads;
        let c = &mut self.counters;
        c.commands += u64::from(stats.commands);
        c.load_torques += u64::from(stats.load_torques);
        c.rejected_channel_count += u64::from(stats.rejected_channel_count);
        c.rejected_mask += u64::from(stats.rejected_mask);
        c.receive_errors += u64::from(stats.receive_errors);
        stats
    }

    /// Publishes the state of tick `tick` at rig time `t_s` by zero-copy
    /// loan: writes the header and `channels` straight into the shared
    /// sample, zeroes the unused capacity, sends. Returns the number of
    /// subscribers reached.
    ///
    /// `channels.len()` must be the rig's channel count. A failure is
    /// returned and counted; the next tick simply tries again.
    ///
    /// # Real-time
    /// Never blocks (safe overflow: a slow or dead subscriber loses its
    /// oldest state), O(`MAX_CHANNELS`). One 48 B heap allocation per call,
    /// made and freed inside iceoryx2 0.10.0's loan (see [`ShmPort`]).
    pub fn publish_state(
        &mut self,
        tick: u64,
        t_s: f64,
        channels: &[ChannelStatus],
    ) -> Result<usize, PublishError> {
        let r = self.publish_state_inner(tick, t_s, channels);
        match r {
            Ok(_) => self.counters.states_published += 1,
            Err(_) => self.counters.state_publish_failures += 1,
        }
        r
    }

    fn publish_state_inner(
        &mut self,
        tick: u64,
        t_s: f64,
        channels: &[ChannelStatus],
    ) -> Result<usize, PublishError> {
        let n = self.n_channels;
        if channels.len() != n {
            return Err(PublishError::ChannelCountMismatch {
                expected: n,
                got: channels.len(),
            });
        }
        let mut sample = self.state_pub.loan_uninit().map_err(PublishError::Loan)?;
        let p: *mut State = sample.payload_mut().as_mut_ptr();
        // SAFETY: `p` points at a loaned, exclusively owned, properly aligned
        // `State` in shared memory. Every field is written below through raw
        // pointers (no reference to uninitialised memory is formed): the
        // header, entries 0..n from `channels`, and entries n..MAX zeroed
        // (all-zero bits are a valid `StateChannel`). So the payload is fully
        // initialised before `assume_init`.
        let sample = unsafe {
            core::ptr::addr_of_mut!((*p).tick).write(tick);
            core::ptr::addr_of_mut!((*p).t_s).write(t_s);
            core::ptr::addr_of_mut!((*p).stamp_ns).write(monotonic_ns());
            core::ptr::addr_of_mut!((*p).n_channels).write(n as u32);
            core::ptr::addr_of_mut!((*p)._reserved).write(0);
            let ch = core::ptr::addr_of_mut!((*p).channels).cast::<StateChannel>();
            for (i, s) in channels.iter().enumerate() {
                ch.add(i).write(StateChannel::from(s));
            }
            core::ptr::write_bytes(ch.add(n), 0, MAX_CHANNELS - n);
            sample.assume_init()
        };
        sample.send().map_err(PublishError::Send)
    }
}

/// The pid of the running emulator of `rig`, for the error message: a live
/// node with the emulator's name in another process (our own refused node
/// has that name too), else in this one.
pub(crate) fn running_instance_pid(rig: &str) -> Option<i32> {
    let name = emulator_node_name(rig);
    let me = std::process::id() as i32;
    let pids: Vec<i32> = crate::cleanup::list_nodes()
        .ok()?
        .into_iter()
        .filter(|n| n.alive && n.name.as_deref() == Some(name.as_str()))
        .filter_map(|n| n.pid)
        .collect();
    pids.iter()
        .copied()
        .find(|&p| p != me)
        .or_else(|| pids.first().copied())
}

fn emulator_node_name(rig: &str) -> String {
    format!("actemu-emulator-{rig}")
}

/// Calls `f(i)` for every set bit `i` of `mask`, lowest first.
fn for_each_bit(mut mask: u64, mut f: impl FnMut(usize)) {
    while mask != 0 {
        let i = mask.trailing_zeros() as usize;
        f(i);
        mask &= mask - 1;
    }
}

/// The two payloads clients publish. They share one layout, so one drain
/// loop ([`drain`]) serves both services.
trait InputPayload: ZeroCopySend + core::fmt::Debug {
    /// The sender's channel count and validity mask.
    fn header(&self) -> (u32, u64);
    /// The input of one valid channel.
    fn input(&self, channel: usize) -> Input;
}

impl InputPayload for Command {
    fn header(&self) -> (u32, u64) {
        (self.n_channels, self.valid_mask)
    }
    fn input(&self, channel: usize) -> Input {
        Input::Command {
            channel,
            value: self.values[channel],
            seq: self.seq,
            t_ns: self.t_ns,
        }
    }
}

impl InputPayload for LoadTorque {
    fn header(&self) -> (u32, u64) {
        (self.n_channels, self.valid_mask)
    }
    fn input(&self, channel: usize) -> Input {
        Input::LoadTorque {
            channel,
            value: self.values[channel],
            seq: self.seq,
            t_ns: self.t_ns,
        }
    }
}

/// Why [`ShmPort::poll`] drops a command or load-torque message whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputReject {
    /// Its `n_channels` is not the rig's channel count.
    ChannelCount,
    /// Its `valid_mask` has a bit at or above the rig's channel count.
    Mask,
}

/// Applies to one received [`Command`] the rule [`ShmPort::poll`] applies
/// to every one: for a rig of `n_channels` channels, the message is
/// rejected whole if its channel count differs or its mask names a channel
/// beyond the rig's, else `on_input` is called once per set bit, lowest
/// first. Any bit pattern of the payload is a valid input (a client's bytes
/// are not trusted).
///
/// # Real-time
/// Allocation-free, O(set bits).
pub fn decode_command(
    m: &Command,
    n_channels: usize,
    mut on_input: impl FnMut(Input),
) -> Result<(), InputReject> {
    decode(m, n_channels, &mut on_input)
}

/// [`decode_command`] for a [`LoadTorque`] message.
pub fn decode_load_torque(
    m: &LoadTorque,
    n_channels: usize,
    mut on_input: impl FnMut(Input),
) -> Result<(), InputReject> {
    decode(m, n_channels, &mut on_input)
}

fn decode<T: InputPayload>(
    m: &T,
    n: usize,
    on_input: &mut impl FnMut(Input),
) -> Result<(), InputReject> {
    let (count, mask) = m.header();
    if count as usize != n {
        Err(InputReject::ChannelCount)
    } else if mask & !channel_mask(n) != 0 {
        Err(InputReject::Mask)
    } else {
        for_each_bit(mask, |channel| on_input(m.input(channel)));
        Ok(())
    }
}

/// Receives at most `limit` samples from `sub` without blocking: a message
/// whose channel count is not `n` or whose mask names a channel ≥ `n` is
/// dropped whole and counted in `stats`; every valid channel of the others
/// goes to `on_input`. Returns the number of messages accepted.
fn drain<T: InputPayload>(
    sub: &Subscriber<ipc::Service, T, ()>,
    limit: usize,
    n: usize,
    stats: &mut PollStats,
    on_input: &mut impl FnMut(Input),
) -> u32 {
    let mut accepted = 0;
    for _ in 0..limit {
        match sub.receive() {
            Ok(Some(sample)) => match decode(sample.payload(), n, &mut *on_input) {
                Ok(()) => accepted += 1,
                Err(InputReject::ChannelCount) => stats.rejected_channel_count += 1,
                Err(InputReject::Mask) => stats.rejected_mask += 1,
            },
            Ok(None) => break,
            Err(_) => {
                stats.receive_errors += 1;
                break;
            }
        }
    }
    accepted
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn for_each_bit_visits_set_bits_in_order() {
        let mut seen = Vec::new();
        for_each_bit(0b1010_0001 | 1 << 63, |i| seen.push(i));
        assert_eq!(seen, vec![0, 5, 7, 63]);
    }

    #[test]
    fn invalid_arguments_are_refused_before_touching_iceoryx2() {
        let l = ShmLimits::default();
        assert!(matches!(
            ShmPort::open_or_create("a/b", 4, &l),
            Err(PortOpenError::InvalidRigName { .. })
        ));
        assert!(matches!(
            ShmPort::open_or_create("ok", 0, &l),
            Err(PortOpenError::InvalidChannelCount { n_channels: 0 })
        ));
        assert!(matches!(
            ShmPort::open_or_create("ok", MAX_CHANNELS + 1, &l),
            Err(PortOpenError::InvalidChannelCount { .. })
        ));
        let bad = ShmLimits {
            state_history_size: 9,
            state_buffer_size: 8,
            ..l
        };
        assert_eq!(
            ShmPort::open_or_create("ok", 4, &bad).unwrap_err(),
            PortOpenError::InvalidLimits {
                field: "state_history_size",
                value: 9
            }
        );
    }
}
