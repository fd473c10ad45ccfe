//! The iceoryx2 port's peer: an [`ShmClient`] in this process. Its reject
//! classes: a message whose channel count is not the rig's, and one whose
//! mask names a channel at or above it (sent raw, past the client's own
//! checks).
//!
//! The port publishes inside the tick, with no ring: check (7) is, here,
//! that a subscriber whose queue is full (it stopped reading) never blocks
//! the tick: every tick still publishes, and the subscriber keeps the
//! newest states. iceoryx2 discards the oldest without counting it.

use std::time::{Duration, Instant};

use actemu_shm::{Command, LoadTorque, ShmClient, channel_mask};

use super::{Observed, ObservedChannel, Peer, RejectCase, RigFile, Run, Sent, summary_line};

/// The shuttle elevons (4 channels at 1 kHz) with a deep client queue, so
/// a test thread descheduled for a while still receives every state.
const STATE_BUFFER: usize = 4096;

/// The iceoryx2 peer.
pub struct ShmPeer {
    rig: RigFile,
    client: Option<ShmClient>,
}

impl ShmPeer {
    fn client(&mut self) -> &mut ShmClient {
        self.client.as_mut().expect("connected")
    }
}

impl Peer for ShmPeer {
    const PORT: &'static str = "shm";
    const COMMANDS: (&'static str, bool) = ("commands", false);
    const RING_DROPS: Option<&'static str> = None;
    const STATUS: Option<&'static str> = None;
    const REJECTS: &'static [RejectCase] = &[
        RejectCase {
            what: "a command for 3 channels",
            counter: "rejected_channel_count",
        },
        RejectCase {
            what: "a load torque for 5 channels",
            counter: "rejected_channel_count",
        },
        RejectCase {
            what: "a command whose mask names channel 4",
            counter: "rejected_mask",
        },
        RejectCase {
            what: "a load torque whose mask names channel 63",
            counter: "rejected_mask",
        },
    ];

    fn harness(_test: &str, body: fn()) {
        body()
    }

    fn rig(test: &str, _with_shm: bool) -> RigFile {
        RigFile::shipped(
            "shm",
            test,
            "shuttle-elevons.toml",
            &["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"],
            &format!("[shm]\nstate_buffer_size = {STATE_BUFFER}\n"),
        )
    }

    fn open(rig: &RigFile) -> Self {
        actemu_shm::set_iceoryx2_log_level(actemu_shm::LogLevel::Error);
        ShmPeer {
            rig: rig.clone(),
            client: None,
        }
    }

    fn connect(&mut self, _run: &mut Run) {
        self.client = Some(
            ShmClient::open_with_timeout(&self.rig.name, self.rig.n(), super::DEADLINE)
                .expect("the rig runs"),
        );
    }

    fn send_command(&mut self, values: &[f64]) -> Sent {
        let s = self.client().send_command(values).unwrap();
        Sent {
            seq: vec![s.seq; values.len()],
            applied: values.to_vec(),
        }
    }

    fn send_load(&mut self, values: &[f64]) -> Vec<f64> {
        self.client().send_load_torque(values).unwrap();
        values.to_vec()
    }

    fn send_malformed(&mut self, case: &RejectCase) {
        let n = self.rig.n();
        let mut c = Command::new(n);
        c.seq = 900_000;
        c.values = [0.1; actemu_shm::MAX_CHANNELS];
        let mut l = LoadTorque::new(n);
        l.seq = 900_000;
        l.values = [1000.0; actemu_shm::MAX_CHANNELS];
        let (c, l) = match case.what {
            "a command for 3 channels" => {
                c.n_channels = 3;
                c.valid_mask = channel_mask(3);
                (Some(c), None)
            }
            "a load torque for 5 channels" => {
                l.n_channels = 5;
                l.valid_mask = channel_mask(5);
                (None, Some(l))
            }
            "a command whose mask names channel 4" => {
                c.valid_mask = channel_mask(n) | 1 << 4;
                (Some(c), None)
            }
            "a load torque whose mask names channel 63" => {
                l.valid_mask = 1 << 63;
                (None, Some(l))
            }
            w => panic!("no such case {w}"),
        };
        if let Some(c) = c {
            self.client().send_raw_command(&c).unwrap();
        }
        if let Some(l) = l {
            self.client().send_raw_load_torque(&l).unwrap();
        }
    }

