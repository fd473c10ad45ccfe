//! Where CAN tests can run: [`VcanEnv`] and its detection.

use std::{
    path::{Path, PathBuf},
    process::{Command, Stdio},
    sync::OnceLock,
};

use crate::native::{af_can_available, ensure_vcan};

/// The interfaces every CAN test may use: they exist and are up wherever a body runs.
pub const VCAN_IFACES: [&str; 2] = ["vcan0", "vcan1"];

/// Set to `1` (CI does), a CAN test that finds no vcan fails instead of being skipped.
pub const REQUIRE_ENV: &str = "ACTEMU_REQUIRE_VCAN";

/// `auto` (the default), `native` (host vcan or nothing), `vm` (the micro-VM even where the
/// host has vcan) or `off` (skip every CAN test).
pub const MODE_ENV: &str = "ACTEMU_VCAN";

/// Path of the VM runner, instead of [`default_runner`].
pub const RUNNER_ENV: &str = "ACTEMU_VCAN_RUNNER";

/// Set inside the micro-VM by `run-in-vcan-vm.sh` (to the backend, `uml` or `qemu`).
pub const GUEST_ENV: &str = "VCAN_VM_GUEST";

/// Where CAN tests can run, as found by [`VcanEnv::detect`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum VcanEnv {
    /// This host's kernel has SocketCAN and `vcan0`/`vcan1` exist and are up (detection
    /// creates them when it can).
    Native,
    /// We are inside the vcan micro-VM ([`GUEST_ENV`] is set and CAN works): run here.
    InVm,
    /// The host has no usable vcan, but the micro-VM runner is there and its cache is
    /// prepared: CAN tests re-run themselves inside it.
    Vm {
        /// The runner script (`tools/vcan-vm/run-in-vcan-vm.sh`).
        runner: PathBuf,
    },
    /// Neither: CAN tests are skipped (or fail under [`REQUIRE_ENV`]).
    Unavailable {
        /// Why, for the skip line: what failed natively and what failed for the VM.
        reason: String,
    },
}

impl VcanEnv {
    /// Finds out where CAN tests can run, in this order:
    ///
    /// 1. [`GUEST_ENV`] set: we are in the VM. [`VcanEnv::InVm`] if `socket(AF_CAN)` works and
    ///    [`VCAN_IFACES`] are up, else [`VcanEnv::Unavailable`] (never the VM again).
    /// 2. `socket(AF_CAN)` works and [`VCAN_IFACES`] exist and are up, or can be made so with
    ///    `ip link add … type vcan` (needs root): [`VcanEnv::Native`]. Note that this step may
    ///    create `vcan0`/`vcan1` on the host: that is what a CAN test needs.
    /// 3. The runner ([`RUNNER_ENV`] or [`default_runner`]) exists and `runner --status`
    ///    says its cache is prepared: [`VcanEnv::Vm`].
    /// 4. Otherwise [`VcanEnv::Unavailable`] with both reasons.
    ///
    /// [`MODE_ENV`] can skip step 2 (`vm`), step 3 (`native`) or everything (`off`). Costs a
    /// socket probe and at most one `ip` and one shell start; use [`VcanEnv::current`] to pay
    /// that once per process.
    pub fn detect() -> VcanEnv {
        detect_with(
            std::env::var(MODE_ENV).ok().as_deref(),
            std::env::var(GUEST_ENV).ok().as_deref(),
            host_probe,
            vm_probe,
        )
    }

    /// [`VcanEnv::detect`], run once per process; later calls return the same answer.
    pub fn current() -> &'static VcanEnv {
        static CURRENT: OnceLock<VcanEnv> = OnceLock::new();
        CURRENT.get_or_init(VcanEnv::detect)
    }

    /// Whether a CAN test body can run in this process ([`VcanEnv::Native`] or
    /// [`VcanEnv::InVm`]).
    pub fn runs_here(&self) -> bool {
        matches!(self, VcanEnv::Native | VcanEnv::InVm)
    }
}

/// This repository's runner, `tools/vcan-vm/run-in-vcan-vm.sh`, located from where this crate
/// was built (so a moved checkout needs a rebuild or [`RUNNER_ENV`]).
pub fn default_runner() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/vcan-vm/run-in-vcan-vm.sh")
}

/// The VM runner, if it is there and its cache is prepared (what [`VcanEnv::Vm`] needs),
/// whatever the host has: for tests of the VM machinery itself. Always `Err` inside the
/// guest. The error says what is missing and how to prepare it.
pub fn prepared_runner() -> Result<PathBuf, String> {
    if std::env::var_os(GUEST_ENV).is_some_and(|g| !g.is_empty()) {
        return Err(format!("inside the vcan VM ({GUEST_ENV} is set)"));
    }
    vm_probe()
}

