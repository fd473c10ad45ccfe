//! The limits request: a run-time change of one actuator's command rate
//! limit and/or command position limits, shared by every place that asks
//! for one (a scenario's `limits` action, `actemu ctl RIG limits …`).
//! [`LimitsRequest::parse`] reads the one-line syntax, [`LimitsRequest::new`]
//! takes the same keys from a table (a scenario file), and
//! [`LimitsRequest::command`] checks the change against the rig's channel
//! configuration and gives the [`LimitsCommand`] the tick applies.

use core::fmt;

use crate::config::{ChannelConfig, ConfigError, PositionLimits, RateLimit};
use crate::rig::LimitsCommand;

/// Which limit a value of a [`LimitsRequest`] sets, and in which unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LimitKey {
    /// `rate_rad_s`: the symmetric command rate limit, rad/s.
    RateRadS,
    /// `rate_deg_s`: the same in deg/s.
    RateDegS,
    /// `min_rad`: the lower command position limit, rad.
    MinRad,
    /// `min_deg`: the same in degrees.
    MinDeg,
    /// `max_rad`: the upper command position limit, rad.
    MaxRad,
    /// `max_deg`: the same in degrees.
    MaxDeg,
}

impl LimitKey {
    /// Every key, in the order of the syntax.
    pub const ALL: [LimitKey; 6] = [
        LimitKey::RateRadS,
        LimitKey::RateDegS,
        LimitKey::MinRad,
        LimitKey::MinDeg,
        LimitKey::MaxRad,
        LimitKey::MaxDeg,
    ];

    /// The key as a scenario file writes it (`rate_deg_s`); the option of
    /// the one-line syntax is this with `-` for `_` after `--`
    /// ([`LimitKey::option`]).
    pub fn as_str(self) -> &'static str {
        match self {
            LimitKey::RateRadS => "rate_rad_s",
            LimitKey::RateDegS => "rate_deg_s",
            LimitKey::MinRad => "min_rad",
            LimitKey::MinDeg => "min_deg",
            LimitKey::MaxRad => "max_rad",
            LimitKey::MaxDeg => "max_deg",
        }
    }

    /// The option of the one-line syntax (`--rate-deg-s`).
    pub fn option(self) -> &'static str {
        match self {
            LimitKey::RateRadS => "--rate-rad-s",
            LimitKey::RateDegS => "--rate-deg-s",
            LimitKey::MinRad => "--min-rad",
            LimitKey::MinDeg => "--min-deg",
            LimitKey::MaxRad => "--max-rad",
            LimitKey::MaxDeg => "--max-deg",
        }
    }

    fn is_deg(self) -> bool {
        matches!(
            self,
            LimitKey::RateDegS | LimitKey::MinDeg | LimitKey::MaxDeg
        )
    }

    /// 0 rate, 1 min, 2 max.
    fn slot(self) -> usize {
        match self {
            LimitKey::RateRadS | LimitKey::RateDegS => 0,
            LimitKey::MinRad | LimitKey::MinDeg => 1,
            LimitKey::MaxRad | LimitKey::MaxDeg => 2,
        }
    }
}

impl fmt::Display for LimitKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One value of a limits request: the key it was given with and the value
/// in radians (or rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitValue {
    /// The key as given.
    pub key: LimitKey,
    /// The value, rad or rad/s.
    pub rad: f64,
}

/// What a [`LimitsRequest`] changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LimitsChange {
    /// These limits (`None` keeps that one; `min` and `max` come together).
    Set {
        /// The symmetric command rate limit.
        rate: Option<LimitValue>,
        /// The lower command position limit.
        min: Option<LimitValue>,
        /// The upper command position limit.
        max: Option<LimitValue>,
    },
    /// Back to the rig file's rate and position limits.
    Reset,
}

