//! The ROS 2 node: subscriptions to inputs, state publishers, diagnostics,
//! `/clock` and `~/set_failure`, all in one task on the runner's tokio
//! runtime (plus ros2-client's spinner task).

use crate::config::{
    ClockSource, CommandsType, QosConfig, Reliability, Ros2Config, Ros2ConfigError, StampMode,
};
use crate::discovery::NetworkChoice;
use crate::netns::{NetnsError, dds_interlock};
use actemu_core::{
    ChannelStatus, FailureAction, FailureCommand, FailureRequest, FailureSender, Flags,
    InputWriter, OutputReceiver, TickBuf,
};
use actemu_msgs::builtin_interfaces::Time;
use actemu_msgs::{
    RosMessage, control_msgs, diagnostic_msgs, fill_dynamic_joint_state, fill_joint_state,
    message_type_name, rosgraph_msgs, sensor_msgs, std_msgs,
};
use futures::StreamExt;
use ros2_client::{Context, Message, Name, Node, NodeName, NodeOptions, Publisher};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

/// Run-time options the runner chooses (not part of the rig's `[ros2]`
/// section).
#[derive(Default)]
pub struct SpawnOptions {
    /// Where `~/set_failure` requests go; without it every request is
    /// refused and counted.
    pub failures: Option<FailureSender>,
    /// Lockstep mode: states are stamped with model time, so subscribers
    /// can run with `use_sim_time`, and `/clock` (rosgraph_msgs/Clock, the
    /// model time of each tick) is published unless `[ros2] clock =
    /// "follow"` (then an external `/clock` releases the ticks, which only a
    /// [`SpawnOptions::permit`] can enforce). In real time (false) stamps
    /// are the tick's deadline on the wall clock, see
    /// [`PortHandle::stamp_epoch_ns`].
    pub lockstep: bool,
    /// Lockstep pacing ([`actemu_core::permit`]): the port grants the ticks
    /// it can take, so none is dropped. Tick 0 waits for `min_subscribers`
    /// matched state subscribers; then the driver may run as far ahead as
    /// the output ring holds and, with `clock = "follow"`, no further than
    /// the external `/clock`; states are published reliable and wait for
    /// the subscribers' acknowledgments (back-pressure). Without it (a
    /// driver that steps on its own) the port publishes what it receives.
    pub permit: Option<actemu_core::TickPermit>,
    /// The run's other ports: each one's [`actemu_core::PortReport`] is
    /// published on `/diagnostics` too (`<node>: <section> port`).
    pub other_ports: Option<actemu_core::ReportsProbe>,
    /// Woken after every `state_decimation`-th tick
    /// ([`actemu_core::PortContext::tick_waiter`]): the port publishes each
    /// tick as soon as it is in the ring. Without it the ring is polled
    /// every `max(dt · state_decimation, 1 ms)`.
    pub tick_waiter: Option<actemu_core::notify::TickWaiter>,
    /// The rig's name: `hardware_id` of every `/diagnostics` status.
    pub rig_name: String,
}

impl std::fmt::Debug for SpawnOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpawnOptions")
            .field("failures", &self.failures)
            .field("lockstep", &self.lockstep)
            .field("permit", &self.permit.is_some())
            .field("other_ports", &self.other_ports.is_some())
            .field("tick_waiter", &self.tick_waiter.is_some())
            .field("rig_name", &self.rig_name)
            .finish()
    }
}

