//! The CAN port on real Linux vcan: natively where the host has vcan,
//! inside the vcan micro-VM otherwise (actemu-vcan's `run_can_test`), or
//! skipped loudly. Every test drives a real-time rig (core `Executive`)
//! through the port and talks to it from real second processes: the Rust
//! client (this binary re-executed), can-utils and Python.
#![allow(clippy::needless_range_loop)]

mod common;

use actemu_can::{CanConfig, CounterTracker, WireFlags, decode_state, encode_state, state_values};
use actemu_core::ChannelConfig;
use actemu_testkit::{hex_bytes, json_number, json_str, serial, sigint};
use common::*;

/// Not a test of its own: the body of the Rust client process (see
/// `common::client_main`); a no-op unless `ACTEMU_CAN_CLIENT` is set.
#[test]
fn client_process() {
    if let Ok(spec) = std::env::var(CLIENT_ENV) {
        client_main(&spec);
    }
}

/// Every state frame the client saw must be exactly the encoding of a
/// recorded tick, in increasing tick order per actuator. Returns (frames
/// matched, ticks the client missed — its own receive queue overflowing
/// when the one-CPU guest starves it; the port's own sends are checked
/// with its counters).
fn assert_states_match(cfg: &CanConfig, f: &Finished, log: &ClientLog, n: usize) -> (usize, u64) {
    let encode = |k: usize, ch: usize| {
        let mut b = [0u8; 8];
        encode_state(
            cfg,
            &state_values(cfg, k as u64, &f.ticks[k].status[ch]),
            &mut b,
        );
        b.to_vec()
    };
    // On a channel with wire rejects the port ORs REJECTED into its next
    // state frames (reject_flag_frames): that bit is the port's, not the
    // core's, so it is compared apart from the rest.
    let rejecting: Vec<bool> = f
        .stats
        .actuators
        .iter()
        .map(|a| a.rejected.total() > 0)
        .collect();
    let same = |ch: usize, a: &[u8], b: &[u8]| {
        if !rejecting[ch] {
            return a == b;
        }
        let mask = |d: &[u8]| {
            let mut d = d.to_vec();
            d[6] &= !WireFlags::REJECTED.0;
            d
        };
        mask(a) == mask(b)
    };
    let mut next = vec![0usize; n];
    let mut missed = 0u64;
    for (i, (id, data)) in log.states.iter().enumerate() {
        let ch = (id - cfg.state_base_id) as usize;
        assert!(ch < n, "frame {i}: id {id:#x}");
        let from = next[ch];
        let k = (from..f.ticks.len())
            .find(|&k| same(ch, &encode(k, ch), data))
            .unwrap_or_else(|| {
                panic!("frame {i} (ch {ch}, {data:02X?}) is no recorded tick after {from}")
            });
        if from > 0 {
            missed += (k - from) as u64;
        }
        next[ch] = k + 1;
    }
    assert!(
        log.states.len() > 10 * n,
        "client saw {} frames",
        log.states.len()
    );
    (log.states.len(), missed / n as u64)
}