/// A limits request: the actuator and what to change.
///
/// One request per line, words separated by white space:
///
/// ```text
/// <actuator> [--rate-deg-s R | --rate-rad-s R] [--min-deg A --max-deg B | --min-rad A --max-rad B]
/// <actuator> reset
/// ```
///
/// `--key=value` works too. A scenario file's `limits` table has the same
/// keys without `--` and with `_` (`rate_deg_s = 10.0`). The rate limit is
/// symmetric; position limits change together; `reset` restores the rig
/// file's limits. Only limits the rig file gives the actuator can change
/// (no stage is added at run time), and the channel after the change must
/// pass the rig file's own checks ([`LimitsRequest::command`]).
///
/// ```
/// use actemu_core::{ChannelConfig, LimitKey, LimitsChange, LimitsRequest, RateLimit};
/// let r = LimitsRequest::parse("elevon_lo --rate-deg-s 10")?;
/// assert_eq!(r.actuator, "elevon_lo");
/// let LimitsChange::Set { rate: Some(v), .. } = r.change else { unreachable!() };
/// assert_eq!((v.key, v.rad), (LimitKey::RateDegS, 10f64.to_radians()));
/// let cfg = ChannelConfig {
///     name: "elevon_lo".into(),
///     rate_limit: Some(RateLimit { up_rad_s: 0.5, down_rad_s: 0.5 }),
///     ..ChannelConfig::default()
/// };
/// let cmd = r.command(&[cfg], 1e-3)?;
/// assert_eq!(cmd.rate_limit.unwrap().up_rad_s, 10f64.to_radians());
/// assert!(LimitsRequest::parse("elevon_lo --min-deg -5").is_err());
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitsRequest<'a> {
    /// The actuator, by its channel name.
    pub actuator: &'a str,
    /// What changes.
    pub change: LimitsChange,
}

/// Why a limits request was refused. [`key`](Self::key) says which value
/// it is about (a scenario file points at it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LimitsRequestError {
    /// Not the one-line syntax (no actuator, an unknown word, a value that
    /// is not a number).
    #[error("{0}")]
    Syntax(String),
    /// A key was given twice.
    #[error("`{0}` is given twice")]
    Twice(LimitKey),
    /// Both units of one limit were given (the key is the second).
    #[error("give `{other}` or `{0}`, not both", other = pair_of(*.0))]
    BothUnits(LimitKey),
    /// `min_*` without `max_*` or the other way round.
    #[error("position limits change together: give both `min_*` and `max_*`")]
    Unpaired(LimitKey),
    /// Nothing to change.
    #[error(
        "a limits change needs `rate_rad_s` (or `rate_deg_s`) and/or `min_*` with `max_*`, or `reset`"
    )]
    Empty,
    /// The actuator is not in the rig.
    #[error("unknown actuator {name:?} (the rig has {known})")]
    UnknownActuator {
        /// The name given.
        name: String,
        /// The rig's actuators, comma-separated.
        known: String,
    },
    /// The actuator has no rate limit (the key is the rate's).
    #[error("the actuator has no rate limit to change (set one in the rig file)")]
    NoRateLimit(LimitKey),
    /// The actuator has no position limits (the key is the min's).
    #[error("the actuator has no position limits to change (set them in the rig file)")]
    NoPositionLimits(LimitKey),
    /// `reset` of an actuator without rate or position limits.
    #[error("the actuator has no rate or position limits (the rig file sets none)")]
    NoLimits,
    /// The channel after the change fails the rig file's checks.
    #[error("the actuator's {error}")]
    Invalid {
        /// The value the failed check is about, if one was given.
        key: Option<LimitKey>,
        /// The check that failed.
        error: ConfigError,
    },
}

fn pair_of(k: LimitKey) -> LimitKey {
    match k {
        LimitKey::RateRadS => LimitKey::RateDegS,
        LimitKey::RateDegS => LimitKey::RateRadS,
        LimitKey::MinRad => LimitKey::MinDeg,
        LimitKey::MinDeg => LimitKey::MinRad,
        LimitKey::MaxRad => LimitKey::MaxDeg,
        LimitKey::MaxDeg => LimitKey::MaxRad,
    }
}

impl LimitsRequestError {
    /// The value the error is about, if it is about one.
    pub fn key(&self) -> Option<LimitKey> {
        match *self {
            LimitsRequestError::Twice(k)
            | LimitsRequestError::BothUnits(k)
            | LimitsRequestError::Unpaired(k)
            | LimitsRequestError::NoRateLimit(k)
            | LimitsRequestError::NoPositionLimits(k) => Some(k),
            LimitsRequestError::Invalid { key, .. } => key,
            _ => None,
        }
    }
}

