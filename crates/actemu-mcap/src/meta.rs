//! What a log records about its rig so that it can be replayed without the
//! original files: the rig config text, the actemu version, dt, the seed and,
//! per actuator, its effects-chain configuration and its continuous and
//! discrete matrices. Written as MCAP metadata records (see the crate docs
//! for the layout); numbers are JSON in shortest round-trip form, so every
//! `f64` reads back bit for bit.

use actemu_core::{ChannelConfig, PlantSpec, Rig, RigBuildError, RigBuilder};
use actemu_lti::{DMatrix, Discrete, StateSpace};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Metadata records: `(name, key → value)`.
pub(crate) type MetadataRecords = Vec<(String, BTreeMap<String, String>)>;

/// The format tag written in the `actemu` metadata record.
pub const FORMAT: &str = "actemu-mcap/1";

/// A dense matrix, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Matrix {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// `rows × cols` values, row after row.
    pub data: Vec<f64>,
}

impl Matrix {
    /// Copies a nalgebra matrix.
    pub fn from_dmatrix(m: &DMatrix<f64>) -> Matrix {
        let (rows, cols) = m.shape();
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(m[(i, j)]);
            }
        }
        Matrix { rows, cols, data }
    }
    /// Back to a nalgebra matrix; `None` if `data` has the wrong length.
    pub fn to_dmatrix(&self) -> Option<DMatrix<f64>> {
        (self.data.len() == self.rows * self.cols)
            .then(|| DMatrix::from_row_slice(self.rows, self.cols, &self.data))
    }
}

/// A discrete model `x ← Φx + Γu, y = Cx + Du` and its sample time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiscreteRecord {
    /// Φ (n×n).
    pub phi: Matrix,
    /// Γ (n×2).
    pub gamma: Matrix,
    /// C (p×n).
    pub c: Matrix,
    /// D (p×2).
    pub d: Matrix,
    /// Sample time, s.
    pub dt_s: f64,
}

impl DiscreteRecord {
    /// Records a discrete model.
    pub fn from_discrete(d: &Discrete) -> DiscreteRecord {
        DiscreteRecord {
            phi: Matrix::from_dmatrix(d.phi()),
            gamma: Matrix::from_dmatrix(d.gamma()),
            c: Matrix::from_dmatrix(d.c()),
            d: Matrix::from_dmatrix(d.d()),
            dt_s: d.dt_s(),
        }
    }
    /// Rebuilds the discrete model.
    pub fn to_discrete(&self) -> Result<Discrete, MetaError> {
        let m = |m: &Matrix, what: &'static str| {
            m.to_dmatrix().ok_or(MetaError::Matrix {
                what,
                rows: m.rows,
                cols: m.cols,
                len: m.data.len(),
            })
        };
        Discrete::from_parts(
            m(&self.phi, "phi")?,
            m(&self.gamma, "gamma")?,
            m(&self.c, "c")?,
            m(&self.d, "d")?,
            self.dt_s,
        )
        .map_err(|e| MetaError::Model(e.to_string()))
    }
}

/// A continuous model `ẋ = Ax + Bu, y = Cx + Du` (for reference and
/// analysis; replay uses the discrete matrices).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContinuousRecord {
    /// A.
    pub a: Matrix,
    /// B.
    pub b: Matrix,
    /// C.
    pub c: Matrix,
    /// D.
    pub d: Matrix,
    /// State names.
    pub states: Vec<String>,
}

impl ContinuousRecord {
    /// Records a continuous model.
    pub fn from_state_space(ss: &StateSpace) -> ContinuousRecord {
        ContinuousRecord {
            a: Matrix::from_dmatrix(ss.a()),
            b: Matrix::from_dmatrix(ss.b()),
            c: Matrix::from_dmatrix(ss.c()),
            d: Matrix::from_dmatrix(ss.d()),
            states: ss.state_names().to_vec(),
        }
    }
}

