//! The SocketCAN port as an [`actemu_core::Port`]: `[can]` of a rig file
//! ([`CanConfig`]), its bus budget for `actemu check`, and the port on its
//! own tokio runtime (one worker thread, `actemu-can`, SCHED_FIFO below the
//! loop when the rig asks for a real-time priority).

use actemu_core::{
    CheckReport, Counter, Health, Port, PortConfig, PortContext, PortOpenError, PortReport,
    PortSpec, RigInfo, SectionError, default_ring_ticks, port_runtime,
};

use crate::budget::{BusVerdict, WARN_LOAD, bus_load};
use crate::config::{CanConfig, CanConfigError as E, CanMode};
use crate::port::{ActuatorStats, CanPortHandle, CanStats, spawn};
use crate::wire::RejectClass;

impl PortConfig for CanConfig {
    const SECTION: &'static str = "can";

    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        if let Err(e) = self.validate(rig.n_channels().max(1)) {
            let key = match &e {
                E::Interface(_) => "interface".to_string(),
                E::Resolution { key, .. } | E::Range { key, .. } | E::FullScale { key, .. } => {
                    format!("scaling.{key}")
                }
                E::Bitrate { key } | E::IdRange { key, .. } => key.to_string(),
                E::IdOverlap { a, .. } => a.to_string(),
                E::Decimation => "state_every_n_ticks".into(),
                E::CounterBits(_) => "counter_bits".into(),
                E::CommandRate(_) => "command_rate_hz".into(),
                _ => String::new(),
            };
            // The message starts with the key; the rig error names it already.
            let msg = e.to_string();
            let msg = [format!("can.{key} "), format!("{key} ")]
                .iter()
                .find_map(|p| msg.strip_prefix(p.as_str()))
                .map_or_else(|| msg.clone(), str::to_string);
            return Err(SectionError::new(key, msg));
        }
        Ok(Some(Box::new(self)))
    }
}

impl PortSpec for CanConfig {
    fn section(&self) -> &'static str {
        Self::SECTION
    }

    /// The port and its worst-case bus load (per message kind and total,
    /// bit stuffing at its worst): an error above 100 %, a warning above
    /// [`WARN_LOAD`].
    fn check(&self, rig: &RigInfo) -> CheckReport {
        let load = bus_load(self, rig.n_channels(), rig.rate_hz);
        let bus = match self.mode {
            CanMode::Classic => format!("classic CAN at {} kbit/s", self.bitrate_bps / 1000),
            CanMode::Fd if self.brs => format!(
                "CAN FD at {}/{} kbit/s (bit-rate switch)",
                self.bitrate_bps / 1000,
                self.data_bitrate_bps / 1000
            ),
            CanMode::Fd => format!(
                "CAN FD at {} kbit/s (no bit-rate switch)",
                self.bitrate_bps / 1000
            ),
        };
        let mut r = CheckReport::default();
        r.lines.push(format!(
            "can: {} on {}, {}-bit ids, states every {} tick{}",
            self.interface,
            bus,
            if self.extended() { 29 } else { 11 },
            self.state_every_n_ticks,
            if self.state_every_n_ticks == 1 {
                ""
            } else {
                "s"
            },
        ));
        r.lines
            .push("can bus load (worst-case bit stuffing):".to_string());
        r.lines.extend(load.table_lines());
        match load.verdict() {
            BusVerdict::Ok => {}
            BusVerdict::Warn => r.warnings.push(format!(
                "[can]: bus load {:.1} % is above {:.0} %: little margin for other traffic (decimate the states with can.state_every_n_ticks, or use CAN FD)",
                100.0 * load.load,
                100.0 * WARN_LOAD
            )),
            BusVerdict::Refuse => r.errors.push(format!(
                "[can]: bus load {:.1} % exceeds 100 %: the bus cannot carry this rig (decimate the states with can.state_every_n_ticks, lower can.command_rate_hz, raise the bit rate, or use CAN FD)",
                100.0 * load.load
            )),
        }
        r
    }

    fn open(&self, ctx: &mut PortContext<'_>) -> Result<Box<dyn Port>, PortOpenError> {
        let rig = ctx.rig().clone();
        let rt = port_runtime(Self::SECTION, &rig)?;
        let rx = ctx.output_ring(default_ring_ticks(rig.rate_hz), self.state_every_n_ticks);
        let port = spawn(
            rt.handle(),
            self,
            &rig.actuators,
            rig.dt_s,
            ctx.input_writer(),
            rx,
        )
        .map_err(|e| format!("can port: {e}"))?;
        let n = rig.n_channels() as u32;
        let ids = |base: u32, count: u32| format!("{base:#x}..={:#x}", base + count - 1);
        ctx.banner(format!(
            "can: {} ({}): commands {}, load torques {}, states {} every {} tick{}",
            self.interface,
            match self.mode {
                CanMode::Classic => "classic CAN",
                CanMode::Fd => "CAN FD",
            },
            ids(self.command_base_id, n),
            ids(self.load_base_id, n),
            ids(
                self.state_base_id,
                self.n_state_frames(rig.n_channels()) as u32
            ),
            self.state_every_n_ticks,
            if self.state_every_n_ticks == 1 {
                ""
            } else {
                "s"
            },
        ));
        Ok(Box::new(CanRunning {
            port: Some(port),
            last: None,
            rt: Some(rt),
            counter_names: counter_names(&rig.actuators),
        }))
    }
}

