//! From the rig file as written ([`super::schema`]) to what the core runs:
//! models found, built, checked for stability and discretized; effects,
//! limits, failures and timeout mapped onto [`ChannelConfig`]; every
//! mistake collected with the place of its key.

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use actemu_core::{
    ChannelBounds, ChannelConfig, CommandTimeout, Deadband, DescriptionError, Failure, FailureKind,
    HardoverDir, Hysteresis, OverrunPolicy, PlantSpec, PortSpec, PositionLimits, RateLimit,
    RigBuildError, RigInfo, SchedConfig, ScheduledFailure, Sensor, SensorStage, Stops,
    TimeoutAction, TransportDelay, Trigger, display_number, is_valid_actuator_name,
    is_valid_rig_name,
};
use actemu_models::{
    ActuatorData, ActuatorKind, ActuatorModel, ActuatorParams, Compensator, InpFile, read_inp,
};
use toml::Spanned;

use super::error::{Locator, RigError, RigErrorKind, RigErrors};
use super::schema::{
    ActuatorSection, FailureSection, ModeName, ModelTable, ModelValue, Overrun, RangeSection,
    RateSection, RigFile, SensorStageSection, TimeoutActionName, WidthSection,
};
use super::{LoadedActuator, LoadedRig, LogConfig, LogFormat, MAX_ACTUATORS};
use crate::ports::{KNOWN_SECTIONS, REGISTRY, SectionLoadError};

use RigErrorKind::{Model as EModel, NotAvailable, Value as EValue};

struct Ctx<'a> {
    loc: Locator<'a>,
    dir: PathBuf,
    errors: Vec<RigError>,
    inp_cache: HashMap<PathBuf, Result<InpFile, String>>,
}

impl Ctx<'_> {
    fn err(
        &mut self,
        span: Range<usize>,
        key: impl Into<String>,
        kind: RigErrorKind,
        msg: impl Into<String>,
    ) {
        let e = self.loc.error(span, key, kind, msg);
        self.errors.push(e);
    }

    /// A finite value, else an error.
    fn finite(&mut self, key: &str, v: &Spanned<f64>) -> Option<f64> {
        let x = *v.get_ref();
        if x.is_finite() {
            Some(x)
        } else {
            self.err(
                v.span(),
                key,
                EValue,
                format!("must be a finite number (got {x})"),
            );
            None
        }
    }

    /// One quantity given either in radians (`<base>_rad…`) or degrees
    /// (`<base>_deg…`), returned in radians with the span and key used.
    fn angle(
        &mut self,
        prefix: &str,
        (rad_key, rad): (&str, &Option<Spanned<f64>>),
        (deg_key, deg): (&str, &Option<Spanned<f64>>),
    ) -> Option<(f64, Range<usize>, String)> {
        match (rad, deg) {
            (Some(_), Some(d)) => {
                self.err(
                    d.span(),
                    format!("{prefix}{deg_key}"),
                    EValue,
                    format!("give either {rad_key} or {deg_key}, not both"),
                );
                None
            }
            (Some(r), None) => {
                let key = format!("{prefix}{rad_key}");
                self.finite(&key, r).map(|v| (v, r.span(), key))
            }
            (None, Some(d)) => {
                let key = format!("{prefix}{deg_key}");
                self.finite(&key, d)
                    .map(|v| (v.to_radians(), d.span(), key))
            }
            (None, None) => None,
        }
    }
}

/// Parses and resolves the rig file `path` (its text is `text`).
pub fn resolve(path: &Path, text: &str) -> Result<LoadedRig, RigErrors> {
    let loc = Locator { path, text };
    let file: RigFile = match toml::from_str(text) {
        Ok(f) => f,
        Err(e) => return Err(RigErrors(vec![loc.toml_error(&e)])),
    };
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut cx = Ctx {
        loc,
        dir,
        errors: Vec::new(),
        inp_cache: HashMap::new(),
    };
    top_level_keys(&mut cx);
    let rig = rig_section(&mut cx, &file);
    let log = log_section(&mut cx, &file, rig.as_ref().map(|r| r.0.as_str()));

    if file.actuators.is_empty() {
        cx.err(
            0..0,
            "actuator",
            RigErrorKind::Schema,
            "a rig needs at least one [[actuator]]",
        );
    }
    if file.actuators.len() > MAX_ACTUATORS {
        cx.err(
            file.actuators[MAX_ACTUATORS].span(),
            format!("actuator[{MAX_ACTUATORS}]"),
            EValue,
            format!(
                "a rig has at most {MAX_ACTUATORS} actuators, got {}",
                file.actuators.len()
            ),
        );
    }
    let mut names: HashMap<String, usize> = HashMap::new();
    let mut actuators = Vec::new();
    for (i, a) in file.actuators.iter().enumerate() {
        let prefix = format!("actuator[{i}].");
        let name = a.get_ref().name.get_ref().clone();
        if !is_valid_actuator_name(&name) {
            cx.err(
                a.get_ref().name.span(),
                format!("{prefix}name"),
                EValue,
                format!("{name:?} is not a valid actuator name: use 1 to 64 characters of A-Z a-z 0-9 _ (it names CSV columns and transport channels)"),
            );
        } else if let Some(j) = names.insert(name.clone(), i) {
            cx.err(
                a.get_ref().name.span(),
                format!("{prefix}name"),
                EValue,
                format!("actuator name {name:?} is already used by actuator[{j}]"),
            );
        }
        if let Some((_, dt_s, _)) = rig
            && let Some(act) = actuator(&mut cx, &prefix, a.get_ref(), dt_s)
        {
            actuators.push((act, a.span()));
        }
    }
    let ports = match &rig {
        Some((name, dt_s, sched)) => {
            let info = RigInfo {
                name: name.clone(),
                actuators: file
                    .actuators
                    .iter()
                    .map(|a| a.get_ref().name.get_ref().clone())
                    .collect(),
                channels: Vec::new(),
                dt_s: *dt_s,
                rate_hz: *file.rig.rate_hz.get_ref(),
                lockstep: false,
                rt_priority: sched.priority,
            };
            port_sections(&mut cx, &info)
        }
        None => Vec::new(),
    };
    if !cx.errors.is_empty() {
        return Err(RigErrors(cx.errors));
    }
    let (name, dt_s, sched) = rig.expect("no error means the rig section resolved");
    let (actuators, spans): (Vec<_>, Vec<_>) = actuators.into_iter().unzip();
    let loaded = LoadedRig {
        path: path.to_path_buf(),
        text: text.to_string(),
        name,
        rate_hz: *file.rig.rate_hz.get_ref(),
        dt_s,
        seed: file.rig.seed,
        sched,
        actuators,
        log,
        ports,
    };
    // The core's own checks, on the description every later build uses (a
    // backstop: the checks above mirror them with places).
    if let Err(e) = loaded.description().build_rig() {
        let span = match &e {
            DescriptionError::Rig(
                RigBuildError::Config { index, .. }
                | RigBuildError::Plant { index, .. }
                | RigBuildError::DtMismatch { index, .. },
            ) => spans.get(*index).cloned().unwrap_or(0..0),
            _ => 0..0,
        };
        cx.err(span, "actuator", EValue, e.to_string());
        return Err(RigErrors(cx.errors));
    }
    Ok(loaded)
}