/// One actuator (channel) of a recorded rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorRecord {
    /// Actuator name (= `channel.name`).
    pub name: String,
    /// What model it runs, free text (e.g. `"ema_b from models/actor_models.inp"`).
    pub model: String,
    /// The effects-chain configuration, scheduled failures included.
    pub channel: ChannelConfig,
    /// Index of δ in the state vector.
    pub delta_state: usize,
    /// Index of δ̇ in the state vector.
    pub delta_dot_state: usize,
    /// The nominal discrete model (Φ, Γ, C, D, dt).
    pub nominal: DiscreteRecord,
    /// The float (servo loop open) variant, if the model has one.
    pub float: Option<DiscreteRecord>,
    /// The nominal continuous model, if the runner gave it.
    pub continuous: Option<ContinuousRecord>,
    /// The continuous float variant, if the runner gave it.
    pub continuous_float: Option<ContinuousRecord>,
    /// The plant state at tick 0 (empty = all zero).
    pub initial_state: Vec<f64>,
}

impl ActuatorRecord {
    /// Records a channel exactly as it is handed to [`RigBuilder::channel`].
    pub fn new(channel: &ChannelConfig, plant: &PlantSpec) -> ActuatorRecord {
        ActuatorRecord {
            name: channel.name.clone(),
            model: String::new(),
            channel: channel.clone(),
            delta_state: plant.delta_state,
            delta_dot_state: plant.delta_dot_state,
            nominal: DiscreteRecord::from_discrete(&plant.nominal),
            float: plant.float.as_ref().map(DiscreteRecord::from_discrete),
            continuous: None,
            continuous_float: None,
            initial_state: Vec::new(),
        }
    }
    /// Adds the model description.
    pub fn model(mut self, model: impl Into<String>) -> ActuatorRecord {
        self.model = model.into();
        self
    }
    /// Adds the continuous matrices (nominal and float variant).
    pub fn continuous(
        mut self,
        nominal: &StateSpace,
        float: Option<&StateSpace>,
    ) -> ActuatorRecord {
        self.continuous = Some(ContinuousRecord::from_state_space(nominal));
        self.continuous_float = float.map(ContinuousRecord::from_state_space);
        self
    }
    /// Sets the initial plant state (as given to [`Rig::set_state`]).
    pub fn initial_state(mut self, x: &[f64]) -> ActuatorRecord {
        self.initial_state = x.to_vec();
        self
    }
    /// The plant as it was recorded.
    pub fn plant_spec(&self) -> Result<PlantSpec, MetaError> {
        Ok(PlantSpec {
            nominal: self.nominal.to_discrete()?,
            float: self.float.as_ref().map(|f| f.to_discrete()).transpose()?,
            delta_state: self.delta_state,
            delta_dot_state: self.delta_dot_state,
        })
    }
}

/// Everything a log needs to reproduce its rig.
///
/// ```
/// use actemu_core::{ChannelConfig, testing::servo_with_float};
/// use actemu_mcap::{ActuatorRecord, RigRecord};
/// let cfg = ChannelConfig { name: "elevon".into(), ..Default::default() };
/// let plant = servo_with_float(1e-3, 60.0);
/// let rec = RigRecord::new("bench", 1e-3, 7).actuator(ActuatorRecord::new(&cfg, &plant));
/// let rig = rec.build_rig()?;
/// assert_eq!(rig.n_channels(), 1);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RigRecord {
    /// Rig name (topics are `/<rig>/…`, sanitized to `[A-Za-z0-9_]`).
    pub rig: String,
    /// The rig config file's path as given ("" if none).
    pub config_path: String,
    /// The rig config file's text ("" if none).
    pub config_text: String,
    /// The actemu version that wrote the log.
    pub actemu_version: String,
    /// Tick period, s.
    pub dt_s: f64,
    /// The rig seed ([`RigBuilder::seed`]).
    pub seed: u64,
    /// Log time of tick 0, ns since the Unix epoch; tick k is logged at
    /// `time_origin_ns + k·round(dt·1e9)`.
    pub time_origin_ns: u64,
    /// The actuators, in channel order.
    pub actuators: Vec<ActuatorRecord>,
}

