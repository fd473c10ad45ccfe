//! The one-line failure request syntax, shared by every place a person or a
//! program asks for a failure at run time (the ROS 2 port's `~/set_failure`,
//! a control client): [`FailureRequest::parse`] reads it and
//! [`FailureRequest`]'s `Display` writes it back.

use core::fmt;
use core::ops::Range;

use crate::config::{Failure, FailureKind, HardoverDir, kind_names};
use crate::io::{FailureAction, FailureCommand};

/// Which channels a [`FailureRequest`] is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FailureTarget<'a> {
    /// `*`: every channel of the rig.
    All,
    /// One actuator, by its channel name ([`ChannelConfig::name`](crate::ChannelConfig::name)).
    Actuator(&'a str),
}

/// A failure request: the target and what to do to it.
///
/// One request per line, words separated by white space:
///
/// ```text
/// <actuator|*> stuck
/// <actuator|*> hardover max|min
/// <actuator|*> float
/// <actuator|*> drift <rate_rad_s>
/// <actuator|*> oscillatory <amplitude_rad> <frequency_hz>
/// <actuator|*> delayed <extra_ticks>
/// <actuator|*> intermittent <start_probability> <min_ticks> <max_ticks>
/// <actuator|*> clear [stuck|hardover|float|drift|oscillatory|delayed|intermittent]
/// ```
///
/// The failure words are [`FailureKind::as_str`], the parameters
/// [`FailureKind::parameters`] in that order. `*` targets every actuator;
/// `clear` without a kind clears every failure of the actuator; `+` and `-`
/// may stand for `max` and `min`. Examples: `rudder stuck`, `rudder clear`,
/// `elevon_l drift 0.01`, `* clear`.
///
/// Parsing checks the syntax and the parameters' ranges
/// ([`Failure::validate`]); whether the channel can take the failure (a
/// float variant, a stop, room in the delay line) is for the rig to say
/// when it applies it.
///
/// ```
/// use actemu_core::{Failure, FailureAction, FailureRequest, FailureTarget};
/// let r = FailureRequest::parse("elevon_l drift 0.01")?;
/// assert_eq!(r.target, FailureTarget::Actuator("elevon_l"));
/// assert_eq!(r.action, FailureAction::Set(Failure::Drift { rate_rad_s: 0.01 }));
/// assert_eq!(r.channels(&["rudder", "elevon_l"])?, 1..2);
/// assert_eq!(r.to_string(), "elevon_l drift 0.01");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailureRequest<'a> {
    /// The channels it is for.
    pub target: FailureTarget<'a>,
    /// What to do to each.
    pub action: FailureAction,
}

/// Why a failure request was refused. Display reads like
/// `failure request "rudder drift": drift takes 1 parameter (rate_rad_s), got 0`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FailureParseError {
    /// Fewer than two words (the whole request).
    #[error("failure request {0:?}: expected \"<actuator|*> <failure> [parameters]\"")]
    Empty(String),
    /// The actuator is not in the rig.
    #[error("failure request: unknown actuator {0:?}")]
    UnknownActuator(String),
    /// The failure word is not a [`FailureKind`] name or `clear`.
    #[error(
        "failure request: unknown failure {0:?} (expected {kinds} or clear)",
        kinds = kind_names(", ")
    )]
    UnknownFailure(String),
    /// Wrong number of parameters, or one does not parse or is out of range.
    #[error("failure request {request:?}: {what}")]
    BadParameters {
        /// The whole request, trimmed.
        request: String,
        /// What is wrong.
        what: String,
    },
}