/// Why the port could not start.
#[derive(Debug, thiserror::Error)]
pub enum PortOpenError {
    /// The `[ros2]` section is invalid.
    #[error(transparent)]
    Config(#[from] Ros2ConfigError),
    /// The test interlock refused (the host's namespace under
    /// `ACTEMU_DDS_REQUIRE_PRIVATE_NETNS=1`).
    #[error(transparent)]
    Netns(#[from] NetnsError),
    /// The ROS 2 environment or `interfaces` cannot be used (the text names
    /// the variable or key).
    #[error("ros2 port: {0}")]
    Network(String),
    /// The actuator names do not fit the input writer.
    #[error("ros2 port: {names} actuator names but the input writer has {channels} channels")]
    ChannelMismatch {
        /// Names given.
        names: usize,
        /// Channels of the writer.
        channels: usize,
    },
    /// No actuator, a duplicate name, or an empty name.
    #[error("ros2 port: bad actuator names: {0}")]
    Names(String),
    /// `dt_s` is not finite and positive.
    #[error("ros2 port: dt_s must be finite and > 0 (got {0})")]
    BadDt(f64),
    /// ros2-client / RustDDS refused to create an entity.
    #[error("ros2 port: cannot create {what}: {detail}")]
    Dds {
        /// The entity, e.g. `publisher ~/joint_states`.
        what: String,
        /// ros2-client's error text.
        detail: String,
    },
}

/// Counters of the port, for the status line and the log.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PortStats {
    /// `~/commands` messages staged.
    pub commands: u64,
    /// `~/commands_named` messages staged.
    pub commands_named: u64,
    /// `~/load_torque` messages staged.
    pub load_torques: u64,
    /// Messages rejected for a wrong length (any input topic, including
    /// `values`/`dof_names` length mismatches).
    pub rejected_length: u64,
    /// `~/commands_named` messages rejected for an unknown or repeated name.
    pub rejected_name: u64,
    /// Samples that could not be deserialized (ros2-client read errors).
    pub read_errors: u64,
    /// `~/set_failure` requests applied (queued to the tick).
    pub failure_requests: u64,
    /// `~/set_failure` requests refused (syntax, unknown actuator, no
    /// failure queue, queue full).
    pub failure_rejected: u64,
    /// Ticks received from the output ring.
    pub ticks: u64,
    /// Ticks the real-time side dropped because the ring was full.
    pub ticks_dropped: u64,
    /// `~/joint_states` messages published (one `~/dynamic_joint_states`
    /// goes with each).
    pub states_published: u64,
    /// Publishes that failed (reliable window full, DDS errors).
    pub publish_errors: u64,
    /// `/diagnostics` messages published.
    pub diagnostics: u64,
    /// `/clock` messages published.
    pub clocks: u64,
}

#[derive(Default)]
struct Counters {
    commands: AtomicU64,
    commands_named: AtomicU64,
    load_torques: AtomicU64,
    rejected_length: AtomicU64,
    rejected_name: AtomicU64,
    read_errors: AtomicU64,
    failure_requests: AtomicU64,
    failure_rejected: AtomicU64,
    ticks: AtomicU64,
    ticks_dropped: AtomicU64,
    states_published: AtomicU64,
    publish_errors: AtomicU64,
    diagnostics: AtomicU64,
    clocks: AtomicU64,
}

fn inc(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

impl Counters {
    fn snapshot(&self) -> PortStats {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        PortStats {
            commands: g(&self.commands),
            commands_named: g(&self.commands_named),
            load_torques: g(&self.load_torques),
            rejected_length: g(&self.rejected_length),
            rejected_name: g(&self.rejected_name),
            read_errors: g(&self.read_errors),
            failure_requests: g(&self.failure_requests),
            failure_rejected: g(&self.failure_rejected),
            ticks: g(&self.ticks),
            ticks_dropped: g(&self.ticks_dropped),
            states_published: g(&self.states_published),
            publish_errors: g(&self.publish_errors),
            diagnostics: g(&self.diagnostics),
            clocks: g(&self.clocks),
        }
    }
}

/// The running port.
#[derive(Debug)]
pub struct PortHandle {
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
    wake: Arc<tokio::sync::Notify>,
    done: std::sync::mpsc::Receiver<()>,
    epoch_ns: i64,
    prefix: String,
    network: NetworkChoice,
}

impl core::fmt::Debug for Counters {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.snapshot().fmt(f)
    }
}

impl PortHandle {
    /// The counters now.
    pub fn stats(&self) -> PortStats {
        self.counters.snapshot()
    }
    /// The epoch of tick-indexed stamps: with [`StampMode::Tick`] (and
    /// for ticks that carry no deadline) header stamps are
    /// `stamp_epoch_ns + round(t_s · 1e9)` (ns since the Unix epoch), the
    /// wall clock at spawn, so tick k of a message is `(stamp − epoch) / dt`;
    /// 0 with [`SpawnOptions::lockstep`] (model time, as on `/clock`).
    /// With [`StampMode::Deadline`] (the default) a real-time tick is
    /// stamped with its deadline on the wall clock instead
    /// ([`actemu_core::TickTiming::stamp_ns`]).
    pub fn stamp_epoch_ns(&self) -> i64 {
        self.epoch_ns
    }
    /// The DDS domain and networks in use, and why.
    pub fn network(&self) -> &NetworkChoice {
        &self.network
    }
    /// The node's private topic namespace, e.g. `/hil/actemu`
    /// (`~/commands` is `<prefix>/commands`, DDS topic `rt<prefix>/commands`).
    pub fn topic_prefix(&self) -> &str {
        &self.prefix
    }
    /// Stops the port: the node, its DDS participant and threads go away.
    /// A paced lockstep port first publishes every tick still in its ring.
    /// Blocks up to 5 s for the task to finish; call it from outside the
    /// runtime's worker threads. Returns the final counters.
    pub fn shutdown(self) -> PortStats {
        self.stop.store(true, Ordering::Relaxed);
        self.wake.notify_one();
        let _ = self.done.recv_timeout(Duration::from_secs(5));
        self.counters.snapshot()
    }
}

/// Ticks one drain of the output ring handles at most (see `PortState::drain`).
const MAX_TICKS_PER_DRAIN: u64 = 64;

/// How long a paced lockstep publish waits for a matched reliable
/// subscriber to acknowledge (room in the send window) before the sample
/// is given up and counted as a publish error: a subscriber that stalls
/// this long (or vanished without a goodbye) must not hang the run.
const PACED_PUBLISH_WAIT: Duration = Duration::from_secs(2);

/// After the state subscribers matched, tick 0 waits this much longer: DDS
/// discovery is not symmetric, and a volatile reader that has not yet
/// matched our writer (its side of the exchange, which we cannot see)
/// would never receive the samples written before it did.
const DISCOVERY_SETTLE: Duration = Duration::from_millis(250);

/// A paced lockstep run ([`SpawnOptions::permit`]).
struct Pacing {
    permit: actemu_core::TickPermit,
    /// `clock = "follow"`: ticks wait for the external `/clock`.
    follow: bool,
    /// Follow: the external clock released ticks k < clock_end.
    clock_end: u64,
    /// The subscribers matched: ticks may be granted.
    started: bool,
    min_subscribers: usize,
    /// Subscribers matched on `~/joint_states`, `~/dynamic_joint_states`.
    matched: [usize; 2],
    /// When enough had matched (tick 0 follows [`DISCOVERY_SETTLE`] later).
    matched_at: Option<std::time::Instant>,
    /// When tick 0 stops waiting for them.
    deadline: std::time::Instant,
    timeout_s: f64,
}

/// `~/commands` as configured (`commands_type`).
enum CmdSub {
    Array(ros2_client::Subscription<std_msgs::Float64MultiArray>),
    Joint(ros2_client::Subscription<sensor_msgs::JointState>),
}

enum Cmd {
    Array(Vec<f64>),
    Joint(sensor_msgs::JointState),
}

struct Pubs {
    joint_states: StateWriter<sensor_msgs::JointState>,
    dynamic: StateWriter<control_msgs::DynamicJointState>,
    diagnostics: Publisher<diagnostic_msgs::DiagnosticArray>,
    clock: Option<Publisher<rosgraph_msgs::Clock>>,
}

/// A state topic's writer: ros2-client's publisher, or (paced lockstep) a
/// RustDDS writer whose reliable send window is `states_qos.depth` samples
/// (a `ResourceLimits` QoS that ros2-client's profile cannot express): a
/// write waits while a matched reliable subscriber has that many samples
/// unacknowledged, and the end of the run waits for its acknowledgments.
/// The paced writers are not listed in the node's `ros_discovery_info`
/// (`ros2 node info` does not show them; `ros2 topic` tools do).
enum StateWriter<M: serde::Serialize> {
    Ros(Publisher<M>),
    Paced(ros2_client::dds::rustdds::no_key::DataWriterCdr<M>),
}

impl<M: serde::Serialize> StateWriter<M> {
    /// Publishes `m`; paced, waits for room in the send window (at most
    /// [`PACED_PUBLISH_WAIT`]). False if it was not sent.
    async fn publish(&self, m: M) -> bool {
        match self {
            StateWriter::Ros(p) => p.publish(m).is_ok(),
            StateWriter::Paced(w) => w
                .async_write(m, Some(ros2_client::ros2::Timestamp::now()))
                .await
                .is_ok(),
        }
    }

    /// Matched subscribers (paced writers only), from the writer's
    /// publication-matched events; `last` is the count seen before.
    fn matched(&self, last: usize) -> usize {
        use ros2_client::dds::rustdds::{StatusEvented, dds::statusevents::DataWriterStatus};
        let StateWriter::Paced(w) = self else {
            return last;
        };
        let mut n = last;
        while let Some(st) = w.try_recv_status() {
            if let DataWriterStatus::PublicationMatched { current, .. } = st {
                n = current.count().max(0) as usize;
            }
        }
        n
    }

