//! How a log records its rig so that it can be replayed without the
//! original files: the rig's [`RigDescription`] (the rig config text, the
//! actemu version, dt, the seed and, per actuator, its effects-chain
//! configuration and its continuous and discrete matrices), written as MCAP
//! metadata records (see the crate docs for the layout); numbers are JSON in
//! shortest round-trip form, so every `f64` reads back bit for bit.

use actemu_core::MAX_CHANNELS;
use actemu_core::{
    ActuatorDescription, ContinuousDescription, DescriptionError, DiscreteDescription,
    RigDescription, RowMajorMatrix,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Metadata records: `(name, key → value)`.
pub(crate) type MetadataRecords = Vec<(String, BTreeMap<String, String>)>;

/// The format tag written in the `actemu` metadata record.
pub const FORMAT: &str = "actemu-mcap/1";

/// The topic prefix `/<rig>` of a log: [`actemu_core::ros_namespace`]
/// (the one rule the ROS 2 port uses too).
pub(crate) fn topic_prefix(rig: &RigDescription) -> String {
    actemu_core::ros_namespace(&rig.rig)
}

/// The key of the CRC-32 each actemu metadata record carries over its other
/// keys and values: metadata records lie outside the chunks, so only the
/// data-section CRC of a *finished* log would otherwise cover them.
pub(crate) const CRC_KEY: &str = "crc32";

/// The CRC of a metadata record's keys and values (without [`CRC_KEY`]),
/// as 8 hex digits.
pub(crate) fn record_crc(m: &BTreeMap<String, String>) -> String {
    let mut h = crc32fast::Hasher::new();
    for (k, v) in m {
        if k == CRC_KEY {
            continue;
        }
        h.update(&(k.len() as u64).to_le_bytes());
        h.update(k.as_bytes());
        h.update(&(v.len() as u64).to_le_bytes());
        h.update(v.as_bytes());
    }
    format!("{:08x}", h.finalize())
}

/// Adds the [`CRC_KEY`] entry to `m`.
pub(crate) fn seal(mut m: BTreeMap<String, String>) -> BTreeMap<String, String> {
    let crc = record_crc(&m);
    m.insert(CRC_KEY.into(), crc);
    m
}

/// Checks the [`CRC_KEY`] entry of the record `name`.
pub(crate) fn check_seal(name: &str, m: &BTreeMap<String, String>) -> Result<(), MetaError> {
    match m.get(CRC_KEY) {
        None => Err(MetaError::Missing {
            record: name.into(),
            key: CRC_KEY,
        }),
        Some(saved) if *saved == record_crc(m) => Ok(()),
        Some(saved) => Err(MetaError::Damaged {
            record: name.into(),
            saved: saved.chars().take(16).collect(),
            computed: record_crc(m),
        }),
    }
}

/// The MCAP metadata records of `rig`: `(name, key → value)`, checked to
/// read back to `rig`.
pub(crate) fn to_checked_metadata(rig: &RigDescription) -> Result<MetadataRecords, MetaError> {
    let meta = to_metadata(rig)?;
    match from_metadata(&meta) {
        Ok(back) if back == *rig => Ok(meta),
        Ok(_) => Err(MetaError::NotReproducible),
        Err(MetaError::Json { .. }) => Err(MetaError::NotReproducible),
        Err(e) => Err(e),
    }
}

/// The MCAP metadata records of `rig`: `(name, key → value)`.
pub(crate) fn to_metadata(rig: &RigDescription) -> Result<MetadataRecords, MetaError> {
    let mut out = Vec::new();
    let mut m = BTreeMap::new();
    m.insert("format".into(), FORMAT.into());
    m.insert("actemu_version".into(), rig.actemu_version.clone());
    m.insert("rig".into(), rig.rig.clone());
    m.insert("dt_s".into(), json(&rig.dt_s)?);
    m.insert("period_ns".into(), rig.period_ns().to_string());
    m.insert("rate_hz".into(), (1.0 / rig.dt_s).to_string());
    m.insert("seed".into(), rig.seed.to_string());
    m.insert("time_origin_ns".into(), rig.time_origin_ns.to_string());
    m.insert("n_actuators".into(), rig.actuators.len().to_string());
    m.insert("actuators".into(), json(&rig.names())?);
    m.insert("topic_prefix".into(), topic_prefix(rig));
    out.push(("actemu".to_string(), m));
    let mut m = BTreeMap::new();
    m.insert("path".into(), rig.config_path.clone());
    m.insert("text".into(), rig.config_text.clone());
    out.push(("actemu.rig_config".to_string(), m));
    for (i, a) in rig.actuators.iter().enumerate() {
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
        // The mode in words, and the physical mode's every parameter, so a
        // log says what ran (and replays it: `physical` rebuilds the plant
        // from `continuous` and `continuous_float`).
        let mode = if a.physical.is_some() {
            "physical"
        } else {
            "linear"
        };
        m.insert("mode".into(), mode.into());
        m.insert("physical".into(), json(&a.physical)?);
        out.push((format!("actemu.actuator.{i}"), m));
    }
    Ok(out.into_iter().map(|(n, m)| (n, seal(m))).collect())
}

/// Rebuilds the rig description from the metadata records of a log.
pub(crate) fn from_metadata(
    meta: &[(String, BTreeMap<String, String>)],
) -> Result<RigDescription, MetaError> {
    let find = |name: &str| -> Result<Option<&BTreeMap<String, String>>, MetaError> {
        match meta.iter().find(|(n, _)| n == name) {
            Some((n, m)) => check_seal(n, m).map(|()| Some(m)),
            None => Ok(None),
        }
    };
    let head = find("actemu")?.ok_or(MetaError::Missing {
        record: "actemu".into(),
        key: "record",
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
    // Bounded before anything is allocated for it.
    if n > MAX_CHANNELS {
        return Err(MetaError::TooMany {
            key: "n_actuators",
            value: n,
            max: MAX_CHANNELS,
        });
    }
    // The channel configs are judged against the recorded rate.
    let dt_s: f64 = from_json(&get(head, "actemu", "dt_s")?, "actemu", "dt_s")?;
    let mut actuators = Vec::with_capacity(n);
    for i in 0..n {
        let rec = format!("actemu.actuator.{i}");
        let m = find(&rec)?.ok_or(MetaError::Missing {
            record: rec.clone(),
            key: "record",
        })?;
        let a = ActuatorDescription {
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
            // Absent in a log written before the physical mode: linear.
            physical: match m.get("physical") {
                Some(s) => from_json(s, &rec, "physical")?,
                None => None,
            },
        };
        check_actuator(&rec, &a, dt_s)?;
        actuators.push(a);
    }
    let (config_path, config_text) = match find("actemu.rig_config")? {
        Some(m) => (
            m.get("path").cloned().unwrap_or_default(),
            m.get("text").cloned().unwrap_or_default(),
        ),
        None => Default::default(),
    };
    Ok(RigDescription {
        rig: get(head, "actemu", "rig")?,
        config_path,
        config_text,
        actemu_version: get(head, "actemu", "actemu_version")?,
        dt_s,
        seed: parse(&get(head, "actemu", "seed")?, "actemu", "seed")?,
        time_origin_ns: parse(
            &get(head, "actemu", "time_origin_ns")?,
            "actemu",
            "time_origin_ns",
        )?,
        actuators,
    })
}

/// Most states a recorded model may have (Flixan actuator models have a
/// handful; the bound keeps a damaged shape from sizing an allocation).
pub const MAX_MODEL_STATES: usize = 64;

/// The checks a recorded actuator passes before the rig is rebuilt from it:
/// the channel config through the core's own validation, every matrix's
/// shape bounded and consistent with its data.
fn check_actuator(rec: &str, a: &ActuatorDescription, dt_s: f64) -> Result<(), MetaError> {
    a.channel.validate(dt_s).map_err(|e| MetaError::Config {
        record: rec.into(),
        message: e.to_string(),
    })?;
    let shape = |key: &'static str, what: &str, m: &RowMajorMatrix| {
        let ok = m.rows <= MAX_MODEL_STATES
            && m.cols <= MAX_MODEL_STATES
            && m.rows.checked_mul(m.cols) == Some(m.data.len());
        if ok {
            Ok(())
        } else {
            Err(MetaError::Json {
                record: rec.into(),
                key,
                message: format!(
                    "matrix {what} is {}x{} with {} values (at most {MAX_MODEL_STATES} rows and columns, rows x cols values)",
                    m.rows,
                    m.cols,
                    m.data.len()
                ),
            })
        }
    };
    let discrete = |key: &'static str, d: &DiscreteDescription| {
        shape(key, "phi", &d.phi)?;
        shape(key, "gamma", &d.gamma)?;
        shape(key, "c", &d.c)?;
        shape(key, "d", &d.d)
    };
    let continuous = |key: &'static str, c: &ContinuousDescription| {
        shape(key, "a", &c.a)?;
        shape(key, "b", &c.b)?;
        shape(key, "c", &c.c)?;
        shape(key, "d", &c.d)
    };
    discrete("nominal", &a.nominal)?;
    if let Some(f) = &a.float {
        discrete("float", f)?;
    }
    if let Some(c) = &a.continuous {
        continuous("continuous", c)?;
    }
    if let Some(c) = &a.continuous_float {
        continuous("continuous_float", c)?;
    }
    if a.initial_state.len() > MAX_MODEL_STATES {
        return Err(MetaError::TooMany {
            key: "initial_state",
            value: a.initial_state.len(),
            max: MAX_MODEL_STATES,
        });
    }
    Ok(())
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

/// The record itself is missing (key `"record"`, or empty): say that, not
/// `has no key "record"`.
fn missing(record: &str, key: &str) -> String {
    if key == "record" || key.is_empty() {
        format!("metadata record {record:?} is missing")
    } else {
        format!("metadata record {record:?} has no key {key:?}")
    }
}

/// A value being written has no record or key yet: no `metadata .:` prefix.
fn json_message(record: &str, key: &str, message: &str) -> String {
    if record.is_empty() && key.is_empty() {
        format!("metadata: {message}")
    } else {
        format!("metadata {record}.{key}: {message}")
    }
}

/// Why a log's rig description could not be written, read back or rebuilt.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MetaError {
    /// A metadata record or key is missing.
    #[error("{}", missing(record, key))]
    Missing {
        /// Record name.
        record: String,
        /// Key (`"record"` = the record itself is missing).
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
    /// A JSON value does not decode (or, with no record, does not encode).
    #[error("{}", json_message(record, key, message))]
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
        "the rig description does not read back unchanged (a non-finite value in a config, matrix or initial state?)"
    )]
    NotReproducible,
    /// A metadata record's CRC does not match its content.
    #[error(
        "metadata record {record:?} is damaged (CRC {saved:?}, its content gives {computed:?})"
    )]
    Damaged {
        /// Record name.
        record: String,
        /// The CRC found.
        saved: String,
        /// The CRC of the content.
        computed: String,
    },
    /// A count is beyond its bound.
    #[error("metadata {key} = {value} is more than the {max} allowed")]
    TooMany {
        /// Key.
        key: &'static str,
        /// The count found.
        value: usize,
        /// The bound.
        max: usize,
    },
    /// A recorded channel config fails the core's validation.
    #[error("metadata {record}.channel_config: {message}")]
    Config {
        /// Record name.
        record: String,
        /// The validation error.
        message: String,
    },
    /// The recorded rig does not build ([`RigDescription::build_rig`]).
    #[error("recorded rig: {0}")]
    Rig(DescriptionError),
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_missing_record_is_said_without_an_empty_key() {
        let e = super::MetaError::Missing {
            record: "actemu".into(),
            key: "",
        };
        assert_eq!(e.to_string(), "metadata record \"actemu\" is missing");
        let e = super::MetaError::Missing {
            record: "actemu".into(),
            key: "dt_s",
        };
        assert_eq!(
            e.to_string(),
            "metadata record \"actemu\" has no key \"dt_s\""
        );
        let e = super::MetaError::Json {
            record: String::new(),
            key: "",
            message: "bad".into(),
        };
        assert_eq!(e.to_string(), "metadata: bad");
    }

    use super::*;
    use actemu_core::testing::{servo_continuous, servo_with_float};
    use actemu_core::{
        ChannelConfig, CommandTimeout, Failure, PositionLimits, RateLimit, ScheduledFailure,
        TimeoutAction, Trigger,
    };

    #[test]
    fn rig_description_round_trips_through_metadata_bit_for_bit() {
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
        let rec = RigDescription::new("r-1", 1e-3, u64::MAX)
            .config("rigs/r.toml", "name = \"r-1\"\n")
            .actuator(
                ActuatorDescription::new(&cfg, &plant)
                    .model("servo")
                    .initial_state(&[0.0, 0.01, 0.0]),
            );
        let meta = to_metadata(&rec).unwrap();
        let back = from_metadata(&meta).unwrap();
        assert_eq!(back, rec);
        let p = back.actuators[0].plant_spec().unwrap();
        for (x, y) in p.nominal.phi().iter().zip(plant.nominal.phi().iter()) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        assert_eq!(topic_prefix(&back), "/r_1");
        let rig = back.build_rig().unwrap();
        assert_eq!(rig.state(0).unwrap(), &[0.0, 0.01, 0.0]);
    }

    #[test]
    fn a_physical_actuator_records_its_mode_and_parameters_and_old_logs_read_as_linear() {
        let cfg = ChannelConfig {
            name: "fin".into(),
            ..Default::default()
        };
        let [ss, float_ss] = servo_continuous(60.0);
        let mut nl = actemu_core::Nonlinearities::default();
        nl.set("hinge_coulomb", 0.1 + 0.2).unwrap();
        nl.set("hinge_coulomb_band", 1e-3).unwrap();
        let rec = RigDescription::new("p", 1e-3, 1).actuator(
            ActuatorDescription::new(&cfg, &servo_with_float(1e-3, 60.0))
                .continuous(&ss, Some(&float_ss))
                .physical(&nl, vec![], vec![]),
        );
        let mut meta = to_metadata(&rec).unwrap();
        let a = &meta
            .iter()
            .find(|(n, _)| n == "actemu.actuator.0")
            .unwrap()
            .1;
        assert_eq!(a["mode"], "physical");
        assert!(
            a["physical"].contains("\"hinge_coulomb\",0.30000000000000004"),
            "{}",
            a["physical"]
        );
        let back = from_metadata(&meta).unwrap();
        assert_eq!(back, rec);
        assert_eq!(
            back.actuators[0]
                .physical
                .as_ref()
                .unwrap()
                .nonlinearities()
                .unwrap(),
            nl
        );
        back.build_rig().unwrap();
        // A log from before the physical mode has neither key: linear.
        let (_, m) = meta
            .iter_mut()
            .find(|(n, _)| n == "actemu.actuator.0")
            .unwrap();
        m.remove("mode");
        m.remove("physical");
        let sealed = seal(std::mem::take(m));
        *m = sealed;
        assert_eq!(from_metadata(&meta).unwrap().actuators[0].physical, None);
    }
}
