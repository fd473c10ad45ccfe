//! Changing one limit or scheduled failure of a loaded channel (`sim --set
//! rudder.limits.max_deg=20`, `sweep --vary rudder.failure.stuck.start_s=…`):
//! the channel's [`ChannelConfig`] with one value replaced and checked by
//! the rules a rig file's passes, so a run with the change is the run of a
//! rig file holding that value.
//!
//! The targets use the rig file's own keys under the actuator: `limits.` /
//! `stops.` `min_rad|min_deg|max_rad|max_deg`, `rate_limit.`
//! `rad_s|deg_s|up_rad_s|up_deg_s|down_rad_s|down_deg_s`, `deadband.` /
//! `hysteresis.` `width_rad|width_deg`, `bias_rad|bias_deg`, and
//! `failure.<kind>.<key>` for the one `[[actuator.failure]]` of that kind,
//! `<key>` being `start_s`, `start_tick`, `end_s`, `end_tick` or one of the
//! kind's parameters ([`FailureKind::parameters`]).
//!
//! A target that defines its effect whole adds the effect if the rig file
//! has none (`rate_limit.deg_s`, a `deadband` width, the start of a `stuck`
//! or `float` failure, which have no other parameter). A target that is
//! one part of several (one end of `limits` or `stops`, one direction of
//! the rate limit, a parameter of a failure that is not scheduled) is
//! refused on such a channel: actemu would have to invent the other parts,
//! and a summary row would not say what it invented.

use actemu_core::{
    ChannelConfig, ConfigError, Deadband, Failure, FailureKind, Hysteresis, RateLimit,
    ScheduledFailure, Trigger, display_number,
};

use super::vary::SetParamError;

/// Whether `param` names the channel's configuration (limits, rate limit,
/// stops, deadband, hysteresis, bias, failures) rather than its model or
/// its physical mode. A dotted name is never a model parameter, so a
/// misspelt one (`limit.max_deg`) is answered with the configuration's
/// targets.
pub(super) fn is_config_param(param: &str) -> bool {
    // The model's parameters have no dots and are never `bias_*`.
    !param.starts_with("physical.") && (param.contains('.') || param.starts_with("bias_"))
}

/// The names of one parameter, for building errors.
struct Target<'a> {
    actuator: &'a str,
    param: &'a str,
    value: f64,
}

impl Target<'_> {
    /// The target exists but this value breaks a rule (a case's own error
    /// in a sweep).
    fn invalid(&self, why: impl Into<String>) -> SetParamError {
        SetParamError::Config {
            actuator: self.actuator.to_string(),
            param: self.param.to_string(),
            value: self.value,
            why: why.into(),
        }
    }

    /// No such target.
    fn unknown(&self, expected: impl Into<String>) -> SetParamError {
        SetParamError::ConfigParam {
            actuator: self.actuator.to_string(),
            param: self.param.to_string(),
            expected: expected.into(),
        }
    }

    /// The target does not exist on this channel's rig file.
    fn unavailable(&self, why: impl Into<String>) -> SetParamError {
        SetParamError::Unavailable {
            actuator: self.actuator.to_string(),
            param: self.param.to_string(),
            why: why.into(),
        }
    }

    /// A core rule broken by the changed config, in the rig file's words
    /// (`limits.`, not the core's `position_limits.`), with the value in
    /// the degrees it was given in as well (the core checks radians).
    fn broken(&self, e: &ConfigError) -> SetParamError {
        let mut field = e.index.map_or(String::new(), |i| format!("failures[{i}]."));
        field.push_str(e.field);
        let unit = if self.param.ends_with("deg_s") && field.ends_with("_rad_s") {
            Some(("rad/s", "deg/s"))
        } else if self.param.ends_with("deg") && field.ends_with("_rad") {
            Some(("rad", "deg"))
        } else {
            None
        };
        let why = match unit {
            Some((rad, deg)) if !e.value.is_nan() => format!(
                "{field} {} {rad} (got {} {deg} = {} {rad})",
                e.expectation(),
                display_number(e.value.to_degrees()),
                display_number(e.value)
            ),
            _ => format!("{field} {}", e.detail()),
        };
        self.invalid(why.replace("position_limits.", "limits."))
    }
}