    /// Paced: waits (at most `wait`) until every matched reliable
    /// subscriber acknowledged every sample.
    async fn flush(&self, wait: Duration) {
        if let StateWriter::Paced(w) = self {
            let _ = tokio::time::timeout(wait, w.async_wait_for_acknowledgments()).await;
        }
    }
}

/// A paced state writer on `ns/base` (see [`StateWriter`]).
fn paced_writer<M: RosMessage + Message>(
    node: &mut Node,
    ctx: &Context,
    ns: &str,
    base: &str,
    window: usize,
) -> Result<StateWriter<M>, PortOpenError> {
    use ros2_client::ros2::{QosPolicyBuilder, policy};
    let window = i32::try_from(window).unwrap_or(i32::MAX);
    let qos = QosPolicyBuilder::new()
        .reliability(policy::Reliability::Reliable {
            max_blocking_time: PACED_PUBLISH_WAIT.into(),
        })
        .durability(policy::Durability::Volatile)
        .history(policy::History::KeepLast { depth: window })
        .resource_limits(policy::ResourceLimits {
            max_samples: window,
            max_instances: 1,
            max_samples_per_instance: window,
        })
        .build();
    let p = QosConfig {
        reliability: Reliability::Reliable,
        depth: window as usize,
    }
    .paced_profile(PACED_PUBLISH_WAIT);
    let t = node
        .create_topic(&name(ns, base)?, message_type_name::<M>(), &p)
        .map_err(dds_err(format!("topic {ns}/{base}")))?;
    let dp = ctx.domain_participant();
    let publisher = dp.create_publisher(&qos).map_err(|e| PortOpenError::Dds {
        what: format!("publisher {ns}/{base}"),
        detail: format!("{e:?}"),
    })?;
    let w = publisher
        .create_datawriter_no_key_cdr::<M>(&t, Some(qos))
        .map_err(|e| PortOpenError::Dds {
            what: format!("writer {ns}/{base}"),
            detail: format!("{e:?}"),
        })?;
    Ok(StateWriter::Paced(w))
}

fn dds_err(what: impl Into<String>) -> impl FnOnce(ros2_client::CreateError) -> PortOpenError {
    let what = what.into();
    move |e| PortOpenError::Dds {
        what,
        detail: format!("{e:?}"),
    }
}

fn name(ns: &str, base: &str) -> Result<Name, PortOpenError> {
    Name::new(ns, base).map_err(|e| PortOpenError::Dds {
        what: format!("topic name {ns}/{base}"),
        detail: format!("{e:?}"),
    })
}

fn publisher<M: RosMessage + Message>(
    node: &mut Node,
    ns: &str,
    base: &str,
    qos: &QosConfig,
) -> Result<Publisher<M>, PortOpenError> {
    publisher_with(node, ns, base, qos.profile())
}

fn publisher_with<M: RosMessage + Message>(
    node: &mut Node,
    ns: &str,
    base: &str,
    p: ros2_client::QosProfile,
) -> Result<Publisher<M>, PortOpenError> {
    let t = node
        .create_topic(&name(ns, base)?, message_type_name::<M>(), &p)
        .map_err(dds_err(format!("topic {ns}/{base}")))?;
    node.create_publisher(&t, Some(p))
        .map_err(dds_err(format!("publisher {ns}/{base}")))
}

fn subscription<M: RosMessage + Message + 'static>(
    node: &mut Node,
    ns: &str,
    base: &str,
    qos: &QosConfig,
) -> Result<ros2_client::Subscription<M>, PortOpenError> {
    let p = qos.profile();
    let t = node
        .create_topic(&name(ns, base)?, message_type_name::<M>(), &p)
        .map_err(dds_err(format!("topic {ns}/{base}")))?;
    node.create_subscription(&t, Some(p))
        .map_err(dds_err(format!("subscription {ns}/{base}")))
}