impl<'a> FailureRequest<'a> {
    /// Parses one request (see [`FailureRequest`] for the syntax); leading,
    /// trailing and repeated white space is ignored. Allocates only for an
    /// error.
    pub fn parse(text: &'a str) -> Result<FailureRequest<'a>, FailureParseError> {
        let mut words = text.split_whitespace();
        let (Some(target), Some(word)) = (words.next(), words.next()) else {
            return Err(FailureParseError::Empty(text.into()));
        };
        let target = match target {
            "*" => FailureTarget::All,
            name => FailureTarget::Actuator(name),
        };
        let bad = |what: String| FailureParseError::BadParameters {
            request: text.trim().into(),
            what,
        };
        // At most three parameters are kept; `n` counts them all.
        let mut kept = [""; 3];
        let mut n = 0;
        for w in words {
            if let Some(slot) = kept.get_mut(n) {
                *slot = w;
            }
            n += 1;
        }
        let params = &kept[..n.min(kept.len())];
        if word == "clear" {
            let action = match (n, params) {
                (0, _) => FailureAction::ClearAll,
                (1, [k]) => FailureAction::Clear(
                    k.parse::<FailureKind>()
                        .map_err(|e| bad(format!("clear: {e}")))?,
                ),
                _ => return Err(bad("clear takes at most one failure kind".into())),
            };
            return Ok(FailureRequest { target, action });
        }
        let kind = word
            .parse::<FailureKind>()
            .map_err(|_| FailureParseError::UnknownFailure(word.into()))?;
        let names = kind.parameters();
        if n != names.len() {
            return Err(bad(match names.len() {
                0 => format!("{word} takes 0 parameters, got {n}"),
                1 => format!("{word} takes 1 parameter ({}), got {n}", names[0]),
                m => format!(
                    "{word} takes {m} parameters ({}), got {n}",
                    names.join(", ")
                ),
            }));
        }
        let f64_at = |i: usize| -> Result<f64, FailureParseError> {
            params[i]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad(format!(
                        "{} must be a finite number, got {:?}",
                        names[i], params[i]
                    ))
                })
        };
        let u32_at = |i: usize| -> Result<u32, FailureParseError> {
            params[i].parse::<u32>().map_err(|_| {
                bad(format!(
                    "{} must be a whole number, got {:?}",
                    names[i], params[i]
                ))
            })
        };
        let failure = match kind {
            FailureKind::Stuck => Failure::Stuck,
            FailureKind::Float => Failure::Float,
            FailureKind::Hardover => Failure::Hardover(
                params[0]
                    .parse::<HardoverDir>()
                    .map_err(|e| bad(e.to_string()))?,
            ),
            FailureKind::Drift => Failure::Drift {
                rate_rad_s: f64_at(0)?,
            },
            FailureKind::Oscillatory => Failure::Oscillatory {
                amplitude_rad: f64_at(0)?,
                frequency_hz: f64_at(1)?,
            },
            FailureKind::Delayed => Failure::Delayed {
                extra_ticks: u32_at(0)?,
            },
            FailureKind::Intermittent => Failure::Intermittent {
                start_probability: f64_at(0)?,
                min_ticks: u32_at(1)?,
                max_ticks: u32_at(2)?,
            },
        };
        failure
            .validate()
            .map_err(|e| bad(format!("{} {}", e.field, e.detail())))?;
        Ok(FailureRequest {
            target,
            action: FailureAction::Set(failure),
        })
    }

    /// The channel indices the request is for, given the rig's channel
    /// `names` in index order: all of them for `*`, else the one named.
    pub fn channels<S: AsRef<str>>(&self, names: &[S]) -> Result<Range<u32>, FailureParseError> {
        match self.target {
            FailureTarget::All => Ok(0..names.len() as u32),
            FailureTarget::Actuator(name) => names
                .iter()
                .position(|n| n.as_ref() == name)
                .map(|i| i as u32..i as u32 + 1)
                .ok_or_else(|| FailureParseError::UnknownActuator(name.into())),
        }
    }

    /// The commands to send to the tick ([`FailureSender`](crate::FailureSender)),
    /// one per channel the request is for.
    pub fn commands<S: AsRef<str>>(
        &self,
        names: &[S],
    ) -> Result<impl Iterator<Item = FailureCommand> + use<'_, S>, FailureParseError> {
        let action = self.action;
        Ok(self
            .channels(names)?
            .map(move |channel| FailureCommand { channel, action }))
    }
}

impl fmt::Display for FailureTarget<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FailureTarget::All => f.write_str("*"),
            FailureTarget::Actuator(name) => f.write_str(name),
        }
    }
}

/// The request's action in the request syntax (`stuck`, `hardover max`,
/// `drift 0.01`, `clear`, `clear drift`); it parses back to the same action.
impl fmt::Display for FailureAction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            FailureAction::ClearAll => f.write_str("clear"),
            FailureAction::Clear(k) => write!(f, "clear {k}"),
            FailureAction::Set(failure) => {
                f.write_str(failure.kind().as_str())?;
                match failure {
                    Failure::Stuck | Failure::Float => Ok(()),
                    Failure::Hardover(dir) => write!(f, " {dir}"),
                    Failure::Drift { rate_rad_s } => write!(f, " {rate_rad_s}"),
                    Failure::Oscillatory {
                        amplitude_rad,
                        frequency_hz,
                    } => write!(f, " {amplitude_rad} {frequency_hz}"),
                    Failure::Delayed { extra_ticks } => write!(f, " {extra_ticks}"),
                    Failure::Intermittent {
                        start_probability,
                        min_ticks,
                        max_ticks,
                    } => write!(f, " {start_probability} {min_ticks} {max_ticks}"),
                }
            }
        }
    }
}

