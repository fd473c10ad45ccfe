//! Scheduler configuration and the real-time thread set-up (SCHED_FIFO,
//! CPU affinity, mlockall), each tried only when configured and reported
//! once, with the reason, when not permitted.

use core::fmt;

/// What to do when a tick ends after the next tick's deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrunPolicy {
    /// Advance the deadline by whole periods past now: the missed periods
    /// are not run (counted in `skipped_periods`), the next tick starts on the
    /// period grid. The tick index counts executed steps, so model time then
    /// lags wall time by the skipped periods.
    Skip,
    /// Keep every deadline: the late ticks run back to back until the loop is
    /// on time again (model time stays locked to wall time).
    CatchUp,
    /// Behave as `Skip`, and stop the run at the N-th overrun.
    HaltAfter(u64),
}

/// How the real-time loop is scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SchedConfig {
    /// Tick period, ns (> 0); must equal the rig's dt.
    pub period_ns: u64,
    /// SCHED_FIFO priority 1..=99 (None = leave the scheduling policy alone).
    pub priority: Option<i32>,
    /// Pin the real-time thread to this CPU.
    pub cpu: Option<usize>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` before the loop.
    pub mlockall: bool,
    /// Overrun policy.
    pub overrun: OverrunPolicy,
    /// Hold a PM QoS CPU latency request of this many µs
    /// (`/dev/cpu_dma_latency`) for the run, as `cyclictest` does by
    /// default (0 keeps idle CPUs out of every sleep state, e.g. a VM's
    /// halt, at the cost of polling; see the README's loop-timing table).
    /// `None` leaves the system's idle policy alone.
    pub cpu_latency_us: Option<u32>,
}

impl SchedConfig {
    /// A plain configuration: `period_ns`, no priority, no pinning, no
    /// mlockall, overruns skipped.
    pub fn new(period_ns: u64) -> SchedConfig {
        SchedConfig {
            period_ns,
            priority: None,
            cpu: None,
            mlockall: false,
            overrun: OverrunPolicy::Skip,
            cpu_latency_us: None,
        }
    }
}

/// Why a schedule is refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SchedError {
    /// `period_ns` is 0.
    #[error("sched.period_ns must be > 0 (got 0)")]
    Period,
    /// The period differs from the rig's dt.
    #[error("sched.period_ns is {period_ns}, but the rig's dt is {rig_dt_ns} ns")]
    PeriodMismatch {
        /// The schedule's period.
        period_ns: u64,
        /// The rig's dt, rounded to ns.
        rig_dt_ns: u64,
    },
    /// The priority is outside 1..=99.
    #[error("sched.priority must be in 1..=99 (got {0})")]
    Priority(i32),
    /// `HaltAfter(0)`.
    #[error("sched.overrun halt_after must be >= 1 (got 0)")]
    HaltAfter,
    /// The real-time thread could not be spawned.
    #[error("cannot spawn the real-time thread (errno {0})")]
    Spawn(i32),
}

impl SchedConfig {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), SchedError> {
        if self.period_ns == 0 {
            return Err(SchedError::Period);
        }
        if let Some(p) = self.priority
            && !(1..=99).contains(&p)
        {
            return Err(SchedError::Priority(p));
        }
        if self.overrun == OverrunPolicy::HaltAfter(0) {
            return Err(SchedError::HaltAfter);
        }
        Ok(())
    }
}

/// A configured real-time setting that could not be applied; the run goes
/// on without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupWarning {
    /// SCHED_FIFO at `priority` was refused.
    Priority {
        /// The priority asked for.
        priority: i32,
        /// The OS error.
        errno: i32,
    },
    /// Pinning to `cpu` was refused.
    Affinity {
        /// The CPU asked for.
        cpu: usize,
        /// The OS error.
        errno: i32,
    },
    /// mlockall was refused.
    Mlockall {
        /// The OS error.
        errno: i32,
    },
    /// The PM QoS CPU latency request could not be made.
    CpuLatency {
        /// The latency asked for, µs.
        us: u32,
        /// The OS error.
        errno: i32,
    },
}

impl fmt::Display for SetupWarning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let os = |e: i32| std::io::Error::from_raw_os_error(e);
        match *self {
            SetupWarning::Priority { priority, errno } => {
                write!(
                    f,
                    "SCHED_FIFO priority {priority} not applied ({}); running with the default policy",
                    os(errno)
                )
            }
            SetupWarning::Affinity { cpu, errno } => {
                write!(
                    f,
                    "pinning to cpu {cpu} not applied ({}); running unpinned",
                    os(errno)
                )
            }
            SetupWarning::Mlockall { errno } => {
                write!(
                    f,
                    "mlockall not applied ({}); memory may be paged",
                    os(errno)
                )
            }
            SetupWarning::CpuLatency { us, errno } => {
                write!(
                    f,
                    "cpu latency request of {us} µs not applied ({}); idle CPUs may sleep deeply",
                    os(errno)
                )
            }
        }
    }
}

fn errno() -> i32 {
    std::io::Error::last_os_error().raw_os_error().unwrap_or(0)
}

/// A PM QoS CPU latency request, held while this lives (the kernel drops
/// it when the file is closed).
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: std::fs::File,
}

/// Makes the configured PM QoS CPU latency request, if any; a refusal
/// (no `/dev/cpu_dma_latency`, no permission) is pushed to `warnings`.
pub fn request_cpu_latency(
    cfg: &SchedConfig,
    warnings: &mut Vec<SetupWarning>,
) -> Option<CpuLatencyRequest> {
    use std::io::Write;
    let us = cfg.cpu_latency_us?;
    // The kernel reads a binary s32 (what cyclictest writes).
    let value = i32::try_from(us).unwrap_or(i32::MAX);
    let r = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .and_then(|mut f| f.write_all(&value.to_ne_bytes()).map(|()| f));
    match r {
        Ok(file) => Some(CpuLatencyRequest { _file: file }),
        Err(e) => {
            warnings.push(SetupWarning::CpuLatency {
                us,
                errno: e.raw_os_error().unwrap_or(0),
            });
            None
        }
    }
}

/// Applies the configured settings to the calling thread; returns one
/// warning per setting that was refused.
///
/// The thread's timer slack is also set to 1 ns: without SCHED_FIFO the
/// kernel may otherwise defer its wake-up by the default 50 µs.
pub fn apply_thread_setup(cfg: &SchedConfig) -> Vec<SetupWarning> {
    let mut warnings = Vec::new();
    // SAFETY: plain prctl on the calling thread; cannot fail for a value > 0.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
    if cfg.mlockall {
        // SAFETY: plain syscall with constant flags.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            warnings.push(SetupWarning::Mlockall { errno: errno() });
        }
    }
    if let Some(cpu) = cfg.cpu {
        // SAFETY: the set is zeroed, then one valid bit set; pid 0 = this thread.
        let r = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            if cpu < libc::CPU_SETSIZE as usize {
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
            } else {
                *libc::__errno_location() = libc::EINVAL;
                -1
            }
        };
        if r != 0 {
            warnings.push(SetupWarning::Affinity {
                cpu,
                errno: errno(),
            });
        }
    }
    if let Some(priority) = cfg.priority
        && let Err(errno) = set_current_thread_fifo(priority)
    {
        warnings.push(SetupWarning::Priority { priority, errno });
    }
    warnings
}

/// Gives the calling thread SCHED_FIFO at `priority`; `Err(errno)` if the
/// kernel refused (no CAP_SYS_NICE, rtprio limit), and the thread keeps its
/// policy.
pub fn set_current_thread_fifo(priority: i32) -> Result<(), i32> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid param; pthread_self is the calling thread.
    let r = unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
    if r == 0 { Ok(()) } else { Err(r) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cpu_latency_request_is_made_only_when_configured_and_a_refusal_is_a_warning() {
        let mut warnings = Vec::new();
        let cfg = SchedConfig::new(1_000_000);
        assert!(request_cpu_latency(&cfg, &mut warnings).is_none());
        assert!(warnings.is_empty());
        let cfg = SchedConfig {
            cpu_latency_us: Some(0),
            ..cfg
        };
        // Root gets the request; anyone else gets one warning naming it.
        match request_cpu_latency(&cfg, &mut warnings) {
            Some(_held) => assert!(warnings.is_empty()),
            None => {
                assert!(matches!(
                    warnings[..],
                    [SetupWarning::CpuLatency { us: 0, .. }]
                ));
                assert!(
                    warnings[0]
                        .to_string()
                        .contains("cpu latency request of 0 µs")
                );
            }
        }
    }
}