impl RigRecord {
    /// A record of rig `rig` ticking every `dt_s` with `seed`, no actuator
    /// yet, time origin = now (CLOCK_REALTIME), version = this crate's.
    pub fn new(rig: &str, dt_s: f64, seed: u64) -> RigRecord {
        RigRecord {
            rig: rig.to_string(),
            config_path: String::new(),
            config_text: String::new(),
            actemu_version: env!("CARGO_PKG_VERSION").to_string(),
            dt_s,
            seed,
            time_origin_ns: unix_now_ns(),
            actuators: Vec::new(),
        }
    }
    /// Adds an actuator (in channel order).
    pub fn actuator(mut self, a: ActuatorRecord) -> RigRecord {
        self.actuators.push(a);
        self
    }
    /// Sets the rig config file's path and text.
    pub fn config(mut self, path: impl Into<String>, text: impl Into<String>) -> RigRecord {
        self.config_path = path.into();
        self.config_text = text.into();
        self
    }
    /// Sets the time origin (e.g. 0 for logs that must be byte-reproducible).
    pub fn time_origin_ns(mut self, ns: u64) -> RigRecord {
        self.time_origin_ns = ns;
        self
    }
    /// The actuator names in channel order.
    pub fn names(&self) -> Vec<String> {
        self.actuators.iter().map(|a| a.name.clone()).collect()
    }
    /// The tick period in ns, `round(dt·1e9)` (what the scheduler uses).
    pub fn period_ns(&self) -> u64 {
        (self.dt_s * 1e9).round() as u64
    }
    /// The topic prefix `/<rig>` with the rig name sanitized for ROS.
    pub fn topic_prefix(&self) -> String {
        let s: String = self
            .rig
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        if s.is_empty() {
            "/rig".into()
        } else {
            format!("/{s}")
        }
    }
    /// Builds the rig exactly as recorded: same channels, models, seed and
    /// initial states.
    pub fn build_rig(&self) -> Result<Rig, MetaError> {
        let mut b = RigBuilder::new(self.dt_s).seed(self.seed);
        for a in &self.actuators {
            b = b.channel(a.channel.clone(), a.plant_spec()?);
        }
        let mut rig = b.build().map_err(MetaError::Rig)?;
        for (i, a) in self.actuators.iter().enumerate() {
            if !a.initial_state.is_empty() && !rig.set_state(i, &a.initial_state) {
                return Err(MetaError::InitialState {
                    actuator: a.name.clone(),
                    len: a.initial_state.len(),
                });
            }
        }
        Ok(rig)
    }

    /// The MCAP metadata records of this rig: `(name, key → value)`,
    /// checked to read back to `self`.
    pub(crate) fn to_checked_metadata(&self) -> Result<MetadataRecords, MetaError> {
        let meta = self.to_metadata()?;
        match RigRecord::from_metadata(&meta) {
            Ok(back) if back == *self => Ok(meta),
            Ok(_) => Err(MetaError::NotReproducible),
            Err(MetaError::Json { .. }) => Err(MetaError::NotReproducible),
            Err(e) => Err(e),
        }
    }

    /// The MCAP metadata records of this rig: `(name, key → value)`.
    pub(crate) fn to_metadata(&self) -> Result<MetadataRecords, MetaError> {
        let mut out = Vec::new();
        let mut m = BTreeMap::new();
        m.insert("format".into(), FORMAT.into());
        m.insert("actemu_version".into(), self.actemu_version.clone());
        m.insert("rig".into(), self.rig.clone());
        m.insert("dt_s".into(), json(&self.dt_s)?);
        m.insert("period_ns".into(), self.period_ns().to_string());
        m.insert("rate_hz".into(), (1.0 / self.dt_s).to_string());
        m.insert("seed".into(), self.seed.to_string());
        m.insert("time_origin_ns".into(), self.time_origin_ns.to_string());
        m.insert("n_actuators".into(), self.actuators.len().to_string());
        m.insert("actuators".into(), json(&self.names())?);
        m.insert("topic_prefix".into(), self.topic_prefix());
        out.push(("actemu".to_string(), m));
        let mut m = BTreeMap::new();
        m.insert("path".into(), self.config_path.clone());
        m.insert("text".into(), self.config_text.clone());
        out.push(("actemu.rig_config".to_string(), m));
        for (i, a) in self.actuators.iter().enumerate() {
            let mut m = BTreeMap::new();
            m.insert("index".into(), i.to_string());
            m.insert("name".into(), a.name.clone());
            m.insert("model".into(), a.model.clone());
            m.insert("channel_config".into(), json(&a.channel)?);
            m.insert("delta_state".into(), a.delta_state.to_string());
            m.insert("delta_dot_state".into(), a.delta_dot_state.to_string());
            m.insert("nominal".into(), json(&a.nominal)?);
            m.insert("float".into(), json(&a.float)?);
            m.insert("continuous".into(), json(&a.continuous)?);
            m.insert("continuous_float".into(), json(&a.continuous_float)?);
            m.insert("initial_state".into(), json(&a.initial_state)?);
            out.push((format!("actemu.actuator.{i}"), m));
        }
        Ok(out)
    }

