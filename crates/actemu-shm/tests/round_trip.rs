//! Two real processes: this test drives a `ShmPort` like the emulator's
//! tick; `actemu-shm-peer` is the client (or a second emulator).

mod common;

use std::io::Read;

use actemu_shm::{ClientOpenError, PortOpenError, ShmClient, ShmLimits, ShmPort};
use common::*;

/// The peer's command schedule (src/bin/peer.rs `cmd_mask`/`cmd_value`):
/// odd messages for channels 0 and 2, even ones for all; value
/// k·0.01 + ch·0.001.
fn expected_commands(count: u64, n: usize) -> Vec<(usize, f64, u64)> {
    let mut v = Vec::new();
    for k in 1..=count {
        for ch in 0..n {
            if k % 2 == 0 || ch % 2 == 0 {
                v.push((ch, k as f64 * 0.01 + ch as f64 * 0.001, k));
            }
        }
    }
    v
}

#[test]
fn commands_and_load_torques_cross_processes_with_values_seqs_and_masks() {
    let rig = unique_rig("rt");
    let n = 4;
    let count = 40;
    let mut port = ShmPort::open_or_create(&rig, n, &ShmLimits::default()).unwrap();
    let mut child = spawn_peer(
        "script",
        &[kv("rig", &rig), kv("channels", n), kv("count", count)],
    );
    let seen = drive(&mut port, Some(&mut child), |_, exited| exited);
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "peer failed: {stderr}\nstdout: {stdout}"
    );
    assert!(stdout.starts_with("OK "), "peer said {stdout}");

    // Client → emulator: every command of every message, in order, exactly
    // the masked channels (the NaNs in unmasked slots never surface).
    assert_eq!(seen.commands, expected_commands(count, n));
    assert_eq!(
        seen.load_torques,
        (0..n)
            .map(|ch| (ch, 100.0 + ch as f64, 1))
            .collect::<Vec<_>>()
    );
    assert_eq!(seen.totals.commands, count as u32);
    assert_eq!(seen.totals.load_torques, 1);
    assert!(!seen.totals.has_rejections(), "{:?}", seen.totals);
    let c = port.counters();
    assert_eq!(c.commands, count);
    assert_eq!(c.states_published, seen.ticks);
    assert_eq!(c.state_publish_failures, 0);
    // Emulator → client was checked by the peer on every state it received
    // (delta, t_s, tick order, seq echo, applied values, zeroed tail).
}

#[test]
fn client_with_wrong_channel_count_is_refused_and_the_rig_keeps_running() {
    let rig = unique_rig("count");
    let mut port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();

    // In-process client: a typed refusal naming both counts.
    let e = ShmClient::open(&rig, 8).unwrap_err();
    assert_eq!(
        e,
        ClientOpenError::ChannelCountMismatch {
            rig: rig.clone(),
            rig_channels: Some(4),
            requested: 8
        }
    );
    assert!(e.to_string().contains("has 4 channels"), "{e}");

    // Another process: refused with exit code 2 and the message, no crash.
    let out = run_peer("open", &[kv("rig", &rig), kv("channels", 8)]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("has 4 channels, this client was opened for 8"),
        "{stderr}"
    );

    // A sender that bypasses the check: its messages are counted and
    // dropped whole, and a valid message after them still arrives.
    let mut raw = spawn_peer(
        "raw-send",
        &[
            kv("rig", &rig),
            kv("rig_channels", 4),
            kv("bad_channels", 8),
        ],
    );
    let _out = expect_line(&mut raw, "SENT");
    let seen = drive(&mut port, None, |s, _| {
        s.commands.iter().any(|&(_, _, seq)| seq == 99)
    });
    raw.kill().unwrap();
    raw.wait().unwrap();
    // SIGKILL left its node behind; remove it as the emulator's supervisor
    // thread would.
    actemu_shm::cleanup_dead_nodes().unwrap();
    assert_eq!(seen.totals.rejected_channel_count, 3);
    assert_eq!(seen.totals.rejected_mask, 1);
    assert_eq!(seen.commands, vec![(0, 0.5, 99)]);
    assert_eq!(port.counters().rejected_channel_count, 3);

    // And a correctly sized client still works.
    let out = run_peer("open", &[kv("rig", &rig), kv("channels", 4)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn second_emulator_instance_of_a_rig_is_refused() {
    let rig = unique_rig("twice");
    let port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();

    // Same process, same count.
    let e = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap_err();
    let me = std::process::id() as i32;
    assert_eq!(
        e,
        PortOpenError::RigAlreadyRunning {
            rig: rig.clone(),
            pid: Some(me)
        }
    );
    assert!(e.to_string().contains("already running"), "{e}");

    // Another process, same count and another count: exit 3, clear text.
    for n in [4, 8] {
        let out = run_peer("emulate", &[kv("rig", &rig), kv("channels", n)]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "channels={n}: {stderr}");
        assert!(
            stderr.contains(&format!(
                "is already running in another emulator instance (pid {me})"
            )),
            "{stderr}"
        );
    }

    // Once the first instance is gone, the rig can start again.
    drop(port);
    let mut child = spawn_peer(
        "emulate",
        &[kv("rig", &rig), kv("channels", 4), kv("ms", 50)],
    );
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    assert!(status.success(), "restart failed: {stderr}");
}

#[test]
fn leftover_services_of_another_size_give_a_channel_count_mismatch() {
    let rig = unique_rig("size");
    let port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();
    // A client keeps the services alive after the emulator stops.
    let client = ShmClient::open(&rig, 4).unwrap();
    drop(port);
    let e = ShmPort::open_or_create(&rig, 6, &ShmLimits::default()).unwrap_err();
    assert!(
        matches!(
            e,
            PortOpenError::ChannelCountMismatch {
                expected: 6,
                found: Some(4),
                ..
            }
        ),
        "{e:?}"
    );
    // With the old size the rig starts again, and the client is served.
    let mut port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();
    assert_eq!(port.connected_clients().state_subscribers, 1);
    drop(client);
    assert_eq!(port.connected_clients().state_subscribers, 0);
    let _ = port.poll(|_| {});
}