/// The running CAN port and its runtime.
struct CanRunning {
    port: Option<CanPortHandle>,
    last: Option<CanStats>,
    rt: Option<tokio::runtime::Runtime>,
    counter_names: Vec<[&'static str; ACTUATOR_COUNTERS.len()]>,
}

/// The per-actuator counters of the report, each named
/// `<actuator>.<counter>` (`tvc_pitch.rejected_dlc`): the summary's
/// per-actuator line shows a port's counters of that actuator.
const ACTUATOR_COUNTERS: [&str; 10] = [
    "commands",
    "holds",
    "loads",
    "lost",
    "rejected",
    "rejected_dlc",
    "rejected_counter",
    "rejected_out_of_range",
    "rejected_invalid",
    "rejected_fd",
];

fn actuator_counters(a: &ActuatorStats) -> [u64; ACTUATOR_COUNTERS.len()] {
    let r = &a.rejected;
    [
        a.commands,
        a.holds,
        a.loads,
        a.lost,
        r.total(),
        r.get(RejectClass::Dlc),
        r.get(RejectClass::Counter),
        r.get(RejectClass::OutOfRange),
        r.get(RejectClass::Invalid),
        r.get(RejectClass::Fd),
    ]
}

/// A `'static` copy of `s`, made once per distinct string in the process
/// ([`Counter::name`] is `'static`; a port reopened with the same actuator
/// names reuses them).
pub(crate) fn intern(s: String) -> &'static str {
    static NAMES: std::sync::Mutex<std::collections::BTreeSet<&'static str>> =
        std::sync::Mutex::new(std::collections::BTreeSet::new());
    let mut names = NAMES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(n) = names.get(s.as_str()) {
        return n;
    }
    let n: &'static str = Box::leak(s.into_boxed_str());
    names.insert(n);
    n
}

fn counter_names(actuators: &[String]) -> Vec<[&'static str; ACTUATOR_COUNTERS.len()]> {
    actuators
        .iter()
        .map(|a| ACTUATOR_COUNTERS.map(|c| intern(format!("{a}.{c}"))))
        .collect()
}

