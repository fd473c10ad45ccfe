//! The ROS 2 port's peer: a ros2-client node in this process, which the
//! harness re-runs inside a private loopback-only network namespace
//! (`actemu_ros2::netns::rerun_test_in_netns`; no DDS participant ever
//! starts in the host's). It commands on `~/commands` and `~/load_torque`
//! and reads `~/dynamic_joint_states` (reliable, as the rig's
//! `states_qos`, so a lost state is rare; the stream check copes with one).
//!
//! Its reject classes: wrong length (commands, load torques), unknown or
//! repeated name (`~/commands_named`), a refused failure request
//! (`~/set_failure`). `read_errors` (an unreadable sample) cannot be sent
//! by a typed ros2-client publisher and is not covered here.

use std::time::{Duration, Instant};

use actemu_msgs::{
    RosMessage, control_msgs, diagnostic_msgs, message_type_name, sensor_msgs, std_msgs,
};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    Context, Message, Name, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};

use super::{
    DEADLINE, Observed, ObservedChannel, Peer, RejectCase, RigFile, Run, Sent, summary_line,
};

const PREFIX: &str = "/hil/emu";

fn qos(depth: usize) -> QosProfile {
    QosProfile::subscription_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(100)))
}

fn subscription<M: RosMessage + Message + 'static>(
    node: &mut Node,
    ns: &str,
    base: &str,
) -> Subscription<M> {
    let t = node
        .create_topic(
            &Name::new(ns, base).unwrap(),
            message_type_name::<M>(),
            &qos(64),
        )
        .unwrap();
    node.create_subscription(&t, Some(qos(64))).unwrap()
}

fn publisher<M: RosMessage + Message>(node: &mut Node, base: &str) -> Publisher<M> {
    let t = node
        .create_topic(
            &Name::new(PREFIX, base).unwrap(),
            message_type_name::<M>(),
            &qos(10),
        )
        .unwrap();
    node.create_publisher(&t, Some(qos(10))).unwrap()
}

/// One ros2-client node and its endpoints.
struct Endpoints {
    cmd: Publisher<std_msgs::Float64MultiArray>,
    named: Publisher<control_msgs::MultiDOFCommand>,
    load: Publisher<std_msgs::Float64MultiArray>,
    fail: Publisher<std_msgs::String>,
    djs: Subscription<control_msgs::DynamicJointState>,
    js: Subscription<sensor_msgs::JointState>,
    diag: Subscription<diagnostic_msgs::DiagnosticArray>,
    node: Node,
    _ctx: Context,
}

impl Drop for Endpoints {
    fn drop(&mut self) {
        self.node.stop_spinner();
    }
}

/// The ROS 2 peer.
pub struct Ros2Peer {
    rig: RigFile,
    rt: tokio::runtime::Runtime,
    ep: Option<Endpoints>,
    /// The stamps' epoch, from the run's banner.
    epoch_ns: i64,
    /// The port numbers every accepted input message, from 1.
    port_seq: u64,
    last_tick: Option<u64>,
}

impl Ros2Peer {
    fn ep(&self) -> &Endpoints {
        self.ep.as_ref().expect("connected")
    }

    fn f64s(data: Vec<f64>) -> std_msgs::Float64MultiArray {
        std_msgs::Float64MultiArray {
            data,
            ..Default::default()
        }
    }

