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

impl PortConfig for CanConfig {
    const SECTION: &'static str = "can";

    fn resolve(self, rig: &RigInfo) -> Result<Option<Box<dyn PortSpec>>, SectionError> {
        if let Err(e) = self.validate(rig.n_channels().max(1)) {
            let key = match &e {
                E::Interface(_) => "interface".to_string(),
                E::Resolution { key, .. } | E::Range { key, .. } => format!("scaling.{key}"),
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
        for m in &load.messages {
            r.lines.push(format!(
                "  {:<8} {:>2} bytes  {:>9.1} frames/s  {:>7.2} us/frame  {:>6.1} %",
                m.kind,
                m.payload_bytes,
                m.frames_per_s,
                m.frame_time_s * 1e6,
                100.0 * m.frames_per_s * m.frame_time_s
            ));
        }
        r.lines.push(format!(
            "  total             {:>9.1} frames/s                {:>6.1} %",
            load.frames_per_s,
            100.0 * load.load
        ));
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
        }))
    }
}

/// The running CAN port and its runtime.
struct CanRunning {
    port: Option<CanPortHandle>,
    last: Option<CanStats>,
    rt: Option<tokio::runtime::Runtime>,
}

impl Port for CanRunning {
    fn report(&self) -> PortReport {
        let s = self
            .last
            .clone()
            .or_else(|| self.port.as_ref().map(CanPortHandle::stats))
            .unwrap_or_default();
        let sum = |f: fn(&ActuatorStats) -> u64| s.actuators.iter().map(f).sum::<u64>();
        let c = |name, value| Counter { name, value };
        let counters = vec![
            c("frames_rx", s.frames_rx),
            c("commands", sum(|a| a.commands)),
            c("loads", sum(|a| a.loads)),
            c("ignored", s.ignored),
            c("rejected_dlc", sum(|a| a.rejected.dlc)),
            c("rejected_counter", sum(|a| a.rejected.counter)),
            c("rejected_out_of_range", sum(|a| a.rejected.out_of_range)),
            c("rejected_invalid", sum(|a| a.rejected.invalid)),
            c("rx_errors", s.rx_errors),
            c("frames_tx", s.frames_tx),
            c("ticks_published", s.ticks_published),
            c("tx_nobufs", s.tx_nobufs),
            c("tx_errors", s.tx_errors),
            c("iface_down", s.iface_down),
            c("dropped_ticks", s.dropped_ticks),
        ];
        PortReport {
            port: CanConfig::SECTION,
            health: if !s.iface_up && self.port.is_some() {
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
                "can: {} frames received ({} commands, {} load torques, {} unknown ids ignored), {} rejected (dlc {}, counter {}, out of range {}, invalid {}), {} receive errors; {} frames sent ({} ticks), {} dropped on a full tx queue (ENOBUFS), {} send errors, interface down {} time{}{}, {} ticks dropped by a full ring",
                s.frames_rx,
                sum(|a| a.commands),
                sum(|a| a.loads),
                s.ignored,
                s.rejected(),
                sum(|a| a.rejected.dlc),
                sum(|a| a.rejected.counter),
                sum(|a| a.rejected.out_of_range),
                sum(|a| a.rejected.invalid),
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

    fn shutdown(&mut self) {
        if let Some(p) = self.port.take() {
            self.last = Some(p.shutdown());
        }
        if let Some(rt) = self.rt.take() {
            rt.shutdown_timeout(std::time::Duration::from_secs(1));
        }
    }
}
