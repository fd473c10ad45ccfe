//! Scenario files (`run --scenario FILE`, `sim --scenario FILE`): a
//! timeline of failure requests, limit changes and command overrides for one rig, each at
//! a time, at a tick, or on a condition of the outputs, read with the same
//! spanned errors as the rig file (`file:line:col: key: message`) and
//! compiled into an [`actemu_core::scenario::Scenario`] that the tick runs.
//!
//! ```toml
//! [[action]]
//! t_s = 0.5                       # or: tick = 500
//! override = { actuator = "elevon_lo", cmd_deg = 5.0 }
//!
//! [[action]]
//! when = { actuator = "elevon_lo", abs_delta_deg_gt = 2.0 }
//! fail = "elevon_lo stuck"        # the failure request syntax
//!
//! [[action]]
//! t_s = 1.5
//! release = "elevon_lo"
//!
//! [[action]]
//! t_s = 2.0
//! limits = { actuator = "elevon_li", rate_deg_s = 5.0, min_deg = -10.0, max_deg = 10.0 }
//! ```
//!
//! Each `[[action]]` has exactly one trigger (`t_s`, `tick` or `when`) and
//! exactly one effect (`fail`, `override`, `release` or `limits`); an optional `name`
//! labels its log event.

use std::path::{Path, PathBuf};

use actemu_core::scenario::{Condition, Effect, Scenario, ScenarioAction, ScenarioEvent, When};
use actemu_core::{FailureRequest, LimitKey, LimitsRequest, LimitsRequestError, Trigger};
use serde::Deserialize;
use toml::Spanned;

use crate::rig::{LoadedRig, Locator, RigError, RigErrorKind, RigErrors};

/// A scenario file as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    #[serde(default, rename = "action")]
    actions: Vec<Spanned<ActionSection>>,
}

/// `[[action]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActionSection {
    name: Option<String>,
    t_s: Option<Spanned<f64>>,
    tick: Option<Spanned<u64>>,
    when: Option<Spanned<WhenSection>>,
    fail: Option<Spanned<String>>,
    #[serde(rename = "override")]
    override_: Option<Spanned<OverrideSection>>,
    release: Option<Spanned<String>>,
    limits: Option<Spanned<LimitsSection>>,
}

/// `action.limits`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitsSection {
    actuator: Spanned<String>,
    rate_rad_s: Option<Spanned<f64>>,
    rate_deg_s: Option<Spanned<f64>>,
    min_rad: Option<Spanned<f64>>,
    min_deg: Option<Spanned<f64>>,
    max_rad: Option<Spanned<f64>>,
    max_deg: Option<Spanned<f64>>,
}

/// `action.when`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WhenSection {
    actuator: Spanned<String>,
    abs_delta_rad_gt: Option<Spanned<f64>>,
    abs_delta_deg_gt: Option<Spanned<f64>>,
}

/// `action.override`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct OverrideSection {
    actuator: Spanned<String>,
    cmd_rad: Option<Spanned<f64>>,
    cmd_deg: Option<Spanned<f64>>,
    load: Option<Spanned<f64>>,
}

/// A scenario file read and checked against its rig.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The file.
    pub path: PathBuf,
    /// Its text, as read.
    pub text: String,
    /// The actions, in file order.
    pub actions: Vec<ScenarioAction>,
    /// One line per action, for its log event and the run's banner:
    /// `action[2] "jam" when |elevon_lo.delta| > 0.0349066 rad: fail elevon_lo stuck`.
    pub descriptions: Vec<String>,
}

impl LoadedScenario {
    /// The compiled scenario, fresh (nothing applied yet), for one run.
    pub fn compile(&self, n_channels: usize) -> Scenario {
        Scenario::new(self.actions.clone(), n_channels)
            .expect("channels were checked when the scenario was loaded")
    }

    /// The log event of an action that took effect: kind
    /// `scenario_action`, detail its description, data
    /// `{"action": i, "tick": k}`.
    pub fn event(&self, e: ScenarioEvent) -> (String, String) {
        let detail = self
            .descriptions
            .get(e.action as usize)
            .cloned()
            .unwrap_or_default();
        let data = format!("{{\"action\":{},\"tick\":{}}}", e.action, e.tick);
        (detail, data)
    }
}