/// `value` in rad (or rad/s) if `key` is a degree key (`*_deg`, `*_deg_s`).
fn radians(key: &str, value: f64) -> f64 {
    if key.ends_with("deg") || key.ends_with("deg_s") {
        value.to_radians()
    } else {
        value
    }
}

/// `c` with the configuration target `param` set to `value` and checked
/// as a rig file's is: [`ChannelConfig::validate`] at `dt_s` and a
/// failure's end after its start. (The rules that need the plant are
/// checked by the caller, which builds the rig.)
pub(super) fn with_config_param(
    c: &ChannelConfig,
    dt_s: f64,
    actuator: &str,
    param: &str,
    value: f64,
) -> Result<ChannelConfig, SetParamError> {
    let t = Target {
        actuator,
        param,
        value,
    };
    if !value.is_finite() {
        return Err(t.invalid("must be a finite number"));
    }
    let mut c = c.clone();
    let (head, key) = param.split_once('.').unwrap_or((param, ""));
    match head {
        "bias_rad" | "bias_deg" if key.is_empty() => c.bias_rad = radians(head, value),
        "limits" | "stops" => {
            let range = if head == "limits" {
                c.position_limits.map(|l| (l.min_rad, l.max_rad))
            } else {
                c.stops.map(|s| (s.min_rad, s.max_rad))
            };
            let ends = "min_rad, min_deg, max_rad or max_deg";
            if !["min_rad", "min_deg", "max_rad", "max_deg"].contains(&key) {
                return Err(t.unknown(format!("{head}.{ends}")));
            }
            let Some((mut lo, mut hi)) = range else {
                return Err(t.unavailable(format!(
                    "the rig file gives this actuator no {head}; add {head} = {{ min_deg = …, max_deg = … }} to its [[actuator]] table to vary one end (the other end would have to be invented)"
                )));
            };
            if key.starts_with("min") {
                lo = radians(key, value);
            } else {
                hi = radians(key, value);
            }
            if head == "limits" {
                let l = c.position_limits.as_mut().expect("checked above");
                (l.min_rad, l.max_rad) = (lo, hi);
            } else {
                let s = c.stops.as_mut().expect("checked above");
                (s.min_rad, s.max_rad) = (lo, hi);
            }
        }
        "rate_limit" => {
            let v = radians(key, value);
            match key {
                "rad_s" | "deg_s" => {
                    c.rate_limit = Some(RateLimit {
                        up_rad_s: v,
                        down_rad_s: v,
                    })
                }
                "up_rad_s" | "up_deg_s" | "down_rad_s" | "down_deg_s" => {
                    let Some(r) = c.rate_limit.as_mut() else {
                        return Err(t.unavailable(
                            "the rig file gives this actuator no rate_limit; vary rate_limit.deg_s (both directions), or add rate_limit = { up_deg_s = …, down_deg_s = … } to its [[actuator]] table",
                        ));
                    };
                    if key.starts_with("up") {
                        r.up_rad_s = v;
                    } else {
                        r.down_rad_s = v;
                    }
                }
                _ => {
                    return Err(t.unknown(
                        "rate_limit.rad_s, deg_s, up_rad_s, up_deg_s, down_rad_s or down_deg_s",
                    ));
                }
            }
        }
        "deadband" | "hysteresis" => {
            if key != "width_rad" && key != "width_deg" {
                return Err(t.unknown(format!("{head}.width_rad or {head}.width_deg")));
            }
            let width_rad = radians(key, value);
            if head == "deadband" {
                c.deadband = Some(Deadband { width_rad });
            } else {
                c.hysteresis = Some(Hysteresis { width_rad });
            }
        }
        "failure" => set_failure(&mut c, &t, key)?,
        _ => {
            return Err(t.unknown(
                "a model parameter, physical.<key>, limits.*, stops.*, rate_limit.*, deadband.*, hysteresis.*, bias_rad, bias_deg or failure.<kind>.*",
            ));
        }
    }
    // The rig file's rule that the core does not hold (it takes any end).
    for f in &c.failures {
        if let Some(end) = f.end
            && end.tick(dt_s) <= f.start.tick(dt_s)
        {
            return Err(t.invalid(format!(
                "the {} failure must end after its start (end tick {} <= start tick {})",
                f.failure.kind(),
                end.tick(dt_s),
                f.start.tick(dt_s)
            )));
        }
    }
    c.validate(dt_s).map_err(|e| t.broken(&e))?;
    Ok(c)
}