impl<'a> LimitsRequest<'a> {
    /// Parses one request (see [`LimitsRequest`] for the syntax).
    pub fn parse(text: &'a str) -> Result<LimitsRequest<'a>, LimitsRequestError> {
        let usage = || {
            LimitsRequestError::Syntax(
                "expected \"<actuator> [--rate-deg-s R|--rate-rad-s R] [--min-deg A --max-deg B|--min-rad A --max-rad B]\" or \"<actuator> reset\"".into(),
            )
        };
        let mut words = text.split_whitespace();
        let actuator = words
            .next()
            .filter(|w| !w.starts_with("--"))
            .ok_or_else(usage)?;
        let mut values = Vec::new();
        let mut reset = false;
        while let Some(w) = words.next() {
            if w == "reset" {
                reset = true;
                continue;
            }
            let (option, inline) = match w.split_once('=') {
                Some((o, v)) => (o, Some(v)),
                None => (w, None),
            };
            let key = LimitKey::ALL
                .into_iter()
                .find(|k| k.option() == option)
                .ok_or_else(|| {
                    LimitsRequestError::Syntax(format!(
                        "unknown option {w:?} (expected {} or reset)",
                        LimitKey::ALL.map(LimitKey::option).join(", ")
                    ))
                })?;
            let v = inline
                .or_else(|| words.next())
                .ok_or_else(|| LimitsRequestError::Syntax(format!("{option} needs a value")))?;
            let v: f64 = v.parse().map_err(|_| {
                LimitsRequestError::Syntax(format!("{option}: expected a number, got {v:?}"))
            })?;
            values.push((key, v));
        }
        if reset {
            if !values.is_empty() {
                return Err(LimitsRequestError::Syntax(
                    "`reset` takes no other option".into(),
                ));
            }
            return Ok(LimitsRequest {
                actuator,
                change: LimitsChange::Reset,
            });
        }
        LimitsRequest::new(actuator, &values)
    }

    /// A request setting `values` (each as written: degrees for a `_deg`
    /// key) on `actuator`, checked as [`parse`](Self::parse) checks it: at
    /// most one unit per limit, `min` with `max`, something to change.
    pub fn new(
        actuator: &'a str,
        values: &[(LimitKey, f64)],
    ) -> Result<LimitsRequest<'a>, LimitsRequestError> {
        let mut slots: [Option<LimitValue>; 3] = [None; 3];
        for &(key, v) in values {
            let slot = &mut slots[key.slot()];
            match slot {
                Some(old) if old.key == key => return Err(LimitsRequestError::Twice(key)),
                Some(_) => return Err(LimitsRequestError::BothUnits(key)),
                None => {
                    *slot = Some(LimitValue {
                        key,
                        rad: if key.is_deg() { v.to_radians() } else { v },
                    })
                }
            }
        }
        let [rate, min, max] = slots;
        match (min, max) {
            (Some(v), None) | (None, Some(v)) => return Err(LimitsRequestError::Unpaired(v.key)),
            _ => {}
        }
        if rate.is_none() && min.is_none() {
            return Err(LimitsRequestError::Empty);
        }
        Ok(LimitsRequest {
            actuator,
            change: LimitsChange::Set { rate, min, max },
        })
    }

