//! The DroneCAN node as an [`actemu_core::Port`]: `[dronecan]` of a rig
//! file ([`DroneCanConfig`]), its bus budget for `actemu check`, and the
//! node on its own tokio runtime.

use super::budget::dronecan_bus_load;
use super::config::DroneCanConfig;
use super::dsdl::unique_id_of;
use super::node::CommandReject;
use super::port::{DroneCanHandle, DroneCanStats, NodeSetup, spawn};
use super::transport::Malformed;
use crate::budget::{BusVerdict, WARN_LOAD};
use crate::section::intern;
use actemu_core::{
    CheckReport, Counter, Health, Port, PortConfig, PortContext, PortOpenError, PortReport,
    PortSpec, RigInfo, SectionError, default_ring_ticks, port_runtime,
};

impl PortConfig for DroneCanConfig {
    const SECTION: &'static str = "dronecan";

    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        let actuators = self
            .map_channels(&rig.actuators, rig.rate_hz)
            .map_err(|e| SectionError::new(e.key, e.message))?;
        Ok(Some(Box::new(NodeSetup {
            name: self.node_name(&rig.name),
            unique_id: unique_id_of(&rig.name),
            status_every_n_ticks: self.status_every_n_ticks(rig.rate_hz),
            actuators,
            cfg: self,
        })))
    }
}

impl NodeSetup {
    fn status_hz(&self, rate_hz: f64) -> f64 {
        rate_hz / self.status_every_n_ticks.max(1) as f64
    }
}

impl PortSpec for NodeSetup {
    fn section(&self) -> &'static str {
        DroneCanConfig::SECTION
    }

    /// The node and its worst-case bus load: an error above 100 % (a
    /// Status rate the bus cannot carry), a warning above [`WARN_LOAD`].
    fn check(&self, rig: &RigInfo) -> CheckReport {
        let c = &self.cfg;
        let status_hz = self.status_hz(rig.rate_hz);
        let load = dronecan_bus_load(
            self.actuators.len(),
            c.command_rate_hz,
            status_hz,
            c.bitrate_bps,
        );
        let mut r = CheckReport::default();
        r.lines.push(format!(
            "dronecan: node {} \"{}\" on {} at {} kbit/s, {} actuator{} (ids {}), Status at {status_hz} Hz (every {} tick{}), ArrayCommand assumed at {} Hz",
            c.node_id,
            self.name,
            c.interface,
            c.bitrate_bps / 1000,
            self.actuators.len(),
            if self.actuators.len() == 1 { "" } else { "s" },
            self.actuators.iter().map(|a| format!("{}={}", rig.actuators[a.ch], a.actuator_id)).collect::<Vec<_>>().join(", "),
            self.status_every_n_ticks,
            if self.status_every_n_ticks == 1 { "" } else { "s" },
            c.command_rate_hz,
        ));
        r.lines
            .push("dronecan bus load (29-bit ids, worst-case bit stuffing):".into());
        r.lines.extend(load.table_lines());
        match load.verdict() {
            BusVerdict::Ok => {}
            BusVerdict::Warn => r.warnings.push(format!(
                "[dronecan]: bus load {:.1} % is above {:.0} %: little margin for other traffic (lower dronecan.status_rate_hz)",
                100.0 * load.load,
                100.0 * WARN_LOAD
            )),
            BusVerdict::Refuse => r.errors.push(format!(
                "[dronecan]: bus load {:.1} % exceeds 100 %: the bus cannot carry actuator.Status for {} actuators at {status_hz} Hz (lower dronecan.status_rate_hz; UDRAL advises at most 50 Hz)",
                100.0 * load.load,
                self.actuators.len()
            )),
        }
        r
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        let rig = ctx.rig().clone();
        let rt = port_runtime(DroneCanConfig::SECTION, &rig)?;
        let rx = ctx.output_ring(default_ring_ticks(rig.rate_hz), self.status_every_n_ticks);
        let port = spawn(
            rt.handle(),
            self,
            rig.n_channels(),
            rig.dt_s,
            ctx.input_writer(),
            rx,
        )
        .map_err(|e| format!("dronecan port: {e}"))?;
        ctx.banner(format!(
            "dronecan: node {} on {}: ArrayCommand in, actuator.Status at {} Hz and NodeStatus at 1 Hz out",
            self.cfg.node_id,
            self.cfg.interface,
            self.status_hz(rig.rate_hz)
        ));
        Ok(Box::new(Running {
            names: self
                .actuators
                .iter()
                .map(|a| actuator_counter_names(&rig.actuators[a.ch]))
                .collect(),
            port: Some(port),
            last: None,
            rt: Some(rt),
        }))
    }
}

