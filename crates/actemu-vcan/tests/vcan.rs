//! The harness, proven on real vcan: raw sockets (classic and FD frames), can-utils as
//! foreign peers, the VM re-run machinery (failure, output, cwd and environment, a wrong
//! name), and the runner's own selftest script.
//!
//! Every `run_can_test` test here runs natively where the host has vcan, in the micro-VM
//! otherwise, and is skipped loudly without either (see the crate docs).

use std::{
    io::Write,
    path::{Path, PathBuf},
    process::{Command, Stdio},
    time::{Duration, Instant},
};

use actemu_vcan::{GUEST_ENV, VcanEnv, VmRunError, prepared_runner, run_can_test, run_test_in_vm};
use socketcan::{
    CanAnyFrame, CanFdFrame, CanFdSocket, CanFrame, CanSocket, EmbeddedFrame, ExtendedId, Id,
    ShouldRetry, Socket, StandardId,
};

/// Long enough for a loaded 2-core machine; a frame on vcan arrives in microseconds.
const RX_TIMEOUT: Duration = Duration::from_secs(5);

fn open<S: Socket>(iface: &str) -> S {
    let s = S::open(iface).unwrap_or_else(|e| panic!("open {iface}: {e}"));
    s.set_read_timeout(RX_TIMEOUT).expect("set_read_timeout");
    s
}

fn std_id(id: u16) -> Id {
    Id::Standard(StandardId::new(id).expect("11-bit id"))
}

fn ext_id(id: u32) -> Id {
    Id::Extended(ExtendedId::new(id).expect("29-bit id"))
}

/// A line on stderr that libtest does not capture, for sub-checks that cannot run here.
fn loud(msg: &str) {
    let _ = writeln!(std::io::stderr().lock(), "{msg}");
}

fn on_path(cmd: &str) -> bool {
    std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(cmd).is_file()))
}

#[test]
fn classic_frames_sent_on_one_socket_arrive_on_another() {
    run_can_test(
        "classic_frames_sent_on_one_socket_arrive_on_another",
        || {
            let tx: CanSocket = open("vcan0");
            let rx: CanSocket = open("vcan0");
            let sent = [
                CanFrame::new(std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF]),
                CanFrame::new(ext_id(0x1ABC_DE01), &[1, 2, 3, 4, 5, 6, 7, 8]),
                CanFrame::new(std_id(0x7FF), &[]),
            ];
            for f in sent {
                let f = f.expect("valid frame");
                tx.write_frame(&f).expect("write_frame");
                let got = rx.read_frame().expect("read_frame");
                assert_eq!(
                    (got.id(), got.is_extended(), got.data()),
                    (f.id(), f.is_extended(), f.data())
                );
            }
        },
    );
}

#[test]
fn fd_frames_arrive_intact_with_bit_rate_switch() {
    run_can_test("fd_frames_arrive_intact_with_bit_rate_switch", || {
        let tx: CanFdSocket = open("vcan0");
        let rx: CanFdSocket = open("vcan0");
        let payload: Vec<u8> = (0..64).map(|i| (i * 7 + 3) as u8).collect();
        for (id, len, brs) in [(ext_id(0x0123_4567), 64, true), (std_id(0x456), 12, false)] {
            let mut f = CanFdFrame::new(id, &payload[..len]).expect("valid FD frame");
            f.set_brs(brs);
            tx.write_frame(&f).expect("write FD frame");
            match rx.read_frame().expect("read FD frame") {
                CanAnyFrame::Fd(got) => {
                    assert_eq!((got.id(), got.is_brs()), (id, brs));
                    assert_eq!(got.data(), &payload[..len]);
                }
                other => panic!("expected an FD frame, got {other:?}"),
            }
        }
        // A classic frame still arrives as one on an FD socket.
        let classic = CanFrame::new(std_id(0x42), &[9, 8, 7]).expect("valid frame");
        tx.write_frame(&classic).expect("write classic frame");
        match rx.read_frame().expect("read classic frame") {
            CanAnyFrame::Normal(got) => {
                assert_eq!((got.id(), got.data()), (std_id(0x42), &[9, 8, 7][..]))
            }
            other => panic!("expected a classic frame, got {other:?}"),
        }
    });
}