    /// Rebuilds the record from the metadata records of a log.
    pub(crate) fn from_metadata(
        meta: &[(String, BTreeMap<String, String>)],
    ) -> Result<RigRecord, MetaError> {
        let find = |name: &str| meta.iter().find(|(n, _)| n == name).map(|(_, m)| m);
        let head = find("actemu").ok_or(MetaError::Missing {
            record: "actemu".into(),
            key: "",
        })?;
        let get = |m: &BTreeMap<String, String>, rec: &str, key: &'static str| {
            m.get(key).cloned().ok_or(MetaError::Missing {
                record: rec.into(),
                key,
            })
        };
        let format = get(head, "actemu", "format")?;
        if format != FORMAT {
            return Err(MetaError::Format(format));
        }
        let n: usize = parse(
            &get(head, "actemu", "n_actuators")?,
            "actemu",
            "n_actuators",
        )?;
        let mut actuators = Vec::with_capacity(n);
        for i in 0..n {
            let rec = format!("actemu.actuator.{i}");
            let m = find(&rec).ok_or(MetaError::Missing {
                record: rec.clone(),
                key: "",
            })?;
            actuators.push(ActuatorRecord {
                name: get(m, &rec, "name")?,
                model: get(m, &rec, "model")?,
                channel: from_json(&get(m, &rec, "channel_config")?, &rec, "channel_config")?,
                delta_state: parse(&get(m, &rec, "delta_state")?, &rec, "delta_state")?,
                delta_dot_state: parse(&get(m, &rec, "delta_dot_state")?, &rec, "delta_dot_state")?,
                nominal: from_json(&get(m, &rec, "nominal")?, &rec, "nominal")?,
                float: from_json(&get(m, &rec, "float")?, &rec, "float")?,
                continuous: from_json(&get(m, &rec, "continuous")?, &rec, "continuous")?,
                continuous_float: from_json(
                    &get(m, &rec, "continuous_float")?,
                    &rec,
                    "continuous_float",
                )?,
                initial_state: from_json(&get(m, &rec, "initial_state")?, &rec, "initial_state")?,
            });
        }
        let (config_path, config_text) = match find("actemu.rig_config") {
            Some(m) => (
                m.get("path").cloned().unwrap_or_default(),
                m.get("text").cloned().unwrap_or_default(),
            ),
            None => Default::default(),
        };
        Ok(RigRecord {
            rig: get(head, "actemu", "rig")?,
            config_path,
            config_text,
            actemu_version: get(head, "actemu", "actemu_version")?,
            dt_s: from_json(&get(head, "actemu", "dt_s")?, "actemu", "dt_s")?,
            seed: parse(&get(head, "actemu", "seed")?, "actemu", "seed")?,
            time_origin_ns: parse(
                &get(head, "actemu", "time_origin_ns")?,
                "actemu",
                "time_origin_ns",
            )?,
            actuators,
        })
    }
}

fn parse<T: core::str::FromStr>(s: &str, record: &str, key: &'static str) -> Result<T, MetaError> {
    s.parse().map_err(|_| MetaError::Value {
        record: record.into(),
        key,
        value: s.chars().take(80).collect(),
    })
}

fn from_json<T: for<'de> Deserialize<'de>>(
    s: &str,
    record: &str,
    key: &'static str,
) -> Result<T, MetaError> {
    serde_json::from_str(s).map_err(|e| MetaError::Json {
        record: record.into(),
        key,
        message: e.to_string(),
    })
}