/// The port's [`PortReport`] for `s` (`open`: the port is running, so a
/// down interface is an error).
fn report(
    s: &CanStats,
    names: &[[&'static str; ACTUATOR_COUNTERS.len()]],
    open: bool,
) -> PortReport {
    let sum = |f: &dyn Fn(&ActuatorStats) -> u64| s.actuators.iter().map(f).sum::<u64>();
    let class = |c: RejectClass| sum(&|a: &ActuatorStats| a.rejected.get(c));
    let c = |name, value| Counter { name, value };
    let mut counters = vec![
        c("frames_rx", s.frames_rx),
        c("commands", sum(&|a| a.commands)),
        c("holds", sum(&|a| a.holds)),
        c("loads", sum(&|a| a.loads)),
        c("lost", sum(&|a| a.lost)),
        c("ignored", s.ignored),
    ];
    for k in RejectClass::ALL {
        counters.push(c(REJECTED[k.index()], class(k)));
    }
    counters.extend([
        c("rx_errors", s.rx_errors),
        c("frames_tx", s.frames_tx),
        c("ticks_published", s.ticks_published),
        c("tx_nobufs", s.tx_nobufs),
        c("tx_errors", s.tx_errors),
        c("iface_down", s.iface_down),
        c("dropped_ticks", s.dropped_ticks),
    ]);
    for (a, names) in s.actuators.iter().zip(names) {
        for (name, value) in names.iter().zip(actuator_counters(a)) {
            counters.push(c(name, value));
        }
    }
    PortReport {
        port: CanConfig::SECTION,
        health: if !s.iface_up && open {
            Health::Error
        } else if s.rejected() + s.tx_nobufs + s.tx_errors + s.dropped_ticks > 0 {
            Health::Warn
        } else {
            Health::Ok
        },
        status: format!(
            "can rx {} rejected {} tx {} nobufs {}{}",
            s.frames_rx,
            s.rejected(),
            s.frames_tx,
            s.tx_nobufs,
            if s.iface_up { "" } else { "  IFACE DOWN" }
        ),
        summary: format!(
            "can: {} frames received ({} commands, {} holds, {} load torques, {} unknown ids ignored), {} lost, {} rejected (dlc {}, counter {}, out of range {}, invalid {}, fd {}), {} receive errors; {} frames sent ({} ticks), {} dropped on a full tx queue (ENOBUFS), {} send errors, interface down {} time{}{}, {} ticks dropped by a full ring",
            s.frames_rx,
            sum(&|a| a.commands),
            sum(&|a| a.holds),
            sum(&|a| a.loads),
            s.ignored,
            sum(&|a| a.lost),
            s.rejected(),
            class(RejectClass::Dlc),
            class(RejectClass::Counter),
            class(RejectClass::OutOfRange),
            class(RejectClass::Invalid),
            class(RejectClass::Fd),
            s.rx_errors,
            s.frames_tx,
            s.ticks_published,
            s.tx_nobufs,
            s.tx_errors,
            s.iface_down,
            if s.iface_down == 1 { "" } else { "s" },
            if s.iface_up { "" } else { " (DOWN at the end)" },
            s.dropped_ticks,
        ),
        counters,
    }
}

/// `rejected_<class>`, by [`RejectClass::index`].
const REJECTED: [&str; RejectClass::ALL.len()] = [
    "rejected_dlc",
    "rejected_counter",
    "rejected_out_of_range",
    "rejected_invalid",
    "rejected_fd",
];

impl Port for CanRunning {
    fn report(&self) -> PortReport {
        let s = self
            .last
            .clone()
            .or_else(|| self.port.as_ref().map(CanPortHandle::stats))
            .unwrap_or_default();
        report(&s, &self.counter_names, self.port.is_some())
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
    use crate::port::RejectCounts;

    // Issue 11: the summary gave reject classes in total only, the
    // per-actuator counts nowhere, and HOLD frames were counted nowhere.
    #[test]
    fn the_report_counts_per_actuator_and_class_holds_included() {
        let names = counter_names(&["tvc_pitch".into(), "tvc_yaw".into()]);
        let s = CanStats {
            frames_rx: 40,
            iface_up: true,
            actuators: vec![
                ActuatorStats {
                    commands: 5,
                    holds: 3,
                    lost: 2,
                    rejected: RejectCounts {
                        dlc: 4,
                        counter: 1,
                        out_of_range: 2,
                        invalid: 3,
                        fd: 1,
                    },
                    ..Default::default()
                },
                ActuatorStats {
                    loads: 7,
                    rejected: RejectCounts {
                        fd: 2,
                        ..Default::default()
                    },
                    ..Default::default()
                },
            ],
            ..Default::default()
        };
        let r = report(&s, &names, true);
        let get = |n: &str| r.counter(n).unwrap_or_else(|| panic!("no {n}"));
        assert_eq!(get("holds"), 3);
        assert_eq!(get("lost"), 2);
        assert_eq!(get("rejected_fd"), 3);
        assert_eq!(get("rejected_dlc"), 4);
        assert_eq!(get("tvc_pitch.commands"), 5);
        assert_eq!(get("tvc_pitch.holds"), 3);
        assert_eq!(get("tvc_pitch.lost"), 2);
        assert_eq!(get("tvc_pitch.rejected"), 11);
        assert_eq!(get("tvc_pitch.rejected_dlc"), 4);
        assert_eq!(get("tvc_pitch.rejected_counter"), 1);
        assert_eq!(get("tvc_pitch.rejected_out_of_range"), 2);
        assert_eq!(get("tvc_pitch.rejected_invalid"), 3);
        assert_eq!(get("tvc_pitch.rejected_fd"), 1);
        assert_eq!(get("tvc_yaw.loads"), 7);
        assert_eq!(get("tvc_yaw.rejected"), 2);
        assert_eq!(get("tvc_yaw.rejected_fd"), 2);
        assert_eq!(r.health, Health::Warn);
        assert!(
            r.summary.contains("(5 commands, 3 holds, 7 load torques,")
                && r.summary.contains(
                    "2 lost, 13 rejected (dlc 4, counter 1, out of range 2, invalid 3, fd 3)"
                ),
            "{}",
            r.summary
        );
        // Names are made once per distinct string.
        assert!(std::ptr::eq(
            counter_names(&["tvc_pitch".into()])[0][0],
            names[0][0]
        ));
    }
}
