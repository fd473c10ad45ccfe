//! Running a test here or inside the micro-VM: [`run_can_test`] and [`run_test_in_vm`].

use std::{
    io::{self, BufRead, BufReader, Read, Write},
    path::{Path, PathBuf},
    process::{Command, ExitStatus, Stdio},
    thread,
    time::{Duration, Instant},
};

use crate::{
    env::{REQUIRE_ENV, VCAN_IFACES, VcanEnv},
    native::ensure_vcan,
};

/// `VCAN_VM_TIMEOUT` given to the runner when the caller has not set one: a hung guest is
/// killed (exit 124) instead of hanging `cargo test` forever.
const DEFAULT_VM_TIMEOUT_S: u32 = 900;

/// What one [`run_test_in_vm`] call saw.
#[derive(Debug, Clone)]
pub struct VmRun {
    /// The runner's exit status: the test binary's inside the guest, 124 if
    /// `VCAN_VM_TIMEOUT` ran out, 125 if the VM failed before the binary reported one.
    pub status: ExitStatus,
    /// Everything the guest wrote to stdout (libtest's report included), lossily UTF-8.
    pub stdout: String,
    /// Everything the guest (and the runner) wrote to stderr, lossily UTF-8.
    pub stderr: String,
    /// Wall time of the whole run, VM boot and shutdown included.
    pub elapsed: Duration,
}

impl VmRun {
    /// How many tests libtest ran in the guest (its `running N tests` line), if it got that far.
    pub fn tests_run(&self) -> Option<usize> {
        self.stdout.lines().find_map(|line| {
            let rest = line.strip_prefix("running ")?;
            let n = rest
                .strip_suffix(" tests")
                .or_else(|| rest.strip_suffix(" test"))?;
            n.parse().ok()
        })
    }

    /// Whether the guest ran exactly one test and it passed (exit 0 and libtest's
    /// `test result: ok. 1 passed`).
    pub fn passed(&self) -> bool {
        self.status.success()
            && self.tests_run() == Some(1)
            && self
                .stdout
                .lines()
                .any(|l| l.starts_with("test result: ok. 1 passed"))
    }

    /// The exit status in words, with the runner's own codes explained.
    pub fn status_text(&self) -> String {
        match self.status.code() {
            Some(0) => "exit status 0".into(),
            Some(124) => "exit status 124: VCAN_VM_TIMEOUT ran out".into(),
            Some(125) => "exit status 125: the VM failed before the test reported a status".into(),
            Some(101) => "exit status 101: the test failed".into(),
            Some(c) => format!("exit status {c}"),
            None => format!("{}", self.status),
        }
    }
}

/// Why [`run_test_in_vm`] could not run the test in the VM.
#[derive(Debug, thiserror::Error)]
pub enum VmRunError {
    /// `std::env::current_exe()` failed.
    #[error("cannot find the current test binary: {0}")]
    CurrentExe(#[source] io::Error),
    /// The runner could not be started or waited for.
    #[error("cannot run the vcan VM runner {}: {source}", runner.display())]
    Spawn {
        /// The runner.
        runner: PathBuf,
        /// The OS error.
        source: io::Error,
    },
    /// The guest's libtest ran no test: the name given is not this binary's full libtest name
    /// for the test (e.g. `module::test_fn`).
    #[error(
        "no test named {test:?} in {}: run_can_test needs the full libtest name, as `cargo test -- --list` prints it",
        exe.display()
    )]
    NoSuchTest {
        /// The name given.
        test: String,
        /// The test binary.
        exe: PathBuf,
    },
}