    /// The command for the tick, given the rig's channel configurations as
    /// the rig file built them (`configs[i].name` is channel i's actuator)
    /// and its tick period: the actuator must have the limits that change,
    /// and its configuration with the change must pass
    /// [`ChannelConfig::validate`], the rig file's own check. Off the
    /// real-time thread (it clones one configuration).
    pub fn command(
        &self,
        configs: &[ChannelConfig],
        dt_s: f64,
    ) -> Result<LimitsCommand, LimitsRequestError> {
        let channel = configs
            .iter()
            .position(|c| c.name == self.actuator)
            .ok_or_else(|| LimitsRequestError::UnknownActuator {
                name: self.actuator.into(),
                known: configs
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })?;
        let built = &configs[channel];
        let (rate, min, max) = match self.change {
            LimitsChange::Reset => {
                if built.rate_limit.is_none() && built.position_limits.is_none() {
                    return Err(LimitsRequestError::NoLimits);
                }
                return Ok(LimitsCommand {
                    channel: channel as u32,
                    rate_limit: built.rate_limit,
                    position_limits: built.position_limits,
                });
            }
            LimitsChange::Set { rate, min, max } => (rate, min, max),
        };
        let mut cfg = built.clone();
        if let Some(r) = rate {
            if cfg.rate_limit.is_none() {
                return Err(LimitsRequestError::NoRateLimit(r.key));
            }
            cfg.rate_limit = Some(RateLimit {
                up_rad_s: r.rad,
                down_rad_s: r.rad,
            });
        }
        let position = min.zip(max);
        if let Some((lo, hi)) = position {
            if cfg.position_limits.is_none() {
                return Err(LimitsRequestError::NoPositionLimits(lo.key));
            }
            cfg.position_limits = Some(PositionLimits {
                min_rad: lo.rad,
                max_rad: hi.rad,
            });
        }
        cfg.validate(dt_s).map_err(|error| {
            let at = if error.field.starts_with("rate_limit") {
                rate
            } else if error.field.starts_with("position_limits.max") {
                max
            } else {
                min
            };
            LimitsRequestError::Invalid {
                key: at.map(|v| v.key),
                error,
            }
        })?;
        Ok(LimitsCommand {
            channel: channel as u32,
            rate_limit: rate.and(cfg.rate_limit),
            position_limits: position.and(cfg.position_limits),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn configs() -> Vec<ChannelConfig> {
        vec![
            ChannelConfig {
                name: "a".into(),
                rate_limit: Some(RateLimit {
                    up_rad_s: 0.4,
                    down_rad_s: 0.3,
                }),
                position_limits: Some(PositionLimits {
                    min_rad: -0.5,
                    max_rad: 0.4,
                }),
                ..ChannelConfig::default()
            },
            ChannelConfig {
                name: "bare".into(),
                ..ChannelConfig::default()
            },
        ]
    }

    fn command(text: &str) -> Result<LimitsCommand, LimitsRequestError> {
        LimitsRequest::parse(text)?.command(&configs(), 1e-3)
    }

    #[test]
    fn options_give_radians_and_reset_gives_the_rig_files_limits() {
        let c = command("a --rate-deg-s 10 --min-deg=-5 --max-deg 5").unwrap();
        assert_eq!(c.channel, 0);
        let r = c.rate_limit.unwrap();
        assert_eq!(
            (r.up_rad_s, r.down_rad_s),
            (10f64.to_radians(), 10f64.to_radians())
        );
        let p = c.position_limits.unwrap();
        assert_eq!(
            (p.min_rad, p.max_rad),
            ((-5f64).to_radians(), 5f64.to_radians())
        );
        let c = command("a --min-rad -0.1 --max-rad 0.2").unwrap();
        assert_eq!(c.rate_limit, None);
        assert_eq!(c.position_limits.unwrap().max_rad, 0.2);
        let c = command("a reset").unwrap();
        assert_eq!(
            (c.rate_limit, c.position_limits),
            (configs()[0].rate_limit, configs()[0].position_limits)
        );
    }

    #[test]
    fn bad_requests_say_what_is_wrong_and_which_value() {
        let e = |t: &str| command(t).unwrap_err();
        assert_eq!(
            e("a --min-deg -5").to_string(),
            "position limits change together: give both `min_*` and `max_*`"
        );
        assert_eq!(
            e("a --rate-rad-s 1 --rate-deg-s 2"),
            LimitsRequestError::BothUnits(LimitKey::RateDegS)
        );
        assert_eq!(
            e("a --rate-rad-s 1 --rate-deg-s 2").to_string(),
            "give `rate_rad_s` or `rate_deg_s`, not both"
        );
        assert_eq!(
            e("a --rate-rad-s 1 --rate-rad-s 2"),
            LimitsRequestError::Twice(LimitKey::RateRadS)
        );
        assert_eq!(
            e("bare --rate-deg-s 5"),
            LimitsRequestError::NoRateLimit(LimitKey::RateDegS)
        );
        assert_eq!(
            e("bare --min-deg -1 --max-deg 1"),
            LimitsRequestError::NoPositionLimits(LimitKey::MinDeg)
        );
        assert_eq!(e("bare reset"), LimitsRequestError::NoLimits);
        assert!(
            e("x --rate-deg-s 5")
                .to_string()
                .starts_with("unknown actuator \"x\" (the rig has a, bare)")
        );
        let bad = e("a --rate-deg-s -5");
        assert_eq!(bad.key(), Some(LimitKey::RateDegS));
        assert!(
            bad.to_string()
                .starts_with("the actuator's rate_limit.up_rad_s must be finite and > 0"),
            "{bad}"
        );
        let bad = e("a --min-deg 5 --max-deg -5");
        assert!(
            bad.to_string()
                .starts_with("the actuator's position_limits"),
            "{bad}"
        );
        for (t, want) in [
            ("a", "a limits change needs"),
            ("", "expected \"<actuator> [--rate-deg-s R|"),
            ("a --rate-deg-s", "--rate-deg-s needs a value"),
            (
                "a --rate-deg-s ten",
                "--rate-deg-s: expected a number, got \"ten\"",
            ),
            (
                "a --rate 5",
                "unknown option \"--rate\" (expected --rate-rad-s, ",
            ),
            ("a reset --rate-deg-s 5", "`reset` takes no other option"),
        ] {
            let got = e(t).to_string();
            assert!(got.starts_with(want), "{t:?}: {got}");
        }
    }
}
