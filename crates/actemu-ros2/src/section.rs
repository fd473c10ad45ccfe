//! The ROS 2 port as an [`actemu_core::Port`]: `[ros2]` of a rig file
//! ([`Ros2Config`]), opened on its own tokio runtime (one worker thread,
//! `actemu-ros2`, SCHED_FIFO below the loop when the rig asks for a
//! real-time priority), never on the real-time thread.

use actemu_core::{
    CheckReport, Counter, Health, Port, PortConfig, PortContext, PortOpenError, PortReport,
    PortSpec, RigInfo, SectionError, default_ring_ticks, port_runtime,
};

use crate::config::{Ros2Config, Ros2ConfigError};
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

    fn check(&self, _rig: &RigInfo) -> CheckReport {
        CheckReport {
            lines: vec![format!(
                "ros2: node {} on DDS domain {} (starts only in a private loopback-only network namespace)",
                self.topic_prefix(),
                self.domain_id
            )],
            ..Default::default()
        }
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        let rig = ctx.rig().clone();
        let rt = port_runtime(Self::SECTION, &rig)?;
        let rx = ctx.output_ring(default_ring_ticks(rig.rate_hz), 1);
        let failures = ctx.failure_queue(FAILURE_QUEUE);
        let other_ports = Some(ctx.reports_probe());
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
                publish_clock: rig.lockstep,
                other_ports,
            },
        )
        .map_err(|e| format!("ros2 port: {e}"))?;
        let p = port.topic_prefix().to_string();
        ctx.banner(format!(
            "ros2: node {p} on DDS domain {}: subscribes {p}/commands, {p}/commands_named, {p}/load_torque, {p}/set_failure; publishes {p}/joint_states, {p}/dynamic_joint_states (every {} tick{}), /diagnostics{}",
            self.domain_id,
            self.state_decimation,
            if self.state_decimation == 1 { "" } else { "s" },
            if rig.lockstep { ", /clock (model time)" } else { "" },
        ));
        ctx.banner(format!(
            "ros2: header stamps are {} ns + model time ({})",
            port.stamp_epoch_ns(),
            if rig.lockstep {
                "model time, as on /clock"
            } else {
                "the wall clock at start"
            }
        ));
        Ok(Box::new(Ros2Running {
            port: Some(port),
            last: None,
            rt: Some(rt),
        }))
    }
}

/// The running ROS 2 port and its runtime.
struct Ros2Running {
    port: Option<PortHandle>,
    last: Option<PortStats>,
    rt: Option<tokio::runtime::Runtime>,
}

impl Port for Ros2Running {
    fn report(&self) -> PortReport {
        let s = self
            .last
            .or_else(|| self.port.as_ref().map(PortHandle::stats))
            .unwrap_or_default();
        let rejected = s.rejected_length + s.rejected_name + s.read_errors;
        let c = |name, value| Counter { name, value };
        PortReport {
            port: Ros2Config::SECTION,
            health: if rejected + s.failure_rejected + s.ticks_dropped + s.publish_errors > 0 {
                Health::Warn
            } else {
                Health::Ok
            },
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