/// Checks the command path: every command the client sent was received and
/// staged (none rejected), carries the exact wire value, and was applied
/// at the first tick sampled after the port received it (or superseded by
/// a fresher one before that tick). Returns (applied, superseded, late).
fn assert_commands_applied(f: &Finished, log: &ClientLog, cmd_n: usize) -> (usize, usize, usize) {
    let sent: Vec<usize> = (0..cmd_n)
        .map(|ch| log.commands.iter().filter(|c| c.0 == ch).count())
        .collect();
    for ch in 0..cmd_n {
        assert_eq!(
            f.stats.actuators[ch].commands, sent[ch] as u64,
            "ch {ch}: commands staged"
        );
        assert_eq!(
            f.stats.actuators[ch].rejected.total(),
            0,
            "ch {ch}: rejects"
        );
    }
    let (mut applied, mut superseded, mut late) = (0, 0, 0);
    let max_stamp: Vec<u64> = f
        .ticks
        .iter()
        .map(|t| {
            t.inputs
                .iter()
                .map(|i| i.cmd.stamp_ns.max(i.load.stamp_ns))
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut wall_late: Vec<u64> = Vec::new();
    for ch in 0..cmd_n {
        let mut last_seq = 0u64;
        for (k, t) in f.ticks.iter().enumerate() {
            let s = t.inputs[ch].cmd;
            if s.seq == 0 {
                continue;
            }
            // Batch j is sent with counter j mod 16: seq j + 1.
            let j = s.seq - 1;
            assert_eq!(
                s.value,
                cmd_raw(j, ch) as f64 * 1e-4,
                "tick {k} ch {ch} value"
            );
            assert_eq!(t.status[ch].last_seq, s.seq, "tick {k} ch {ch}: echo");
            assert_eq!(
                CounterTracker::echo_of(4, t.status[ch].last_seq),
                (j % 16) as u8
            );
            if s.seq != last_seq {
                assert!(s.seq > last_seq, "seq goes back at tick {k}");
                superseded += (s.seq - last_seq - 1) as usize;
                applied += 1;
                // Applied at tick k: it must not have been visible for tick
                // k-1. The RX task publishes in arrival (stamp) order, so if
                // tick k-1 already saw any sample stamped after this one, this
                // one was published before that sample: applied late. (An
                // ordering check, immune to the VM being descheduled.)
                if k > 0 && max_stamp[k - 1] > s.stamp_ns {
                    late += 1;
                    eprintln!("late: ch {ch} seq {} first applied at tick {k}", s.seq);
                }
                if k > 0 && f.times[k - 1] > s.stamp_ns {
                    wall_late.push(f.times[k - 1] - s.stamp_ns);
                }
                last_seq = s.seq;
            }
        }
        assert_eq!(
            last_seq as usize, sent[ch],
            "ch {ch}: the last command was applied"
        );
    }
    wall_late.sort_unstable();
    println!(
        "commands stamped before the previous tick's sample hook (wall clock, e.g. the guest \
         descheduled between the two): {} (max {} us)",
        wall_late.len(),
        wall_late.last().copied().unwrap_or(0) / 1000
    );
    (applied, superseded, late)
}

fn run_pingpong(
    cfg: &CanConfig,
    n: usize,
    cmd_n: usize,
    batches: u64,
    flood: Option<&str>,
    priority: Option<i32>,
    extra: &str,
) -> (Finished, ClientLog) {
    let dt = 1e-3;
    let chan = ChannelConfig::default();
    let record = 60_000;
    let run = start(cfg, n, dt, chan.clone(), record, priority);
    let cpu0 = process_cpu_s();
    let mut flooder = flood.map(|args| {
        std::process::Command::new("cangen")
            .args(args.split_whitespace())
            .spawn()
            .expect("cangen (apt-get install can-utils)")
    });
    if flooder.is_some() {
        // The flood must overlap the client's commands: on a loaded machine
        // cangen can take longer to start than the whole client run, so the
        // client starts only once the port has seen flood frames.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while run.stats().frames_rx == 0 {
            assert!(
                std::time::Instant::now() < deadline,
                "no flood frame reached the port within 60 s"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
    let child = run_client(&format!("n={n};cmd_n={cmd_n};batches={batches};{extra}"));
    let out = child.wait_with_output().unwrap();
    if let Some(fl) = &mut flooder {
        // cangen ends by itself after its -n frames; waiting for it (not
        // killing it) makes the count the port sees independent of timing.
        let _ = fl.wait();
    }
    assert!(out.status.success(), "client failed");
    let log = parse_client(&String::from_utf8_lossy(&out.stdout));
    let f = run.finish(cpu0);
    f.assert_lockstep_equal(n, dt, &chan);
    (f, log)
}

fn print_run(what: &str, f: &Finished, log: &ClientLog) {
    let mut lat = log.latencies_ns.clone();
    lat.sort_unstable();
    let p = |q: f64| {
        lat.get(((lat.len() as f64 - 1.0) * q) as usize)
            .copied()
            .unwrap_or(0) as f64
            / 1e3
    };
    println!(
        "{what}: {} ticks in {:.2} s, overruns {}, skipped {}, wake p50/p99/max {:.0}/{:.0}/{:.0} us, \
         cmd->echo p50/p99/max {:.0}/{:.0}/{:.0} us, cpu {:.3} s ({:.1} us/tick), stats {:?}",
        f.report.ticks,
        f.wall_s,
        f.report.overruns,
        f.report.skipped_periods,
        f.report.wake_latency.p50 as f64 / 1e3,
        f.report.wake_latency.p99 as f64 / 1e3,
        f.report.wake_latency.max as f64 / 1e3,
        p(0.5),
        p(0.99),
        p(1.0),
        f.cpu_s,
        f.cpu_s / f.report.ticks as f64 * 1e6,
        f.stats
    );
}

#[test]
fn rust_client_commands_states_and_echo_match_lockstep() {
    actemu_vcan::run_can_test(
        "rust_client_commands_states_and_echo_match_lockstep",
        || {
            let _serial = serial();
            let mut cfg = CanConfig::default();
            if let Ok(p) = std::env::var("ACTEMU_TEST_POLLS") {
                cfg.tx_polls_per_tick = p.parse().unwrap();
            }
            let n = 3;
            let batches = std::env::var("ACTEMU_TEST_BATCHES").map_or(400, |b| b.parse().unwrap());
            let (f, log) = run_pingpong(&cfg, n, n, batches, None, Some(50), "");
            print_run("pingpong", &f, &log);
            let (frames, missed) = assert_states_match(&cfg, &f, &log, n);
            assert_eq!(
                f.stats.frames_tx,
                f.stats.ticks_published * n as u64,
                "port sent every tick"
            );
            let (applied, superseded, late) = assert_commands_applied(&f, &log, n);
            println!(
                "{frames} state frames matched bit for bit ({missed} ticks missed by the client); {applied} commands applied, {superseded} superseded, {late} late"
            );
            assert_eq!(
                late, 0,
                "commands applied later than the first tick after arrival"
            );
            // Load torques: every 10th batch, all staged.
            assert_eq!(
                f.stats.actuators.iter().map(|a| a.loads).sum::<u64>(),
                log.loads
            );
            assert!(f.ticks.iter().any(|t| t.status[1].load_torque != 0.0));
            assert_eq!(f.stats.tx_nobufs + f.stats.tx_errors + f.stats.rx_errors, 0);
        },
    );
}

#[test]
fn state_frames_flag_values_clamped_on_the_wire() {
    // Pure check, no vcan: a status beyond the δ range shows SATURATED.
    let cfg = CanConfig::default();
    let s = actemu_core::ChannelStatus {
        delta: 4.0,
        ..Default::default()
    };
    let mut b = [0u8; 8];
    encode_state(&cfg, &state_values(&cfg, 0, &s), &mut b);
    let d = decode_state(&cfg, &b).unwrap();
    assert_eq!(d.raw[0], 32767);
    assert!(d.flags.contains(WireFlags::SATURATED));
}

// ---------------------------------------------------------------------------
// Foreign peers: can-utils and Python (python-can + cantools).

/// The venv's interpreter with python-can and cantools, or `None` after a
/// loud skip line; with `ACTEMU_REQUIRE_PYTHON=1` a missing venv fails the
/// test instead.
fn python() -> Option<std::path::PathBuf> {
    actemu_testkit::python(
        &["can", "cantools"],
        "crates/actemu-can/tests/requirements.txt",
    )
}

fn py_script(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/py")
        .join(name)
}

fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("actemu-can-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// No vcan needed: for every protocol variant (byte order, 11/29-bit,
/// classic/FD, counter width, mode byte), cantools loads the exported DBC
/// and decodes the port's own encodings to the same physical values.
#[test]
fn dbc_loads_in_cantools_and_decodes_what_the_port_encodes() {
    let Some(py) = python() else {
        return;
    };
    use actemu_can::{ByteOrder, CanMode, IdFormat, Mode, StateValues, encode_command};
    let names: Vec<String> = (0..10).map(|i| format!("fin-{i}")).collect();
    let mut variants = Vec::new();
    for order in [ByteOrder::Little, ByteOrder::Big] {
        for mode in [CanMode::Classic, CanMode::Fd] {
            for ids in [IdFormat::Standard, IdFormat::Extended] {
                variants.push(CanConfig {
                    byte_order: order,
                    mode,
                    id_format: ids,
                    counter_bits: if ids == IdFormat::Extended { 8 } else { 4 },
                    mode_byte: order == ByteOrder::Big,
                    ..Default::default()
                });
            }
        }
    }
    let dir = temp_dir("dbc");
    for (v, cfg) in variants.iter().enumerate() {
        cfg.validate(names.len()).unwrap();
        let dbc_path = dir.join(format!("v{v}.dbc"));
        std::fs::write(&dbc_path, actemu_can::dbc(cfg, &names, 500.0)).unwrap();
        // One command frame and one state frame (classic: actuator 3; FD:
        // the frame of actuators 8 and 9), with values on odd LSBs.
        let mut lines = String::new();
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02X}")).collect::<String>();
        let (c, len) = encode_command(cfg, -0.1234, 5, Mode::Hold);
        lines += &format!("{:X} {}\n", cfg.command_base_id + 3, hex(&c[..len]));
        let state = |k: usize| StateValues {
            delta: 0.0123 * k as f64 - 0.05,
            delta_dot: -1.234 + k as f64,
            delta_ddot: 321.1 * k as f64,
            flags: WireFlags(k as u8 & 0xF),
            counter: (k % 16) as u8,
            echo: 200 + k as u8,
        };
        let mut expect = Vec::new();
        match cfg.mode {
            CanMode::Classic => {
                let mut b = [0u8; 8];
                encode_state(cfg, &state(3), &mut b);
                lines += &format!("{:X} {}\n", cfg.state_base_id + 3, hex(&b));
                expect.push(("fin_3", state(3)));
            }
            CanMode::Fd => {
                let mut b = [0u8; 16];
                encode_state(cfg, &state(8), &mut b[..8]);
                encode_state(cfg, &state(9), &mut b[8..]);
                lines += &format!("{:X} {}\n", cfg.state_base_id + 1, hex(&b));
                expect.push(("fin_8", state(8)));
                expect.push(("fin_9", state(9)));
            }
        }
        let frames = dir.join(format!("v{v}.txt"));
        std::fs::write(&frames, lines).unwrap();
        let out = std::process::Command::new(&py)
            .arg(py_script("decode_frames.py"))
            .arg(&dbc_path)
            .arg(&frames)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "variant {v}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let rows: Vec<&str> = text.lines().collect();
        assert_eq!(rows.len(), 2, "variant {v}: {text}");
        let get = |row: &str, sig: &str| json_number(row, sig);
        assert_eq!(
            get(rows[0], "fin_3_delta_cmd"),
            -1234.0 * 1e-4,
            "variant {v}"
        );
        assert_eq!(get(rows[0], "fin_3_cmd_counter"), 5.0);
        if cfg.mode_byte {
            assert_eq!(get(rows[0], "fin_3_mode"), 1.0);
        }
        assert_eq!(
            rows[1].contains("\"is_fd\": true"),
            cfg.mode == CanMode::Fd,
            "{}",
            rows[1]
        );
        assert!(rows[0].contains("\"cycle_time\": 2"), "{}", rows[0]);
        for (name, s) in expect {
            let q = |x: f64, lsb: f64| (x / lsb).round() * lsb;
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
            let sc = &cfg.scaling;
            assert!(
                close(
                    get(rows[1], &format!("{name}_delta")),
                    q(s.delta, sc.delta_rad_per_lsb)
                ),
                "variant {v} {name}"
            );
            assert!(close(
                get(rows[1], &format!("{name}_delta_dot")),
                q(s.delta_dot, sc.delta_dot_rad_s_per_lsb)
            ));
            assert!(close(
                get(rows[1], &format!("{name}_delta_ddot")),
                q(s.delta_ddot, sc.delta_ddot_rad_s2_per_lsb)
            ));
            for (bit, flag) in ["saturated", "stale", "failure", "rejected"]
                .iter()
                .enumerate()
            {
                assert_eq!(
                    get(rows[1], &format!("{name}_{flag}")),
                    ((s.flags.0 >> bit) & 1) as f64,
                    "variant {v} {name} {flag}"
                );
            }
            assert_eq!(
                get(rows[1], &format!("{name}_state_counter")),
                s.counter as f64
            );
            assert_eq!(get(rows[1], &format!("{name}_cmd_echo")), s.echo as f64);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Waits (60 s at most) until the port's counters satisfy `done`; the
/// counters seen last are in the panic message.
fn wait_stats(run: &Running, what: &str, done: impl Fn(&actemu_can::CanStats) -> bool) {
    let t0 = std::time::Instant::now();
    loop {
        let s = run.stats();
        if done(&s) {
            return;
        }
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(60),
            "no {what} in 60 s: {s:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn cansend(frame: &str) {
    let ok = std::process::Command::new("cansend")
        .args(["vcan0", frame])
        .status()
        .expect("cansend (apt-get install can-utils)")
        .success();
    assert!(ok, "cansend vcan0 {frame}");
    // Let the port read it and a few ticks pass before the next frame.
    std::thread::sleep(std::time::Duration::from_millis(30));
}

/// cansend commands move an actuator, candump sees the state frames, and
/// every rejection class is counted per actuator and class, flagged
/// REJECTED in the following state frames, and never applied.
#[test]
fn cansend_moves_an_actuator_candump_sees_states_and_every_reject_class_is_counted() {
    actemu_vcan::run_can_test(
        "cansend_moves_an_actuator_candump_sees_states_and_every_reject_class_is_counted",
        || {
            let _serial = serial();
            let mut cfg = CanConfig::default();
            cfg.scaling.cmd_max_abs_rad = Some(0.5);
            let n = 2;
            let chan = ChannelConfig::default();
            // To a file: a pipe nobody reads during the run would fill
            // (64 KiB) and block candump.
            let dump_path = temp_dir("candump").join("dump.log");
            let mut dump = std::process::Command::new("candump")
                .args(["-L", "vcan0,300:7FE"])
                .stdout(std::fs::File::create(&dump_path).unwrap())
                .spawn()
                .expect("candump (apt-get install can-utils)");
            let run = start(&cfg, n, 1e-3, chan.clone(), 60_000, Some(50));
            let cpu0 = process_cpu_s();
            std::thread::sleep(std::time::Duration::from_millis(100));
            cansend("100#E80300"); // ch0 δc = 1000 LSB = 0.1 rad, counter 0: applied
            // 300 ticks for δ to get near 0.1 rad before the next command.
            wait_stats(&run, "the first command", |s| s.actuators[0].commands == 1);
            let p = run.stats().ticks_published;
            wait_stats(&run, "300 ticks", |s| s.ticks_published >= p + 300);
            cansend("100#E803"); // length 2: dlc
            cansend("100#E8030001"); // length 4 without mode byte: dlc
            cansend("100#E80310"); // reserved counter bits: out of range
            cansend("100#701701"); // 6000 LSB = 0.6 rad > 0.5, counter 1: out of range
            cansend("100#008002"); // 0x8000, counter 2: invalid
            cansend("100#E80302"); // counter 2 again: counter (repeat)
            cansend("100#DC0509"); // 0.15 rad, counter 9 after 2: a jump, applied, 6 lost
            cansend("100#E80307"); // counter 7 after 9: counter (a step back)
            cansend("123#E80300"); // an id the protocol does not use: ignored
            cansend("300#E80300"); // a state id: ignored
            cansend("100#D0070A"); // 2000 LSB = 0.2 rad, counter 10: applied
            cansend("100##0E8030B"); // a CAN FD frame, counter 11: fd
            cansend("201#F40100"); // ch1 TL = 500 LSB = 5.0, counter 0: applied
            cansend("201#F401"); // ch1 load, length 2: dlc
            // Every frame handled (in order: the last one's reject says so),
            // then 400 ticks for REJECTED to clear and δ to settle.
            wait_stats(&run, "the last frame", |s| s.actuators[1].rejected.dlc == 1);
            let p = run.stats().ticks_published;
            wait_stats(&run, "400 ticks", |s| s.ticks_published >= p + 400);
            let f = run.finish(cpu0);
            // candump (normal priority) may lag the SCHED_FIFO rig on one CPU.
            std::thread::sleep(std::time::Duration::from_millis(300));
            // SIGINT: candump flushes and exits.
            sigint(&dump);
            dump.wait().unwrap();
            let dumped = std::fs::read_to_string(&dump_path).unwrap();
            f.assert_lockstep_equal(n, 1e-3, &chan);
            let a0 = f.stats.actuators[0];
            let a1 = f.stats.actuators[1];
            println!("{:?}", f.stats);
            assert_eq!((a0.commands, a0.lost), (3, 6));
            assert_eq!(
                (
                    a0.rejected.dlc,
                    a0.rejected.out_of_range,
                    a0.rejected.invalid,
                    a0.rejected.counter,
                    a0.rejected.fd
                ),
                (2, 2, 1, 2, 1)
            );
            assert_eq!((a1.loads, a1.rejected.dlc, a1.rejected.total()), (1, 1, 1));
            // Only the three accepted commands were ever applied.
            let mut applied: Vec<f64> = f.ticks.iter().map(|t| t.inputs[0].cmd.value).collect();
            applied.dedup();
            assert_eq!(
                applied,
                vec![0.0, 1000.0 * 1e-4, 1500.0 * 1e-4, 2000.0 * 1e-4]
            );
            let last = f.ticks.last().unwrap();
            assert!(
                (last.status[0].delta - 0.2).abs() < 2e-3,
                "δ = {}",
                last.status[0].delta
            );
            assert_eq!(last.inputs[1].load.value, 5.0);
            assert_eq!(last.status[1].load_torque, 5.0);
            // candump saw the state frames: echo 0 after the first command,
            // 10 after the last; REJECTED raised after the rejects and
            // cleared again.
            let frames: Vec<(u32, Vec<u8>)> = dumped
                .lines()
                .filter_map(|l| l.split_whitespace().nth(2))
                .filter_map(|f| f.split_once('#'))
                .map(|(id, d)| (u32::from_str_radix(id, 16).unwrap(), hex_bytes(d)))
                .collect();
            let ch0: Vec<actemu_can::DecodedState> = frames
                .iter()
                .filter(|(id, _)| *id == 0x300)
                // (The last line may be cut short by the SIGINT.)
                .filter_map(|(_, d)| decode_state(&cfg, d))
                .collect();
            println!(
                "candump saw {} frames ({} of actuator 0)",
                frames.len(),
                ch0.len()
            );
            assert!(
                ch0.len() > 500,
                "candump saw {} state frames of actuator 0",
                ch0.len()
            );
            assert!(frames.iter().any(|(id, _)| *id == 0x301));
            let rejected = ch0
                .iter()
                .filter(|s| s.flags.contains(WireFlags::REJECTED))
                .count();
            assert!(rejected >= 10, "{rejected} frames flagged REJECTED");
            let first_flag = ch0
                .iter()
                .position(|s| s.flags.contains(WireFlags::REJECTED))
                .unwrap();
            assert!(
                ch0[first_flag..]
                    .iter()
                    .any(|s| !s.flags.contains(WireFlags::REJECTED) && s.echo == 10)
            );
            assert_eq!(ch0.last().unwrap().echo, 10);
            assert!(ch0.iter().any(|s| s.echo == 0 && s.raw[0] > 900));
        },
    );
}

/// Issue 11: a HOLD did not refresh the command timeout. A HOLD (cansend,
/// mode byte 1) stages the last accepted command again with the HOLD's own
/// sequence number: a fresh sample to the core (which is what refreshes
/// the timeout), never the value the HOLD frame carries; a HOLD before any
/// command is counted and stages nothing.
#[test]
fn a_hold_stages_the_last_command_again_as_a_fresh_sample() {
    actemu_vcan::run_can_test(
        "a_hold_stages_the_last_command_again_as_a_fresh_sample",
        || {
            let _serial = serial();
            let cfg = CanConfig {
                mode_byte: true,
                ..Default::default()
            };
            let chan = ChannelConfig::default();
            let run = start(&cfg, 1, 1e-3, chan.clone(), 60_000, Some(50));
            let cpu0 = process_cpu_s();
            std::thread::sleep(std::time::Duration::from_millis(100));
            cansend("100#B80B0001"); // HOLD (0.3 rad), counter 0: nothing to keep
            cansend("100#E8030100"); // ACTIVE 0.1 rad, counter 1: applied, seq 2
            cansend("100#B80B0201"); // HOLD, counter 2: 0.1 rad again, seq 3
            cansend("100#B80B0401"); // HOLD, counter 4 (3 lost): seq 5
            // The port counts a HOLD after staging it; ticks published
            // after that sampled it.
            wait_stats(&run, "3 holds", |s| s.actuators[0].holds == 3);
            let p = run.stats().ticks_published;
            wait_stats(&run, "3 more ticks", |s| s.ticks_published >= p + 3);
            let f = run.finish(cpu0);
            f.assert_lockstep_equal(1, 1e-3, &chan);
            let a = f.stats.actuators[0];
            println!("{a:?}");
            assert_eq!(
                (a.commands, a.holds, a.lost, a.rejected.total()),
                (1, 3, 1, 0)
            );
            let mut samples: Vec<(u64, f64)> = f
                .ticks
                .iter()
                .map(|t| (t.inputs[0].cmd.seq, t.inputs[0].cmd.value))
                .collect();
            samples.dedup();
            // The ticks sample every publish but may miss one superseded
            // within a tick; the first and last are certain.
            assert_eq!(samples.first(), Some(&(0, 0.0)), "{samples:?}");
            assert_eq!(samples.last(), Some(&(5, 1000.0 * 1e-4)), "{samples:?}");
            assert!(
                samples
                    .iter()
                    .all(|&(seq, v)| seq == 0 || v == 1000.0 * 1e-4),
                "only the ACTIVE command's value is ever applied: {samples:?}"
            );
            assert!(samples.contains(&(3, 1000.0 * 1e-4)), "{samples:?}");
            assert_eq!(f.ticks.last().unwrap().status[0].last_seq, 5);
        },
    );
}

/// A Python peer (python-can + cantools, driven by the exported DBC)
/// commands actuator 0 and decodes its states: the actuator moves to the
/// command, the echo is the Python counter, and every decoded value is the
/// DBC scaling of the raw frame.
#[test]
fn python_peer_drives_the_rig_through_the_exported_dbc() {
    actemu_vcan::run_can_test(
        "python_peer_drives_the_rig_through_the_exported_dbc",
        || {
            let _serial = serial();
            let Some(py) = python() else {
                return;
            };
            let cfg = CanConfig::default();
            let n = 2;
            let chan = ChannelConfig::default();
            let dir = temp_dir("pydrive");
            let dbc_path = dir.join("rig.dbc");
            std::fs::write(&dbc_path, actemu_can::dbc(&cfg, &names(n), 1000.0)).unwrap();
            let run = start(&cfg, n, 1e-3, chan.clone(), 60_000, Some(50));
            let cpu0 = process_cpu_s();
            let out = std::process::Command::new(&py)
                .arg(py_script("drive_rig.py"))
                .args([dbc_path.to_str().unwrap(), "vcan0", "act0", "0.25", "1.5"])
                .output()
                .unwrap();
            let f = run.finish(cpu0);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            f.assert_lockstep_equal(n, 1e-3, &chan);
            let text = String::from_utf8(out.stdout).unwrap();
            let rows: Vec<&str> = text.lines().collect();
            let summary = rows.last().unwrap();
            println!(
                "python: {} state frames decoded; {summary}; port {:?}",
                rows.len() - 1,
                f.stats
            );
            assert!(rows.len() > 50, "python decoded {} frames", rows.len() - 1);
            assert_eq!(f.stats.actuators[0].rejected.total(), 0);
            let get = |row: &str, key: &str| -> f64 {
                let k = format!("\"{key}\": ");
                let at = row.find(&k).unwrap() + k.len();
                row[at..]
                    .split([',', '}'])
                    .next()
                    .unwrap()
                    .trim()
                    .parse()
                    .unwrap()
            };
            let sent = get(summary, "sent") as u64;
            assert_eq!(f.stats.actuators[0].commands, sent);
            for row in &rows[..rows.len() - 1] {
                let raw = hex_bytes(&json_str(row, "raw")[..16]);
                let d = decode_state(&cfg, &raw).unwrap();
                assert_eq!(get(row, "act0_delta"), d.values[0].unwrap());
                assert_eq!(get(row, "act0_delta_dot"), d.values[1].unwrap());
                assert_eq!(get(row, "act0_cmd_echo"), d.echo as f64);
                assert_eq!(get(row, "act0_state_counter"), d.counter as f64);
            }
            let last = rows[rows.len() - 2];
            assert!((get(last, "act0_delta") - 0.25).abs() < 2e-3, "{last}");
            let last_counter = get(summary, "last_counter") as u8;
            // The rig applied Python's last command (Python reads its queue with
            // a lag on the one-CPU guest, so its last decoded echo may be older).
            let last_seq = f.ticks.last().unwrap().status[0].last_seq;
            assert_eq!(CounterTracker::echo_of(4, last_seq), last_counter);
            assert_eq!(last_seq, sent, "counter 0 first: seq = commands sent");
            let _ = std::fs::remove_dir_all(&dir);
        },
    );
}

/// A bus flood (`cangen` at full rate on actuator 2's command id, random
/// payloads, 20000 frames: on the one-CPU guest an endless one would starve
/// the client process) while a client commands actuators 0 and 1 every tick: the
/// rig keeps ticking, the flood is rejected (or, where a random frame
/// passes every check, applied to actuator 2 only), and actuators 0 and
/// 1 get every command on time with states bit-identical to lockstep.
#[test]
fn a_bus_flood_on_the_command_ids_leaves_the_other_actuators_exact() {
    actemu_vcan::run_can_test(
        "a_bus_flood_on_the_command_ids_leaves_the_other_actuators_exact",
        || {
            let _serial = serial();
            let cfg = CanConfig::default();
            let n = 3;
            let (f, log) = run_pingpong(
                &cfg,
                n,
                2,
                150,
                Some("vcan0 -I 102 -L 3 -D r -g 0 -p 1 -n 20000"),
                Some(50),
                "",
            );
            print_run("flood", &f, &log);
            let (frames, missed) = assert_states_match(&cfg, &f, &log, n);
            let (applied, superseded, late) = assert_commands_applied(&f, &log, 2);
            let flood = f.stats.actuators[2];
            println!(
                "{frames} state frames matched ({missed} missed by the client); {applied} applied, {superseded} superseded, {late} late; flood on ch2: {} frames, {} rejected, {} applied",
                f.stats.frames_rx,
                flood.rejected.total(),
                flood.commands
            );
            assert_eq!(late, 0);
            assert!(
                flood.rejected.total() > 1000,
                "the flood reached the port: {flood:?}"
            );
            assert_eq!(f.stats.frames_tx, f.stats.ticks_published * n as u64);
            // The rig kept its rate. On a real kernel: at most 1 % of the periods
            // skipped. Not judged in the UML guest: there the vcan delivery of
            // every flood frame runs in the guest kernel (not preemptible by the
            // SCHED_FIFO loop, one CPU, ~50 us per syscall), so the figures are
            // printed only.
            println!(
                "flood: {} ticks, {} periods skipped, {} overruns in {:.2} s",
                f.report.ticks, f.report.skipped_periods, f.report.overruns, f.wall_s
            );
            if std::env::var("VCAN_VM_GUEST").as_deref() != Ok("uml") {
                assert!(
                    f.report.skipped_periods as f64 <= 0.01 * f.report.ticks as f64,
                    "{} periods skipped in {} ticks",
                    f.report.skipped_periods,
                    f.report.ticks
                );
            }
        },
    );
}

/// A missing interface at start is a clear, typed error.
#[test]
fn a_missing_interface_is_a_clear_error() {
    let check = |expect_no_such: bool| {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        let mut bus = actemu_core::InputBus::new(1);
        let (_sink, rx) = actemu_core::output_ring(4, 1, 1);
        let cfg = CanConfig {
            interface: "nosuchcan7".into(),
            ..Default::default()
        };
        let e =
            actemu_can::spawn(rt.handle(), &cfg, &names(1), 1e-3, bus.writer(), rx).unwrap_err();
        println!("{e}");
        match e {
            actemu_can::CanOpenError::NoSuchInterface { interface } => {
                assert_eq!(interface, "nosuchcan7")
            }
            actemu_can::CanOpenError::NoSocketCan { .. } if !expect_no_such => {}
            e => panic!("unexpected: {e:?}"),
        }
    };
    // Here: without AF_CAN the error says so; with it, the interface is missing.
    check(false);
    actemu_vcan::run_can_test("a_missing_interface_is_a_clear_error", || {
        let _serial = serial();
        check(true)
    });
}

fn ip(args: &str) {
    let ok = std::process::Command::new("ip")
        .args(args.split_whitespace())
        .status()
        .unwrap()
        .success();
    assert!(ok, "ip {args}");
}

/// The interface goes down mid-run: the port reports it (counters, log),
/// the real-time loop keeps running and the channel goes stale through the
/// core's timeout; when the interface is back, commands and states flow
/// again without a restart.
#[test]
fn an_interface_going_down_mid_run_is_reported_and_recovered() {
    actemu_vcan::run_can_test(
        "an_interface_going_down_mid_run_is_reported_and_recovered",
        || {
            let _serial = serial();
            let cfg = CanConfig::default();
            let chan = ChannelConfig {
                timeout: Some(actemu_core::CommandTimeout {
                    after_s: 0.05,
                    action: actemu_core::TimeoutAction::Hold,
                }),
                ..Default::default()
            };
            let run = start(&cfg, 1, 1e-3, chan.clone(), 60_000, Some(50));
            let cpu0 = process_cpu_s();
            // Paced by the port's counters (model ticks), not the clock.
            let ticks = |n: u64| {
                let p = run.stats().ticks_published;
                wait_stats(&run, &format!("{n} ticks"), |s| s.ticks_published >= p + n);
            };
            ticks(100);
            cansend("100#E80300");
            wait_stats(&run, "the first command", |s| s.actuators[0].commands == 1);
            ticks(100);
            let before = run.stats();
            ip("link set vcan0 down");
            wait_stats(&run, "the interface reported down", |s| {
                !s.iface_up && s.tx_errors > 0
            });
            // The command timeout (50 ms) and 300 stale ticks.
            ticks(400);
            let down = run.stats();
            ip("link set vcan0 up");
            wait_stats(&run, "the interface up again", |s| s.iface_up);
            ticks(100);
            cansend("100#D00701");
            wait_stats(&run, "the command after the outage", |s| {
                s.actuators[0].commands == 2
            });
            ticks(100);
            let f = run.finish(cpu0);
            println!("before {before:?}\ndown {down:?}\nend {:?}", f.stats);
            f.assert_lockstep_equal(1, 1e-3, &chan);
            assert!(before.iface_up && before.tx_errors == 0);
            assert!(!down.iface_up, "reported down");
            assert!(down.iface_down >= 1 && down.tx_errors > 0, "{down:?}");
            assert!(f.stats.iface_up, "back up");
            assert!(f.stats.frames_tx > down.frames_tx, "states flow again");
            assert_eq!(
                f.stats.actuators[0].commands, 2,
                "the command after the outage was applied"
            );
            // The loop kept running through the outage and the channel went stale.
            let stale: Vec<bool> = f
                .ticks
                .iter()
                .map(|t| t.status[0].flags.contains(actemu_core::Flags::STALE))
                .collect();
            assert!(stale.iter().filter(|s| **s).count() > 300);
            let back = f
                .ticks
                .iter()
                .position(|t| t.inputs[0].cmd.value == 2000.0 * 1e-4)
                .unwrap();
            assert!(
                !stale[back],
                "fresh again at the first tick with the new command"
            );
            let last = f.ticks.last().unwrap();
            assert_eq!(last.inputs[0].cmd.value, 2000.0 * 1e-4);
        },
    );
}

/// The 2-core timing budget: 8 actuators at 1 kHz, a client process
/// commanding all of them every tick for 10 s, all on this machine's (the
/// VM's) CPUs. See the crate README for the budget and tolerances.
#[test]
fn eight_actuators_at_1khz_for_10s_meet_the_timing_budget() {
    actemu_vcan::run_can_test(
        "eight_actuators_at_1khz_for_10s_meet_the_timing_budget",
        || {
            let _serial = serial();
            let cfg = CanConfig::default();
            let n = 8;
            let (f, log) = run_pingpong(&cfg, n, n, u64::MAX, None, Some(50), "seconds=10;quiet=1");
            print_run("budget", &f, &log);
            let (applied, superseded, late) = assert_commands_applied(&f, &log, n);
            let per_tick_us = f.cpu_s / f.report.ticks as f64 * 1e6;
            let batches = log.commands.len() / n;
            println!(
                "budget: {batches} command batches, {applied} commands applied, {superseded} superseded, {late} late; \
             emulator CPU {:.3} s over {} ticks = {per_tick_us:.1} us/tick = {:.1} % of one core",
                f.cpu_s,
                f.report.ticks,
                per_tick_us / 10.0
            );
            assert_eq!(late, 0);
            assert!(batches > 100, "the client kept commanding");
            // The CPU budget: 25 % of one core per tick (250 us at 1 kHz) on a
            // real kernel. The UML guest (one CPU, HZ=100, ~50 us per syscall,
            // see tools/vcan-vm/README.md) cannot hold it: there the figures
            // are printed, not judged.
            if std::env::var("VCAN_VM_GUEST").as_deref() != Ok("uml") {
                assert!(
                    per_tick_us <= 250.0,
                    "{per_tick_us:.1} us/tick > 250 us (25 % of a core)"
                );
                assert!(f.report.skipped_periods as f64 <= 0.01 * f.report.ticks as f64);
            }
        },
    );
}
