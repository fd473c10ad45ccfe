//! The SocketCAN port's peer: raw CAN sockets on `vcan0` in this process,
//! with `actemu_can`'s codec. The harness (`actemu_vcan::run_can_test`)
//! runs the test natively where the host has vcan, else inside the vcan
//! micro-VM (one CPU, far slower than real time: every check is paced by
//! the states received, never by the clock).
//!
//! The state frames carry a 4-bit counter, not the tick: the peer opens
//! its socket before the run starts, so its first frame is tick 0, and
//! unwraps the counter from there (after a restart, from the first frame
//! the new socket sees). They carry no load torque, so the stream check
//! places each load by the first mismatch with `sim`. Values compare bit
//! for bit after the wire's quantization.
//!
//! Its reject classes: wrong length (commands, load torques), a repeated
//! rolling counter and one stepping back, reserved counter bits set (out
//! of range), the invalid raw value 0x8000, a CAN FD frame on this classic
//! rig. The peer mirrors the port's counter tracking ([`CounterTracker`])
//! to know the sequence number each command gets.

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use actemu_can::{
    CanConfig, CounterTracker, INVALID_RAW, Mode, WireFlags, decode_state, dequantize,
    encode_command, encode_load, quantize, wire_flags,
};
use socketcan::{EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};

use super::{Observed, ObservedChannel, Peer, RejectCase, RigFile, Run, Sent, summary_line};

const NAMES: [&str; 2] = ["tvc_pitch", "tvc_yaw"];

/// The state-frame reader: a thread on its own raw socket (opened before
/// the run, with a large receive buffer).
struct Reader {
    frames: mpsc::Receiver<(u32, [u8; 8])>,
    done: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Reader {
    fn open(n: usize) -> Reader {
        let sock = socketcan::CanSocket::open("vcan0").expect("vcan0");
        sock.set_filters(&[socketcan::CanFilter::new(0x300, 0x7FF & !(n as u32 - 1))])
            .unwrap();
        sock.set_read_timeout(Duration::from_millis(100)).unwrap();
        {
            use std::os::fd::AsRawFd;
            actemu_testkit::set_receive_buffer(sock.as_raw_fd(), 8 << 20);
        }
        let (tx, frames) = mpsc::channel();
        let done = Arc::new(AtomicBool::new(false));
        let d = done.clone();
        let thread = std::thread::spawn(move || {
            while !d.load(Ordering::Acquire) {
                if let Ok(f) = sock.read_frame() {
                    let mut b = [0u8; 8];
                    assert_eq!(f.data().len(), 8, "state frame length");
                    b.copy_from_slice(f.data());
                    if tx.send((f.raw_id(), b)).is_err() {
                        break;
                    }
                }
            }
        });
        Reader {
            frames,
            done,
            thread: Some(thread),
        }
    }
}

impl Drop for Reader {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The CAN peer.
pub struct CanPeer {
    cfg: CanConfig,
    n: usize,
    reader: Option<Reader>,
    tx: socketcan::CanSocket,
    /// Per channel: the next command counter, and the port's tracker as
    /// this peer mirrors it.
    cmd_counter: Vec<u8>,
    cmd_tracker: Vec<CounterTracker>,
    load_counter: Vec<u8>,
    /// Per channel: the tick and counter of the last frame.
    last: Vec<Option<(u64, u8)>>,
    /// Ticks with some channels' frames in.
    pending: BTreeMap<u64, Vec<Option<ObservedChannel>>>,
    last_tick: Option<u64>,
}

impl CanPeer {
    fn send(&self, id: u32, data: &[u8]) {
        let f = socketcan::CanFrame::new(StandardId::new(id as u16).unwrap(), data).unwrap();
        self.tx.write_frame(&f).expect("send");
    }

    fn counter_mask(&self) -> u8 {
        ((1u16 << self.cfg.counter_bits) - 1) as u8
    }

