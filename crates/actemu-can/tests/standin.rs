//! Both CAN ports over the frame link's `SOCK_SEQPACKET` stand-in
//! (`interface = "unix:<path>"`), natively: no vcan needed, and the same
//! port code as on SocketCAN above the link. A peer process (this test
//! binary re-executed) commands the actuators every tick and prints every
//! frame it gets back; the states equal the lockstep replay of the applied
//! inputs, and every command is applied.

mod common;

use actemu_can::dronecan::dsdl::{self, ActuatorCommand, ActuatorStatus};
use actemu_can::dronecan::transport::{
    CanId, Frame8, Reassembled, Reassembler, TransferKind, split_transfer,
};
use actemu_can::{CanConfig, CanMode, decode_state};
use actemu_core::{ChannelConfig, clock};
use actemu_testkit::{hex_bytes, serial};
use common::standin::{accept, listen, read_frame, write_frame, zero};
use std::os::fd::AsRawFd;

const PEER_ENV: &str = "ACTEMU_STANDIN_PEER";
const TICKS: u64 = 400;
const N: usize = 3;

/// Not a test of its own: the peer process's body (a no-op unless
/// `ACTEMU_STANDIN_PEER` is set).
#[test]
fn standin_peer_process() {
    let Ok(spec) = std::env::var(PEER_ENV) else {
        return;
    };
    let (mode, fd) = spec.split_once(' ').unwrap();
    let conn = accept(fd.parse().unwrap());
    // SAFETY: fcntl on our own descriptor.
    unsafe { libc::fcntl(conn.as_raw_fd(), libc::F_SETFL, libc::O_NONBLOCK) };
    let mut buf = zero();
    let mut next = clock::now_ns() + 20_000_000;
    let mut sent = 0;
    let drain = |buf: &mut libc::canfd_frame| {
        while read_frame(&conn, buf, libc::MSG_DONTWAIT) > 0 {
            let d = &buf.data[..buf.len as usize];
            let hex: String = d.iter().map(|b| format!("{b:02x}")).collect();
            println!("frame {:x} {hex}", buf.can_id & libc::CAN_EFF_MASK);
        }
    };
    for k in 0..TICKS {
        clock::sleep_until_ns(next);
        next += 1_000_000;
        let mut frames = Vec::new();
        if mode == "dronecan" {
            let cmds: Vec<ActuatorCommand> = (0..N)
                .map(|i| ActuatorCommand {
                    actuator_id: i as u8,
                    command_type: dsdl::command_type::POSITION,
                    value: common::cmd_raw(k, i) as f32 * 1e-4,
                })
                .collect();
            let mut p = [0; 60];
            let len = dsdl::encode_array_command(&cmds, &mut p).unwrap();
            let mut split = [Frame8::default(); 9];
            let id = CanId {
                priority: 16,
                kind: TransferKind::Message,
                data_type_id: dsdl::ARRAY_COMMAND.id,
                source: 10,
                dest: 0,
            };
            let m = split_transfer(
                &p[..len],
                (k % 32) as u8,
                dsdl::ARRAY_COMMAND.crc_seed,
                &mut split,
            )
            .unwrap();
            for s in &split[..m] {
                let mut f = zero();
                f.can_id = id.raw() | libc::CAN_EFF_FLAG;
                f.len = s.len;
                f.data[..8].copy_from_slice(&s.data);
                frames.push(f);
            }
        } else {
            for i in 0..N {
                let mut f = zero();
                f.can_id = 0x100 + i as u32;
                f.len = 3;
                let raw = common::cmd_raw(k, i).to_le_bytes();
                f.data[..3].copy_from_slice(&[raw[0], raw[1], (k % 16) as u8]);
                frames.push(f);
            }
        }
        for f in &frames {
            assert!(
                write_frame(&conn, f, libc::CAN_MTU),
                "send: {}",
                std::io::Error::last_os_error()
            );
        }
        sent += 1;
        drain(&mut buf);
    }
    std::thread::sleep(std::time::Duration::from_millis(200));
    drain(&mut buf);
    println!("sent {sent}");
}

