//! The `~/set_failure` request syntax (std_msgs/String); see
//! [`parse_failure_request`].

use actemu_core::{Failure, FailureAction, FailureKind, HardoverDir};

/// Why a `~/set_failure` request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FailureRequestError {
    /// Fewer than two words.
    #[error("failure request {0:?}: expected \"<actuator|*> <failure> [parameters]\"")]
    Empty(String),
    /// The actuator name is not in the rig.
    #[error("failure request: unknown actuator {0:?}")]
    UnknownActuator(String),
    /// The failure word is not one of the documented ones.
    #[error(
        "failure request: unknown failure {0:?} (expected stuck, hardover, float, drift, oscillatory, delayed, intermittent or clear)"
    )]
    UnknownFailure(String),
    /// Wrong number of parameters, or one does not parse or is out of range.
    #[error("failure request {request:?}: {what}")]
    BadParameters {
        /// The whole request.
        request: String,
        /// What is wrong.
        what: String,
    },
}

/// A parsed request: the channels it targets and what to do to each.
#[derive(Debug, Clone, PartialEq)]
pub struct FailureRequest {
    /// Channel indices in config order (all of them for `*`).
    pub channels: Vec<u32>,
    /// The action for each channel.
    pub action: FailureAction,
}

fn kind_of(word: &str) -> Option<FailureKind> {
    Some(match word {
        "stuck" => FailureKind::Stuck,
        "hardover" => FailureKind::Hardover,
        "float" => FailureKind::Float,
        "drift" => FailureKind::Drift,
        "oscillatory" => FailureKind::Oscillatory,
        "delayed" => FailureKind::Delayed,
        "intermittent" => FailureKind::Intermittent,
        _ => return None,
    })
}

