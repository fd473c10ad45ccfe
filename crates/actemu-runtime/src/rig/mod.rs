//! Rig files (`launch-configs/*.toml`): the schema, its resolution into the
//! core's types, and the errors, each naming file, line, column and key.
//!
//! A rig file has a `[rig]` table (name, `rate_hz`, overrun policy,
//! `[rig.realtime]`), one `[[actuator]]` table per channel (model by `.Inp`
//! file + title or inline Flixan parameters; `mode` linear or physical and
//! `[actuator.physical]`; limits, stops, rate limit,
//! deadband, hysteresis, bias, delay, sensor, timeout, scheduled failures),
//! and one section per transport and for the log (`[shm]`, `[can]`,
//! `[ros2]`, `[log]`). Angles are radians (`*_rad`, `*_rad_s`) or, where
//! engineers usually think in degrees, degrees (`*_deg`, `*_deg_s`: converted
//! once with `f64::to_radians`); one or the other, never both.

mod error;
mod physical;
mod resolve;
mod schema;
mod vary;
mod vary_config;

use std::path::{Path, PathBuf};

use actemu_core::{
    ActuatorDescription, ChannelConfig, Nonlinearities, PlantSpec, PortSpec, Rig, RigDescription,
    RigInfo, SchedConfig,
};
use actemu_models::ActuatorModel;

pub(crate) use error::Locator;
pub use error::{RigError, RigErrorKind, RigErrors};
pub use physical::{offers, physical_plant, physical_sites};
pub use vary::{SetParamError, split_param};

/// Most actuators one rig may have ([`actemu_core::MAX_CHANNELS`]); a port
/// whose wire format holds fewer refuses a bigger rig at load.
pub const MAX_ACTUATORS: usize = actemu_core::MAX_CHANNELS;

/// A rig file read, checked and resolved: everything needed to build and
/// run the rig.
#[derive(Debug)]
pub struct LoadedRig {
    /// The rig file.
    pub path: PathBuf,
    /// The rig file's text, as read (part of the rig's description, so
    /// the MCAP log records it).
    pub text: String,
    /// `rig.name`.
    pub name: String,
    /// `rig.rate_hz`.
    pub rate_hz: f64,
    /// The tick period, s (a whole number of ns).
    pub dt_s: f64,
    /// `rig.seed`.
    pub seed: u64,
    /// Period, priority, CPU, mlockall, overrun policy.
    pub sched: SchedConfig,
    /// The channels, in file order.
    pub actuators: Vec<LoadedActuator>,
    /// `[log]`.
    pub log: LogConfig,
    /// The ports the rig opens (`[shm]`, `[ros2]`, `[can]`, …), validated,
    /// in registry order.
    pub ports: Vec<Box<dyn PortSpec>>,
}

/// One channel of a [`LoadedRig`].
#[derive(Debug, Clone)]
pub struct LoadedActuator {
    /// `actuator.name`.
    pub name: String,
    /// The continuous model.
    pub model: ActuatorModel,
    /// The model discretized at the rig's dt, with its float variant.
    pub plant: PlantSpec,
    /// The effects chain.
    pub config: ChannelConfig,
    /// False if the model is unstable (only with `allow_unstable = true`).
    pub stable: bool,
    /// `mode = "physical"`: the channel steps the non-linear physical mode
    /// with these non-linearities (`[actuator.physical]`); `None` is the
    /// linear mode, stepping `plant`.
    pub physical: Option<Nonlinearities>,
}

impl LoadedActuator {
    /// The mode's name as the rig file writes it: `"linear"` or
    /// `"physical"`.
    pub fn mode(&self) -> &'static str {
        if self.physical.is_some() {
            "physical"
        } else {
            "linear"
        }
    }
}

/// The log's format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    /// The `sim --out` CSV, one row per tick (`format = "csv"`; no replay).
    Csv,
    /// the MCAP log of every tick (`format = "mcap"`, the
    /// default in a build with the `mcap` feature).
    #[cfg(feature = "mcap")]
    Mcap,
}

/// `[log]`.
#[derive(Debug, Clone, PartialEq)]
pub struct LogConfig {
    /// Record the run (false when there is no `[log]` section; `--log PATH`
    /// turns it on).
    pub enabled: bool,
    /// Where, relative to the working directory; `None` = the default
    /// ([`LogConfig::resolve_path`]).
    pub path: Option<PathBuf>,
    /// The format.
    pub format: LogFormat,
    /// Replace an existing regular file at the path (`[log] overwrite`,
    /// `--overwrite`); never through a symlink either way.
    pub overwrite: bool,
    /// the MCAP recorder's settings (its `path` and `enabled`
    /// are those above).
    #[cfg(feature = "mcap")]
    pub mcap: actemu_mcap::LogConfig,
}