/// `<target> <action>`, the syntax [`FailureRequest::parse`] reads.
impl fmt::Display for FailureRequest<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.target, self.action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn action(s: &str) -> FailureAction {
        FailureRequest::parse(s).unwrap().action
    }

    fn err(s: &str) -> FailureParseError {
        FailureRequest::parse(s).unwrap_err()
    }

    #[test]
    fn documented_examples_parse() {
        let r = FailureRequest::parse("rudder stuck").unwrap();
        assert_eq!(r.target, FailureTarget::Actuator("rudder"));
        assert_eq!(r.action, FailureAction::Set(Failure::Stuck));
        let r = FailureRequest::parse("  elevon_l   drift 0.01 ").unwrap();
        assert_eq!(r.target, FailureTarget::Actuator("elevon_l"));
        assert_eq!(
            r.action,
            FailureAction::Set(Failure::Drift { rate_rad_s: 0.01 })
        );
        let r = FailureRequest::parse("* clear").unwrap();
        assert_eq!(r.target, FailureTarget::All);
        assert_eq!(r.action, FailureAction::ClearAll);
        assert_eq!(
            action("rudder clear float"),
            FailureAction::Clear(FailureKind::Float)
        );
        assert_eq!(
            action("rudder hardover min"),
            FailureAction::Set(Failure::Hardover(HardoverDir::Min))
        );
        assert_eq!(
            action("rudder hardover +"),
            FailureAction::Set(Failure::Hardover(HardoverDir::Max))
        );
        assert_eq!(
            action("rudder intermittent 0.1 2 5"),
            FailureAction::Set(Failure::Intermittent {
                start_probability: 0.1,
                min_ticks: 2,
                max_ticks: 5
            })
        );
        assert_eq!(
            action("rudder oscillatory 0.01 2.5"),
            FailureAction::Set(Failure::Oscillatory {
                amplitude_rad: 0.01,
                frequency_hz: 2.5
            })
        );
        assert_eq!(
            action("rudder delayed 3"),
            FailureAction::Set(Failure::Delayed { extra_ticks: 3 })
        );
        assert_eq!(action("rudder float"), FailureAction::Set(Failure::Float));
    }

    #[test]
    fn bad_requests_are_refused_with_the_reason() {
        assert_eq!(err(""), FailureParseError::Empty("".into()));
        assert_eq!(err("rudder"), FailureParseError::Empty("rudder".into()));
        assert_eq!(
            err("rudder melt"),
            FailureParseError::UnknownFailure("melt".into())
        );
        assert_eq!(
            err("rudder drift").to_string(),
            "failure request \"rudder drift\": drift takes 1 parameter (rate_rad_s), got 0"
        );
        assert_eq!(
            err("rudder intermittent 0.1 1 2 3 4 5").to_string(),
            "failure request \"rudder intermittent 0.1 1 2 3 4 5\": intermittent takes 3 parameters (start_probability, min_ticks, max_ticks), got 6"
        );
        assert!(err("rudder drift nan").to_string().contains("finite"));
        assert!(err("rudder stuck now").to_string().contains("takes 0"));
        assert!(err("rudder hardover up").to_string().contains("max or min"));
        assert!(
            err("rudder delayed -1")
                .to_string()
                .contains("extra_ticks must be a whole number")
        );
        assert!(
            err("rudder clear melt")
                .to_string()
                .contains("unknown failure kind")
        );
        assert!(
            err("rudder clear drift float")
                .to_string()
                .contains("at most one")
        );
        // Core's own parameter check runs too.
        assert_eq!(
            err("rudder intermittent 2.0 1 1").to_string(),
            "failure request \"rudder intermittent 2.0 1 1\": start_probability must be in [0, 1] (got 2)"
        );
    }

    #[test]
    fn unknown_failure_lists_every_kind() {
        let msg = err("rudder melt").to_string();
        for k in FailureKind::ALL {
            assert!(msg.contains(k.as_str()), "{msg}");
        }
        assert!(msg.ends_with("intermittent or clear)"), "{msg}");
    }

    #[test]
    fn targets_resolve_against_the_channel_names() {
        let names = ["rudder", "elevon_l", "elevon_r"];
        let r = FailureRequest::parse("* stuck").unwrap();
        assert_eq!(r.channels(&names), Ok(0..3));
        let r = FailureRequest::parse("elevon_r clear").unwrap();
        assert_eq!(r.channels(&names), Ok(2..3));
        let cmds: Vec<_> = r.commands(&names).unwrap().collect();
        assert_eq!(
            cmds,
            [FailureCommand {
                channel: 2,
                action: FailureAction::ClearAll
            }]
        );
        let r = FailureRequest::parse("aileron stuck").unwrap();
        assert_eq!(
            r.channels(&names),
            Err(FailureParseError::UnknownActuator("aileron".into()))
        );
    }

    #[test]
    fn display_writes_what_parse_reads() {
        for text in [
            "rudder stuck",
            "* hardover max",
            "rudder hardover min",
            "rudder float",
            "rudder drift -0.015",
            "rudder oscillatory 0.01 2.5",
            "rudder delayed 3",
            "rudder intermittent 0.1 2 5",
            "rudder clear",
            "* clear intermittent",
            "rudder drift 0.00000000000000000001",
        ] {
            let r = FailureRequest::parse(text).unwrap();
            assert_eq!(r.to_string(), text);
            assert_eq!(FailureRequest::parse(&r.to_string()).unwrap(), r);
        }
    }
}
