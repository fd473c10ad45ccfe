//! The ROS 2 port as an [`actemu_core::Port`]: `[ros2]` of a rig file
//! ([`Ros2Config`]), opened on its own tokio runtime (one worker thread,
//! `actemu-ros2`, SCHED_FIFO below the loop when the rig asks for a
//! real-time priority), never on the real-time thread.

use actemu_core::{
    CheckReport, Counter, Health, Port, PortConfig, PortContext, PortOpenError, PortReport,
    PortSpec, RigInfo, SectionError, default_ring_ticks, port_runtime,
};

use crate::config::{ClockSource, Ros2Config, Ros2ConfigError};
use crate::port::{PortHandle, PortStats, SpawnOptions, spawn};

/// Failure requests that may wait for the tick.
const FAILURE_QUEUE: usize = 64;

impl PortConfig for Ros2Config {
    const SECTION: &'static str = "ros2";

    fn resolve(self, _rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        match self.validate() {
            Ok(()) => Ok(Some(Box::new(self))),
            Err(Ros2ConfigError::Invalid { key, expected, got }) => Err(SectionError::new(
                key,
                format!("must be {expected} (got {got})"),
            )),
        }
    }
}

impl PortSpec for Ros2Config {
    fn section(&self) -> &'static str {
        Self::SECTION
    }

    fn check(&self, rig: &RigInfo) -> CheckReport {
        let mut r = CheckReport::default();
        match self.network() {
            Ok(n) => r.lines.push(format!(
                "ros2: node {}: {}",
                self.topic_prefix(),
                n.describe()
            )),
            Err(e) => r.errors.push(format!("ros2: {e}")),
        }
        r.lines
            .push(format!("ros2: {}", stamp_convention(self, rig.lockstep)));
        r.lines.push(format!(
            "ros2: with `run --lockstep`: {}",
            lockstep_convention(self)
        ));
        if self.clock == ClockSource::Follow {
            r.warnings.push(
                "ros2.clock = \"follow\": this rig runs only with `actemu run --lockstep` (it steps on an external /clock)".into(),
            );
        }
        r
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        let rig = ctx.rig().clone();
        let rt = port_runtime(Self::SECTION, &rig)?;
        let rx = ctx.output_ring(default_ring_ticks(rig.rate_hz), 1);
        let failures = ctx.failure_queue(FAILURE_QUEUE);
        let other_ports = Some(ctx.reports_probe());
        if self.clock == ClockSource::Follow && !rig.lockstep {
            return Err(
                "ros2 port: ros2.clock = \"follow\" steps the rig on an external /clock: run it with `actemu run --lockstep`"
                    .into(),
            );
        }
        // Lockstep: the driver runs no tick this port cannot publish.
        let permit = rig.lockstep.then(|| ctx.tick_permit(Self::SECTION));
        // Woken by each published tick; without an eventfd, the port polls.
        let tick_waiter = match ctx.tick_waiter(self.state_decimation) {
            Ok(w) => Some(w),
            Err(e) => {
                tracing::warn!("ros2 port: no tick notifier ({e}); polling the ring");
                None
            }
        };
        // The network-safety guard inside `spawn` refuses before any DDS
        // entity exists unless this is a private loopback-only namespace.
        let port = spawn(
            rt.handle(),
            self,
            &rig.actuators,
            rig.dt_s,
            ctx.input_writer(),
            rx,
            SpawnOptions {
                failures: Some(failures),
                lockstep: rig.lockstep,
                permit,
                other_ports,
                tick_waiter,
                rig_name: rig.name.clone(),
            },
        )
        .map_err(|e| format!("ros2 port: {e}"))?;
        let p = port.topic_prefix().to_string();
        let full = |remap: &Option<String>, ns: &str, base: &str| {
            let (ns, b) = self.topic_name(remap, if ns.is_empty() { "/" } else { ns }, base);
            if ns == "/" {
                format!("/{b}")
            } else {
                format!("{ns}/{b}")
            }
        };
        ctx.banner(format!("ros2: {}", port.network().describe()));
        ctx.banner(format!(
            "ros2: node {p}: subscribes {} ({}), {}, {}, {}; publishes {}, {} (every {} tick{}), {}{}",
            full(&self.topics.commands, &p, "commands"),
            match self.commands_type {
                crate::config::CommandsType::Float64MultiArray => "std_msgs/Float64MultiArray",
                crate::config::CommandsType::JointState => "sensor_msgs/JointState",
            },
            full(&self.topics.commands_named, &p, "commands_named"),
            full(&self.topics.load_torque, &p, "load_torque"),
            full(&self.topics.set_failure, &p, "set_failure"),
            full(&self.topics.joint_states, &p, "joint_states"),
            full(&self.topics.dynamic_joint_states, &p, "dynamic_joint_states"),
            self.state_decimation,
            if self.state_decimation == 1 { "" } else { "s" },
            full(&self.topics.diagnostics, "", "diagnostics"),
            match (rig.lockstep, self.clock) {
                (true, ClockSource::Publish) =>
                    format!(", {} (model time)", full(&self.topics.clock, "", "clock")),
                (true, ClockSource::Follow) =>
                    format!("; steps on {}", full(&self.topics.clock, "", "clock")),
                (false, _) => String::new(),
            },
        ));
        if rig.lockstep {
            ctx.banner(format!("ros2: lockstep: {}", lockstep_convention(self)));
        }
        // Kept first on its line: tools read the epoch from it.
        ctx.banner(format!(
            "ros2: header stamps are {} ns + model time (epoch of tick-indexed stamps); {}",
            port.stamp_epoch_ns(),
            stamp_convention(self, rig.lockstep)
        ));
        Ok(Box::new(Ros2Running {
            port: Some(port),
            last: None,
            prev: std::sync::Mutex::new(PortStats::default()),
            rt: Some(rt),
        }))
    }
}

