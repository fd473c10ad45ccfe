//! A client killed with SIGKILL leaves its iceoryx2 node behind; the
//! non-real-time cleanup removes it, and the running rig stops counting it.
//! Its own test binary: no other test here creates nodes (node creation
//! runs iceoryx2's automatic cleanup, which would race with this one).

mod common;

use actemu_shm::{ShmLimits, ShmPort, cleanup_dead_nodes, list_nodes};
use common::*;

fn node_of(pid: i32) -> Option<bool> {
    list_nodes()
        .unwrap()
        .into_iter()
        .find(|n| n.pid == Some(pid))
        .map(|n| n.alive)
}

#[test]
fn client_killed_with_sigkill_is_cleaned_up_and_no_longer_counted() {
    let rig = unique_rig("kill");
    let mut port = ShmPort::open_or_create(&rig, 3, &ShmLimits::default()).unwrap();
    let mut child = spawn_peer("hold", &[kv("rig", &rig), kv("channels", 3)]);
    let pid = child.id() as i32;
    let _stdout = expect_line(&mut child, "READY");
    drive(&mut port, None, |s, _| s.ticks >= 20);
    assert_eq!(port.connected_clients().state_subscribers, 1);
    assert_eq!(port.connected_clients().command_publishers, 1);
    assert_eq!(node_of(pid), Some(true), "the peer's node is listed alive");

    // SIGKILL: no destructor runs, the node and its ports stay registered.
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(node_of(pid), Some(false), "the killed peer's node is dead");
    drive(&mut port, None, |s, _| s.ticks >= 20);
    assert_eq!(
        port.connected_clients().state_subscribers,
        1,
        "before cleanup the dead subscriber is still counted"
    );

    // From another thread, as the emulator's supervisor would: the port
    // (not Send) stays on this one.
    let report = std::thread::spawn(cleanup_dead_nodes)
        .join()
        .unwrap()
        .unwrap();
    assert!(report.dead >= 1, "{report:?}");
    assert!(report.removed >= 1, "{report:?}");
    assert_eq!(node_of(pid), None, "the dead node is gone after cleanup");
    assert_eq!(port.connected_clients().state_subscribers, 0);
    assert_eq!(port.connected_clients().command_publishers, 0);

    // The rig kept publishing through all of it and still does.
    let before = port.counters().states_published;
    drive(&mut port, None, |s, _| s.ticks >= 10);
    assert_eq!(port.counters().states_published, before + 10);
    assert_eq!(port.counters().state_publish_failures, 0);

    // A second call finds nothing left to do for this node.
    let again = cleanup_dead_nodes().unwrap();
    assert_eq!(node_of(pid), None, "{again:?}");
}