/// Parses one `~/set_failure` request against the rig's actuator `names`.
///
/// One request per message, words separated by white space:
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
/// `*` applies the request to every actuator; `clear` without a kind clears
/// every failure of the actuator. Examples: `rudder stuck`, `rudder clear`,
/// `elevon_l drift 0.01`, `* clear`.
///
/// A refused request is logged and counted by the port
/// ([`PortStats::failure_rejected`](crate::PortStats::failure_rejected));
/// an applied one is logged and goes to the tick through core's
/// `FailureSender` (it acts at the next tick).
pub fn parse_failure_request(
    text: &str,
    names: &[String],
) -> Result<FailureRequest, FailureRequestError> {
    let words: Vec<&str> = text.split_whitespace().collect();
    if words.len() < 2 {
        return Err(FailureRequestError::Empty(text.into()));
    }
    let channels: Vec<u32> = if words[0] == "*" {
        (0..names.len() as u32).collect()
    } else {
        match names.iter().position(|n| n == words[0]) {
            Some(i) => vec![i as u32],
            None => return Err(FailureRequestError::UnknownActuator(words[0].into())),
        }
    };
    let params = &words[2..];
    let bad = |what: String| FailureRequestError::BadParameters {
        request: text.trim().into(),
        what,
    };
    let want = |n: usize| {
        if params.len() == n {
            Ok(())
        } else {
            Err(bad(format!(
                "{} takes {n} parameter(s), got {}",
                words[1],
                params.len()
            )))
        }
    };
    let f64_at = |i: usize, name: &str| -> Result<f64, FailureRequestError> {
        params[i]
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                bad(format!(
                    "{name} must be a finite number, got {:?}",
                    params[i]
                ))
            })
    };
    let u32_at = |i: usize, name: &str| -> Result<u32, FailureRequestError> {
        params[i].parse::<u32>().map_err(|_| {
            bad(format!(
                "{name} must be a whole number, got {:?}",
                params[i]
            ))
        })
    };
    let action = match words[1] {
        "clear" => match params {
            [] => FailureAction::ClearAll,
            [k] => FailureAction::Clear(
                kind_of(k).ok_or_else(|| bad(format!("unknown failure kind {k:?} to clear")))?,
            ),
            _ => return Err(bad("clear takes at most one failure kind".into())),
        },
        "stuck" => {
            want(0)?;
            FailureAction::Set(Failure::Stuck)
        }
        "float" => {
            want(0)?;
            FailureAction::Set(Failure::Float)
        }
        "hardover" => {
            want(1)?;
            let dir = match params[0] {
                "max" | "+" => HardoverDir::Max,
                "min" | "-" => HardoverDir::Min,
                d => {
                    return Err(bad(format!(
                        "hardover direction must be max or min, got {d:?}"
                    )));
                }
            };
            FailureAction::Set(Failure::Hardover(dir))
        }
        "drift" => {
            want(1)?;
            FailureAction::Set(Failure::Drift {
                rate_rad_s: f64_at(0, "rate_rad_s")?,
            })
        }
        "oscillatory" => {
            want(2)?;
            FailureAction::Set(Failure::Oscillatory {
                amplitude_rad: f64_at(0, "amplitude_rad")?,
                frequency_hz: f64_at(1, "frequency_hz")?,
            })
        }
        "delayed" => {
            want(1)?;
            FailureAction::Set(Failure::Delayed {
                extra_ticks: u32_at(0, "extra_ticks")?,
            })
        }
        "intermittent" => {
            want(3)?;
            FailureAction::Set(Failure::Intermittent {
                start_probability: f64_at(0, "start_probability")?,
                min_ticks: u32_at(1, "min_ticks")?,
                max_ticks: u32_at(2, "max_ticks")?,
            })
        }
        w => return Err(FailureRequestError::UnknownFailure(w.into())),
    };
    if let FailureAction::Set(f) = &action
        && let Err(e) = f.validate()
    {
        return Err(bad(format!("{} {} (got {})", e.field, e.expected, e.value)));
    }
    Ok(FailureRequest { channels, action })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        vec!["rudder".into(), "elevon_l".into()]
    }

    #[test]
    fn documented_examples_parse() {
        let n = names();
        let r = parse_failure_request("rudder stuck", &n).unwrap();
        assert_eq!(r.channels, [0]);
        assert_eq!(r.action, FailureAction::Set(Failure::Stuck));
        let r = parse_failure_request("  elevon_l   drift 0.01 ", &n).unwrap();
        assert_eq!(r.channels, [1]);
        assert_eq!(
            r.action,
            FailureAction::Set(Failure::Drift { rate_rad_s: 0.01 })
        );
        let r = parse_failure_request("* clear", &n).unwrap();
        assert_eq!(r.channels, [0, 1]);
        assert_eq!(r.action, FailureAction::ClearAll);
        let r = parse_failure_request("rudder clear float", &n).unwrap();
        assert_eq!(r.action, FailureAction::Clear(FailureKind::Float));
        let r = parse_failure_request("rudder hardover min", &n).unwrap();
        assert_eq!(
            r.action,
            FailureAction::Set(Failure::Hardover(HardoverDir::Min))
        );
        let r = parse_failure_request("rudder intermittent 0.1 2 5", &n).unwrap();
        assert_eq!(
            r.action,
            FailureAction::Set(Failure::Intermittent {
                start_probability: 0.1,
                min_ticks: 2,
                max_ticks: 5
            })
        );
        let r = parse_failure_request("rudder oscillatory 0.01 2.5", &n).unwrap();
        assert!(matches!(
            r.action,
            FailureAction::Set(Failure::Oscillatory { .. })
        ));
        let r = parse_failure_request("rudder delayed 3", &n).unwrap();
        assert_eq!(
            r.action,
            FailureAction::Set(Failure::Delayed { extra_ticks: 3 })
        );
    }

    #[test]
    fn bad_requests_are_refused_with_the_reason() {
        let n = names();
        let err = |s: &str| parse_failure_request(s, &n).unwrap_err();
        assert_eq!(err(""), FailureRequestError::Empty("".into()));
        assert_eq!(err("rudder"), FailureRequestError::Empty("rudder".into()));
        assert_eq!(
            err("aileron stuck"),
            FailureRequestError::UnknownActuator("aileron".into())
        );
        assert_eq!(
            err("rudder melt"),
            FailureRequestError::UnknownFailure("melt".into())
        );
        assert!(
            err("rudder drift")
                .to_string()
                .contains("takes 1 parameter")
        );
        assert!(err("rudder drift nan").to_string().contains("finite"));
        assert!(err("rudder stuck now").to_string().contains("takes 0"));
        assert!(err("rudder hardover up").to_string().contains("max or min"));
        assert!(
            err("rudder delayed -1")
                .to_string()
                .contains("whole number")
        );
        assert!(
            err("rudder clear melt")
                .to_string()
                .contains("unknown failure kind")
        );
        // Core's own parameter check runs too.
        assert!(matches!(
            err("rudder intermittent 2.0 1 1"),
            FailureRequestError::BadParameters { .. }
        ));
    }
}