/// The peer's output: (frames as (id, bytes), ticks it commanded).
fn run_peer(
    mode: &str,
    start: impl FnOnce(String) -> common::Running,
) -> (common::Finished, Vec<(u32, Vec<u8>)>, u64) {
    let dir = std::env::temp_dir().join(format!("actemu-standin-{mode}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bus");
    let listener = listen(&path);
    let child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "standin_peer_process",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(PEER_ENV, format!("{mode} {}", listener.as_raw_fd()))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let run = start(format!("unix:{}", path.display()));
    let out = child.wait_with_output().unwrap();
    let f = run.finish(0.0);
    assert!(
        out.status.success(),
        "peer: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let frames = text
        .lines()
        .filter_map(|l| l.strip_prefix("frame "))
        .map(|l| {
            let (id, hex) = l.split_once(' ').unwrap();
            (u32::from_str_radix(id, 16).unwrap(), hex_bytes(hex))
        })
        .collect();
    let sent = text
        .lines()
        .find_map(|l| l.strip_prefix("sent "))
        .unwrap()
        .parse()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (f, frames, sent)
}

#[test]
fn the_dbc_port_over_the_stand_in_applies_every_command_and_matches_lockstep() {
    let _serial = serial();
    let chan = ChannelConfig::default();
    for mode in [CanMode::Classic, CanMode::Fd] {
        let mut cfg = CanConfig {
            mode,
            ..CanConfig::default()
        };
        let (f, frames, sent) = run_peer("dbc", |interface| {
            cfg.interface = interface;
            common::start(&cfg, N, 1e-3, chan.clone(), 10_000, None)
        });
        f.assert_lockstep_equal(N, 1e-3, &chan);
        assert_eq!(sent, TICKS);
        for a in &f.stats.actuators {
            assert_eq!(
                (a.commands, a.rejected.total(), a.lost),
                (TICKS, 0, 0),
                "{:?}",
                f.stats
            );
        }
        // Every state record is the encoding of a recorded tick, in order.
        let mut at = [0usize; N];
        let mut records = 0;
        for (id, bytes) in &frames {
            let recs: Vec<(usize, &[u8])> = match mode {
                CanMode::Classic => vec![((id - 0x300) as usize, &bytes[..])],
                CanMode::Fd => (0..N).map(|i| (i, &bytes[8 * i..8 * i + 8])).collect(),
            };
            for (ch, rec) in recs {
                let found = f.ticks[at[ch]..].iter().position(|t| {
                    let mut b = [0u8; 8];
                    actemu_can::encode_state(
                        &cfg,
                        &actemu_can::state_values(&cfg, t.tick, &t.status[ch]),
                        &mut b,
                    );
                    b[..] == *rec
                });
                at[ch] += found.unwrap_or_else(|| {
                    panic!("{mode:?}: record {rec:?} of ch {ch} is no recorded tick")
                });
                records += 1;
            }
        }
        assert!(records > N * 300, "{mode:?}: {records} records");
        assert!(decode_state(&cfg, &frames.last().unwrap().1[..8]).is_some());
        println!(
            "{mode:?}: {records} state records matched; {} ticks",
            f.ticks.len()
        );
    }
}

#[test]
fn the_dronecan_node_over_the_stand_in_applies_every_command() {
    let _serial = serial();
    let chan = ChannelConfig::default();
    let (f, frames, sent) = run_peer("dronecan", |interface| {
        let cfg = actemu_can::DroneCanConfig {
            interface,
            status_rate_hz: 1000.0,
            ..Default::default()
        };
        let setup = actemu_can::dronecan::NodeSetup {
            actuators: cfg.map_channels(&common::names(N), 1000.0).unwrap(),
            name: "standin".into(),
            unique_id: dsdl::unique_id_of("standin"),
            status_every_n_ticks: 1,
            cfg,
        };
        common::start_dronecan(&setup, N, 1e-3, chan.clone(), 10_000, None)
    });
    f.assert_lockstep_equal(N, 1e-3, &chan);
    let d = f.dronecan_stats.unwrap();
    assert_eq!(sent, TICKS);
    assert!(d.actuators.iter().all(|a| a.commands == TICKS), "{d:?}");
    assert_eq!(
        (d.rejected_total(), d.malformed_total(), d.duplicates),
        (0, 0, 0),
        "{d:?}"
    );
    // The Status transfers reassemble and are the float16 of recorded ticks.
    let mut r = Reassembler::new(dsdl::ACTUATOR_STATUS.crc_seed, 8, 1_000_000_000);
    let mut at = [0usize; N];
    let mut statuses = 0;
    for (k, (id, bytes)) in frames.iter().enumerate() {
        let id = CanId::parse(*id).unwrap();
        if id.data_type_id != dsdl::ACTUATOR_STATUS.id {
            continue;
        }
        if let Reassembled::Transfer { payload, .. } = r.on_frame(id.source, bytes, k as u64) {
            let s = ActuatorStatus::decode(payload).unwrap();
            let ch = s.actuator_id as usize;
            let found = f.ticks[at[ch]..].iter().position(|t| {
                dsdl::f16_saturated(t.status[ch].delta as f32).to_f32() == s.position
                    && dsdl::f16_saturated(t.status[ch].delta_dot as f32).to_f32() == s.speed
            });
            at[ch] += found.unwrap_or_else(|| panic!("{s:?} is no recorded tick"));
            statuses += 1;
        }
    }
    assert!(statuses > N * 300, "{statuses} Status");
}