/// Starts the ROS 2 port on `handle` (the runner's runtime).
///
/// `names` are the actuator names in config order (`inputs` must have that
/// many channels); `dt_s` is the tick period. Refuses (with
/// [`PortOpenError::Netns`]) unless the process is in a private
/// loopback-only network namespace, see [`crate::netns`].
///
/// # Real-time
/// The real-time thread never waits on DDS: inputs are staged into `inputs`
/// (wait-free) and states drained from `outputs` (wait-free), both by the
/// port's task. The ring is polled every `max(dt · state_decimation, 1 ms)`
/// (tokio's timer resolution is 1 ms): size it for at least 50 ms of ticks.
pub fn spawn(
    handle: &tokio::runtime::Handle,
    cfg: &Ros2Config,
    names: &[String],
    dt_s: f64,
    inputs: InputWriter,
    outputs: OutputReceiver,
    options: SpawnOptions,
) -> Result<PortHandle, PortOpenError> {
    cfg.validate()?;
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(PortOpenError::BadDt(dt_s));
    }
    if names.len() != inputs.n_channels() {
        return Err(PortOpenError::ChannelMismatch {
            names: names.len(),
            channels: inputs.n_channels(),
        });
    }
    if names.is_empty() {
        return Err(PortOpenError::Names("no actuator".into()));
    }
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() || names[..i].contains(n) {
            return Err(PortOpenError::Names(format!("{n:?} is empty or repeated")));
        }
    }
    let network = cfg.network().map_err(PortOpenError::Network)?;
    let builder = network.builder().map_err(PortOpenError::Network)?;
    // The test interlock runs before anything touches the network.
    dds_interlock()?;

    let dp = builder.build().map_err(|e| PortOpenError::Dds {
        what: "DDS participant".into(),
        detail: format!("{e:?}"),
    })?;
    let ctx = Context::from_domain_participant(dp).map_err(dds_err("DDS participant"))?;
    let node_name =
        NodeName::new(&cfg.namespace, &cfg.node_name).map_err(|e| PortOpenError::Dds {
            what: "node name".into(),
            detail: format!("{e:?}"),
        })?;
    let mut node = ctx
        .new_node(
            node_name,
            NodeOptions::new()
                .enable_rosout(false)
                .start_parameter_services(false),
        )
        .map_err(|e| PortOpenError::Dds {
            what: "node".into(),
            detail: format!("{e:?}"),
        })?;
    let prefix = cfg.topic_prefix();
    let p = prefix.as_str();
    let cmd_q = &cfg.commands_qos;
    let t = &cfg.topics;
    let topic = |remap: &Option<String>, ns: &str, base: &str| cfg.topic_name(remap, ns, base);
    let (cns, cb) = topic(&t.commands, p, "commands");
    let sub_cmd = match cfg.commands_type {
        CommandsType::Float64MultiArray => CmdSub::Array(subscription::<
            std_msgs::Float64MultiArray,
        >(&mut node, &cns, &cb, cmd_q)?),
        CommandsType::JointState => CmdSub::Joint(subscription::<sensor_msgs::JointState>(
            &mut node, &cns, &cb, cmd_q,
        )?),
    };
    let (ns, b) = topic(&t.commands_named, p, "commands_named");
    let sub_named = subscription::<control_msgs::MultiDOFCommand>(&mut node, &ns, &b, cmd_q)?;
    let (ns, b) = topic(&t.load_torque, p, "load_torque");
    let sub_load = subscription::<std_msgs::Float64MultiArray>(&mut node, &ns, &b, cmd_q)?;
    let (ns, b) = topic(&t.set_failure, p, "set_failure");
    let sub_fail = subscription::<std_msgs::String>(&mut node, &ns, &b, cmd_q)?;
    let st_q = &cfg.states_qos;
    // /diagnostics: reliable keep-last 10 like rclcpp's diagnostic_updater;
    // /clock: best-effort keep-last 1 like rclcpp::ClockQoS.
    let diag_q = QosConfig {
        reliability: Reliability::Reliable,
        depth: 10,
    };
    let clock_q = QosConfig {
        reliability: Reliability::BestEffort,
        depth: 1,
    };
    let paced = options.permit.is_some();
    let follow = options.lockstep && cfg.clock == ClockSource::Follow;
    let publish_clock = options.lockstep && !follow;
    // Paced: reliable states whose send window (the keep-last depth) is the
    // back-pressure; a publish waits for room, at most PACED_PUBLISH_WAIT.
    let (js_ns, js_b) = topic(&t.joint_states, p, "joint_states");
    let (djs_ns, djs_b) = topic(&t.dynamic_joint_states, p, "dynamic_joint_states");
    let (d_ns, d_b) = topic(&t.diagnostics, "/", "diagnostics");
    let (c_ns, c_b) = topic(&t.clock, "/", "clock");
    let (joint_states, dynamic) = if paced {
        (
            paced_writer(&mut node, &ctx, &js_ns, &js_b, st_q.depth)?,
            paced_writer(&mut node, &ctx, &djs_ns, &djs_b, st_q.depth)?,
        )
    } else {
        (
            StateWriter::Ros(publisher(&mut node, &js_ns, &js_b, st_q)?),
            StateWriter::Ros(publisher(&mut node, &djs_ns, &djs_b, st_q)?),
        )
    };
    let pubs = Pubs {
        joint_states,
        dynamic,
        diagnostics: publisher(&mut node, &d_ns, &d_b, &diag_q)?,
        clock: if publish_clock {
            Some(publisher(&mut node, &c_ns, &c_b, &clock_q)?)
        } else {
            None
        },
    };
    // The simulator's clock: best-effort (matches any publisher, like
    // rclcpp's ClockQoS); only its newest value matters.
    let sub_clock = if follow {
        let q = QosConfig {
            reliability: Reliability::BestEffort,
            depth: 10,
        };
        Some(subscription::<rosgraph_msgs::Clock>(
            &mut node, &c_ns, &c_b, &q,
        )?)
    } else {
        None
    };
    let spinner = node.spinner().map_err(dds_err("spinner"))?;
    handle.spawn(async move {
        if let Err(e) = spinner.spin().await {
            tracing::error!("ros2 port: spinner stopped: {e:?}");
        }
    });

    let epoch_ns = if options.lockstep {
        0
    } else {
        actemu_core::clock::realtime_ns() as i64
    };
    let counters = Arc::new(Counters::default());
    let stop = Arc::new(AtomicBool::new(false));
    let wake = Arc::new(tokio::sync::Notify::new());
    let (done_tx, done) = std::sync::mpsc::channel();
    let n = names.len();
    let state = PortState {
        names: names.to_vec(),
        inputs,
        outputs,
        failures: options.failures,
        counters: counters.clone(),
        seq: 0,
        epoch_ns,
        dt_s,
        decimation: cfg.state_decimation as u64,
        pubs,
        tick: TickBuf::new(n),
        diag: DiagWindow::default(),
        failures_set: vec![Vec::new(); n],
        last_tick: None,
        other_ports: options.other_ports,
        stamps: if options.lockstep {
            None
        } else {
            Some(cfg.stamps)
        },
        pacing: options.permit.map(|permit| Pacing {
            permit,
            follow,
            clock_end: 0,
            started: false,
            min_subscribers: cfg.min_subscribers as usize,
            matched: [0; 2],
            matched_at: None,
            deadline: std::time::Instant::now() + Duration::from_secs_f64(cfg.subscriber_timeout_s),
            timeout_s: cfg.subscriber_timeout_s,
        }),
        node: cfg.node_name.clone(),
        rig_name: options.rig_name,
        diag_prev: PortStats::default(),
    };
    let poll = Duration::from_secs_f64((dt_s * cfg.state_decimation as f64).max(1e-3));
    let waiter = options.tick_waiter;
    let diag_period = Duration::from_secs_f64(cfg.diagnostics_period_s);
    let (stop2, wake2) = (stop.clone(), wake.clone());
    handle.spawn(async move {
        run(
            state,
            node,
            ctx,
            sub_cmd,
            sub_named,
            sub_load,
            sub_fail,
            sub_clock,
            poll,
            waiter,
            diag_period,
            stop2,
            wake2,
        )
        .await;
        let _ = done_tx.send(());
    });
    tracing::info!(
        "ros2 port: node {}/{}, topics under {prefix}; {}",
        cfg.namespace,
        cfg.node_name,
        network.describe()
    );
    Ok(PortHandle {
        counters,
        stop,
        wake,
        done,
        epoch_ns,
        prefix,
        network,
    })
}

#[derive(Default)]
struct DiagWindow {
    ticks: u64,
    tet_sum_ns: u128,
    tet_max_ns: u64,
    wake_sum_ns: i128,
    wake_max_ns: i64,
    overruns: u64,
    overruns_at_start: Option<u64>,
    dropped_at_start: u64,
}

