//! The rig file as written: serde structs mirroring the TOML, unknown keys
//! rejected everywhere. Values that later checks must point at are
//! `Spanned`, so a semantic error names the line and column of its key's
//! value. Meaning, units and defaults are documented in `launch-configs/README`
//! material (see `crate::rig` docs); [`super::resolve`] turns this into the
//! core's types.

use std::collections::BTreeMap;

use serde::Deserialize;
use toml::Spanned;

/// The whole rig file (unknown top-level tables are refused by
/// `resolve`, against the port registry).
#[derive(Debug, Deserialize)]
pub struct RigFile {
    /// `[rig]`: name, rate, schedule.
    pub rig: RigSection,
    /// `[[actuator]]`: one table per channel, in channel order.
    #[serde(rename = "actuator")]
    pub actuators: Vec<Spanned<ActuatorSection>>,
    /// `[log]`: where the run's record goes.
    pub log: Option<Spanned<LogSection>>,
    // The port sections (`[shm]`, `[ros2]`, `[can]`, …) are read by the
    // port registry (`crate::ports`), each by its own crate's type; the
    // top-level keys are checked against it in `resolve`.
}

/// `[rig]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// Rig name: shm service prefix `actemu/<name>/`, lock file, log name.
    pub name: Spanned<String>,
    /// Tick rate, Hz.
    pub rate_hz: Spanned<f64>,
    /// Seed of every random stream (sensor noise, drop-outs).
    #[serde(default)]
    pub seed: u64,
    /// Overrun policy.
    #[serde(default)]
    pub overrun: Overrun,
    /// With `overrun = "halt"`: stop at this many overruns (default 1).
    pub halt_after: Option<Spanned<u64>>,
    /// `[rig.realtime]`.
    #[serde(default)]
    pub realtime: RealtimeSection,
}

/// `rig.overrun`.
#[derive(Debug, Deserialize, Default, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Overrun {
    /// Skip the missed periods.
    #[default]
    Skip,
    /// Run the late ticks back to back.
    CatchUp,
    /// Skip, and stop at `halt_after` overruns.
    Halt,
}

/// `[rig.realtime]`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RealtimeSection {
    /// SCHED_FIFO priority 1..=99.
    pub priority: Option<Spanned<i64>>,
    /// CPU to pin the real-time thread to.
    pub cpu: Option<Spanned<i64>>,
    /// mlockall before the loop.
    #[serde(default)]
    pub mlockall: bool,
    /// PM QoS CPU latency request held for the run, µs.
    pub cpu_latency_us: Option<Spanned<i64>>,
}

/// The `model` table: either `file` + `title`, or `type` + the Flixan
/// parameters in lower case (+ `compensator`, `title`). Kept as a spanned
/// map because the allowed keys depend on `type`.
pub type ModelTable = BTreeMap<Spanned<String>, Spanned<ModelValue>>;

/// A value in the model table.
#[derive(Debug, Deserialize, Clone)]
#[serde(untagged)]
pub enum ModelValue {
    /// A parameter value.
    Num(f64),
    /// `file`, `title`, `type`.
    Str(String),
    /// `compensator`: the Flixan C(s) row.
    Row(Vec<f64>),
}

/// `actuator.mode`.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModeName {
    /// The exact ZOH linear model.
    #[default]
    Linear,
    /// The non-linear physical mode (`"nonlinear"` is taken as this too).
    #[serde(alias = "nonlinear")]
    Physical,
}

/// `[actuator.physical]`: parameter name → value, each with its place.
pub type PhysicalTable = BTreeMap<Spanned<String>, Spanned<f64>>;