/// The top-level tables of the rig file: `[rig]`, `[[actuator]]`,
/// `[log]`, and one per port of the registry; any other is an error at its
/// key (a port this build lacks is named as such).
fn top_level_keys(cx: &mut Ctx<'_>) {
    let Ok(doc) = toml::de::DeTable::parse(cx.loc.text) else {
        return;
    };
    let mut unknown = Vec::new();
    for (k, _) in doc.get_ref().iter() {
        let key = k.get_ref();
        if matches!(key.as_ref(), "rig" | "actuator" | "log")
            || REGISTRY.iter().any(|p| p.section == key.as_ref())
        {
            continue;
        }
        unknown.push((k.span(), key.to_string()));
    }
    for (span, key) in unknown {
        let msg = match KNOWN_SECTIONS.iter().find(|(s, _)| *s == key) {
            Some((_, what)) => {
                format!(
                    "[{key}]: {what} is not available in this build (built without the `{key}` feature)"
                )
            }
            None => {
                let mut known = vec!["rig", "actuator", "log"];
                known.extend(REGISTRY.iter().map(|p| p.section));
                format!(
                    "unknown section [{key}]; expected one of: {}",
                    known.join(", ")
                )
            }
        };
        let kind = if KNOWN_SECTIONS.iter().any(|(s, _)| *s == key) {
            NotAvailable
        } else {
            RigErrorKind::Schema
        };
        cx.err(span, key, kind, msg);
    }
}

/// Every port section of the registry, read (each error with its place)
/// and resolved for the rig.
fn port_sections(cx: &mut Ctx<'_>, info: &RigInfo) -> Vec<Box<dyn PortSpec>> {
    let mut specs = Vec::new();
    for kind in REGISTRY {
        match kind.load(cx.loc.text, info) {
            Ok(Some(spec)) => specs.push(spec),
            Ok(None) => {}
            Err(SectionLoadError::Schema(e)) => {
                let e = cx.loc.toml_error(&e);
                cx.errors.push(e);
            }
            Err(SectionLoadError::Invalid(e)) => {
                let key = if e.key.is_empty() {
                    kind.section.to_string()
                } else {
                    format!("{}.{}", kind.section, e.key)
                };
                let span = super::error::value_span_of(cx.loc.text, &key)
                    .or_else(|| super::error::value_span_of(cx.loc.text, kind.section))
                    .unwrap_or(0..0);
                cx.err(span, key, EValue, e.message);
            }
        }
    }
    specs
}

fn rig_section(cx: &mut Ctx<'_>, file: &RigFile) -> Option<(String, f64, SchedConfig)> {
    let r = &file.rig;
    let mut ok = true;
    let name = r.name.get_ref().clone();
    if !is_valid_rig_name(&name) {
        cx.err(
            r.name.span(),
            "rig.name",
            EValue,
            format!(
                "{name:?} is not a valid rig name: use {}",
                actemu_core::RIG_NAME_RULE
            ),
        );
        ok = false;
    }
    let rate = *r.rate_hz.get_ref();
    let mut period_ns = 0;
    if !(rate.is_finite() && (1.0..=100_000.0).contains(&rate)) {
        cx.err(
            r.rate_hz.span(),
            "rig.rate_hz",
            EValue,
            format!("must be in 1..=100000 Hz (got {rate})"),
        );
        ok = false;
    } else {
        let p = 1e9 / rate;
        if p.fract() != 0.0 {
            cx.err(
                r.rate_hz.span(),
                "rig.rate_hz",
                EValue,
                format!("must give a whole number of nanoseconds per tick (1e9 / {rate} = {p}); e.g. 1000, 2000, 2500, 4000, 5000, 8000, 10000"),
            );
            ok = false;
        } else {
            period_ns = p as u64;
        }
    }
    let overrun = match r.overrun {
        Overrun::Skip => OverrunPolicy::Skip,
        Overrun::CatchUp => OverrunPolicy::CatchUp,
        Overrun::Halt => {
            let n = r.halt_after.as_ref().map_or(1, |h| *h.get_ref());
            if n == 0 {
                let span = r.halt_after.as_ref().map(|h| h.span()).unwrap_or(0..0);
                cx.err(span, "rig.halt_after", EValue, "must be >= 1 (got 0)");
                ok = false;
            }
            OverrunPolicy::HaltAfter(n.max(1))
        }
    };
    if r.overrun != Overrun::Halt
        && let Some(h) = &r.halt_after
    {
        cx.err(
            h.span(),
            "rig.halt_after",
            EValue,
            "only applies with overrun = \"halt\"",
        );
        ok = false;
    }
    let rt = &r.realtime;
    let priority = match &rt.priority {
        Some(p) if !(1..=99).contains(p.get_ref()) => {
            cx.err(
                p.span(),
                "rig.realtime.priority",
                EValue,
                format!(
                    "must be a SCHED_FIFO priority in 1..=99 (got {})",
                    p.get_ref()
                ),
            );
            ok = false;
            None
        }
        Some(p) => Some(*p.get_ref() as i32),
        None => None,
    };
    let cpu = match &rt.cpu {
        Some(c) if !(0..1024).contains(c.get_ref()) => {
            cx.err(
                c.span(),
                "rig.realtime.cpu",
                EValue,
                format!("must be a CPU index in 0..1024 (got {})", c.get_ref()),
            );
            ok = false;
            None
        }
        Some(c) => Some(*c.get_ref() as usize),
        None => None,
    };
    let cpu_latency_us = match &rt.cpu_latency_us {
        Some(l) if !(0..=i32::MAX as i64).contains(l.get_ref()) => {
            cx.err(
                l.span(),
                "rig.realtime.cpu_latency_us",
                EValue,
                format!(
                    "must be a latency in 0..={} µs (got {})",
                    i32::MAX,
                    l.get_ref()
                ),
            );
            ok = false;
            None
        }
        Some(l) => Some(*l.get_ref() as u32),
        None => None,
    };
    if !ok {
        return None;
    }
    let sched = SchedConfig {
        period_ns,
        priority,
        cpu,
        mlockall: rt.mlockall,
        overrun,
        cpu_latency_us,
    };
    Some((name, period_ns as f64 * 1e-9, sched))
}