struct PortState {
    names: Vec<String>,
    inputs: InputWriter,
    outputs: OutputReceiver,
    failures: Option<FailureSender>,
    counters: Arc<Counters>,
    seq: u64,
    epoch_ns: i64,
    dt_s: f64,
    decimation: u64,
    pubs: Pubs,
    /// The tick being published, taken whole from `outputs`.
    tick: TickBuf,
    diag: DiagWindow,
    failures_set: Vec<Vec<&'static str>>,
    last_tick: Option<(u64, f64, Vec<ChannelStatus>)>,
    other_ports: Option<actemu_core::ReportsProbe>,
    /// None in lockstep (model time).
    stamps: Option<StampMode>,
    /// The node name: the prefix of the `/diagnostics` status names.
    node: String,
    /// `hardware_id` of every `/diagnostics` status.
    rig_name: String,
    /// The counters at the previous `/diagnostics`: levels judge the period.
    diag_prev: PortStats,
    /// Lockstep pacing, if the driver waits on this port.
    pacing: Option<Pacing>,
}

#[allow(clippy::too_many_arguments)]
async fn run(
    mut st: PortState,
    node: Node,
    ctx: Context,
    sub_cmd: CmdSub,
    sub_named: ros2_client::Subscription<control_msgs::MultiDOFCommand>,
    sub_load: ros2_client::Subscription<std_msgs::Float64MultiArray>,
    sub_fail: ros2_client::Subscription<std_msgs::String>,
    sub_clock: Option<ros2_client::Subscription<rosgraph_msgs::Clock>>,
    poll: Duration,
    waiter: Option<actemu_core::notify::TickWaiter>,
    diag_period: Duration,
    stop: Arc<AtomicBool>,
    wake: Arc<tokio::sync::Notify>,
) {
    // The tick waiter's eventfd on tokio's reactor; if it cannot be
    // registered, the poll interval does the work.
    let waiter = waiter.and_then(|w| {
        // SAFETY: the waiter owns its eventfd (shared only with the
        // notifier, which never closes it), so the descriptor stays open
        // and unchanged while the AsyncFd holds the waiter.
        let r = unsafe {
            tokio::io::unix::AsyncFd::register_with_interest(w, tokio::io::Interest::READABLE)
        };
        match r {
            Ok(a) => Some(a),
            Err(e) => {
                tracing::warn!("ros2 port: tick waiter unusable ({e}); polling the ring");
                None
            }
        }
    });
    // With the waiter the poll is only a safety net.
    let poll = if waiter.is_some() {
        poll.max(Duration::from_millis(100))
    } else {
        poll
    };
    // A drain that stopped at its batch limit leaves ticks whose
    // notifications were already taken: drain again after other work.
    let mut more = false;
    // One stream of commands, whichever type `~/commands` has.
    let cmd: futures::stream::BoxStream<'_, Result<Cmd, ros2_client::ReadError>> = match &sub_cmd {
        CmdSub::Array(s) => s
            .async_stream()
            .map(|r| r.map(|(m, _)| Cmd::Array(m.data)))
            .boxed(),
        CmdSub::Joint(s) => s
            .async_stream()
            .map(|r| r.map(|(m, _)| Cmd::Joint(m)))
            .boxed(),
    };
    let named = sub_named.async_stream();
    let load = sub_load.async_stream();
    let fail = sub_fail.async_stream();
    // Follow: the simulator's /clock (a stream that never yields otherwise).
    let clock: futures::stream::BoxStream<'_, _> = match &sub_clock {
        Some(s) => s.async_stream().boxed(),
        None => futures::stream::pending().boxed(),
    };
    futures::pin_mut!(cmd, named, load, fail, clock);
    // Paced lockstep: tick 0 waits for the state subscribers, checked on
    // this interval (the match is made by ros2-client's spinner).
    let mut match_t = tokio::time::interval(Duration::from_millis(10));
    match_t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let waiting = |st: &PortState| st.pacing.as_ref().is_some_and(|p| !p.started);
    let mut poll_t = tokio::time::interval(poll);
    poll_t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut diag_t = tokio::time::interval(diag_period);
    diag_t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    diag_t.tick().await;
    while !stop.load(Ordering::Relaxed) {
        tokio::select! {
            _ = wake.notified() => {}
            Some(r) = cmd.next() => st.on_cmd_sample(r),
            Some(r) = named.next() => st.on_named_sample(r),
            Some(r) = load.next() => st.on_load_sample(r),
            Some(r) = fail.next() => st.on_fail_sample(r),
            Some(r) = clock.next() => match r {
                Ok((m, _)) => {
                    // Inputs the simulator sent before this /clock are in
                    // their readers already (one DDS receive thread, in
                    // arrival order): stage them before releasing ticks.
                    take_pending_inputs(&mut st, &sub_cmd, &sub_named, &sub_load, &sub_fail);
                    st.on_clock(m.clock);
                }
                Err(e) => st.read_error("clock", &e),
            },
            _ = match_t.tick(), if waiting(&st) => st.check_subscribers(),
            r = async { waiter.as_ref().unwrap().readable().await }, if waiter.is_some() => {
                if let Ok(mut g) = r {
                    g.get_inner().drain();
                    g.clear_ready();
                }
                more = st.drain().await;
            }
            _ = tokio::task::yield_now(), if more => more = st.drain().await,
            _ = poll_t.tick() => more = st.drain().await,
            _ = diag_t.tick() => st.publish_diagnostics(),
        }
    }
    // Paced lockstep: every tick the driver ran is published before the
    // node goes (the driver stopped, so the ring only empties).
    if st.pacing.is_some() {
        while st.drain().await {}
        st.pubs.joint_states.flush(PACED_PUBLISH_WAIT).await;
        st.pubs.dynamic.flush(PACED_PUBLISH_WAIT).await;
    }
    node.stop_spinner();
    drop(node);
    drop(ctx);
}

/// Takes every input sample already in the readers (non-blocking), as the
/// streams would one by one.
fn take_pending_inputs(
    st: &mut PortState,
    sub_cmd: &CmdSub,
    sub_named: &ros2_client::Subscription<control_msgs::MultiDOFCommand>,
    sub_load: &ros2_client::Subscription<std_msgs::Float64MultiArray>,
    sub_fail: &ros2_client::Subscription<std_msgs::String>,
) {
    // Bounded: a flood cannot keep the task here.
    for _ in 0..1024 {
        let mut any = false;
        let cmd = match sub_cmd {
            CmdSub::Array(s) => s
                .take()
                .transpose()
                .map(|r| r.map(|(m, _)| Cmd::Array(m.data))),
            CmdSub::Joint(s) => s.take().transpose().map(|r| r.map(|(m, _)| Cmd::Joint(m))),
        };
        if let Some(r) = cmd {
            any = true;
            st.on_cmd_sample(r);
        }
        if let Some(r) = sub_named.take().transpose() {
            any = true;
            st.on_named_sample(r);
        }
        if let Some(r) = sub_load.take().transpose() {
            any = true;
            st.on_load_sample(r);
        }
        if let Some(r) = sub_fail.take().transpose() {
            any = true;
            st.on_fail_sample(r);
        }
        if !any {
            return;
        }
    }
}