    /// The next command counter of `ch`, mirrored into its tracker
    /// (`Some(seq)` if the port accepts it as in sequence).
    fn next_cmd_counter(&mut self, ch: usize) -> (u8, Option<u64>) {
        let c = self.cmd_counter[ch];
        self.cmd_counter[ch] = (c + 1) & self.counter_mask();
        (c, self.cmd_tracker[ch].accept(c).ok().map(|a| a.seq))
    }
}

impl Peer for CanPeer {
    const PORT: &'static str = "can";
    const COMMANDS: (&'static str, bool) = ("commands", true);
    const RING_DROPS: Option<&'static str> = Some("dropped_ticks");
    const STATUS: Option<&'static str> = Some("can rx ");
    const REJECTS: &'static [RejectCase] = &[
        RejectCase {
            what: "a command of the wrong length",
            counter: "rejected_dlc",
        },
        RejectCase {
            what: "a load torque of the wrong length",
            counter: "rejected_dlc",
        },
        RejectCase {
            what: "a command repeating the last counter",
            counter: "rejected_counter",
        },
        RejectCase {
            what: "a command stepping its counter back",
            counter: "rejected_counter",
        },
        RejectCase {
            what: "a command in a CAN FD frame",
            counter: "rejected_fd",
        },
        RejectCase {
            what: "a command with reserved counter bits set",
            counter: "rejected_out_of_range",
        },
        RejectCase {
            what: "a command with the invalid raw value 0x8000",
            counter: "rejected_invalid",
        },
    ];

    fn harness(test: &str, body: fn()) {
        actemu_vcan::run_can_test(test, || {
            let _serial = actemu_testkit::serial();
            body()
        });
    }

    fn rig(test: &str, with_shm: bool) -> RigFile {
        let shm = if with_shm {
            "[shm]\nstate_buffer_size = 4096\n"
        } else {
            "[shm]\nenabled = false\n"
        };
        RigFile::shipped(
            "can",
            test,
            "stage1-ema-tvc.toml",
            &NAMES,
            &format!("{shm}\n[can]\ninterface = \"vcan0\"\n"),
        )
    }

    fn open(rig: &RigFile) -> Self {
        let n = rig.n();
        let cfg = CanConfig::default();
        CanPeer {
            reader: Some(Reader::open(n)),
            tx: socketcan::CanSocket::open("vcan0").expect("vcan0"),
            // From 1: the echo is 0 before any command.
            cmd_counter: vec![1; n],
            cmd_tracker: vec![CounterTracker::new(cfg.counter_bits); n],
            load_counter: vec![0; n],
            last: vec![None; n],
            pending: BTreeMap::new(),
            last_tick: None,
            cfg,
            n,
        }
    }

    fn connect(&mut self, run: &mut Run) {
        run.wait_line("saying the CAN port is up", |l| l.contains("can: vcan0"));
    }

    fn send_command(&mut self, values: &[f64]) -> Sent {
        let mut sent = Sent {
            seq: vec![],
            applied: vec![],
        };
        for (ch, &v) in values.iter().enumerate() {
            let (c, seq) = self.next_cmd_counter(ch);
            let (b, len) = encode_command(&self.cfg, v, c, Mode::Active);
            self.send(self.cfg.command_base_id + ch as u32, &b[..len]);
            let lsb = self.cfg.scaling.cmd_rad_per_lsb;
            sent.seq.push(seq.expect("in sequence"));
            sent.applied
                .push(dequantize(quantize(v, lsb).0, lsb).unwrap());
        }
        sent
    }

    fn send_load(&mut self, values: &[f64]) -> Vec<f64> {
        let lsb = self.cfg.scaling.load_per_lsb;
        values
            .iter()
            .enumerate()
            .map(|(ch, &v)| {
                let c = self.load_counter[ch];
                self.load_counter[ch] = (c + 1) & self.counter_mask();
                self.send(
                    self.cfg.load_base_id + ch as u32,
                    &encode_load(&self.cfg, v, c),
                );
                dequantize(quantize(v, lsb).0, lsb).unwrap()
            })
            .collect()
    }

    fn send_malformed(&mut self, case: &RejectCase) {
        let id = self.cfg.command_base_id;
        match case.what {
            "a command of the wrong length" => self.send(id, &[0x10, 0x00]),
            "a load torque of the wrong length" => {
                self.send(self.cfg.load_base_id, &[0x10, 0x00, 0x00, 0x00])
            }
            "a command repeating the last counter" => {
                let c = self.cmd_counter[0].wrapping_sub(1) & self.counter_mask();
                let (b, len) = encode_command(&self.cfg, 0.1, c, Mode::Active);
                self.send(id, &b[..len]);
            }
            "a command stepping its counter back" => {
                let c = self.cmd_counter[0].wrapping_sub(4) & self.counter_mask();
                let (b, len) = encode_command(&self.cfg, 0.1, c, Mode::Active);
                self.send(id, &b[..len]);
            }
            "a command in a CAN FD frame" => {
                // In sequence, and well formed but for its frame format.
                let c = self.cmd_counter[0];
                let (b, len) = encode_command(&self.cfg, 0.1, c, Mode::Active);
                let f = socketcan::CanFdFrame::new(StandardId::new(id as u16).unwrap(), &b[..len])
                    .unwrap();
                socketcan::CanFdSocket::open("vcan0")
                    .expect("vcan0")
                    .write_frame(&f)
                    .expect("send an FD frame");
            }
            "a command with reserved counter bits set" => {
                let c = self.cmd_counter[0];
                let (mut b, len) = encode_command(&self.cfg, 0.1, c, Mode::Active);
                b[2] |= !self.counter_mask();
                self.send(id, &b[..len]);
            }
            "a command with the invalid raw value 0x8000" => {
                // In sequence: the port's tracker takes the counter, then
                // refuses the value.
                let (c, _) = self.next_cmd_counter(0);
                let (mut b, len) = encode_command(&self.cfg, 0.0, c, Mode::Active);
                b[..2].copy_from_slice(&INVALID_RAW.to_le_bytes());
                self.send(id, &b[..len]);
            }
            w => panic!("no such case {w}"),
        }
    }