/// How a lockstep run is timed and paced, in words.
fn lockstep_convention(cfg: &Ros2Config) -> String {
    let clock = match cfg.clock {
        ClockSource::Publish => {
            "actemu keeps the time and publishes /clock (ros2.clock = \"publish\")".to_string()
        }
        ClockSource::Follow => {
            "tick k runs once the external /clock reaches k·dt (ros2.clock = \"follow\")"
                .to_string()
        }
    };
    format!(
        "{clock}; tick 0 waits for {} state subscriber(s) (up to {} s); then no tick runs ahead of what the port has published, and states go out reliable with a window of {} unacknowledged samples per subscriber (back-pressure: a subscriber that matched sees every tick)",
        cfg.min_subscribers, cfg.subscriber_timeout_s, cfg.states_qos.depth
    )
}

/// What `header.stamp` means for this rig, in words.
fn stamp_convention(cfg: &Ros2Config, lockstep: bool) -> &'static str {
    use crate::config::StampMode;
    match (lockstep, cfg.stamps) {
        (true, _) => "states are stamped with model time k·dt, as on /clock",
        (false, StampMode::Deadline) => {
            "states are stamped with the wall-clock time of their tick's deadline (ros2.stamps = \"deadline\")"
        }
        (false, StampMode::Tick) => {
            "states are stamped with the wall clock at start + k·dt (ros2.stamps = \"tick\")"
        }
    }
}

/// The running ROS 2 port and its runtime.
struct Ros2Running {
    port: Option<PortHandle>,
    last: Option<PortStats>,
    /// The counters at the previous report: health judges what changed
    /// since, not the whole run.
    prev: std::sync::Mutex<PortStats>,
    rt: Option<tokio::runtime::Runtime>,
}

impl Port for Ros2Running {
    fn report(&self) -> PortReport {
        let s = self
            .last
            .or_else(|| self.port.as_ref().map(PortHandle::stats))
            .unwrap_or_default();
        let rejected = s.rejected_length + s.rejected_name + s.read_errors;
        let bad = |s: &PortStats| {
            s.rejected_length
                + s.rejected_name
                + s.read_errors
                + s.failure_rejected
                + s.ticks_dropped
                + s.publish_errors
        };
        // While running: since the previous report (the live status, so
        // one old reject does not keep it WARN; a report taken elsewhere at
        // the same moment judges the whole run rather than wait). After
        // shutdown: the whole run, the verdict of the summary.
        let since = match (self.last.is_some(), self.prev.try_lock()) {
            (false, Ok(mut p)) => bad(&s) - bad(&std::mem::replace(&mut *p, s)),
            _ => bad(&s),
        };
        let c = |name, value| Counter { name, value };
        PortReport {
            port: Ros2Config::SECTION,
            health: if since > 0 { Health::Warn } else { Health::Ok },
            status: format!(
                "ros2 cmds {} rejected {rejected}",
                s.commands + s.commands_named
            ),
            summary: format!(
                "ros2: {} command, {} named-command and {} load-torque messages accepted, {} rejected (wrong length {}, unknown or repeated name {}, unreadable {}); failure requests {} applied, {} refused; {} states published ({} ticks received, {} dropped by a full ring), {} publish errors, {} diagnostics, {} clocks",
                s.commands,
                s.commands_named,
                s.load_torques,
                rejected,
                s.rejected_length,
                s.rejected_name,
                s.read_errors,
                s.failure_requests,
                s.failure_rejected,
                s.states_published,
                s.ticks,
                s.ticks_dropped,
                s.publish_errors,
                s.diagnostics,
                s.clocks,
            ),
            counters: vec![
                c("commands", s.commands),
                c("commands_named", s.commands_named),
                c("load_torques", s.load_torques),
                c("rejected_length", s.rejected_length),
                c("rejected_name", s.rejected_name),
                c("read_errors", s.read_errors),
                c("failure_requests", s.failure_requests),
                c("failure_rejected", s.failure_rejected),
                c("ticks", s.ticks),
                c("ticks_dropped", s.ticks_dropped),
                c("states_published", s.states_published),
                c("publish_errors", s.publish_errors),
                c("diagnostics", s.diagnostics),
                c("clocks", s.clocks),
            ],
        }
    }

    fn shutdown(&mut self) {
        // The port waits up to 2 s for its tasks; this thread is outside
        // the runtime, as `PortHandle::shutdown` requires.
        if let Some(p) = self.port.take() {
            self.last = Some(p.shutdown());
        }
        if let Some(rt) = self.rt.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}