fn stamp(epoch_ns: i64, t_s: f64) -> Time {
    Time::from_nanos(epoch_ns.saturating_add((t_s * 1e9).round() as i64))
}

/// A sample as a stream or `take` gives it.
type Sample<M> = Result<(M, ros2_client::MessageInfo), ros2_client::ReadError>;

impl PortState {
    /// One `~/commands` sample, from its stream or [`take_pending_inputs`].
    fn on_cmd_sample(&mut self, r: Result<Cmd, ros2_client::ReadError>) {
        match r {
            Ok(Cmd::Array(data)) => self.on_commands(&data),
            Ok(Cmd::Joint(m)) => self.on_joint_commands(&m),
            Err(e) => self.read_error("commands", &e),
        }
    }

    fn on_named_sample(&mut self, r: Sample<control_msgs::MultiDOFCommand>) {
        match r {
            Ok((m, _)) => self.on_named(&m),
            Err(e) => self.read_error("commands_named", &e),
        }
    }

    fn on_load_sample(&mut self, r: Sample<std_msgs::Float64MultiArray>) {
        match r {
            Ok((m, _)) => self.on_load(&m.data),
            Err(e) => self.read_error("load_torque", &e),
        }
    }

    fn on_fail_sample(&mut self, r: Sample<std_msgs::String>) {
        match r {
            Ok((m, _)) => self.on_failure(&m.data),
            Err(e) => self.read_error("set_failure", &e),
        }
    }

