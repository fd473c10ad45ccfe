//! Allocation on the tick path, measured rather than claimed: a counting
//! global allocator sees what `ShmPort::poll` and `ShmPort::publish_state`
//! allocate on this thread while a real client process streams commands and
//! load torques and subscribes to the state.
//!
//! Result with iceoryx2 0.10.0: `poll` allocates nothing; `publish_state`
//! allocates exactly once per call, a 48 B `Rc` that
//! `Publisher::loan_uninit` creates for the sample's shared state
//! (iceoryx2-0.10.0/src/sample_mut_uninit.rs:327 →
//! port/details/chunk_mut_shared_state.rs:102) and frees on `send`. Every
//! iceoryx2 publish path (`loan`, `loan_uninit`, `send_copy`) goes through
//! it. The test pins that down: zero for `poll`, at most one per
//! `publish_state`, so a regression in either shows. Set `RT_ALLOC_TRACE=1`
//! to print the backtrace of the first allocation inside `publish_state`.

mod common;

use actemu_shm::{ChannelStatus, Input, ShmLimits, ShmPort};
use actemu_testkit::CountingAlloc;
use common::*;

// Armed on the test's thread only: the count is what this thread allocates.
#[global_allocator]
static A: CountingAlloc = CountingAlloc::new();

#[test]
fn poll_never_allocates_and_publish_state_allocates_at_most_once_per_tick() {
    A.arm();
    let rig = unique_rig("alloc");
    let n = 6;
    let mut port = ShmPort::open_or_create(&rig, n, &ShmLimits::default()).unwrap();
    let mut child = spawn_peer("stream", &[kv("rig", &rig), kv("channels", n)]);
    // Warm up until the client is connected and its commands arrive.
    drive(&mut port, None, |s, _| s.commands.len() > 500);
    let _stdout = expect_line(&mut child, "READY");
    drive(&mut port, None, |s, _| s.ticks >= 500);

    let mut ch = [ChannelStatus::default(); 6];
    let (mut inputs, mut commands, mut loads, mut reached) = (0u64, 0u64, 0u64, 0usize);
    let ticks = 5_000u64;
    let trace = std::env::var_os("RT_ALLOC_TRACE").is_some();
    let (mut in_poll, mut in_publish) = (0u64, 0u64);
    for tick in 0..ticks {
        let a0 = A.count();
        let st = port.poll(|input| {
            inputs += 1;
            match input {
                Input::Command {
                    channel,
                    value,
                    seq,
                    ..
                } => {
                    ch[channel].cmd_applied = value;
                    ch[channel].last_seq = seq;
                }
                Input::LoadTorque { channel, value, .. } => ch[channel].load_torque = value,
            }
        });
        in_poll += A.count() - a0;
        commands += u64::from(st.commands);
        loads += u64::from(st.load_torques);
        for c in ch.iter_mut() {
            c.delta = tick as f64;
        }
        if tick == 100 && trace {
            A.trace_next();
        }
        let a1 = A.count();
        reached += port.publish_state(tick, tick as f64 * 1e-3, &ch).unwrap();
        in_publish += A.count() - a1;
        // Let the client run (it sends every 200 µs).
        std::hint::spin_loop();
        if tick % 8 == 0 {
            std::thread::yield_now();
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    actemu_shm::cleanup_dead_nodes().unwrap();

    // Not vacuous: traffic flowed both ways during the measured window.
    assert!(
        commands > 0 && loads > 0,
        "commands {commands}, loads {loads}"
    );
    assert!(inputs >= commands * n as u64);
    assert!(reached > 0, "the client's subscriber was reached");
    eprintln!(
        "rt_alloc: {ticks} ticks, {commands} commands + {loads} load torques received: \
         poll allocated {in_poll} times, publish_state {in_publish} times"
    );
    assert_eq!(
        in_poll, 0,
        "poll allocated {in_poll} times in {ticks} ticks"
    );
    assert!(
        in_publish <= ticks,
        "publish_state allocated {in_publish} times in {ticks} ticks (iceoryx2 0.10 costs 1)"
    );
}