fn log_section(cx: &mut Ctx<'_>, file: &RigFile, _rig_name: Option<&str>) -> LogConfig {
    #[cfg(feature = "mcap")]
    const DEFAULT_FORMAT: LogFormat = LogFormat::Mcap;
    #[cfg(not(feature = "mcap"))]
    const DEFAULT_FORMAT: LogFormat = LogFormat::Csv;
    let Some(s) = &file.log else {
        return LogConfig {
            enabled: false,
            path: None,
            format: DEFAULT_FORMAT,
            overwrite: false,
            #[cfg(feature = "mcap")]
            mcap: actemu_mcap::LogConfig::default(),
        };
    };
    let l = s.get_ref();
    let format = match &l.format {
        None => DEFAULT_FORMAT,
        Some(f) if f.get_ref() == "csv" => LogFormat::Csv,
        #[cfg(feature = "mcap")]
        Some(f) if f.get_ref() == "mcap" => LogFormat::Mcap,
        #[cfg(not(feature = "mcap"))]
        Some(f) if f.get_ref() == "mcap" => {
            cx.err(
                f.span(),
                "log.format",
                NotAvailable,
                "the mcap recorder is not available in this build (feature `mcap`); use format = \"csv\"",
            );
            LogFormat::Csv
        }
        Some(f) => {
            cx.err(
                f.span(),
                "log.format",
                EValue,
                format!("expected \"mcap\" or \"csv\", got {:?}", f.get_ref()),
            );
            DEFAULT_FORMAT
        }
    };
    let path = match &l.path {
        Some(p) if p.get_ref().is_empty() => {
            cx.err(p.span(), "log.path", EValue, "must not be empty");
            None
        }
        Some(p) => Some(PathBuf::from(p.get_ref())),
        None => None,
    };
    let overwrite = l.overwrite.as_ref().is_some_and(|o| *o.get_ref());
    #[cfg(feature = "mcap")]
    let mut mcap = mcap_log(cx, s, path.clone());
    #[cfg(feature = "mcap")]
    {
        mcap.overwrite = overwrite;
    }
    // Without the `mcap` feature the MCAP-only keys are read and ignored,
    // so the shipped rigs (MCAP by default) still load and log CSV.
    LogConfig {
        enabled: l.enabled,
        path,
        format,
        overwrite,
        #[cfg(feature = "mcap")]
        mcap,
    }
}