/// Runs one test of the current test binary inside the vcan micro-VM and returns what it did,
/// without judging it: `runner -- <current_exe> <test> --exact --nocapture --test-threads=1
/// --include-ignored`, with this process's environment and cwd (the runner carries both into
/// the guest) and `VCAN_VM_TIMEOUT=900` unless that is set.
///
/// The guest's stdout and stderr are relayed line by line as they arrive, through `print!`
/// and `eprint!` (so libtest shows them for a failing test or under `--nocapture`), and kept
/// in the returned [`VmRun`]. `--include-ignored` lets an `#[ignore]`d test be run this way
/// on purpose. Blocks until the VM has exited. Call it from a test binary only (a doctest or
/// a normal program has no libtest to select the test).
pub fn run_test_in_vm(runner: &Path, test: &str) -> Result<VmRun, VmRunError> {
    let exe = std::env::current_exe().map_err(VmRunError::CurrentExe)?;
    let spawn_err = |source| VmRunError::Spawn {
        runner: runner.to_owned(),
        source,
    };
    let mut cmd = Command::new(runner);
    cmd.arg("--")
        .arg(&exe)
        .args([
            test,
            "--exact",
            "--nocapture",
            "--test-threads=1",
            "--include-ignored",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if std::env::var_os("VCAN_VM_TIMEOUT").is_none() {
        cmd.env("VCAN_VM_TIMEOUT", DEFAULT_VM_TIMEOUT_S.to_string());
    }
    let t0 = Instant::now();
    let mut child = cmd.spawn().map_err(spawn_err)?;
    let out = child.stdout.take().expect("stdout is piped");
    let err = child.stderr.take().expect("stderr is piped");
    // Scoped threads inherit libtest's output capture, so print! there lands in this test's
    // captured output, as the body's own prints would natively.
    let (stdout, stderr) = thread::scope(|s| {
        let o = s.spawn(|| relay(out, |l| print!("{l}")));
        let e = s.spawn(|| relay(err, |l| eprint!("{l}")));
        (o.join().unwrap_or_default(), e.join().unwrap_or_default())
    });
    let status = child.wait().map_err(spawn_err)?;
    let run = VmRun {
        status,
        stdout,
        stderr,
        elapsed: t0.elapsed(),
    };
    if run.tests_run() == Some(0) {
        return Err(VmRunError::NoSuchTest {
            test: test.to_owned(),
            exe,
        });
    }
    Ok(run)
}

/// Copies a pipe line by line to `emit` and returns all of it.
fn relay(pipe: impl Read, emit: impl Fn(&str)) -> String {
    let mut reader = BufReader::new(pipe);
    let mut all = String::new();
    let mut buf = Vec::new();
    loop {
        buf.clear();
        match reader.read_until(b'\n', &mut buf) {
            Ok(0) | Err(_) => break,
            Ok(_) => {
                let line = String::from_utf8_lossy(&buf);
                emit(&line);
                all.push_str(&line);
            }
        }
    }
    all
}

/// Runs a CAN test body where `vcan0` and `vcan1` exist, and is what a `#[test]` calls.
///
/// `name` is the test's full libtest name (`module::test_fn` inside a module; `cargo test --
/// --list` prints it). Depending on [`VcanEnv::current`]:
///
/// - [`VcanEnv::Native`] / [`VcanEnv::InVm`]: makes sure [`VCAN_IFACES`] are up, runs `body`.
/// - [`VcanEnv::Vm`]: does not run `body` here; [`run_test_in_vm`] runs this same test in
///   the micro-VM (where this call then runs `body`), relays its output, and panics unless
///   it ran and passed there.
/// - [`VcanEnv::Unavailable`]: writes `SKIPPED (no vcan): <name>: <reason>` straight to
///   stderr (past libtest's capture, so it is seen) and returns, so the test counts as
///   passed; with [`REQUIRE_ENV`]`=1` it panics instead.
///
/// # Panics
///
/// When the test fails (the body panics, natively or in the VM), when vcan is required but
/// unavailable, when `name` is not this test's name (checked against libtest's thread name
/// where there is one), or when the VM cannot be run.
pub fn run_can_test<F: FnOnce()>(name: &str, body: F) {
    check_name(name);
    match VcanEnv::current() {
        VcanEnv::Native | VcanEnv::InVm => {
            if let Err(e) = ensure_vcan(&VCAN_IFACES) {
                panic!("{name}: cannot set up {VCAN_IFACES:?}: {e}");
            }
            body();
        }
        VcanEnv::Vm { runner } => {
            let run = run_test_in_vm(runner, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            println!(
                "vcan VM run of {name}: {:.2} s, {}",
                run.elapsed.as_secs_f64(),
                run.status_text()
            );
            assert!(
                run.passed(),
                "{name}: failed inside the vcan VM ({}); its output is above",
                run.status_text()
            );
        }
        VcanEnv::Unavailable { reason } => skip(name, reason),
    }
}

fn required() -> bool {
    std::env::var(REQUIRE_ENV).is_ok_and(|v| !v.is_empty() && v != "0")
}

fn skip(name: &str, reason: &str) {
    if required() {
        panic!("{name}: vcan is required ({REQUIRE_ENV} is set) but unavailable: {reason}");
    }
    // io::stderr(), not eprintln!: libtest captures the macros, and a skip must be seen.
    let _ = writeln!(
        io::stderr().lock(),
        "SKIPPED (no vcan): {name}: {reason} (set {REQUIRE_ENV}=1 to fail instead)"
    );
}

/// libtest runs each test on a thread named after it: a mismatch would only show later, in
/// the VM, as a test not found. (Other callers, e.g. on `main`, are not checked.)
fn check_name(name: &str) {
    if let Some(thread_name) = thread::current().name()
        && thread_name != "main"
        && thread_name != name
    {
        panic!("run_can_test({name:?}) is called from the test {thread_name:?}: pass that name");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::process::ExitStatusExt;

    fn run(code: i32, stdout: &str) -> VmRun {
        VmRun {
            status: ExitStatus::from_raw(code << 8),
            stdout: stdout.into(),
            stderr: String::new(),
            elapsed: Duration::ZERO,
        }
    }

    const PASSED: &str = "\nrunning 1 test\ntest a::b ... ok\n\ntest result: ok. 1 passed; 0 failed; 0 ignored; 0 measured; 9 filtered out; finished in 0.00s\n\n";

    #[test]
    fn one_passed_test_with_exit_0_is_a_pass() {
        assert_eq!(run(0, PASSED).tests_run(), Some(1));
        assert!(run(0, PASSED).passed());
    }

    #[test]
    fn a_non_zero_exit_is_a_failure_even_with_a_passing_report() {
        assert!(!run(125, PASSED).passed());
        assert_eq!(
            run(125, "").status_text(),
            "exit status 125: the VM failed before the test reported a status"
        );
    }

    #[test]
    fn zero_or_two_tests_run_is_not_a_pass() {
        let none = "running 0 tests\n\ntest result: ok. 0 passed; 0 failed; 0 ignored; 0 measured; 10 filtered out\n";
        assert_eq!(run(0, none).tests_run(), Some(0));
        assert!(!run(0, none).passed());
        let two = "running 2 tests\ntest result: ok. 2 passed; 0 failed\n";
        assert_eq!(run(0, two).tests_run(), Some(2));
        assert!(!run(0, two).passed());
        assert_eq!(run(0, "garbage").tests_run(), None);
    }

    #[test]
    fn relay_keeps_every_byte_and_emits_per_line() {
        let lines = std::cell::RefCell::new(Vec::new());
        let all = relay(&b"one\ntwo\nno newline"[..], |l| {
            lines.borrow_mut().push(l.to_owned())
        });
        assert_eq!(all, "one\ntwo\nno newline");
        assert_eq!(lines.into_inner(), ["one\n", "two\n", "no newline"]);
    }

    #[test]
    fn a_wrong_name_is_caught_before_anything_runs() {
        if thread::current().name().is_none_or(|n| n == "main") {
            eprintln!("(libtest runs this test on the main thread: no name to check against)");
            return;
        }
        let err = std::panic::catch_unwind(|| run_can_test("not_this_test", || unreachable!()))
            .expect_err("a wrong name must panic");
        let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
        assert!(msg.contains("pass that name"), "{msg}");
    }
}