impl LogConfig {
    /// The file to write for rig `rig`: `path` if set, else `<rig>.csv`
    /// (CSV) or `<rig>-<UTC timestamp>.mcap` in the working directory
    /// (MCAP, `actemu_mcap::default_log_path`).
    pub fn resolve_path(&self, rig: &str) -> PathBuf {
        if let Some(p) = &self.path {
            return p.clone();
        }
        match self.format {
            LogFormat::Csv => PathBuf::from(format!("{rig}.csv")),
            #[cfg(feature = "mcap")]
            LogFormat::Mcap => self.mcap.resolve_path(Path::new(""), rig),
        }
    }

    /// Applies `--log PATH`: on, to this file (the format follows the
    /// extension: `.csv` is CSV, anything else MCAP when built in).
    pub fn set_cli_path(&mut self, path: &Path) {
        self.enabled = true;
        self.path = Some(path.to_path_buf());
        #[cfg(feature = "mcap")]
        {
            self.format = if path.extension().is_some_and(|e| e == "csv") {
                LogFormat::Csv
            } else {
                LogFormat::Mcap
            };
        }
    }
}

/// Reads and resolves a rig file.
pub fn load(path: &Path) -> Result<LoadedRig, RigErrors> {
    let text = actemu_models::read_input_file(path).map_err(|e| {
        RigErrors(vec![RigError {
            path: path.to_path_buf(),
            line: 0,
            col: 0,
            key: String::new(),
            kind: RigErrorKind::Io,
            message: format!("cannot read the rig file: {e}"),
        }])
    })?;
    resolve::resolve(path, &text)
}

/// Resolves rig-file `text` as [`load`] does after reading it: `path` names
/// the file in errors, and model files are found relative to its directory.
/// For callers that hold the text already (a fuzzer, an editor).
pub fn parse(path: &Path, text: &str) -> Result<LoadedRig, RigErrors> {
    resolve::resolve(path, text)
}

impl LoadedRig {
    /// The actuator names, in channel order.
    pub fn names(&self) -> Vec<String> {
        self.actuators.iter().map(|a| a.name.clone()).collect()
    }

    /// The rig, fresh (tick 0), stepped without a wall clock and without
    /// ports: give it inputs with `step_with`, or a source with `run_from`.
    pub fn lockstep(&self) -> actemu_core::LockstepRunner {
        actemu_core::Executive::new(self.build_rig(), self.sched).into_lockstep()
    }

    /// What the rig's ports know of it, for a run in lockstep or not.
    pub fn info(&self, lockstep: bool) -> RigInfo {
        RigInfo {
            name: self.name.clone(),
            actuators: self.names(),
            channels: self.actuators.iter().map(|a| a.config.clone()).collect(),
            dt_s: self.dt_s,
            rate_hz: self.rate_hz,
            lockstep,
            rt_priority: self.sched.priority,
        }
    }

    /// The validated config of the port configured by `C` (e.g.
    /// `actemu_can::CanConfig`), if the rig opens it.
    pub fn port_config<C: PortSpec>(&self) -> Option<&C> {
        self.ports
            .iter()
            .find_map(|p| (p.as_ref() as &dyn std::any::Any).downcast_ref::<C>())
    }

    /// The port of section `section`, if the rig opens it.
    pub fn port(&self, section: &str) -> Option<&dyn PortSpec> {
        self.ports
            .iter()
            .find(|p| p.section() == section)
            .map(|p| p.as_ref())
    }

    /// Builds a fresh rig (tick 0) from [`LoadedRig::description`], the
    /// very description an MCAP log stores, so replay rebuilds the same rig
    /// by construction. Loading built it this way once already, so it
    /// cannot fail here.
    pub fn build_rig(&self) -> Rig {
        self.description()
            .build_rig()
            .expect("checked when the rig file was loaded")
    }

    /// The rig's canonical description, the one place a loaded rig becomes
    /// one: the rig file's path and text, dt, seed, and per actuator its
    /// channel config, model title, continuous (nominal and float) and
    /// discrete matrices, and the physical mode's parameters where it runs. The time origin is now (CLOCK_REALTIME); `sim`
    /// sets it to 0 for a byte-reproducible log.
    pub fn description(&self) -> RigDescription {
        let mut r = RigDescription::new(&self.name, self.dt_s, self.seed)
            .config(self.path.display().to_string(), self.text.clone());
        for a in &self.actuators {
            let m = &a.model;
            let mut d = ActuatorDescription::new(&a.config, &a.plant)
                .model(m.data.title.clone())
                .continuous(&m.ss, Some(&m.float_ss));
            if let Some(nl) = &a.physical {
                let sites = |float| physical_sites(m, float, nl).expect("checked at load");
                d = d.physical(nl, sites(false), sites(true));
            }
            r = r.actuator(d);
        }
        r
    }
}