fn json<T: Serialize + ?Sized>(v: &T) -> Result<String, MetaError> {
    serde_json::to_string(v).map_err(|e| MetaError::Json {
        record: String::new(),
        key: "",
        message: e.to_string(),
    })
}

/// Nanoseconds since the Unix epoch now (CLOCK_REALTIME).
pub(crate) fn unix_now_ns() -> u64 {
    actemu_core::clock::realtime_ns()
}

/// Why a log's rig record could not be written or read back.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MetaError {
    /// A metadata record or key is missing.
    #[error("metadata record {record:?} has no key {key:?}")]
    Missing {
        /// Record name.
        record: String,
        /// Key ("" = the record itself is missing).
        key: &'static str,
    },
    /// The log was written in another format.
    #[error("metadata format is {0:?}, expected {FORMAT:?}")]
    Format(String),
    /// A value does not parse.
    #[error("metadata {record}.{key}: cannot parse {value:?}")]
    Value {
        /// Record name.
        record: String,
        /// Key.
        key: &'static str,
        /// The text found (first 80 characters).
        value: String,
    },
    /// A JSON value does not decode.
    #[error("metadata {record}.{key}: {message}")]
    Json {
        /// Record name.
        record: String,
        /// Key.
        key: &'static str,
        /// The decoder's message.
        message: String,
    },
    /// The record does not read back equal to itself (a non-finite value,
    /// which JSON cannot carry, in a configuration, matrix or state).
    #[error(
        "the rig record does not read back unchanged (a non-finite value in a config, matrix or initial state?)"
    )]
    NotReproducible,
    /// A matrix's data length does not match its shape.
    #[error("matrix {what} is {rows}x{cols} but has {len} values")]
    Matrix {
        /// Which matrix.
        what: &'static str,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Values found.
        len: usize,
    },
    /// A recorded model is inconsistent.
    #[error("recorded model: {0}")]
    Model(String),
    /// The recorded rig does not build.
    #[error("recorded rig: {0}")]
    Rig(RigBuildError),
    /// A recorded initial state has the wrong length.
    #[error("actuator {actuator:?}: initial state of length {len} does not fit the model")]
    InitialState {
        /// Actuator name.
        actuator: String,
        /// Length found.
        len: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use actemu_core::testing::servo_with_float;
    use actemu_core::{
        CommandTimeout, Failure, PositionLimits, RateLimit, ScheduledFailure, TimeoutAction,
        Trigger,
    };

    #[test]
    fn rig_record_round_trips_through_metadata_bit_for_bit() {
        let cfg = ChannelConfig {
            name: "elevon".into(),
            initial_cmd_rad: 0.1 + 0.2,
            position_limits: Some(PositionLimits {
                min_rad: -0.3,
                max_rad: 0.3,
            }),
            rate_limit: Some(RateLimit {
                up_rad_s: 1.0 / 3.0,
                down_rad_s: 2.0,
            }),
            timeout: Some(CommandTimeout {
                after_s: 0.05,
                action: TimeoutAction::Neutral {
                    position_rad: 1e-300,
                },
            }),
            failures: vec![ScheduledFailure {
                failure: Failure::Oscillatory {
                    amplitude_rad: 0.01,
                    frequency_hz: 3.7,
                },
                start: Trigger::TimeS(0.1),
                end: Some(Trigger::Tick(500)),
            }],
            ..Default::default()
        };
        let plant = servo_with_float(1e-3, 60.0);
        let rec = RigRecord::new("r-1", 1e-3, u64::MAX)
            .config("rigs/r.toml", "name = \"r-1\"\n")
            .actuator(
                ActuatorRecord::new(&cfg, &plant)
                    .model("servo")
                    .initial_state(&[0.0, 0.01, 0.0]),
            );
        let meta = rec.to_metadata().unwrap();
        let back = RigRecord::from_metadata(&meta).unwrap();
        assert_eq!(back, rec);
        let p = back.actuators[0].plant_spec().unwrap();
        for (x, y) in p.nominal.phi().iter().zip(plant.nominal.phi().iter()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert_eq!(back.topic_prefix(), "/r_1");
        let rig = back.build_rig().unwrap();
        assert_eq!(rig.state(0).unwrap(), &[0.0, 0.01, 0.0]);
    }
}