/// `[[actuator]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSection {
    /// Channel name.
    pub name: Spanned<String>,
    /// The model.
    pub model: Spanned<ModelTable>,
    /// Run the model even if it is unstable.
    #[serde(default)]
    pub allow_unstable: bool,
    /// How the model is stepped: `"linear"` (the default) or `"physical"`.
    pub mode: Option<Spanned<ModeName>>,
    /// `[actuator.physical]`: the physical mode's non-linearities, by
    /// their [`actemu_core::Nonlinearities::parameters`] names (checked in
    /// resolve, where the names are known).
    pub physical: Option<Spanned<PhysicalTable>>,
    /// Command before the first one arrives.
    pub initial_cmd_rad: Option<Spanned<f64>>,
    /// Same, degrees.
    pub initial_cmd_deg: Option<Spanned<f64>>,
    /// Constant command bias.
    pub bias_rad: Option<Spanned<f64>>,
    /// Same, degrees.
    pub bias_deg: Option<Spanned<f64>>,
    /// Command position limits.
    pub limits: Option<Spanned<RangeSection>>,
    /// Mechanical stops on δ.
    pub stops: Option<Spanned<RangeSection>>,
    /// Command rate limit.
    pub rate_limit: Option<Spanned<RateSection>>,
    /// Command deadband.
    pub deadband: Option<Spanned<WidthSection>>,
    /// Command hysteresis (backlash).
    pub hysteresis: Option<Spanned<WidthSection>>,
    /// Command transport delay.
    #[serde(default)]
    pub delay: DelaySection,
    /// Sensor path on the outputs.
    #[serde(default)]
    pub sensor: SensorSection,
    /// Command timeout.
    pub timeout: Option<Spanned<TimeoutSection>>,
    /// Scheduled failures.
    #[serde(default, rename = "failure")]
    pub failures: Vec<Spanned<FailureSection>>,
}

/// `limits` / `stops`: a min and a max, each in rad or deg.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RangeSection {
    /// Lower bound, rad.
    pub min_rad: Option<Spanned<f64>>,
    /// Upper bound, rad.
    pub max_rad: Option<Spanned<f64>>,
    /// Lower bound, deg.
    pub min_deg: Option<Spanned<f64>>,
    /// Upper bound, deg.
    pub max_deg: Option<Spanned<f64>>,
}

/// `rate_limit`: symmetric (`rad_s`) or asymmetric (`up_*`, `down_*`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateSection {
    /// Both directions, rad/s.
    pub rad_s: Option<Spanned<f64>>,
    /// Both directions, deg/s.
    pub deg_s: Option<Spanned<f64>>,
    /// Increase, rad/s.
    pub up_rad_s: Option<Spanned<f64>>,
    /// Decrease (magnitude), rad/s.
    pub down_rad_s: Option<Spanned<f64>>,
    /// Increase, deg/s.
    pub up_deg_s: Option<Spanned<f64>>,
    /// Decrease (magnitude), deg/s.
    pub down_deg_s: Option<Spanned<f64>>,
}

/// `deadband` / `hysteresis`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WidthSection {
    /// Total width, rad.
    pub width_rad: Option<Spanned<f64>>,
    /// Total width, deg.
    pub width_deg: Option<Spanned<f64>>,
}

/// `delay`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct DelaySection {
    /// Delay, ticks.
    #[serde(default)]
    pub ticks: u32,
    /// Largest extra delay a `delayed` failure may add, ticks.
    #[serde(default)]
    pub max_extra_ticks: u32,
}

/// `sensor`.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SensorSection {
    /// On δ, rad.
    pub delta: Option<Spanned<SensorStageSection>>,
    /// On δ̇, rad/s.
    pub delta_dot: Option<Spanned<SensorStageSection>>,
    /// On δ̈, rad/s².
    pub delta_ddot: Option<Spanned<SensorStageSection>>,
}

/// `sensor.delta` etc., in the output's unit.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorStageSection {
    /// Added bias.
    pub bias: Option<Spanned<f64>>,
    /// Noise standard deviation.
    pub noise_std: Option<Spanned<f64>>,
    /// Quantization step.
    pub quantum: Option<Spanned<f64>>,
}

/// `timeout`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeoutSection {
    /// Time without a fresh command, s.
    pub after_s: Spanned<f64>,
    /// What happens then.
    pub action: Spanned<TimeoutActionName>,
    /// The neutral position for `action = "neutral"`, rad.
    pub neutral_rad: Option<Spanned<f64>>,
    /// Same, deg.
    pub neutral_deg: Option<Spanned<f64>>,
}

/// `timeout.action`.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum TimeoutActionName {
    /// Keep the last valid command.
    Hold,
    /// Go to `neutral_*` at the rate limit.
    Neutral,
    /// Open the servo loop.
    Float,
}

