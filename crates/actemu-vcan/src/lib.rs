//! `[internal]` Test support for actemu's CAN tests: write a test once against `vcan0`/`vcan1`
//! and it runs on real Linux SocketCAN wherever that can be had, natively when the host kernel
//! has vcan, otherwise inside the project's vcan micro-VM (`tools/vcan-vm/`), and otherwise it
//! is skipped with a loud line on stderr (or fails, when CI demands vcan). This crate opens no
//! CAN socket for the caller and knows nothing of actemu's protocol; it only finds or makes a
//! place where `vcan0` and `vcan1` exist and runs the test body there.
//!
//! # Overview
//!
//! - [`VcanEnv`] says where CAN tests can run: [`VcanEnv::Native`], [`VcanEnv::InVm`],
//!   [`VcanEnv::Vm`] or [`VcanEnv::Unavailable`]; [`VcanEnv::detect`] finds out,
//!   [`VcanEnv::current`] remembers the answer for the process.
//! - [`run_can_test`] is what a `#[test]` calls: it runs the body here, or re-runs this very
//!   test inside the VM, or skips.
//! - [`run_test_in_vm`] is the lower layer: run one test of the current test binary in the
//!   VM and return its [`VmRun`] (status and output) without judging it.
//! - [`prepared_runner`] finds the VM runner when its cache is ready, for tests of the VM
//!   machinery itself.
//! - [`ensure_vcan`] creates and brings up vcan interfaces on a host (or guest) that has vcan.
//!
//! # How a test runs in the VM
//!
//! In [`VcanEnv::Vm`], [`run_can_test`] starts
//! `tools/vcan-vm/run-in-vcan-vm.sh -- <current test exe> <name> --exact --nocapture
//! --test-threads=1 --include-ignored`. The guest's `/` is the host's `/`, so the same binary
//! runs there with the caller's cwd and environment; the runner adds `VCAN_VM_GUEST` (see
//! [`GUEST_ENV`]), so inside, [`VcanEnv::detect`] answers [`VcanEnv::InVm`] and the same
//! `run_can_test` call runs the body. The guest's output is relayed through `print!`/`eprint!`
//! (so libtest captures it like any test output) and the outer test fails unless the guest
//! ran exactly that one test and it passed. Every such test boots its own VM (about 1.2 s on
//! this project's machines); parallel test threads boot parallel VMs, which do not interfere.
//! To pay the boot once per test binary instead, use the runner as cargo's target runner
//! (`CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=tools/vcan-vm/run-in-vcan-vm.sh`): then the
//! whole binary runs in one VM and every test sees [`VcanEnv::InVm`].
//!
//! # Environment
//!
//! | variable | meaning |
//! |---|---|
//! | [`REQUIRE_ENV`] `ACTEMU_REQUIRE_VCAN=1` | a test that would be skipped fails instead (CI sets it) |
//! | [`MODE_ENV`] `ACTEMU_VCAN=auto\|native\|vm\|off` | force one way (`off`: skip every CAN test) |
//! | [`RUNNER_ENV`] `ACTEMU_VCAN_RUNNER=PATH` | the VM runner, instead of this repository's `tools/vcan-vm/run-in-vcan-vm.sh` |
//! | [`GUEST_ENV`] `VCAN_VM_GUEST` | set by the runner inside the guest; never set it yourself |
//! | `VCAN_VM_*` | passed through to the runner (cache dir, backend, timeout; see its `--help`) |
//!
//! # Example
//!
//! ```no_run
//! // In crates/<your crate>/tests/<file>.rs. The name is the test's full libtest name
//! // (`module::test_fn` when the test sits in a module).
//! #[test]
//! fn frame_on_vcan0_reaches_a_second_socket() {
//!     actemu_vcan::run_can_test("frame_on_vcan0_reaches_a_second_socket", || {
//!         // open sockets on "vcan0" / "vcan1" here; panic (assert!) on failure
//!     });
//! }
//! ```
#![deny(missing_docs)]

mod env;
mod native;
mod vm;

pub use crate::{
    env::{
        GUEST_ENV, MODE_ENV, REQUIRE_ENV, RUNNER_ENV, VCAN_IFACES, VcanEnv, default_runner,
        prepared_runner,
    },
    native::{VcanSetupError, af_can_available, ensure_vcan},
    vm::{VmRun, VmRunError, run_can_test, run_test_in_vm},
};