const PER_ACTUATOR: usize = 2 + CommandReject::ALL.len();

fn actuator_counter_names(a: &str) -> [&'static str; PER_ACTUATOR] {
    let mut n = [""; PER_ACTUATOR];
    n[0] = intern(format!("{a}.commands"));
    n[1] = intern(format!("{a}.rejected"));
    for c in CommandReject::ALL {
        n[2 + c.index()] = intern(format!("{a}.rejected_{}", c.name()));
    }
    n
}

struct Running {
    port: Option<DroneCanHandle>,
    last: Option<DroneCanStats>,
    rt: Option<tokio::runtime::Runtime>,
    names: Vec<[&'static str; PER_ACTUATOR]>,
}

/// The node's [`PortReport`].
fn report(s: &DroneCanStats, names: &[[&'static str; PER_ACTUATOR]]) -> PortReport {
    let c = |name, value| Counter { name, value };
    let commands: u64 = s.actuators.iter().map(|a| a.commands).sum();
    let class = |k: CommandReject| {
        s.actuators
            .iter()
            .map(|a| a.rejected[k.index()])
            .sum::<u64>()
    };
    let mut counters = vec![
        c("frames_rx", s.frames_rx),
        c("commands", commands),
        c("rejected", s.rejected_total()),
    ];
    for k in CommandReject::ALL {
        counters.push(c(intern(format!("rejected_{}", k.name())), class(k)));
    }
    counters.push(c("malformed", s.malformed_total()));
    for m in Malformed::ALL {
        counters.push(c(
            intern(format!("malformed_{}", m.name())),
            s.malformed[m.index()],
        ));
    }
    counters.extend([
        c("timed_out", s.timed_out),
        c("interrupted", s.interrupted),
        c("duplicates", s.duplicates),
        c("unmapped", s.unmapped),
        c("ignored", s.ignored),
        c("node_info_requests", s.node_info_requests),
        c("param_requests", s.param_requests),
        c("param_sets_refused", s.param_sets_refused),
        c("rx_errors", s.rx_errors),
        c("frames_tx", s.frames_tx),
        c("status_tx", s.status_tx),
        c("node_status_tx", s.node_status_tx),
        c("tx_nobufs", s.tx_nobufs),
        c("tx_errors", s.tx_errors),
        c("dropped_ticks", s.dropped_ticks),
    ]);
    for (a, n) in s.actuators.iter().zip(names) {
        counters.push(c(n[0], a.commands));
        counters.push(c(n[1], a.rejected.iter().sum()));
        for k in CommandReject::ALL {
            counters.push(c(n[2 + k.index()], a.rejected[k.index()]));
        }
    }
    let malformed = Malformed::ALL
        .iter()
        .filter(|m| s.malformed[m.index()] > 0)
        .map(|m| format!("{} {}", m.name(), s.malformed[m.index()]))
        .collect::<Vec<_>>()
        .join(", ");
    let bad = s.rejected_total() + s.malformed_total() + s.timed_out + s.interrupted;
    PortReport {
        port: DroneCanConfig::SECTION,
        health: if bad + s.tx_nobufs + s.tx_errors + s.dropped_ticks > 0 {
            Health::Warn
        } else {
            Health::Ok
        },
        status: format!(
            "dronecan rx {} cmds {} refused {} tx {}",
            s.frames_rx, commands, bad, s.frames_tx
        ),
        summary: format!(
            "dronecan: {} frames received, {commands} commands applied, {} refused (command type {}, not finite {}, out of range {}), {} malformed frames{}, {} incomplete transfers timed out, {} interrupted, {} duplicates, {} commands for unmapped ids, {} frames ignored, {} GetNodeInfo answered, {} param.GetSet answered ({} sets refused: read-only); {} frames sent ({} actuator.Status, {} NodeStatus), {} dropped on a full tx queue, {} send errors, {} ticks dropped by a full ring",
            s.frames_rx,
            s.rejected_total(),
            class(CommandReject::CommandType),
            class(CommandReject::NonFinite),
            class(CommandReject::OutOfRange),
            s.malformed_total(),
            if malformed.is_empty() {
                String::new()
            } else {
                format!(" ({malformed})")
            },
            s.timed_out,
            s.interrupted,
            s.duplicates,
            s.unmapped,
            s.ignored,
            s.node_info_requests,
            s.param_requests,
            s.param_sets_refused,
            s.frames_tx,
            s.status_tx,
            s.node_status_tx,
            s.tx_nobufs,
            s.tx_errors,
            s.dropped_ticks,
        ),
        counters,
    }
}

impl Port for Running {
    fn report(&self) -> PortReport {
        let s = self
            .last
            .clone()
            .or_else(|| self.port.as_ref().map(DroneCanHandle::stats))
            .unwrap_or_default();
        report(&s, &self.names)
    }

    fn shutdown(&mut self) {
        if let Some(p) = self.port.take() {
            self.last = Some(p.shutdown());
        }
        if let Some(rt) = self.rt.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dronecan::port::DroneCanActuatorStats;

    fn rig(rate_hz: f64, n: usize) -> RigInfo {
        RigInfo {
            name: "stage1".into(),
            actuators: (0..n).map(|i| format!("fin{i}")).collect(),
            channels: Vec::new(),
            dt_s: 1.0 / rate_hz,
            rate_hz,
            lockstep: false,
            rt_priority: None,
        }
    }

    fn spec(toml_text: &str, rig: &RigInfo) -> Box<dyn PortSpec> {
        let cfg: DroneCanConfig = toml::from_str(toml_text).unwrap();
        PortConfig::resolve(cfg, rig).unwrap().unwrap()
    }

    #[test]
    fn check_refuses_a_status_rate_the_bus_cannot_carry() {
        let r = rig(1000.0, 8);
        let ok = spec("", &r).check(&r);
        assert!(ok.errors.is_empty() && ok.warnings.is_empty(), "{ok:?}");
        assert!(
            ok.lines[0].contains("Status at 50 Hz (every 20 ticks)"),
            "{}",
            ok.lines[0]
        );
        let bad = spec("status_rate_hz = 1000.0", &r).check(&r);
        assert_eq!(bad.errors.len(), 1, "{bad:?}");
        assert!(bad.errors[0].contains("exceeds 100 %"), "{}", bad.errors[0]);
        // 2 actuators at 1 kHz: 2 × 280 bits/ms = 56 %, fine.
        let r2 = rig(1000.0, 2);
        assert!(
            spec("status_rate_hz = 1000.0", &r2)
                .check(&r2)
                .errors
                .is_empty()
        );
    }

    #[test]
    fn a_bad_key_is_a_section_error_naming_it() {
        let cfg: DroneCanConfig = toml::from_str("[actuators.fin9]\nactuator_id = 1").unwrap();
        let e = PortConfig::resolve(cfg, &rig(1000.0, 2)).err().unwrap();
        assert_eq!(e.key, "actuators.fin9");
    }

    #[test]
    fn the_report_counts_per_actuator_and_class() {
        let names = vec![actuator_counter_names("fin0")];
        let mut s = DroneCanStats {
            frames_rx: 10,
            actuators: vec![DroneCanActuatorStats {
                commands: 4,
                rejected: [1, 2, 0],
            }],
            ..Default::default()
        };
        s.malformed[Malformed::Crc.index()] = 3;
        let r = report(&s, &names);
        let get = |n: &str| r.counter(n).unwrap_or_else(|| panic!("no {n}"));
        assert_eq!(
            (
                get("commands"),
                get("rejected"),
                get("malformed_crc"),
                get("malformed")
            ),
            (4, 3, 3, 3)
        );
        assert_eq!(
            (get("fin0.rejected_non_finite"), get("fin0.rejected")),
            (2, 3)
        );
        assert_eq!(r.health, Health::Warn);
        assert!(
            r.summary.contains("3 malformed frames (crc 3)"),
            "{}",
            r.summary
        );
    }
}