/// `[[actuator.failure]]`: `kind`, a start, an optional end, and the kind's
/// own parameters (checked against `kind` in resolve).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailureSection {
    /// The failure kind.
    pub kind: Spanned<FailureKindName>,
    /// Start time, s.
    pub start_s: Option<Spanned<f64>>,
    /// Start tick.
    pub start_tick: Option<Spanned<u64>>,
    /// End time, s.
    pub end_s: Option<Spanned<f64>>,
    /// End tick.
    pub end_tick: Option<Spanned<u64>>,
    /// hardover: `"max"` or `"min"`.
    pub direction: Option<Spanned<HardoverName>>,
    /// drift: ramp rate, rad/s.
    pub rate_rad_s: Option<Spanned<f64>>,
    /// oscillatory: amplitude, rad.
    pub amplitude_rad: Option<Spanned<f64>>,
    /// oscillatory: frequency, Hz.
    pub frequency_hz: Option<Spanned<f64>>,
    /// delayed: extra ticks.
    pub extra_ticks: Option<Spanned<u32>>,
    /// intermittent: probability per tick.
    pub start_probability: Option<Spanned<f64>>,
    /// intermittent: shortest drop-out, ticks.
    pub min_ticks: Option<Spanned<u32>>,
    /// intermittent: longest drop-out, ticks.
    pub max_ticks: Option<Spanned<u32>>,
}

/// `failure.kind`: a failure kind by its one name
/// ([`actemu_core::FailureKind::as_str`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FailureKindName(pub actemu_core::FailureKind);

/// The kinds' names, from the core's (for serde's "unknown variant" error,
/// in the form every other enum key of the rig file reports).
const KIND_NAMES: [&str; actemu_core::FailureKind::ALL.len()] = {
    let mut names = [""; actemu_core::FailureKind::ALL.len()];
    let mut i = 0;
    while i < names.len() {
        names[i] = actemu_core::FailureKind::ALL[i].as_str();
        i += 1;
    }
    names
};

impl<'de> Deserialize<'de> for FailureKindName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse()
            .map(FailureKindName)
            .map_err(|_| serde::de::Error::unknown_variant(&s, &KIND_NAMES))
    }
}

/// `failure.direction`: `"max"` or `"min"`
/// ([`actemu_core::HardoverDir::as_str`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HardoverName(pub actemu_core::HardoverDir);

const DIRECTION_NAMES: [&str; 2] = [
    actemu_core::HardoverDir::Max.as_str(),
    actemu_core::HardoverDir::Min.as_str(),
];

impl<'de> Deserialize<'de> for HardoverName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse()
            .map(HardoverName)
            .map_err(|_| serde::de::Error::unknown_variant(&s, &DIRECTION_NAMES))
    }
}

/// `[log]`: the run's record. the keys after `format` mirror
/// `actemu_mcap::LogConfig` (same names, same defaults) so each keeps its
/// place for errors; [`super::resolve`] builds the `LogConfig` from them.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[cfg_attr(not(feature = "mcap"), allow(dead_code))]
pub struct LogSection {
    /// Record the run.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Where (relative to the working directory).
    pub path: Option<Spanned<String>>,
    /// `"mcap"` (the default in a build with the `mcap` feature) or `"csv"`.
    pub format: Option<Spanned<String>>,
    /// Replace an existing log file (default false: refused).
    pub overwrite: Option<Spanned<bool>>,
    /// MCAP chunk compression: `"zstd"`, `"lz4"` or `"none"`.
    pub compression: Option<Spanned<String>>,
    /// MCAP compression level (0 = the library default).
    pub compression_level: Option<Spanned<u32>>,
    /// MCAP target uncompressed chunk size, bytes.
    pub chunk_size_bytes: Option<Spanned<u64>>,
    /// Decimation of `/<rig>/joint_states`, ticks.
    pub joint_states_every: Option<Spanned<u32>>,
    /// Decimation of `/<rig>/dynamic_joint_states`, ticks.
    pub dynamic_joint_states_every: Option<Spanned<u32>>,
    /// Decimation of `/<rig>/commands`, ticks.
    pub commands_every: Option<Spanned<u32>>,
    /// Decimation of `/<rig>/load_torque`, ticks.
    pub load_torque_every: Option<Spanned<u32>>,
    /// Decimation of `/<rig>/timing`, ticks.
    pub timing_every: Option<Spanned<u32>>,
    /// How long the recorder may stall before the ring overflows, s.
    pub buffer_s: Option<Spanned<f64>>,
}

fn yes() -> bool {
    true
}