    fn recv(&mut self, deadline: Instant) -> Option<Observed> {
        loop {
            // A tick whose frames are all in, with none later missing.
            if let Some((&t, _)) = self
                .pending
                .iter()
                .find(|(_, chs)| chs.iter().all(Option::is_some))
            {
                let chs = self.pending.remove(&t).unwrap();
                // Earlier ticks still incomplete lost a frame.
                self.pending.retain(|&k, _| k > t);
                if self.last_tick.is_some_and(|l| t <= l) {
                    continue;
                }
                self.last_tick = Some(t);
                return Some(Observed {
                    tick: t,
                    channels: chs.into_iter().map(Option::unwrap).collect(),
                });
            }
            let left = deadline.saturating_duration_since(Instant::now());
            let reader = self.reader.as_ref().expect("connected");
            let Ok((id, d)) = reader
                .frames
                .recv_timeout(left.min(Duration::from_millis(100)))
            else {
                if Instant::now() > deadline {
                    return None;
                }
                continue;
            };
            let ch = (id - self.cfg.state_base_id) as usize;
            let s = decode_state(&self.cfg, &d).unwrap();
            let tick = match self.last[ch] {
                None => s.counter as u64,
                Some((k, c)) => {
                    let step = (s.counter + 16 - c) % 16;
                    k + if step == 0 { 16 } else { step as u64 }
                }
            };
            self.last[ch] = Some((tick, s.counter));
            let n = self.n;
            self.pending.entry(tick).or_insert_with(|| vec![None; n])[ch] = Some(ObservedChannel {
                values: s.values.map(|v| v.expect("a valid value")),
                flags: s.flags.0 as u32,
                echo: s.echo as u64,
                load: None,
                command: None,
            });
        }
    }

    fn restart(&mut self, _run: &mut Run) {
        // New sockets: the frames sent meanwhile are not seen. The port
        // keeps its counter tracking, so the peer keeps its counters.
        self.reader = None;
        self.tx = socketcan::CanSocket::open("vcan0").expect("vcan0");
        self.reader = Some(Reader::open(self.n));
        self.last = vec![None; self.n];
        self.pending.clear();
        self.last_tick = None;
    }

    fn echo_of(seq: u64) -> u64 {
        CounterTracker::echo_of(CanConfig::default().counter_bits, seq) as u64
    }

    fn on_wire(values: [f64; 3], flags: u32) -> ([f64; 3], u32) {
        let s = CanConfig::default().scaling;
        let lsb = [
            s.delta_rad_per_lsb,
            s.delta_dot_rad_s_per_lsb,
            s.delta_ddot_rad_s2_per_lsb,
        ];
        let mut w = wire_flags(actemu_core::Flags(flags));
        let mut out = [0.0; 3];
        for j in 0..3 {
            let (raw, clamped) = quantize(values[j], lsb[j]);
            if clamped {
                w |= WireFlags::SATURATED;
            }
            out[j] = dequantize(raw, lsb[j]).unwrap();
        }
        (out, w.0 as u32)
    }

    fn counter(stderr: &str, counter: &str) -> u64 {
        let line = summary_line(stderr, "can: ", "frames received");
        let (key, before) = match counter {
            "commands" => (" commands,", true),
            "rejected_dlc" => ("dlc ", false),
            "rejected_counter" => ("counter ", false),
            "rejected_out_of_range" => ("out of range ", false),
            "rejected_invalid" => ("invalid ", false),
            "rejected_fd" => ("fd ", false),
            "dropped_ticks" => (" ticks dropped by a full ring", true),
            c => panic!("no summary key for {c}"),
        };
        super::number_near(line, key, before)
    }
}

crate::all_conformance_checks!(can, CanPeer);