/// The decision, apart from the probes (which touch the system), so that it can be tested.
fn detect_with(
    mode: Option<&str>,
    guest: Option<&str>,
    host: impl FnOnce() -> Result<(), String>,
    vm: impl FnOnce() -> Result<PathBuf, String>,
) -> VcanEnv {
    let mode = mode.unwrap_or("auto");
    if !matches!(mode, "auto" | "native" | "vm" | "off") {
        return VcanEnv::Unavailable {
            reason: format!("{MODE_ENV}={mode:?} is not one of auto, native, vm, off"),
        };
    }
    if mode == "off" {
        return VcanEnv::Unavailable {
            reason: format!("{MODE_ENV}=off"),
        };
    }
    // Inside the guest the VM is never an option: that would nest VMs forever.
    if let Some(backend) = guest.filter(|g| !g.is_empty()) {
        return match host() {
            Ok(()) => VcanEnv::InVm,
            Err(e) => VcanEnv::Unavailable {
                reason: format!("inside the vcan VM ({GUEST_ENV}={backend}) but {e}"),
            },
        };
    }
    let native_reason = if mode == "vm" {
        format!("host: not tried ({MODE_ENV}=vm)")
    } else {
        match host() {
            Ok(()) => return VcanEnv::Native,
            Err(e) => format!("host: {e}"),
        }
    };
    if mode == "native" {
        return VcanEnv::Unavailable {
            reason: format!("{native_reason}; vm: not tried ({MODE_ENV}=native)"),
        };
    }
    match vm() {
        Ok(runner) => VcanEnv::Vm { runner },
        Err(e) => VcanEnv::Unavailable {
            reason: format!("{native_reason}; vm: {e}"),
        },
    }
}

fn host_probe() -> Result<(), String> {
    af_can_available().map_err(|e| format!("socket(AF_CAN) failed: {e}"))?;
    ensure_vcan(&VCAN_IFACES).map_err(|e| format!("cannot set up vcan0/vcan1: {e}"))
}

fn vm_probe() -> Result<PathBuf, String> {
    let runner = match std::env::var_os(RUNNER_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => default_runner(),
    };
    let runner = runner
        .canonicalize()
        .map_err(|e| format!("no runner at {}: {e}", runner.display()))?;
    let out = Command::new(&runner)
        .arg("--status")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run {} --status: {e}", runner.display()))?;
    if out.status.success() {
        return Ok(runner);
    }
    let said = String::from_utf8_lossy(&out.stdout);
    let said = said.trim();
    let prepare = runner.with_file_name("ci-prepare.sh");
    Err(format!(
        "the VM is not prepared (`{} --status`: {}); run {} (or the runner with --prepare)",
        runner.display(),
        if said.is_empty() { "no answer" } else { said },
        prepare.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn host_ok() -> Result<(), String> {
        Ok(())
    }
    fn host_no() -> Result<(), String> {
        Err("socket(AF_CAN) failed: errno 97".into())
    }
    fn vm_ok() -> Result<PathBuf, String> {
        Ok(PathBuf::from("/r/run-in-vcan-vm.sh"))
    }
    fn vm_no() -> Result<PathBuf, String> {
        Err("the VM is not prepared".into())
    }
    fn never_host() -> Result<(), String> {
        panic!("host probe must not run")
    }
    fn never_vm() -> Result<PathBuf, String> {
        panic!("vm probe must not run")
    }

    #[test]
    fn native_vcan_wins_and_the_vm_is_not_probed() {
        assert_eq!(detect_with(None, None, host_ok, never_vm), VcanEnv::Native);
    }

    #[test]
    fn without_host_can_a_prepared_vm_is_used() {
        let env = detect_with(None, None, host_no, vm_ok);
        assert_eq!(
            env,
            VcanEnv::Vm {
                runner: PathBuf::from("/r/run-in-vcan-vm.sh")
            }
        );
        assert!(!env.runs_here());
    }

    #[test]
    fn without_either_the_reason_names_both() {
        let VcanEnv::Unavailable { reason } = detect_with(Some("auto"), None, host_no, vm_no)
        else {
            panic!("expected Unavailable");
        };
        assert_eq!(
            reason,
            "host: socket(AF_CAN) failed: errno 97; vm: the VM is not prepared"
        );
    }

    #[test]
    fn inside_the_guest_the_vm_is_never_tried_again() {
        assert_eq!(
            detect_with(Some("vm"), Some("uml"), host_ok, never_vm),
            VcanEnv::InVm
        );
        let env = detect_with(None, Some("uml"), host_no, never_vm);
        assert_eq!(
            env,
            VcanEnv::Unavailable {
                reason:
                    "inside the vcan VM (VCAN_VM_GUEST=uml) but socket(AF_CAN) failed: errno 97"
                        .into()
            }
        );
    }

    #[test]
    fn an_empty_guest_marker_means_the_host() {
        assert_eq!(
            detect_with(None, Some(""), host_ok, never_vm),
            VcanEnv::Native
        );
    }

    #[test]
    fn mode_vm_skips_host_vcan_and_mode_native_skips_the_vm() {
        assert_eq!(
            detect_with(Some("vm"), None, never_host, vm_ok),
            vm_ok().map(|runner| VcanEnv::Vm { runner }).unwrap()
        );
        let env = detect_with(Some("native"), None, host_no, never_vm);
        assert!(
            matches!(env, VcanEnv::Unavailable { ref reason } if reason.ends_with("vm: not tried (ACTEMU_VCAN=native)")),
            "{env:?}"
        );
    }

    #[test]
    fn mode_off_and_a_bad_mode_probe_nothing() {
        assert_eq!(
            detect_with(Some("off"), Some("uml"), never_host, never_vm),
            VcanEnv::Unavailable {
                reason: "ACTEMU_VCAN=off".into()
            }
        );
        let env = detect_with(Some("yes"), None, never_host, never_vm);
        assert_eq!(
            env,
            VcanEnv::Unavailable {
                reason: "ACTEMU_VCAN=\"yes\" is not one of auto, native, vm, off".into()
            }
        );
    }

    #[test]
    fn the_default_runner_is_this_repositorys_script() {
        assert!(default_runner().ends_with("tools/vcan-vm/run-in-vcan-vm.sh"));
        assert!(default_runner().is_file(), "{}", default_runner().display());
    }
}