    fn start_node(&mut self) {
        let ctx = Context::new().unwrap();
        let mut node = ctx
            .new_node(
                NodeName::new("/", &format!("conf_peer_{}", std::process::id())).unwrap(),
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .unwrap();
        self.rt.spawn(node.spinner().unwrap().spin());
        let cmd = publisher(&mut node, "commands");
        let named = publisher(&mut node, "commands_named");
        let load = publisher(&mut node, "load_torque");
        let fail = publisher(&mut node, "set_failure");
        let t = node
            .create_topic(
                &Name::new(PREFIX, "dynamic_joint_states").unwrap(),
                message_type_name::<control_msgs::DynamicJointState>(),
                &qos(256),
            )
            .unwrap();
        let djs = node.create_subscription(&t, Some(qos(256))).unwrap();
        let js = subscription(&mut node, PREFIX, "joint_states");
        let diag = subscription(&mut node, "/", "diagnostics");
        // Matched both ways before anything is sent, so nothing is lost to
        // discovery. Polled, not awaited: the counts are the spinner's
        // record of discovery, and a poll cannot miss an event that came
        // before the wait began.
        let t0 = Instant::now();
        while !(cmd.get_subscription_count(&node) > 0
            && named.get_subscription_count(&node) > 0
            && load.get_subscription_count(&node) > 0
            && fail.get_subscription_count(&node) > 0
            && djs.get_publisher_count(&node) > 0)
        {
            assert!(
                t0.elapsed() < DEADLINE,
                "the ROS 2 port never matched the peer"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        self.ep = Some(Endpoints {
            cmd,
            named,
            load,
            fail,
            djs,
            js,
            diag,
            node,
            _ctx: ctx,
        });
    }
}

/// What only the ROS 2 port has, for `tests/ros2.rs`.
impl Ros2Peer {
    /// Sends a named command (`~/commands_named`); returns the port's
    /// sequence number for it.
    pub fn send_named(&mut self, names: &[&str], values: &[f64]) -> u64 {
        self.ep()
            .named
            .publish(control_msgs::MultiDOFCommand {
                dof_names: names.iter().map(|s| s.to_string()).collect(),
                values: values.to_vec(),
                values_dot: vec![],
            })
            .unwrap();
        self.port_seq += 1;
        self.port_seq
    }

    /// Sends a failure request (`~/set_failure`).
    pub fn send_failure(&mut self, request: &str) {
        self.ep()
            .fail
            .publish(std_msgs::String {
                data: request.into(),
            })
            .unwrap();
    }

    /// Waits for a `~/joint_states` message; its joint names.
    pub fn wait_joint_state(&mut self) -> Vec<String> {
        let t0 = Instant::now();
        loop {
            if let Some((m, _)) = self.ep().js.take().unwrap() {
                return m.name;
            }
            assert!(t0.elapsed() < DEADLINE, "no joint_states");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Waits for a `/diagnostics` message; its status names.
    pub fn wait_diagnostics(&mut self) -> Vec<String> {
        let t0 = Instant::now();
        loop {
            if let Some((m, _)) = self.ep().diag.take().unwrap() {
                return m.status.into_iter().map(|s| s.name).collect();
            }
            assert!(t0.elapsed() < DEADLINE, "no /diagnostics");
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}

impl Peer for Ros2Peer {
    const PORT: &'static str = "ros2";
    const COMMANDS: (&'static str, bool) = ("commands", false);
    const RING_DROPS: Option<&'static str> = Some("ticks_dropped");
    const STATUS: Option<&'static str> = Some("ros2 cmds ");
    const REJECTS: &'static [RejectCase] = &[
        RejectCase {
            what: "a command with one value too many",
            counter: "rejected_length",
        },
        RejectCase {
            what: "a load torque with one value too few",
            counter: "rejected_length",
        },
        RejectCase {
            what: "a named command with an unknown name",
            counter: "rejected_name",
        },
        RejectCase {
            what: "a named command naming an actuator twice",
            counter: "rejected_name",
        },
        RejectCase {
            what: "a failure request for an unknown actuator",
            counter: "failure_rejected",
        },
    ];

    fn harness(test: &str, body: fn()) {
        if actemu_ros2::netns::rerun_test_in_netns(test) {
            body()
        }
    }

    /// Tick-indexed stamps (`stamps = "tick"`): the suite reads each
    /// state's tick from its stamp.
    fn rig(test: &str, with_shm: bool) -> RigFile {
        let shm = if with_shm {
            "[shm]\nstate_buffer_size = 4096\n"
        } else {
            "[shm]\nenabled = false\n"
        };
        RigFile::shipped(
            "ros2",
            test,
            "shuttle-elevons.toml",
            &["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"],
            &format!(
                "{shm}\n[ros2]\nnamespace = \"/hil\"\nnode_name = \"emu\"\nstates_qos = {{ reliability = \"reliable\", depth = 64 }}\nstamps = \"tick\"\n"
            ),
        )
    }

    fn open(rig: &RigFile) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        Ros2Peer {
            rig: rig.clone(),
            rt,
            ep: None,
            epoch_ns: 0,
            port_seq: 0,
            last_tick: None,
        }
    }

    fn connect(&mut self, run: &mut Run) {
        let l = run.wait_line("giving the stamps' epoch", |l| {
            l.trim().starts_with("ros2: header stamps are ")
        });
        self.epoch_ns = l
            .trim()
            .strip_prefix("ros2: header stamps are ")
            .and_then(|r| r.split(' ').next())
            .and_then(|e| e.parse().ok())
            .unwrap();
        self.start_node();
    }

    fn send_command(&mut self, values: &[f64]) -> Sent {
        self.ep().cmd.publish(Self::f64s(values.to_vec())).unwrap();
        self.port_seq += 1;
        Sent {
            seq: vec![self.port_seq; values.len()],
            applied: values.to_vec(),
        }
    }

    fn send_load(&mut self, values: &[f64]) -> Vec<f64> {
        self.ep().load.publish(Self::f64s(values.to_vec())).unwrap();
        self.port_seq += 1;
        values.to_vec()
    }

    fn send_malformed(&mut self, case: &RejectCase) {
        let n = self.rig.n();
        let first = self.rig.actuators[0].clone();
        let ep = self.ep();
        match case.what {
            "a command with one value too many" => {
                ep.cmd.publish(Self::f64s(vec![0.1; n + 1])).unwrap()
            }
            "a load torque with one value too few" => {
                ep.load.publish(Self::f64s(vec![1.0; n - 1])).unwrap()
            }
            "a named command with an unknown name" => ep
                .named
                .publish(control_msgs::MultiDOFCommand {
                    dof_names: vec![first, "no_such_actuator".into()],
                    values: vec![0.1, 0.1],
                    values_dot: vec![],
                })
                .unwrap(),
            "a named command naming an actuator twice" => ep
                .named
                .publish(control_msgs::MultiDOFCommand {
                    dof_names: vec![first.clone(), first],
                    values: vec![0.1, 0.1],
                    values_dot: vec![],
                })
                .unwrap(),
            "a failure request for an unknown actuator" => ep
                .fail
                .publish(std_msgs::String {
                    data: "no_such_actuator stuck".into(),
                })
                .unwrap(),
            w => panic!("no such case {w}"),
        }
    }

    fn recv(&mut self, deadline: Instant) -> Option<Observed> {
        let n = self.rig.n();
        let dt_ns = self.rig.dt_s * 1e9;
        loop {
            if let Some((m, _)) = self.ep().djs.take().unwrap() {
                let tick = ((m.header.stamp.to_nanos() - self.epoch_ns) as f64 / dt_ns).round();
                let tick = tick as u64;
                // A duplicate or late sample says nothing new.
                if self.last_tick.is_some_and(|t| tick <= t) {
                    continue;
                }
                self.last_tick = Some(tick);
                assert_eq!(m.joint_names, self.rig.actuators, "joint names in order");
                assert_eq!(m.interface_values.len(), n);
                let channels = m
                    .interface_values
                    .iter()
                    .map(|iv| {
                        assert_eq!(iv.interface_names, actemu_ros2::DYNAMIC_INTERFACES);
                        let v = &iv.values;
                        ObservedChannel {
                            values: [v[0], v[1], v[2]],
                            flags: v[5] as u32,
                            echo: v[6] as u64,
                            load: Some(v[4]),
                            command: Some(v[3]),
                        }
                    })
                    .collect();
                return Some(Observed { tick, channels });
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    fn restart(&mut self, _run: &mut Run) {
        // The whole participant goes, as when a peer process exits.
        self.ep = None;
        self.last_tick = None;
        self.start_node();
    }

    fn counter(stderr: &str, counter: &str) -> u64 {
        let line = summary_line(stderr, "ros2: ", "messages accepted");
        let (key, before) = match counter {
            "commands" => (" command,", true),
            "rejected_length" => ("wrong length ", false),
            "rejected_name" => ("unknown or repeated name ", false),
            "read_errors" => ("unreadable ", false),
            "failure_rejected" => (" refused", true),
            "ticks_dropped" => (" dropped by a full ring", true),
            c => panic!("no summary key for {c}"),
        };
        super::number_near(line, key, before)
    }
}

crate::all_conformance_checks!(ros2, Ros2Peer);