#[test]
fn vcan0_and_vcan1_are_separate_buses() {
    run_can_test("vcan0_and_vcan1_are_separate_buses", || {
        let rx0: CanSocket = open("vcan0");
        let rx1: CanSocket = open("vcan1");
        let tx1: CanSocket = open("vcan1");
        rx0.set_read_timeout(Duration::from_millis(300))
            .expect("set_read_timeout");
        let f = CanFrame::new(std_id(0x321), &[1]).expect("valid frame");
        tx1.write_frame(&f).expect("write_frame");
        assert_eq!(
            rx1.read_frame()
                .expect("vcan1 receives its own bus's frame")
                .id(),
            std_id(0x321)
        );
        match rx0.read_frame() {
            Err(e) if e.should_retry() => {}
            other => panic!("vcan0 must not see a vcan1 frame, got {other:?}"),
        }
    });
}

#[test]
fn two_thousand_frames_round_trip_in_order() {
    run_can_test("two_thousand_frames_round_trip_in_order", || {
        let tx: CanSocket = open("vcan0");
        let rx: CanSocket = open("vcan0");
        let n = 2000u32;
        let t0 = Instant::now();
        for i in 0..n {
            let f = CanFrame::new(std_id(0x100), &i.to_le_bytes()).expect("valid frame");
            tx.write_frame(&f).expect("write_frame");
            let got = rx.read_frame().expect("read_frame");
            assert_eq!(got.data(), i.to_le_bytes(), "frame {i}");
        }
        let dt = t0.elapsed();
        let place = std::env::var(GUEST_ENV).map_or("host".to_owned(), |b| format!("{b} VM"));
        println!(
            "{n} send+recv pairs on vcan0 ({place}): {:.1} ms, {:.1} us each",
            dt.as_secs_f64() * 1e3,
            dt.as_secs_f64() * 1e6 / f64::from(n)
        );
    });
}

#[test]
fn can_utils_interoperate_with_raw_sockets() {
    run_can_test("can_utils_interoperate_with_raw_sockets", || {
        if !(on_path("cansend") && on_path("candump")) {
            loud(
                "SKIPPED (no can-utils): can_utils_interoperate_with_raw_sockets: cansend/candump \
                 not on PATH (apt-get install can-utils, or tools/vcan-vm/ci-prepare.sh)",
            );
            return;
        }
        // cansend -> our socket, classic and FD (`##1`: FD with the bit-rate-switch flag).
        let rx: CanFdSocket = open("vcan1");
        let st = Command::new("cansend")
            .args(["vcan1", "123#DEADBEEF"])
            .status()
            .expect("run cansend");
        assert!(st.success(), "cansend: {st}");
        match rx.read_frame().expect("frame from cansend") {
            CanAnyFrame::Normal(f) => {
                assert_eq!(
                    (f.id(), f.data()),
                    (std_id(0x123), &[0xDE, 0xAD, 0xBE, 0xEF][..])
                )
            }
            other => panic!("expected a classic frame from cansend, got {other:?}"),
        }
        let st = Command::new("cansend")
            .args(["vcan1", "1ABCDE01##1000102030405060708090A0B"])
            .status()
            .expect("run cansend");
        assert!(st.success(), "cansend FD: {st}");
        match rx.read_frame().expect("FD frame from cansend") {
            CanAnyFrame::Fd(f) => {
                assert_eq!((f.id(), f.is_brs()), (ext_id(0x1ABC_DE01), true));
                assert_eq!(f.data(), (0..12).collect::<Vec<u8>>());
            }
            other => panic!("expected an FD frame from cansend, got {other:?}"),
        }

        // our socket -> candump. candump may not be listening yet when we first send, so
        // send until it has seen one frame and exits (-n 1); -T ends it if it never does.
        let mut dump = Command::new("candump")
            .args(["-L", "-n", "1", "-T", "10000", "vcan1"])
            .stdout(Stdio::piped())
            .spawn()
            .expect("run candump");
        let tx: CanSocket = open("vcan1");
        let f = CanFrame::new(std_id(0x2A5), &[0xCA, 0xFE]).expect("valid frame");
        let t0 = Instant::now();
        while dump.try_wait().expect("poll candump").is_none()
            && t0.elapsed() < Duration::from_secs(15)
        {
            tx.write_frame(&f).expect("write_frame");
            std::thread::sleep(Duration::from_millis(50));
        }
        let out = dump.wait_with_output().expect("candump output");
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "candump: {} {text}", out.status);
        // -L (log format): "(1765590000.123456) vcan1 2A5#CAFE"
        assert!(
            text.trim_end().ends_with("vcan1 2A5#CAFE"),
            "candump printed {text:?}"
        );
    });
}