/// the MCAP keys of `[log]` into `actemu_mcap::LogConfig`,
/// checked by its `validate()`; an error points at the bad key's value
/// (or at `[log]` for a key not given).
#[cfg(feature = "mcap")]
fn mcap_log(
    cx: &mut Ctx<'_>,
    s: &Spanned<super::schema::LogSection>,
    path: Option<PathBuf>,
) -> actemu_mcap::LogConfig {
    use actemu_mcap::LogCompression;
    let l = s.get_ref();
    let mut c = actemu_mcap::LogConfig {
        enabled: l.enabled,
        path,
        ..Default::default()
    };
    if let Some(v) = &l.compression {
        c.compression = match v.get_ref().as_str() {
            "zstd" => LogCompression::Zstd,
            "lz4" => LogCompression::Lz4,
            "none" => LogCompression::None,
            other => {
                cx.err(
                    v.span(),
                    "log.compression",
                    EValue,
                    format!("expected \"zstd\", \"lz4\" or \"none\", got {other:?}"),
                );
                LogCompression::Zstd
            }
        };
    }
    let mut spans: Vec<(&'static str, Range<usize>)> = Vec::new();
    macro_rules! take {
        ($($key:ident),*) => {$(
            if let Some(v) = &l.$key {
                c.$key = *v.get_ref();
                spans.push((stringify!($key), v.span()));
            }
        )*};
    }
    take!(
        compression_level,
        chunk_size_bytes,
        joint_states_every,
        dynamic_joint_states_every,
        commands_every,
        load_torque_every,
        timing_every,
        buffer_s
    );
    if let Err(e) = c.validate() {
        let span = spans
            .iter()
            .find(|(k, _)| *k == e.key)
            .map_or(s.span(), |(_, sp)| sp.clone());
        cx.err(
            span,
            format!("log.{}", e.key),
            EValue,
            format!("{} (got {})", e.expected, e.got),
        );
    }
    c
}

fn actuator(
    cx: &mut Ctx<'_>,
    prefix: &str,
    a: &ActuatorSection,
    dt_s: f64,
) -> Option<LoadedActuator> {
    let n_err = cx.errors.len();
    let model = model(cx, prefix, &a.model, a.name.get_ref());
    let config = channel_config(cx, prefix, a, dt_s);
    let model = model?;
    let stable = match model.require_stable() {
        Ok(()) => true,
        Err(e) if !a.allow_unstable => {
            cx.err(
                a.model.span(),
                format!("{prefix}model"),
                EModel,
                format!("{e}; set allow_unstable = true on this actuator to run it anyway"),
            );
            false
        }
        Err(_) => false,
    };
    let nominal = model.ss.discretize(dt_s);
    let float = model.float_ss.discretize(dt_s);
    let plant = match (nominal, float) {
        (Ok(nominal), Ok(float)) => Some(PlantSpec {
            nominal,
            float: Some(float),
            delta_state: model.delta_state,
            delta_dot_state: model.delta_dot_state,
        }),
        (Err(e), _) | (_, Err(e)) => {
            cx.err(
                a.model.span(),
                format!("{prefix}model"),
                EModel,
                format!(
                    "cannot discretize {:?} at dt = {dt_s} s: {e}",
                    model.title()
                ),
            );
            None
        }
    };
    let physical = physical_mode(cx, prefix, a, &model, dt_s);
    if cx.errors.len() > n_err {
        return None;
    }
    let mut config = config?;
    config.name = a.name.get_ref().clone();
    Some(LoadedActuator {
        name: a.name.get_ref().clone(),
        model,
        plant: plant?,
        config,
        stable,
        physical: physical?,
    })
}

/// `mode` and `[actuator.physical]`: `Some(None)` for the linear mode,
/// `Some(Some(nl))` for the physical one with its plants built (nominal
/// and float) through [`super::physical_plant`]; `None` after an error.
/// A `physical` table on a linear channel is an error: it would silently
/// do nothing.
fn physical_mode(
    cx: &mut Ctx<'_>,
    prefix: &str,
    a: &ActuatorSection,
    model: &ActuatorModel,
    dt_s: f64,
) -> Option<Option<actemu_core::Nonlinearities>> {
    let mode = a.mode.as_ref().map_or(ModeName::Linear, |m| *m.get_ref());
    let table = a.physical.as_ref();
    if mode == ModeName::Linear {
        if let Some(t) = table {
            cx.err(
                t.span(),
                format!("{prefix}physical"),
                EValue,
                "the physical table needs mode = \"physical\" on this actuator (the mode is linear)",
            );
            return None;
        }
        return Some(None);
    }
    let mut nl = actemu_core::Nonlinearities::default();
    let mut ok = true;
    for (k, v) in table.map(|t| t.get_ref().iter()).into_iter().flatten() {
        let key = format!("{prefix}physical.{}", k.get_ref());
        let Some(x) = cx.finite(&key, v) else {
            ok = false;
            continue;
        };
        if let Err(e) = nl.set(k.get_ref(), x) {
            cx.err(k.span(), key, RigErrorKind::Schema, e.to_string());
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    match super::physical::physical_spec(model, dt_s, &nl) {
        Ok(_) => Some(Some(nl)),
        Err(e) => {
            // A parameter's error points at its key (or at the table, or
            // the mode, when the file leaves it at its default).
            let field = match &e {
                actemu_core::NonlinearError::Parameter { field, .. } => Some(*field),
                _ => None,
            };
            let at_key = field
                .and_then(|f| table.and_then(|t| t.get_ref().keys().find(|k| k.get_ref() == f)));
            let (span, key) = match (at_key, field, table, &a.mode) {
                (Some(k), Some(f), _, _) => (k.span(), format!("{prefix}physical.{f}")),
                (None, Some(f), Some(t), _) => (t.span(), format!("{prefix}physical.{f}")),
                (_, _, _, Some(m)) => (m.span(), format!("{prefix}mode")),
                _ => (a.model.span(), format!("{prefix}mode")),
            };
            cx.err(
                span,
                key,
                EValue,
                format!("physical mode of {:?}: {e}", model.title()),
            );
            None
        }
    }
}

fn model(
    cx: &mut Ctx<'_>,
    prefix: &str,
    m: &Spanned<ModelTable>,
    actuator_name: &str,
) -> Option<ActuatorModel> {
    let key = format!("{prefix}model");
    let table = m.get_ref();
    let get = |k: &str| table.iter().find(|(kk, _)| kk.get_ref() == k);
    let string = |cx: &mut Ctx<'_>, k: &str| -> Option<Spanned<String>> {
        let (_, v) = get(k)?;
        match v.get_ref() {
            ModelValue::Str(s) => Some(Spanned::new(v.span(), s.clone())),
            _ => {
                cx.err(
                    v.span(),
                    format!("{key}.{k}"),
                    RigErrorKind::Schema,
                    "expected a string",
                );
                None
            }
        }
    };
    let file = string(cx, "file");
    let title = string(cx, "title");
    let ty = string(cx, "type");
    if let Some(file) = file {
        for (k, v) in table {
            if !matches!(k.get_ref().as_str(), "file" | "title") {
                cx.err(k.span(), format!("{key}.{}", k.get_ref()), RigErrorKind::Schema, format!("unknown key `{}` for a model read from a file, expected `file` and `title` (inline parameters need `type` instead of `file`)", k.get_ref()));
                let _ = v;
            }
        }
        let Some(title) = title else {
            cx.err(
                m.span(),
                format!("{key}.title"),
                RigErrorKind::Schema,
                "missing key `title` (the data set title in the .Inp file)",
            );
            return None;
        };
        let path = cx.dir.join(file.get_ref());
        let inp = cx
            .inp_cache
            .entry(path.clone())
            .or_insert_with(|| read_inp(&path).map_err(|e| e.to_string()))
            .clone();
        let inp = match inp {
            Ok(f) => f,
            Err(e) => {
                cx.err(
                    file.span(),
                    format!("{key}.file"),
                    EModel,
                    format!("cannot read the model file {}: {e}", path.display()),
                );
                return None;
            }
        };
        let Some(data) = inp.get(title.get_ref()) else {
            let titles: Vec<String> = inp.titles().iter().map(|t| format!("{t:?}")).collect();
            cx.err(
                title.span(),
                format!("{key}.title"),
                EModel,
                format!(
                    "no data set titled {:?} in {}; expected one of: {}",
                    title.get_ref(),
                    path.display(),
                    titles.join(", ")
                ),
            );
            return None;
        };
        return match data.build() {
            Ok(m) => Some(m),
            Err(e) => {
                cx.err(
                    title.span(),
                    format!("{key}.title"),
                    EModel,
                    format!("invalid data set: {e}"),
                );
                None
            }
        };
    }
    let Some(ty) = ty else {
        cx.err(m.span(), key.clone(), RigErrorKind::Schema, "missing key: give `file` + `title` (a data set of a Flixan .Inp file) or `type` + the parameters (inline)");
        return None;
    };
    let ids: Vec<&str> = ActuatorKind::ALL.iter().map(|k| k.id()).collect();
    let Some(kind) = ActuatorKind::from_id(ty.get_ref()) else {
        cx.err(
            ty.span(),
            format!("{key}.type"),
            RigErrorKind::Schema,
            format!(
                "unknown model type {:?}, expected one of {}",
                ty.get_ref(),
                ids.join(", ")
            ),
        );
        return None;
    };
    let specs = kind.specs();
    let mut values = vec![f64::NAN; specs.len()];
    let mut seen = vec![false; specs.len()];
    let mut compensator = Compensator::None;
    let mut comp_span = None;
    let mut ok = true;
    for (k, v) in table {
        let name = k.get_ref().as_str();
        if matches!(name, "type" | "title") {
            continue;
        }
        if name == "compensator" {
            comp_span = Some(v.span());
            match v.get_ref() {
                ModelValue::Row(row) => match compensator_from_row(row) {
                    Ok(c) => compensator = c,
                    Err(msg) => {
                        cx.err(v.span(), format!("{key}.compensator"), EValue, msg);
                        ok = false;
                    }
                },
                _ => {
                    cx.err(v.span(), format!("{key}.compensator"), RigErrorKind::Schema, "expected the Flixan C(s) row as an array: [0], [1, tau_n, tau_d] or [2, zeta_n, wn, zeta_d, wd]");
                    ok = false;
                }
            }
            continue;
        }
        match specs.iter().position(|s| s.field == name) {
            Some(i) => match v.get_ref() {
                ModelValue::Num(x) => {
                    values[i] = *x;
                    seen[i] = true;
                }
                _ => {
                    cx.err(
                        v.span(),
                        format!("{key}.{name}"),
                        RigErrorKind::Schema,
                        format!(
                            "expected a number ({}, {})",
                            specs[i].description, specs[i].units
                        ),
                    );
                    ok = false;
                }
            },
            None => {
                let fields: Vec<&str> = specs.iter().map(|s| s.field).collect();
                cx.err(k.span(), format!("{key}.{name}"), RigErrorKind::Schema, format!("unknown key `{name}` for a {} model, expected one of: type, title, compensator, {}", kind.id(), fields.join(", ")));
                ok = false;
            }
        }
    }
    for (i, s) in specs.iter().enumerate() {
        if !seen[i] {
            cx.err(
                m.span(),
                format!("{key}.{}", s.field),
                RigErrorKind::Schema,
                format!(
                    "missing key `{}` ({}: {}, {})",
                    s.field, s.symbol, s.description, s.units
                ),
            );
            ok = false;
        }
    }
    if !ok {
        return None;
    }
    let params = ActuatorParams::from_values(kind, &values).expect("one value per spec");
    let data = ActuatorData {
        title: title.map_or_else(|| actuator_name.to_string(), |t| t.get_ref().clone()),
        comments: Vec::new(),
        params,
        compensator,
        source: None,
    };
    match data.build() {
        Ok(m) => Some(m),
        Err(e) => {
            // Point at the offending parameter (its key is the symbol in lower case).
            let what = e.what.to_lowercase();
            let span = if what.starts_with("c(s)") {
                comp_span.unwrap_or(m.span())
            } else {
                get(&what).map(|(k, _)| k.span()).unwrap_or(m.span())
            };
            let field = if what.starts_with("c(s)") {
                "compensator".to_string()
            } else {
                what
            };
            cx.err(
                span,
                format!("{key}.{field}"),
                EValue,
                format!("{} {} (got {})", e.what, e.expectation, e.value),
            );
            None
        }
    }
}

/// The Flixan C(s) row: `[0]`, `[1, τn, τd]`, `[2, ζn, ωn, ζd, ωd]`.
fn compensator_from_row(row: &[f64]) -> Result<Compensator, String> {
    match row {
        [o] if *o == 0.0 => Ok(Compensator::None),
        [o, tau_n_s, tau_d_s] if *o == 1.0 => Ok(Compensator::FirstOrder {
            tau_n_s: *tau_n_s,
            tau_d_s: *tau_d_s,
        }),
        [o, zeta_n, wn_rad_s, zeta_d, wd_rad_s] if *o == 2.0 => Ok(Compensator::SecondOrder {
            zeta_n: *zeta_n,
            wn_rad_s: *wn_rad_s,
            zeta_d: *zeta_d,
            wd_rad_s: *wd_rad_s,
        }),
        _ => Err(format!(
            "expected [0], [1, tau_n, tau_d] or [2, zeta_n, wn, zeta_d, wd] (got {row:?})"
        )),
    }
}

fn range(cx: &mut Ctx<'_>, key: &str, r: &Spanned<RangeSection>) -> Option<(f64, f64)> {
    let s = r.get_ref();
    let p = format!("{key}.");
    let min = cx.angle(&p, ("min_rad", &s.min_rad), ("min_deg", &s.min_deg));
    let max = cx.angle(&p, ("max_rad", &s.max_rad), ("max_deg", &s.max_deg));
    match (min, max) {
        (Some((lo, _, lo_key)), Some((hi, hi_span, hi_key))) => {
            if hi <= lo {
                cx.err(
                    hi_span,
                    hi_key,
                    EValue,
                    format!("must be greater than {lo_key} ({hi} rad <= {lo} rad)"),
                );
                None
            } else {
                Some((lo, hi))
            }
        }
        (lo, hi) => {
            if lo.is_none() && s.min_rad.is_none() && s.min_deg.is_none() {
                cx.err(
                    r.span(),
                    format!("{key}.min_rad"),
                    RigErrorKind::Schema,
                    "missing key `min_rad` (or `min_deg`)",
                );
            }
            if hi.is_none() && s.max_rad.is_none() && s.max_deg.is_none() {
                cx.err(
                    r.span(),
                    format!("{key}.max_rad"),
                    RigErrorKind::Schema,
                    "missing key `max_rad` (or `max_deg`)",
                );
            }
            None
        }
    }
}

fn positive(cx: &mut Ctx<'_>, v: Option<(f64, Range<usize>, String)>) -> Option<f64> {
    let (x, span, key) = v?;
    if x > 0.0 {
        Some(x)
    } else {
        cx.err(span, key, EValue, format!("must be > 0 (got {x})"));
        None
    }
}

fn rate(cx: &mut Ctx<'_>, key: &str, r: &Spanned<RateSection>) -> Option<RateLimit> {
    let s = r.get_ref();
    let p = format!("{key}.");
    let both = cx.angle(&p, ("rad_s", &s.rad_s), ("deg_s", &s.deg_s));
    let up = cx.angle(&p, ("up_rad_s", &s.up_rad_s), ("up_deg_s", &s.up_deg_s));
    let down = cx.angle(
        &p,
        ("down_rad_s", &s.down_rad_s),
        ("down_deg_s", &s.down_deg_s),
    );
    match (both, up, down) {
        (Some(b), None, None) => {
            let v = positive(cx, Some(b))?;
            Some(RateLimit {
                up_rad_s: v,
                down_rad_s: v,
            })
        }
        (None, Some(u), Some(d)) => {
            let u = positive(cx, Some(u));
            let d = positive(cx, Some(d));
            Some(RateLimit {
                up_rad_s: u?,
                down_rad_s: d?,
            })
        }
        (Some(_), _, _) => {
            cx.err(
                r.span(),
                key,
                EValue,
                "give either rad_s (both directions) or up_rad_s + down_rad_s, not both",
            );
            None
        }
        (None, None, None)
            if s.rad_s.is_none()
                && s.deg_s.is_none()
                && s.up_rad_s.is_none()
                && s.up_deg_s.is_none()
                && s.down_rad_s.is_none()
                && s.down_deg_s.is_none() =>
        {
            cx.err(
                r.span(),
                format!("{key}.rad_s"),
                RigErrorKind::Schema,
                "missing key `rad_s` (or `deg_s`, or `up_rad_s` + `down_rad_s`)",
            );
            None
        }
        (None, u, d) => {
            if u.is_none() && s.up_rad_s.is_none() && s.up_deg_s.is_none() {
                cx.err(r.span(), format!("{key}.up_rad_s"), RigErrorKind::Schema, "missing key `up_rad_s` (or `up_deg_s`): an asymmetric rate limit needs both directions");
            }
            if d.is_none() && s.down_rad_s.is_none() && s.down_deg_s.is_none() {
                cx.err(r.span(), format!("{key}.down_rad_s"), RigErrorKind::Schema, "missing key `down_rad_s` (or `down_deg_s`): an asymmetric rate limit needs both directions");
            }
            None
        }
    }
}

fn width(cx: &mut Ctx<'_>, key: &str, w: &Spanned<WidthSection>) -> Option<f64> {
    let s = w.get_ref();
    let p = format!("{key}.");
    match cx.angle(&p, ("width_rad", &s.width_rad), ("width_deg", &s.width_deg)) {
        Some((x, span, k)) if x < 0.0 => {
            cx.err(span, k, EValue, format!("must be >= 0 (got {x})"));
            None
        }
        Some((x, _, _)) => Some(x),
        None => {
            if s.width_rad.is_none() && s.width_deg.is_none() {
                cx.err(
                    w.span(),
                    format!("{key}.width_rad"),
                    RigErrorKind::Schema,
                    "missing key `width_rad` (or `width_deg`)",
                );
            }
            None
        }
    }
}

fn sensor_stage(
    cx: &mut Ctx<'_>,
    key: &str,
    s: &Option<Spanned<SensorStageSection>>,
) -> SensorStage {
    let Some(s) = s else {
        return SensorStage::default();
    };
    let s = s.get_ref();
    let mut out = SensorStage::default();
    if let Some(b) = &s.bias {
        out.bias = cx.finite(&format!("{key}.bias"), b).unwrap_or(0.0);
    }
    for (field, v, slot) in [
        ("noise_std", &s.noise_std, &mut out.noise_std),
        ("quantum", &s.quantum, &mut out.quantum),
    ] {
        if let Some(v) = v {
            let x = *v.get_ref();
            if x.is_finite() && x >= 0.0 {
                *slot = x;
            } else {
                cx.err(
                    v.span(),
                    format!("{key}.{field}"),
                    EValue,
                    format!("must be finite and >= 0 (got {x})"),
                );
            }
        }
    }
    out
}

fn channel_config(
    cx: &mut Ctx<'_>,
    prefix: &str,
    a: &ActuatorSection,
    dt_s: f64,
) -> Option<ChannelConfig> {
    let n_err = cx.errors.len();
    let mut c = ChannelConfig::default();
    if let Some((v, _, _)) = cx.angle(
        prefix,
        ("initial_cmd_rad", &a.initial_cmd_rad),
        ("initial_cmd_deg", &a.initial_cmd_deg),
    ) {
        c.initial_cmd_rad = v;
    }
    if let Some((v, _, _)) = cx.angle(prefix, ("bias_rad", &a.bias_rad), ("bias_deg", &a.bias_deg))
    {
        c.bias_rad = v;
    }
    if let Some(l) = &a.limits {
        c.position_limits = range(cx, &format!("{prefix}limits"), l)
            .map(|(min_rad, max_rad)| PositionLimits { min_rad, max_rad });
    }
    if let Some(s) = &a.stops {
        c.stops = range(cx, &format!("{prefix}stops"), s)
            .map(|(min_rad, max_rad)| Stops { min_rad, max_rad });
    }
    if let Some(r) = &a.rate_limit {
        c.rate_limit = rate(cx, &format!("{prefix}rate_limit"), r);
    }
    if let Some(w) = &a.deadband {
        c.deadband =
            width(cx, &format!("{prefix}deadband"), w).map(|width_rad| Deadband { width_rad });
    }
    if let Some(w) = &a.hysteresis {
        c.hysteresis =
            width(cx, &format!("{prefix}hysteresis"), w).map(|width_rad| Hysteresis { width_rad });
    }
    c.delay = TransportDelay {
        ticks: a.delay.ticks,
        max_extra_ticks: a.delay.max_extra_ticks,
    };
    c.sensor = Sensor {
        delta: sensor_stage(cx, &format!("{prefix}sensor.delta"), &a.sensor.delta),
        delta_dot: sensor_stage(
            cx,
            &format!("{prefix}sensor.delta_dot"),
            &a.sensor.delta_dot,
        ),
        delta_ddot: sensor_stage(
            cx,
            &format!("{prefix}sensor.delta_ddot"),
            &a.sensor.delta_ddot,
        ),
    };
    if let Some(t) = &a.timeout {
        let key = format!("{prefix}timeout");
        let s = t.get_ref();
        let after = *s.after_s.get_ref();
        if !(after.is_finite() && after > 0.0) {
            cx.err(
                s.after_s.span(),
                format!("{key}.after_s"),
                EValue,
                format!("must be finite and > 0 s (got {after})"),
            );
        }
        let neutral = cx.angle(
            &format!("{key}."),
            ("neutral_rad", &s.neutral_rad),
            ("neutral_deg", &s.neutral_deg),
        );
        let action = match *s.action.get_ref() {
            TimeoutActionName::Hold | TimeoutActionName::Float if neutral.is_some() => {
                let (_, span, k) = neutral.clone().expect("checked");
                cx.err(span, k, EValue, "only applies with action = \"neutral\"");
                TimeoutAction::Hold
            }
            TimeoutActionName::Hold => TimeoutAction::Hold,
            TimeoutActionName::Float => TimeoutAction::Float,
            TimeoutActionName::Neutral => {
                if c.rate_limit.is_none() && a.rate_limit.is_none() {
                    cx.err(s.action.span(), format!("{key}.action"), EValue, "\"neutral\" needs a [rate_limit] on this actuator (the command moves to neutral at the rate limit)");
                }
                TimeoutAction::Neutral {
                    position_rad: neutral.map_or(0.0, |n| n.0),
                }
            }
        };
        c.timeout = Some(CommandTimeout {
            after_s: after,
            action,
        });
    }
    for (i, f) in a.failures.iter().enumerate() {
        let key = format!("{prefix}failure[{i}]");
        if let Some(sf) = failure(cx, &key, f, &c, a, dt_s) {
            c.failures.push(sf);
        }
    }
    if cx.errors.len() > n_err {
        return None;
    }
    // The core's rules and bounds (`ChannelConfig::validate`, the one check
    // a log's recorded config passes too), pointed at the key that broke one.
    if let Err(e) = c.validate(dt_s) {
        config_error(cx, prefix, a, &e);
        return None;
    }
    Some(c)
}

/// Reports a core [`actemu_core::ConfigError`] at the rig-file key it came
/// from (the `_deg` spelling if that is the one written), else at the
/// actuator's name.
fn config_error(cx: &mut Ctx<'_>, prefix: &str, a: &ActuatorSection, e: &actemu_core::ConfigError) {
    let field = match e.index {
        Some(i) => format!("failure[{i}].{}", e.field.trim_start_matches("failure.")),
        None => e.field.replacen("position_limits.", "limits.", 1).replacen(
            "timeout.action.position_rad",
            "timeout.neutral_rad",
            1,
        ),
    };
    let mut candidates = vec![field.clone(), field.replace("_rad", "_deg")];
    if field == "delay.ticks" {
        let extra = "delay.max_extra_ticks".to_string();
        if a.delay.max_extra_ticks > a.delay.ticks {
            candidates.insert(0, extra);
        } else {
            candidates.push(extra);
        }
    }
    if field.starts_with("rate_limit.") {
        candidates.extend(["rate_limit.rad_s".into(), "rate_limit.deg_s".into()]);
    }
    let found = candidates.iter().find_map(|k| {
        let key = format!("{prefix}{k}");
        super::error::value_span_of(cx.loc.text, &key).map(|span| (key, span))
    });
    let (key, span) = found.unwrap_or_else(|| (format!("{prefix}{field}"), a.name.span()));
    let message = if key.contains("_deg") && !e.value.is_nan() {
        format!(
            "{} rad (got {} deg = {} rad)",
            e.expectation(),
            display_number(e.value.to_degrees()),
            display_number(e.value)
        )
    } else {
        e.detail()
    };
    cx.err(span, key, EValue, message);
}

fn failure(
    cx: &mut Ctx<'_>,
    key: &str,
    f: &Spanned<FailureSection>,
    c: &ChannelConfig,
    a: &ActuatorSection,
    dt_s: f64,
) -> Option<ScheduledFailure> {
    let s = f.get_ref();
    let kind = s.kind.get_ref().0;
    let n_err = cx.errors.len();
    // Which parameter keys each kind takes.
    let params: [(&str, Option<Range<usize>>); 7] = [
        ("direction", s.direction.as_ref().map(|v| v.span())),
        ("rate_rad_s", s.rate_rad_s.as_ref().map(|v| v.span())),
        ("amplitude_rad", s.amplitude_rad.as_ref().map(|v| v.span())),
        ("frequency_hz", s.frequency_hz.as_ref().map(|v| v.span())),
        ("extra_ticks", s.extra_ticks.as_ref().map(|v| v.span())),
        (
            "start_probability",
            s.start_probability.as_ref().map(|v| v.span()),
        ),
        ("min_ticks", s.min_ticks.as_ref().map(|v| v.span())),
    ];
    let mut params = params.to_vec();
    params.push(("max_ticks", s.max_ticks.as_ref().map(|v| v.span())));
    let (kind_name, allowed) = (kind.as_str(), kind.parameters());
    for (name, span) in &params {
        if let Some(span) = span
            && !allowed.contains(name)
        {
            let expected = if allowed.is_empty() {
                "none".to_string()
            } else {
                allowed.join(", ")
            };
            cx.err(
                span.clone(),
                format!("{key}.{name}"),
                EValue,
                format!("is not a parameter of a {kind_name} failure (its parameters: {expected})"),
            );
        }
    }
    for name in allowed {
        if params.iter().any(|(n, s)| n == name && s.is_none()) {
            cx.err(
                f.span(),
                format!("{key}.{name}"),
                RigErrorKind::Schema,
                format!(
                    "missing key `{name}` (a {kind_name} failure needs: {})",
                    allowed.join(", ")
                ),
            );
        }
    }
    let trigger = |cx: &mut Ctx<'_>,
                   which: &str,
                   t: &Option<Spanned<f64>>,
                   k: &Option<Spanned<u64>>|
     -> Option<Trigger> {
        match (t, k) {
            (Some(_), Some(k)) => {
                cx.err(
                    k.span(),
                    format!("{key}.{which}_tick"),
                    EValue,
                    format!("give either {which}_s or {which}_tick, not both"),
                );
                None
            }
            (Some(t), None) => {
                let v = *t.get_ref();
                if v.is_finite() && v >= 0.0 {
                    Some(Trigger::TimeS(v))
                } else {
                    cx.err(
                        t.span(),
                        format!("{key}.{which}_s"),
                        EValue,
                        format!("must be finite and >= 0 s (got {v})"),
                    );
                    None
                }
            }
            (None, Some(k)) => Some(Trigger::Tick(*k.get_ref())),
            (None, None) => None,
        }
    };
    let start = trigger(cx, "start", &s.start_s, &s.start_tick);
    if start.is_none() && s.start_s.is_none() && s.start_tick.is_none() {
        cx.err(
            f.span(),
            format!("{key}.start_s"),
            RigErrorKind::Schema,
            "missing key `start_s` (or `start_tick`)",
        );
    }
    let end = trigger(cx, "end", &s.end_s, &s.end_tick);
    if let (Some(st), Some(en)) = (start, end)
        && en.tick(dt_s) <= st.tick(dt_s)
    {
        let span = s
            .end_s
            .as_ref()
            .map(|v| v.span())
            .or(s.end_tick.as_ref().map(|v| v.span()))
            .unwrap_or(f.span());
        cx.err(
            span,
            format!("{key}.end"),
            EValue,
            format!(
                "must be after the start (end tick {} <= start tick {})",
                en.tick(dt_s),
                st.tick(dt_s)
            ),
        );
    }
    if cx.errors.len() > n_err {
        return None;
    }
    let num = |v: &Option<Spanned<f64>>| v.as_ref().map_or(0.0, |v| *v.get_ref());
    let int = |v: &Option<Spanned<u32>>| v.as_ref().map_or(0, |v| *v.get_ref());
    let failure = match kind {
        FailureKind::Stuck => Failure::Stuck,
        FailureKind::Float => Failure::Float,
        FailureKind::Hardover => {
            if c.stops.is_none()
                && c.position_limits.is_none()
                && a.stops.is_none()
                && a.limits.is_none()
            {
                cx.err(s.kind.span(), format!("{key}.kind"), EValue, "a hardover failure needs [stops] or [limits] on this actuator (it drives to the stop)");
                return None;
            }
            Failure::Hardover(
                s.direction
                    .as_ref()
                    .map_or(HardoverDir::Max, |d| d.get_ref().0),
            )
        }
        FailureKind::Drift => Failure::Drift {
            rate_rad_s: num(&s.rate_rad_s),
        },
        FailureKind::Oscillatory => Failure::Oscillatory {
            amplitude_rad: num(&s.amplitude_rad),
            frequency_hz: num(&s.frequency_hz),
        },
        FailureKind::Delayed => {
            let extra = int(&s.extra_ticks);
            if extra > c.delay.max_extra_ticks {
                cx.err(
                    s.extra_ticks.as_ref().map(|v| v.span()).unwrap_or(f.span()),
                    format!("{key}.extra_ticks"),
                    EValue,
                    format!("must be <= delay.max_extra_ticks = {} (got {extra}); raise [delay] max_extra_ticks to reserve room", c.delay.max_extra_ticks),
                );
                return None;
            }
            Failure::Delayed { extra_ticks: extra }
        }
        FailureKind::Intermittent => Failure::Intermittent {
            start_probability: num(&s.start_probability),
            min_ticks: int(&s.min_ticks),
            max_ticks: int(&s.max_ticks),
        },
    };
    // The channel's bounds (Nyquist, reach) need its stops and limits,
    // which are resolved before its failures.
    if let Err(e) = failure.validate_within(&ChannelBounds::of(c, dt_s)) {
        let span = params
            .iter()
            .find(|(n, _)| *n == e.field)
            .and_then(|(_, s)| s.clone())
            .unwrap_or(f.span());
        cx.err(span, format!("{key}.{}", e.field), EValue, e.detail());
        return None;
    }
    Some(ScheduledFailure {
        failure,
        start: start?,
        end,
    })
}