/// The event kind of a scenario action in the MCAP log.
pub const EVENT_KIND: &str = "scenario_action";

/// Reads the scenario file `path` for `rig`.
pub fn load(path: &Path, rig: &LoadedRig) -> Result<LoadedScenario, RigErrors> {
    let text = actemu_models::read_input_file(path).map_err(|e| {
        RigErrors(vec![RigError {
            path: path.to_path_buf(),
            line: 0,
            col: 0,
            key: String::new(),
            kind: RigErrorKind::Io,
            message: format!("cannot read the scenario file: {e}"),
        }])
    })?;
    parse(path, &text, rig)
}

/// Checks scenario-file `text` (named `path` in errors) against `rig`.
pub fn parse(path: &Path, text: &str, rig: &LoadedRig) -> Result<LoadedScenario, RigErrors> {
    let loc = Locator { path, text };
    let file: ScenarioFile =
        toml::from_str(text).map_err(|e| RigErrors(vec![loc.toml_error(&e)]))?;
    let names = rig.names();
    let mut errors = Vec::new();
    let mut actions = Vec::new();
    let mut descriptions = Vec::new();
    for (i, a) in file.actions.iter().enumerate() {
        let key = format!("action[{i}]");
        macro_rules! err {
            ($span:expr, $k:expr, $kind:expr, $msg:expr $(,)?) => {
                errors.push(loc.error($span, $k, $kind, $msg))
            };
        }
        let s = a.get_ref();
        let channel_of = |n: &Spanned<String>| names.iter().position(|x| x == n.get_ref());
        let unknown = |n: &Spanned<String>| {
            format!(
                "unknown actuator {:?} (the rig has {})",
                n.get_ref(),
                names.join(", ")
            )
        };
        // The trigger.
        let n_triggers = s.t_s.is_some() as u8 + s.tick.is_some() as u8 + s.when.is_some() as u8;
        let mut when = None;
        let mut when_text = String::new();
        if n_triggers != 1 {
            err!(
                a.span(),
                key.clone(),
                RigErrorKind::Schema,
                format!(
                    "an action needs exactly one of `t_s`, `tick` or `when` (got {n_triggers})"
                ),
            );
        } else if let Some(t) = &s.t_s {
            let v = *t.get_ref();
            if v.is_finite() && v >= 0.0 {
                let k = Trigger::TimeS(v).tick(rig.dt_s);
                when = Some(When::Tick(k));
                when_text = format!("at t = {v} s (tick {k})");
            } else {
                err!(
                    t.span(),
                    format!("{key}.t_s"),
                    RigErrorKind::Value,
                    format!("must be a finite time >= 0 s (got {v})"),
                );
            }
        } else if let Some(k) = &s.tick {
            when = Some(When::Tick(*k.get_ref()));
            when_text = format!("at tick {}", k.get_ref());
        } else if let Some(w) = &s.when {
            let w_ref = w.get_ref();
            let ch = channel_of(&w_ref.actuator);
            if ch.is_none() {
                err!(
                    w_ref.actuator.span(),
                    format!("{key}.when.actuator"),
                    RigErrorKind::Value,
                    unknown(&w_ref.actuator),
                );
            }
            let thr = match (&w_ref.abs_delta_rad_gt, &w_ref.abs_delta_deg_gt) {
                (Some(r), None) => Some((*r.get_ref(), r.span(), "abs_delta_rad_gt")),
                (None, Some(d)) => Some((d.get_ref().to_radians(), d.span(), "abs_delta_deg_gt")),
                (None, None) => {
                    err!(
                        w.span(),
                        format!("{key}.when.abs_delta_rad_gt"),
                        RigErrorKind::Schema,
                        "missing key `abs_delta_rad_gt` (or `abs_delta_deg_gt`)",
                    );
                    None
                }
                (Some(_), Some(d)) => {
                    err!(
                        d.span(),
                        format!("{key}.when.abs_delta_deg_gt"),
                        RigErrorKind::Value,
                        "give `abs_delta_rad_gt` or `abs_delta_deg_gt`, not both",
                    );
                    None
                }
            };
            match thr {
                Some((rad, span, field)) if !(rad.is_finite() && rad >= 0.0) => err!(
                    span,
                    format!("{key}.when.{field}"),
                    RigErrorKind::Value,
                    "must be a finite angle >= 0",
                ),
                Some((rad, _, _)) => {
                    if let Some(c) = ch {
                        when = Some(When::Met(Condition::AbsDeltaAbove {
                            channel: c as u32,
                            rad,
                        }));
                        when_text = format!("when |{}.delta| > {rad} rad", names[c]);
                    }
                }
                None => {}
            }
        }
        // The effect.
        let n_effects = s.fail.is_some() as u8
            + s.override_.is_some() as u8
            + s.release.is_some() as u8
            + s.limits.is_some() as u8;
        let mut effects = None;
        let mut effect_text = String::new();
        if n_effects != 1 {
            err!(
                a.span(),
                key.clone(),
                RigErrorKind::Schema,
                format!(
                    "an action needs exactly one of `fail`, `override`, `release` or `limits` (got {n_effects})"
                ),
            );
        } else if let Some(f) = &s.fail {
            // One parser for every failure request (ROS 2, ctl, scenarios).
            match FailureRequest::parse(f.get_ref()).and_then(|r| {
                let cmds: Vec<Effect> = r.commands(&names)?.map(Effect::Failure).collect();
                Ok((r.to_string(), cmds))
            }) {
                Ok((t, cmds)) => {
                    effect_text = format!("fail {t}");
                    effects = Some(cmds);
                }
                Err(e) => err!(
                    f.span(),
                    format!("{key}.fail"),
                    RigErrorKind::Value,
                    e.to_string(),
                ),
            }
        } else if let Some(o) = &s.override_ {
            let o_ref = o.get_ref();
            let ch = channel_of(&o_ref.actuator);
            if ch.is_none() {
                err!(
                    o_ref.actuator.span(),
                    format!("{key}.override.actuator"),
                    RigErrorKind::Value,
                    unknown(&o_ref.actuator),
                );
            }
            let mut ok = true;
            macro_rules! finite {
                ($v:expr, $field:expr, $x:expr) => {{
                    let x: f64 = $x;
                    if !x.is_finite() {
                        ok = false;
                        err!(
                            $v.span(),
                            format!("{key}.override.{}", $field),
                            RigErrorKind::Value,
                            format!("must be a finite number (got {})", $v.get_ref())
                        );
                    }
                    x
                }};
            }
            let cmd = match (&o_ref.cmd_rad, &o_ref.cmd_deg) {
                (Some(r), None) => Some(finite!(r, "cmd_rad", *r.get_ref())),
                (None, Some(d)) => Some(finite!(d, "cmd_deg", d.get_ref().to_radians())),
                (None, None) => None,
                (Some(_), Some(d)) => {
                    ok = false;
                    errors.push(loc.error(
                        d.span(),
                        format!("{key}.override.cmd_deg"),
                        RigErrorKind::Value,
                        "give `cmd_rad` or `cmd_deg`, not both",
                    ));
                    None
                }
            };
            let load = o_ref.load.as_ref().map(|l| *l.get_ref());
            if let (Some(l), Some(v)) = (&o_ref.load, load)
                && !v.is_finite()
            {
                ok = false;
                errors.push(loc.error(
                    l.span(),
                    format!("{key}.override.load"),
                    RigErrorKind::Value,
                    format!("must be a finite number (got {v})"),
                ));
            }
            if cmd.is_none() && load.is_none() && ok {
                ok = false;
                errors.push(loc.error(
                    o.span(),
                    format!("{key}.override.cmd_rad"),
                    RigErrorKind::Schema,
                    "missing key `cmd_rad` (or `cmd_deg`, or `load`): an override needs a value",
                ));
            }
            if let (Some(c), true) = (ch, ok) {
                let mut t = format!("override {}", names[c]);
                if let Some(v) = cmd {
                    t += &format!(" cmd {v} rad");
                }
                if let Some(v) = load {
                    t += &format!(" load {v}");
                }
                effect_text = t;
                effects = Some(vec![Effect::Override {
                    channel: c as u32,
                    cmd_rad: cmd,
                    load,
                }]);
            }
        } else if let Some(r) = &s.release {
            match channel_of(r) {
                Some(c) => {
                    effect_text = format!("release {}", names[c]);
                    effects = Some(vec![Effect::Release { channel: c as u32 }]);
                }
                None => errors.push(loc.error(
                    r.span(),
                    format!("{key}.release"),
                    RigErrorKind::Value,
                    unknown(r),
                )),
            }
        }
        if let Some(l) = &s.limits {
            let l_ref = l.get_ref();
            let ch = channel_of(&l_ref.actuator);
            if ch.is_none() {
                err!(
                    l_ref.actuator.span(),
                    format!("{key}.limits.actuator"),
                    RigErrorKind::Value,
                    unknown(&l_ref.actuator),
                );
            }
            // The one limits request of `actemu ctl … limits` and this
            // table, with the same keys.
            let fields = [
                (LimitKey::RateRadS, &l_ref.rate_rad_s),
                (LimitKey::RateDegS, &l_ref.rate_deg_s),
                (LimitKey::MinRad, &l_ref.min_rad),
                (LimitKey::MinDeg, &l_ref.min_deg),
                (LimitKey::MaxRad, &l_ref.max_rad),
                (LimitKey::MaxDeg, &l_ref.max_deg),
            ];
            let values: Vec<(LimitKey, f64)> = fields
                .iter()
                .filter_map(|(k, v)| v.as_ref().map(|v| (*k, *v.get_ref())))
                .collect();
            let configs: Vec<actemu_core::ChannelConfig> =
                rig.actuators.iter().map(|a| a.config.clone()).collect();
            let result =
                LimitsRequest::new(l_ref.actuator.get_ref(), &values).and_then(|r| match ch {
                    Some(_) => r.command(&configs, rig.dt_s).map(Some),
                    None => Ok(None),
                });
            match result {
                Ok(Some(cmd)) => {
                    effect_text = cmd.describe(&names[cmd.channel as usize]);
                    effects = Some(vec![Effect::Limits(cmd)]);
                }
                Ok(None) => {}
                Err(e) => {
                    let at = e
                        .key()
                        .and_then(|k| fields.iter().find(|(f, _)| *f == k))
                        .and_then(|(k, v)| v.as_ref().map(|v| (v.span(), *k)));
                    match at {
                        Some((span, k)) => err!(
                            span,
                            format!("{key}.limits.{k}"),
                            RigErrorKind::Value,
                            e.to_string(),
                        ),
                        None => err!(
                            l.span(),
                            format!("{key}.limits"),
                            if e == LimitsRequestError::Empty {
                                RigErrorKind::Schema
                            } else {
                                RigErrorKind::Value
                            },
                            e.to_string(),
                        ),
                    }
                }
            }
        }
        if let (Some(when), Some(effects)) = (when, effects) {
            actions.push(ScenarioAction { when, effects });
            let name = s
                .name
                .as_ref()
                .map(|n| format!(" {n:?}"))
                .unwrap_or_default();
            descriptions.push(format!("{key}{name} {when_text}: {effect_text}"));
        }
    }
    if !errors.is_empty() {
        return Err(RigErrors(errors));
    }
    Ok(LoadedScenario {
        path: path.to_path_buf(),
        text: text.to_string(),
        actions,
        descriptions,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> LoadedRig {
        crate::rig::load("../../launch-configs/shuttle-elevons.toml".as_ref()).unwrap()
    }

    fn errors(text: &str) -> String {
        parse(Path::new("s.toml"), text, &rig())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_scenario_files_name_file_line_column_and_key() {
        assert_eq!(
            errors("[[action]]\nt_s = 1.0\nfail = \"elevon_lo melt\"\n"),
            "s.toml:3:8: action[0].fail: failure request: unknown failure \"melt\" (expected stuck, hardover, float, drift, oscillatory, delayed, intermittent or clear)"
        );
        assert_eq!(
            errors("[[action]]\nt_s = 1.0\nfail = \"rudder stuck\"\n"),
            "s.toml:3:8: action[0].fail: failure request: unknown actuator \"rudder\""
        );
        assert_eq!(
            errors(
                "[[action]]\ntick = 3\nrelease = \"elevon_lo\"\n\n[[action]]\nt_s = -1\nrelease = \"elevon_lo\"\n"
            ),
            "s.toml:6:7: action[1].t_s: must be a finite time >= 0 s (got -1)"
        );
        let e = errors(
            "[[action]]\nwhen = { actuator = \"x\", abs_delta_deg_gt = 2 }\noverride = { actuator = \"elevon_li\", cmd_deg = 1, cmd_rad = 0.1 }\n",
        );
        assert!(
            e.starts_with("s.toml:2:21: action[0].when.actuator: unknown actuator \"x\" (the rig has elevon_lo, elevon_li, elevon_ri, elevon_ro)\ns.toml:3:"),
            "{e}"
        );
        assert!(
            e.ends_with("action[0].override.cmd_deg: give `cmd_rad` or `cmd_deg`, not both"),
            "{e}"
        );
        assert_eq!(
            errors("[[action]]\ntick = 1\nlimits = { actuator = \"elevon_lo\", min_deg = -5 }\n"),
            "s.toml:3:46: action[0].limits.min_deg: position limits change together: give both `min_*` and `max_*`"
        );
        assert_eq!(
            errors(
                "[[action]]\ntick = 1\nlimits = { actuator = \"elevon_lo\", rate_deg_s = -5 }\n"
            ),
            "s.toml:3:49: action[0].limits.rate_deg_s: the actuator's rate_limit.up_rad_s must be finite and > 0 (got -0.08726646259971647)"
        );
        assert_eq!(
            errors("[[action]]\nrelease = \"elevon_lo\"\n"),
            "s.toml:1:1: action[0]: an action needs exactly one of `t_s`, `tick` or `when` (got 0)"
        );
        assert_eq!(
            errors("[[action]]\ntick = 1\nrelese = \"elevon_lo\"\n"),
            "s.toml:3:1: action[0].relese: unknown key `relese`, expected one of `name`, `t_s`, `tick`, `when`, `fail`, `override`, `release`, `limits`"
        );
    }

    #[test]
    fn every_prefix_and_edge_number_of_a_scenario_loads_or_errs_without_panic() {
        let rig = rig();
        let text =
            std::fs::read_to_string("../../launch-configs/scenarios/elevon-jam.toml").unwrap();
        assert!(parse(Path::new("s.toml"), &text, &rig).is_ok());
        for (i, _) in text.char_indices() {
            let _ = parse(Path::new("s.toml"), &text[..i], &rig);
        }
        for edge in ["nan", "inf", "-inf", "1e308", "-1e308", "0", "-0", "1e-320"] {
            for number in ["2.0", "1.0", "0.2", "-1.5", "5.0", "-10.0", "10.0", "0.45"] {
                let t = text.replace(number, edge);
                if let Err(e) = parse(Path::new("s.toml"), &t, &rig) {
                    assert!(e.0.iter().all(|e| e.line > 0), "{e}");
                }
            }
        }
    }

    #[test]
    fn actions_compile_to_ticks_channels_and_effects() {
        let s = parse(
            Path::new("s.toml"),
            "[[action]]\nt_s = 0.0105\noverride = { actuator = \"elevon_li\", cmd_deg = 2 }\n\n[[action]]\nname = \"jam\"\nwhen = { actuator = \"elevon_li\", abs_delta_rad_gt = 0.01 }\nfail = \"* stuck\"\n",
            &rig(),
        )
        .unwrap();
        assert_eq!(s.actions.len(), 2);
        assert_eq!(s.actions[0].when, When::Tick(11));
        assert_eq!(
            s.actions[0].effects,
            [Effect::Override {
                channel: 1,
                cmd_rad: Some(2f64.to_radians()),
                load: None
            }]
        );
        assert_eq!(s.actions[1].effects.len(), 4);
        assert_eq!(
            s.descriptions[1],
            "action[1] \"jam\" when |elevon_li.delta| > 0.01 rad: fail * stuck"
        );
    }
}