#[test]
fn the_body_sees_the_callers_cwd_and_environment() {
    run_can_test("the_body_sees_the_callers_cwd_and_environment", || {
        // cargo runs a test binary in its package root and exports CARGO_MANIFEST_DIR; in the
        // VM both must be what the host process had.
        let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
        assert_eq!(
            std::env::current_dir().expect("cwd"),
            manifest_dir.canonicalize().expect("canonical")
        );
        match std::env::var_os("CARGO_MANIFEST_DIR") {
            Some(v) => assert_eq!(Path::new(&v), manifest_dir),
            None => loud(
                "note: CARGO_MANIFEST_DIR is not set (not run by cargo): env sub-check skipped",
            ),
        }
        if let Ok(backend) = std::env::var(GUEST_ENV) {
            assert!(
                matches!(backend.as_str(), "uml" | "qemu"),
                "{GUEST_ENV}={backend}"
            );
            assert_eq!(std::env::var("VCAN_VM_NUM_VCAN").as_deref(), Ok("2"));
        }
    });
}

/// Fails only inside the VM, on purpose; `a_failing_body_fails_the_vm_run_with_its_output`
/// runs it there. Anywhere else it passes, so `--include-ignored` stays green.
#[test]
#[ignore = "run inside the VM by a_failing_body_fails_the_vm_run_with_its_output"]
fn fails_on_purpose_inside_the_vm() {
    if std::env::var_os(GUEST_ENV).is_some() {
        println!("stdout marker 7c1f from the guest");
        panic!("deliberate failure 7c1f inside the VM");
    }
}

fn runner_or_skip(test: &str) -> Option<PathBuf> {
    match prepared_runner() {
        Ok(r) => Some(r),
        Err(reason) => {
            if std::env::var_os(GUEST_ENV).is_none() && actemu_vcan_required() {
                panic!("{test}: the vcan VM is required but unavailable: {reason}");
            }
            loud(&format!("SKIPPED (no vcan VM): {test}: {reason}"));
            None
        }
    }
}

/// CI demands vcan; where the host has it natively the VM is not prepared and not needed.
fn actemu_vcan_required() -> bool {
    std::env::var("ACTEMU_REQUIRE_VCAN").is_ok_and(|v| !v.is_empty() && v != "0")
        && !matches!(VcanEnv::current(), VcanEnv::Native)
}

#[test]
fn a_failing_body_fails_the_vm_run_with_its_output() {
    let Some(runner) = runner_or_skip("a_failing_body_fails_the_vm_run_with_its_output") else {
        return;
    };
    let run = run_test_in_vm(&runner, "fails_on_purpose_inside_the_vm").expect("the VM runs");
    assert!(!run.passed(), "a panicking test must not pass: {run:?}");
    assert_eq!(
        run.status.code(),
        Some(101),
        "libtest's failure status: {}",
        run.status_text()
    );
    assert_eq!(run.tests_run(), Some(1));
    assert!(
        run.stdout.contains("stdout marker 7c1f from the guest"),
        "stdout: {}",
        run.stdout
    );
    assert!(
        run.stderr.contains("deliberate failure 7c1f inside the VM"),
        "stderr: {}",
        run.stderr
    );
}

#[test]
fn a_name_that_matches_no_test_is_an_error_not_a_pass() {
    let Some(runner) = runner_or_skip("a_name_that_matches_no_test_is_an_error_not_a_pass") else {
        return;
    };
    match run_test_in_vm(&runner, "no_such_test_in_this_binary") {
        Err(VmRunError::NoSuchTest { test, .. }) => assert_eq!(test, "no_such_test_in_this_binary"),
        other => panic!("expected NoSuchTest, got {other:?}"),
    }
}

#[test]
fn a_passing_test_passes_in_the_vm_and_the_overhead_is_printed() {
    let Some(runner) =
        runner_or_skip("a_passing_test_passes_in_the_vm_and_the_overhead_is_printed")
    else {
        return;
    };
    let run = run_test_in_vm(&runner, "the_body_sees_the_callers_cwd_and_environment")
        .expect("the VM runs");
    assert!(
        run.passed(),
        "{}: {}{}",
        run.status_text(),
        run.stdout,
        run.stderr
    );
    println!(
        "one trivial CAN test in the VM: {:.2} s wall (boot, test, shutdown)",
        run.elapsed.as_secs_f64()
    );
}

#[test]
fn runner_selftest_passes() {
    let Some(runner) = runner_or_skip("runner_selftest_passes") else {
        return;
    };
    let script = runner
        .parent()
        .expect("runner dir")
        .join("tests/selftest.sh");
    let out = Command::new(&script)
        .stdin(Stdio::null())
        .output()
        .expect("run selftest.sh");
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success(),
        "{} failed: {}",
        script.display(),
        out.status
    );
    assert!(
        stdout.lines().any(|l| l.ends_with(" 0 failed")),
        "no summary line"
    );
}