    fn read_error(&mut self, topic: &str, e: &ros2_client::ReadError) {
        inc(&self.counters.read_errors);
        tracing::warn!("ros2 port: ~/{topic}: unreadable sample: {e:?}");
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    fn on_commands(&mut self, data: &[f64]) {
        if data.len() != self.names.len() {
            inc(&self.counters.rejected_length);
            tracing::warn!(
                "ros2 port: ~/commands with {} values rejected (rig has {} actuators)",
                data.len(),
                self.names.len()
            );
            return;
        }
        let (seq, now) = (self.next_seq(), actemu_core::clock::now_ns());
        for (ch, v) in data.iter().enumerate() {
            // NaN/Inf pass through: the core rejects them per channel, holds
            // the last valid command and raises Flags::REJECTED.
            let _ = self.inputs.stage_cmd_with(ch, *v, seq, now);
        }
        self.inputs.publish();
        inc(&self.counters.commands);
    }

    /// `~/commands` as sensor_msgs/JointState: `position[i]` for the joint
    /// `name[i]`, any subset in any order; rejected whole (and counted) on a
    /// length mismatch, no position, or an unknown or repeated name.
    fn on_joint_commands(&mut self, m: &sensor_msgs::JointState) {
        if m.name.len() != m.position.len() || m.position.is_empty() {
            inc(&self.counters.rejected_length);
            tracing::warn!(
                "ros2 port: ~/commands (JointState) rejected: {} names, {} positions",
                m.name.len(),
                m.position.len()
            );
            return;
        }
        let mut channels = Vec::with_capacity(m.name.len());
        for n in &m.name {
            match self.names.iter().position(|x| x == n) {
                Some(ch) if !channels.contains(&ch) => channels.push(ch),
                _ => {
                    inc(&self.counters.rejected_name);
                    tracing::warn!(
                        "ros2 port: ~/commands (JointState) rejected: unknown or repeated joint {n:?}"
                    );
                    return;
                }
            }
        }
        let (seq, now) = (self.next_seq(), actemu_core::clock::now_ns());
        for (ch, v) in channels.iter().zip(&m.position) {
            let _ = self.inputs.stage_cmd_with(*ch, *v, seq, now);
        }
        self.inputs.publish();
        inc(&self.counters.commands);
    }

    fn on_load(&mut self, data: &[f64]) {
        if data.len() != self.names.len() {
            inc(&self.counters.rejected_length);
            tracing::warn!(
                "ros2 port: ~/load_torque with {} values rejected (rig has {} actuators)",
                data.len(),
                self.names.len()
            );
            return;
        }
        let (seq, now) = (self.next_seq(), actemu_core::clock::now_ns());
        for (ch, v) in data.iter().enumerate() {
            let _ = self.inputs.stage_load_with(ch, *v, seq, now);
        }
        self.inputs.publish();
        inc(&self.counters.load_torques);
    }

    fn on_named(&mut self, m: &control_msgs::MultiDOFCommand) {
        // values_dot is optional in MultiDOFCommand; the models take δc only.
        if m.dof_names.len() != m.values.len()
            || (!m.values_dot.is_empty() && m.values_dot.len() != m.values.len())
        {
            inc(&self.counters.rejected_length);
            tracing::warn!(
                "ros2 port: ~/commands_named rejected: {} names, {} values, {} values_dot",
                m.dof_names.len(),
                m.values.len(),
                m.values_dot.len()
            );
            return;
        }
        let mut channels = Vec::with_capacity(m.dof_names.len());
        for n in &m.dof_names {
            match self.names.iter().position(|x| x == n) {
                Some(ch) if !channels.contains(&ch) => channels.push(ch),
                _ => {
                    inc(&self.counters.rejected_name);
                    tracing::warn!(
                        "ros2 port: ~/commands_named rejected: unknown or repeated actuator {n:?}"
                    );
                    return;
                }
            }
        }
        let (seq, now) = (self.next_seq(), actemu_core::clock::now_ns());
        for (ch, v) in channels.iter().zip(&m.values) {
            let _ = self.inputs.stage_cmd_with(*ch, *v, seq, now);
        }
        self.inputs.publish();
        inc(&self.counters.commands_named);
    }

    /// A `~/set_failure` request. A refused one is logged and counted
    /// ([`PortStats::failure_rejected`]); an applied one is logged and goes
    /// to the tick through core's `FailureSender` (it acts at the next tick).
    fn on_failure(&mut self, text: &str) {
        let parsed =
            FailureRequest::parse(text).and_then(|r| Ok((r.action, r.channels(&self.names)?)));
        let (action, channels) = match parsed {
            Ok(r) => r,
            Err(e) => {
                inc(&self.counters.failure_rejected);
                tracing::warn!("ros2 port: ~/set_failure: {e}");
                return;
            }
        };
        let Some(tx) = &mut self.failures else {
            inc(&self.counters.failure_rejected);
            tracing::warn!(
                "ros2 port: ~/set_failure {text:?} refused: this rig takes no run-time failures"
            );
            return;
        };
        for channel in channels {
            if tx.send(FailureCommand { channel, action }).is_err() {
                inc(&self.counters.failure_rejected);
                tracing::warn!("ros2 port: ~/set_failure {text:?}: failure queue full");
                return;
            }
            let set = &mut self.failures_set[channel as usize];
            match action {
                FailureAction::Set(f) => {
                    let k = f.kind().as_str();
                    if !set.contains(&k) {
                        set.push(k);
                    }
                }
                FailureAction::Clear(k) => set.retain(|x| *x != k.as_str()),
                FailureAction::ClearAll => set.clear(),
            }
        }
        inc(&self.counters.failure_requests);
        tracing::info!("ros2 port: failure request applied: {}", text.trim());
    }

    /// Drains the output ring, publishing every decimated tick; at most
    /// [`MAX_TICKS_PER_DRAIN`] ticks per call, so that a producer faster than
    /// the publishing (a free-running lockstep run) cannot keep the task in
    /// here: `/clock` still goes out after each batch, and the next polls
    /// drain the rest (64 ticks per 1 ms poll: a 10 kHz rig catches up six
    /// times faster than it produces).
    /// Returns true if it stopped at the batch limit (ticks may remain).
    async fn drain(&mut self) -> bool {
        let ticks_before = self.counters.ticks.load(Ordering::Relaxed);
        let mut full = false;
        while !full && self.outputs.pop_tick(&mut self.tick) {
            self.on_tick().await;
            full =
                self.counters.ticks.load(Ordering::Relaxed) - ticks_before >= MAX_TICKS_PER_DRAIN;
            // Paced: the ring has room again as soon as a tick is out.
            self.grant();
        }
        self.counters
            .ticks_dropped
            .store(self.outputs.dropped_ticks(), Ordering::Relaxed);
        let new_ticks = self.counters.ticks.load(Ordering::Relaxed) > ticks_before;
        // /clock: the newest tick's model time, once per drain that saw one
        // (a paced run publishes it with every tick instead).
        if let (true, false, Some((_, t_s, _))) =
            (new_ticks, self.pacing.is_some(), &self.last_tick)
        {
            self.publish_clock(*t_s);
        }
        full
    }

    fn publish_clock(&self, t_s: f64) {
        if let Some(clock) = &self.pubs.clock {
            let msg = rosgraph_msgs::Clock {
                clock: stamp(0, t_s),
            };
            match clock.publish(msg) {
                Ok(()) => inc(&self.counters.clocks),
                Err(_) => inc(&self.counters.publish_errors),
            }
        }
    }

    /// Paced lockstep: lets the driver run every tick the ring can hold
    /// and (follow) the external clock has released.
    fn grant(&self) {
        let Some(p) = self.pacing.as_ref().filter(|p| p.started) else {
            return;
        };
        let room =
            self.counters.ticks.load(Ordering::Relaxed) + self.outputs.capacity_ticks() as u64;
        p.permit.grant_until(if p.follow {
            room.min(p.clock_end)
        } else {
            room
        });
    }

    /// Follow: an external `/clock` at `t` releases every tick k with
    /// k·dt ≤ t (a clock that goes back changes nothing).
    fn on_clock(&mut self, t: Time) {
        let Some(p) = self.pacing.as_mut() else {
            return;
        };
        let t_s = t.to_nanos() as f64 * 1e-9;
        // A clock exactly on a tick (k·dt in whole ns) is that tick, not
        // one short of it by rounding.
        let k = (t_s / self.dt_s + 1e-6).floor();
        if k >= 0.0 {
            p.clock_end = p.clock_end.max(k as u64 + 1);
        }
        self.grant();
    }

    /// Paced lockstep, before tick 0: have enough state subscribers
    /// matched, or has the wait timed out?
    fn check_subscribers(&mut self) {
        let Some(p) = self.pacing.as_mut() else {
            return;
        };
        p.matched = [
            self.pubs.joint_states.matched(p.matched[0]),
            self.pubs.dynamic.matched(p.matched[1]),
        ];
        let matched = p.matched[0].max(p.matched[1]);
        let now = std::time::Instant::now();
        if matched >= p.min_subscribers {
            let at = *p.matched_at.get_or_insert(now);
            if now < at + DISCOVERY_SETTLE && p.min_subscribers > 0 {
                return;
            }
            p.started = true;
            tracing::info!(
                "ros2 port: lockstep starts: {matched} state subscriber(s) matched{}",
                if p.follow {
                    "; ticks follow /clock"
                } else {
                    ""
                }
            );
            self.grant();
        } else if now >= p.deadline {
            p.permit.fail(format!(
                "lockstep: {matched} of {} state subscribers matched within {} s (ros2.min_subscribers, ros2.subscriber_timeout_s)",
                p.min_subscribers, p.timeout_s
            ));
            // Stop checking: the run ends.
            p.started = true;
        }
    }

    async fn on_tick(&mut self) {
        let (tick, t_s, timing) = (self.tick.tick(), self.tick.t_s(), self.tick.timing());
        let status = self.tick.status();
        inc(&self.counters.ticks);
        let d = &mut self.diag;
        d.ticks += 1;
        d.tet_sum_ns += timing.tet_ns as u128;
        d.tet_max_ns = d.tet_max_ns.max(timing.tet_ns);
        d.wake_sum_ns += timing.wake_latency_ns as i128;
        d.wake_max_ns = d.wake_max_ns.max(timing.wake_latency_ns);
        d.overruns = timing.overruns;
        d.overruns_at_start.get_or_insert(timing.overruns);
        match &mut self.last_tick {
            Some((k, t, s)) if s.len() == status.len() => {
                *k = tick;
                *t = t_s;
                s.copy_from_slice(status);
            }
            last => *last = Some((tick, t_s, status.to_vec())),
        }
        if !tick.is_multiple_of(self.decimation) {
            return;
        }
        let header = std_msgs::Header {
            stamp: match (self.stamps, timing.stamp_ns) {
                (Some(StampMode::Deadline), ns) if ns != 0 => Time::from_nanos(ns as i64),
                _ => stamp(self.epoch_ns, t_s),
            },
            frame_id: String::new(),
        };
        // Each publish takes its message, so both are built afresh.
        let mut js = sensor_msgs::JointState::default();
        fill_joint_state(&mut js, &header, &self.names, status);
        let mut djs = control_msgs::DynamicJointState::default();
        fill_dynamic_joint_state(&mut djs, &header, &self.names, status);
        // Paced: waits for room in the reliable send window (back-pressure).
        let a = self.pubs.joint_states.publish(js).await;
        let b = self.pubs.dynamic.publish(djs).await;
        if a && b {
            inc(&self.counters.states_published);
        } else {
            inc(&self.counters.publish_errors);
        }
        if self.pacing.is_some() {
            self.publish_clock(t_s);
        }
    }

    fn publish_diagnostics(&mut self) {
        use diagnostic_msgs::{DiagnosticStatus as S, KeyValue};
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let d = std::mem::take(&mut self.diag);
        let dropped = self.outputs.dropped_ticks();
        let dropped_now = dropped.saturating_sub(d.dropped_at_start);
        self.diag.dropped_at_start = dropped;
        self.diag.overruns_at_start = Some(d.overruns);
        let new_overruns = d
            .overruns
            .saturating_sub(d.overruns_at_start.unwrap_or(d.overruns));
        let stats = self.counters.snapshot();
        // This period's counts: one old reject must not keep the level WARN.
        let prev = std::mem::replace(&mut self.diag_prev, stats);
        let rejected_now = (stats.rejected_length + stats.rejected_name + stats.read_errors)
            - (prev.rejected_length + prev.rejected_name + prev.read_errors);
        let refused_now = stats.failure_rejected - prev.failure_rejected;
        let publish_errors_now = stats.publish_errors - prev.publish_errors;
        let node = self.node.as_str();
        let hw = self.rig_name.as_str();
        let (level, message) = if self.outputs.is_abandoned() {
            (S::STALE, "run ended".to_string())
        } else if d.ticks == 0 {
            (S::STALE, "no ticks received".to_string())
        } else if new_overruns > 0 || dropped_now > 0 {
            (
                S::WARN,
                format!("{new_overruns} overruns, {dropped_now} ticks dropped this period"),
            )
        } else {
            (S::OK, "running".to_string())
        };
        let mean = |sum: f64| {
            if d.ticks > 0 {
                sum / d.ticks as f64
            } else {
                0.0
            }
        };
        let mut status = vec![S {
            level,
            name: format!("{node}: timing"),
            message,
            hardware_id: hw.into(),
            values: vec![
                kv("ticks_in_period", d.ticks.to_string()),
                kv("rate_hz", format!("{:.1}", 1.0 / self.dt_s)),
                kv(
                    "tet_mean_us",
                    format!("{:.2}", mean(d.tet_sum_ns as f64) / 1e3),
                ),
                kv("tet_max_us", format!("{:.2}", d.tet_max_ns as f64 / 1e3)),
                kv(
                    "wake_latency_mean_us",
                    format!("{:.2}", mean(d.wake_sum_ns as f64) / 1e3),
                ),
                kv(
                    "wake_latency_max_us",
                    format!("{:.2}", d.wake_max_ns as f64 / 1e3),
                ),
                kv("overruns_total", d.overruns.to_string()),
                kv("overruns_in_period", new_overruns.to_string()),
                kv("ticks_dropped_total", dropped.to_string()),
            ],
        }];
        let (level, message) = if rejected_now + refused_now + publish_errors_now > 0 {
            (
                S::WARN,
                format!(
                    "{rejected_now} messages rejected, {refused_now} failure requests refused, {publish_errors_now} publish errors this period"
                ),
            )
        } else {
            (S::OK, "inputs ok".to_string())
        };
        status.push(S {
            level,
            name: format!("{node}: ros2 port"),
            message,
            hardware_id: hw.into(),
            values: vec![
                kv("commands", stats.commands.to_string()),
                kv("commands_named", stats.commands_named.to_string()),
                kv("load_torques", stats.load_torques.to_string()),
                kv("rejected_length", stats.rejected_length.to_string()),
                kv("rejected_name", stats.rejected_name.to_string()),
                kv("read_errors", stats.read_errors.to_string()),
                kv("failure_requests", stats.failure_requests.to_string()),
                kv("failure_rejected", stats.failure_rejected.to_string()),
                kv("states_published", stats.states_published.to_string()),
                kv("publish_errors", stats.publish_errors.to_string()),
                kv("rejected_in_period", rejected_now.to_string()),
                kv("failure_rejected_in_period", refused_now.to_string()),
            ],
        });
        // The run's other ports, from their one report shape.
        if let Some(probe) = &self.other_ports {
            for r in probe().into_iter().filter(|r| r.port != "ros2") {
                status.push(S {
                    level: match r.health {
                        actemu_core::Health::Ok => S::OK,
                        actemu_core::Health::Warn => S::WARN,
                        actemu_core::Health::Error => S::ERROR,
                    },
                    name: format!("{node}: {} port", r.port),
                    message: if r.status.is_empty() {
                        r.summary.clone()
                    } else {
                        r.status.clone()
                    },
                    hardware_id: hw.into(),
                    values: r
                        .counters
                        .iter()
                        .map(|c| kv(c.name, c.value.to_string()))
                        .collect(),
                });
            }
        }
        if let Some((tick, _, last)) = &self.last_tick {
            for (i, s) in last.iter().enumerate() {
                let stale = s.flags.contains(Flags::STALE);
                let failed = s.flags.contains(Flags::FAILURE);
                let (level, message) = if failed {
                    (S::ERROR, "failure active")
                } else if stale {
                    (S::WARN, "command stale")
                } else {
                    (S::OK, "ok")
                };
                status.push(S {
                    level,
                    name: format!("{node}/{}", self.names[i]),
                    message: message.into(),
                    hardware_id: hw.into(),
                    values: vec![
                        kv("tick", tick.to_string()),
                        kv("position_rad", format!("{:e}", s.delta)),
                        kv("command_rad", format!("{:e}", s.cmd_applied)),
                        kv("flags", format!("{:#x}", s.flags.0)),
                        kv("stale", stale.to_string()),
                        kv("failure", failed.to_string()),
                        kv("failures_set_via_ros", self.failures_set[i].join(",")),
                        kv("last_seq", s.last_seq.to_string()),
                    ],
                });
            }
        }
        let t_s = self.last_tick.as_ref().map_or(0.0, |l| l.1);
        let msg = diagnostic_msgs::DiagnosticArray {
            header: std_msgs::Header {
                stamp: match self.stamps {
                    // Lockstep: model time, as on /clock.
                    None => stamp(0, t_s),
                    Some(StampMode::Tick) => stamp(self.epoch_ns, t_s),
                    Some(StampMode::Deadline) => {
                        Time::from_nanos(actemu_core::clock::realtime_ns() as i64)
                    }
                },
                frame_id: String::new(),
            },
            status,
        };
        match self.pubs.diagnostics.publish(msg) {
            Ok(()) => inc(&self.counters.diagnostics),
            Err(_) => inc(&self.counters.publish_errors),
        }
    }
}