    fn recv(&mut self, deadline: Instant) -> Option<Observed> {
        let n = self.rig.n();
        loop {
            if let Some(s) = self.client().receive_state().unwrap() {
                assert_eq!(s.n_channels as usize, n);
                return Some(Observed {
                    tick: s.tick,
                    channels: s.channels[..n]
                        .iter()
                        .map(|c| ObservedChannel {
                            values: [c.delta, c.delta_dot, c.delta_ddot],
                            flags: c.flags,
                            echo: c.last_seq,
                            load: Some(c.load_torque),
                            command: Some(c.cmd_applied),
                        })
                        .collect(),
                });
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
    }

    fn restart(&mut self, run: &mut Run) {
        // Dropping the client removes its node; the new one starts its
        // sequence numbers at 1 again, as a restarted flight computer would.
        self.client = None;
        self.connect(run);
    }

    fn counter(stderr: &str, counter: &str) -> u64 {
        let line = summary_line(stderr, "iceoryx2: ", "accepted");
        let (key, before) = match counter {
            "commands" => (" command and", true),
            "load_torques" => (" load-torque messages", true),
            "rejected_channel_count" => ("wrong channel count ", false),
            "rejected_mask" => (", mask ", false),
            c => panic!("no summary key for {c}"),
        };
        super::number_near(line, key, before)
    }
}

crate::all_conformance_checks_but_the_ring!(shm, ShmPeer);

/// (7) for iceoryx2: a client that stops reading lets its queue fill; the
/// tick goes on publishing every state (none fails), and the client, when
/// it reads again, gets the newest ones. Stepped in-process through
/// `PortSpec::open` (the hook runs on this thread in lockstep).
#[test]
fn a_full_subscriber_queue_never_blocks_the_tick() {
    use actemu_core::{Executive, InputBus, PortContext};
    use std::sync::{Arc, atomic::AtomicBool};
    let rig = RigFile::shipped(
        "shm",
        "ring",
        "shuttle-elevons.toml",
        &["elevon_lo", "elevon_li", "elevon_ri", "elevon_ro"],
        "[shm]\nstate_buffer_size = 16\nstate_history_size = 1\n",
    );
    let loaded = actemu_runtime::rig::load(&rig.path).expect("the rig loads");
    let info = loaded.info(true);
    let spec = loaded
        .ports
        .iter()
        .find(|s| s.section() == "shm")
        .expect("the port is enabled");
    let mut bus = InputBus::new(rig.n());
    let stop = Arc::new(AtomicBool::new(false));
    let exec = Executive::new(loaded.build_rig(), loaded.sched);
    let mut ctx = PortContext::new(&info, &mut bus, stop, std::sync::Arc::new(Vec::new));
    let mut port = spec.open(&mut ctx).expect("the port opens");
    let (exec, _banner) = ctx.attach(exec);
    let mut driver = exec.inputs(bus.into_sampler()).into_lockstep();
    driver.run(1);
    assert_eq!(port.open_error(), None);
    let mut client = ShmClient::open(&rig.name, rig.n()).expect("the port is up");
    driver.run(9999);
    assert_eq!(driver.rig().tick(), 10_000, "every tick stepped");
    let r = port.report();
    assert_eq!(r.counter("states_published"), Some(10_000), "{r:?}");
    assert_eq!(r.counter("state_publish_failures"), Some(0), "{r:?}");
    let mut got = Vec::new();
    while let Some(s) = client.receive_state().unwrap() {
        got.push(s.tick);
    }
    assert!(!got.is_empty() && got.len() <= 16, "{got:?}");
    assert_eq!(*got.last().unwrap(), 9_999, "the newest state is kept");
    port.shutdown();
}