/// `failure.<kind>.<key>`: the start, end or a parameter of the one
/// scheduled failure of that kind (or, for the start of a kind without
/// parameters, a new one).
fn set_failure(c: &mut ChannelConfig, t: &Target<'_>, key: &str) -> Result<(), SetParamError> {
    let kinds = || {
        FailureKind::ALL
            .iter()
            .map(|k| k.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let Some((kind, field)) = key.split_once('.') else {
        return Err(t.unknown(format!("failure.<kind>.<key>, <kind> one of {}", kinds())));
    };
    let Ok(kind) = kind.parse::<FailureKind>() else {
        return Err(t.unknown(format!("failure.<kind>.<key>, <kind> one of {}", kinds())));
    };
    let timing = ["start_s", "start_tick", "end_s", "end_tick"];
    let params = kind.parameters();
    if !timing.contains(&field) && !params.contains(&field) {
        let mut keys = timing.to_vec();
        keys.extend(params.iter().filter(|p| **p != "direction"));
        return Err(t.unknown(format!("failure.{kind}.{}", keys.join(", "))));
    }
    if field == "direction" {
        return Err(t.unavailable(
            "the hardover direction is max or min, not a number; schedule each direction in the rig file",
        ));
    }
    let trigger = |seconds: bool| -> Result<Trigger, SetParamError> {
        if seconds {
            if t.value >= 0.0 {
                Ok(Trigger::TimeS(t.value))
            } else {
                Err(t.invalid("must be finite and >= 0 s"))
            }
        } else {
            whole(t, u64::MAX as f64).map(|k| Trigger::Tick(k as u64))
        }
    };
    let scheduled: Vec<usize> = (0..c.failures.len())
        .filter(|&i| c.failures[i].failure.kind() == kind)
        .collect();
    let i = match scheduled[..] {
        [i] => i,
        [] if params.is_empty() && field.starts_with("start") => {
            c.failures.push(ScheduledFailure {
                failure: if kind == FailureKind::Stuck {
                    Failure::Stuck
                } else {
                    Failure::Float
                },
                start: trigger(field == "start_s")?,
                end: None,
            });
            return Ok(());
        }
        [] => {
            let how = if params.is_empty() {
                format!("set failure.{kind}.start_s first to schedule one")
            } else {
                format!(
                    "add [[actuator.failure]] kind = \"{kind}\", start_s = …, {} = … to its rig file",
                    params.join(" = …, ")
                )
            };
            return Err(t.unavailable(format!(
                "the rig file schedules no {kind} failure on this actuator; {how}"
            )));
        }
        _ => {
            return Err(t.unavailable(format!(
                "the rig file schedules {} {kind} failures on this actuator, so which one is meant is ambiguous",
                scheduled.len()
            )));
        }
    };
    let s = &mut c.failures[i];
    match (field, &mut s.failure) {
        ("start_s" | "start_tick", _) => s.start = trigger(field == "start_s")?,
        ("end_s" | "end_tick", _) => s.end = Some(trigger(field == "end_s")?),
        ("rate_rad_s", Failure::Drift { rate_rad_s }) => *rate_rad_s = t.value,
        ("amplitude_rad", Failure::Oscillatory { amplitude_rad, .. }) => *amplitude_rad = t.value,
        ("frequency_hz", Failure::Oscillatory { frequency_hz, .. }) => *frequency_hz = t.value,
        ("extra_ticks", Failure::Delayed { extra_ticks }) => {
            *extra_ticks = whole(t, u32::MAX as f64)? as u32
        }
        (
            "start_probability",
            Failure::Intermittent {
                start_probability, ..
            },
        ) => *start_probability = t.value,
        ("min_ticks", Failure::Intermittent { min_ticks, .. }) => {
            *min_ticks = whole(t, u32::MAX as f64)? as u32
        }
        ("max_ticks", Failure::Intermittent { max_ticks, .. }) => {
            *max_ticks = whole(t, u32::MAX as f64)? as u32
        }
        // The kinds' parameters are the variants' fields, so no other pair.
        _ => return Err(t.unknown(format!("failure.{kind}.{}", params.join(", ")))),
    }
    Ok(())
}

/// The value as a whole number of ticks in `0..=max`.
fn whole(t: &Target<'_>, max: f64) -> Result<f64, SetParamError> {
    if t.value >= 0.0 && t.value.fract() == 0.0 && t.value <= max {
        Ok(t.value)
    } else {
        Err(t.invalid(format!(
            "must be a whole number of ticks in 0..={}",
            max as u64
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::LoadedRig;

    /// The shipped EMA rudder (limits ±30°, stops ±31°, 60°/s, no
    /// failures), with `extra` appended to its actuator table.
    fn rudder(extra: &str) -> LoadedRig {
        let path = std::path::Path::new("../../launch-configs/ema-rudder.toml");
        let text = std::fs::read_to_string(path).unwrap();
        let text = text.split("[log]").next().unwrap().to_string() + extra;
        crate::rig::parse(path, &text).unwrap()
    }

    fn config(rig: &LoadedRig) -> ChannelConfig {
        rig.actuators[0].config.clone()
    }

    #[test]
    fn a_limit_is_set_by_its_rig_file_key_and_checked_as_loading_checks_it() {
        let mut rig = rudder("");
        rig.set_param("rudder", "limits.max_deg", 20.0).unwrap();
        let l = config(&rig).position_limits.unwrap();
        assert_eq!(l.max_rad, 20f64.to_radians());
        assert_eq!(l.min_rad, (-30f64).to_radians());
        rig.set_param("rudder", "stops.min_rad", -0.6).unwrap();
        assert_eq!(config(&rig).stops.unwrap().min_rad, -0.6);
        rig.set_param("rudder", "rate_limit.deg_s", 30.0).unwrap();
        let r = config(&rig).rate_limit.unwrap();
        assert_eq!(
            (r.up_rad_s, r.down_rad_s),
            (30f64.to_radians(), 30f64.to_radians())
        );
        rig.set_param("rudder", "rate_limit.down_rad_s", 0.2)
            .unwrap();
        assert_eq!(config(&rig).rate_limit.unwrap().down_rad_s, 0.2);
        rig.set_param("rudder", "bias_deg", 0.5).unwrap();
        assert_eq!(config(&rig).bias_rad, 0.5f64.to_radians());
        // The description (and so a log) carries the change.
        assert_eq!(rig.description().actuators[0].channel, config(&rig));
        let before = config(&rig);
        for (param, value, says) in [
            (
                "limits.max_deg",
                400.0,
                "limits.max_rad must be within ± a full turn",
            ),
            (
                "limits.min_deg",
                25.0,
                "limits.max_rad must be > limits.min_rad",
            ),
            (
                "rate_limit.deg_s",
                -1.0,
                "rate_limit.up_rad_s must be finite and > 0",
            ),
            (
                "deadband.width_deg",
                -1.0,
                "deadband.width_rad must be finite and >= 0",
            ),
            ("limits.max_deg", f64::NAN, "must be a finite number"),
        ] {
            let e = rig.set_param("rudder", param, value).unwrap_err();
            assert!(e.is_value_error(), "{e}");
            assert!(e.to_string().contains(says), "{param}: {e}");
            assert!(
                e.to_string().starts_with(&format!("rudder.{param} = ")),
                "{e}"
            );
        }
        assert_eq!(config(&rig), before);
    }

    #[test]
    fn an_effect_the_rig_file_lacks_is_added_when_one_value_defines_it_else_refused() {
        let path = std::path::Path::new("../../launch-configs/ema-rudder.toml");
        let bare = "[rig]\nname = \"b\"\nrate_hz = 1000\n[[actuator]]\nname = \"rudder\"\nmodel = { file = \"models/actor_models.inp\", title = \"Electro-Mechanical Rudder Actuator, Type-B (feet)\" }\n";
        let mut rig = crate::rig::parse(path, bare).unwrap();
        rig.set_param("rudder", "rate_limit.deg_s", 45.0).unwrap();
        assert_eq!(
            config(&rig).rate_limit.unwrap().up_rad_s,
            45f64.to_radians()
        );
        rig.set_param("rudder", "deadband.width_deg", 0.2).unwrap();
        assert_eq!(
            config(&rig).deadband.unwrap().width_rad,
            0.2f64.to_radians()
        );
        for (param, says) in [
            ("limits.max_deg", "no limits; add limits = { min_deg"),
            ("stops.min_rad", "no stops"),
        ] {
            let e = rig.set_param("rudder", param, 10.0).unwrap_err();
            assert!(matches!(e, SetParamError::Unavailable { .. }), "{e}");
            assert!(e.to_string().contains(says), "{e}");
        }
        let e = rig.set_param("rudder", "limit.max_deg", 1.0).unwrap_err();
        assert!(e.to_string().contains("physical.<key>, limits.*"), "{e}");
        let e = rig.set_param("rudder", "limits.top_deg", 1.0).unwrap_err();
        assert!(matches!(e, SetParamError::ConfigParam { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("limits.min_rad, min_deg, max_rad or max_deg"),
            "{e}"
        );
        // A hardover needs a stop or limit, as in the rig file: not added.
        let e = rig
            .set_param("rudder", "failure.hardover.start_s", 0.1)
            .unwrap_err();
        assert!(
            e.to_string().contains("schedules no hardover failure"),
            "{e}"
        );
    }

    #[test]
    fn a_scheduled_failure_is_moved_added_or_refused_by_kind() {
        let mut rig = rudder("");
        rig.set_param("rudder", "failure.stuck.start_s", 0.1)
            .unwrap();
        rig.set_param("rudder", "failure.stuck.start_s", 0.2)
            .unwrap();
        let f = config(&rig).failures;
        assert_eq!(f.len(), 1);
        assert_eq!(
            (f[0].failure, f[0].start, f[0].end),
            (Failure::Stuck, Trigger::TimeS(0.2), None)
        );
        let e = rig
            .set_param("rudder", "failure.stuck.end_s", 0.1)
            .unwrap_err();
        assert!(
            e.is_value_error() && e.to_string().contains("must end after its start"),
            "{e}"
        );
        rig.set_param("rudder", "failure.stuck.end_tick", 600.0)
            .unwrap();
        assert_eq!(config(&rig).failures[0].end, Some(Trigger::Tick(600)));
        let e = rig
            .set_param("rudder", "failure.stuck.start_tick", 1.5)
            .unwrap_err();
        assert!(e.to_string().contains("whole number of ticks"), "{e}");
        let e = rig
            .set_param("rudder", "failure.drift.rate_rad_s", 0.1)
            .unwrap_err();
        assert!(matches!(e, SetParamError::Unavailable { .. }), "{e}");
        assert!(
            e.to_string()
                .contains("kind = \"drift\", start_s = …, rate_rad_s = …"),
            "{e}"
        );
        let e = rig
            .set_param("rudder", "failure.jammed.start_s", 0.1)
            .unwrap_err();
        assert!(e.to_string().contains("stuck, hardover, float"), "{e}");
        let e = rig
            .set_param("rudder", "failure.stuck.rate_rad_s", 0.1)
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("failure.stuck.start_s, start_tick, end_s, end_tick"),
            "{e}"
        );

        let drift = "[[actuator.failure]]\nkind = \"drift\"\nstart_s = 0.1\nrate_rad_s = 0.01\n";
        let mut rig = rudder(drift);
        rig.set_param("rudder", "failure.drift.rate_rad_s", -0.05)
            .unwrap();
        rig.set_param("rudder", "failure.drift.start_s", 0.3)
            .unwrap();
        let f = config(&rig).failures;
        assert_eq!(f[0].failure, Failure::Drift { rate_rad_s: -0.05 });
        assert_eq!(f[0].start, Trigger::TimeS(0.3));
        // Beyond the reach per second, as Failure::validate_within says.
        let e = rig
            .set_param("rudder", "failure.drift.rate_rad_s", 1e3)
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("failures[0].rate_rad_s must be within"),
            "{e}"
        );
        let mut rig = rudder(&format!("{drift}{drift}"));
        let e = rig
            .set_param("rudder", "failure.drift.start_s", 0.2)
            .unwrap_err();
        assert!(e.to_string().contains("2 drift failures"), "{e}");
    }
}
