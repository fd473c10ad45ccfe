//! Changing one parameter of a loaded rig (`sim --set`, `sweep --vary`,
//! `sweep --random`), the one place they are changed: a model parameter
//! (the actuator's data set with one value replaced, rebuilt, checked and
//! discretized as loading does), `physical.<key>` (a non-linearity of a
//! physical-mode channel, `[actuator.physical]`), or a limit or scheduled
//! failure (`limits.max_deg`, `failure.stuck.start_s`, …; see
//! [`super::vary_config`]). A run with the change is the run of a rig file
//! holding that value.

use actemu_core::PlantSpec;

use super::LoadedRig;
use super::physical::physical_spec;
use super::vary_config::{is_config_param, with_config_param};

/// Why a parameter could not be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SetParamError {
    /// No `actuator.param` in the text.
    #[error("`{0}`: expected <actuator>.<parameter>, e.g. rudder.kfb")]
    Syntax(String),
    /// The rig has no actuator of that name.
    #[error("no actuator named \"{name}\"; the rig has: {names}")]
    Actuator {
        /// The name given.
        name: String,
        /// The rig's actuators, comma-separated.
        names: String,
    },
    /// The actuator's model type has no parameter of that name.
    #[error("{actuator}: model type {kind} has no parameter \"{param}\"; it has: {params}")]
    Param {
        /// The actuator.
        actuator: String,
        /// The model type's id.
        kind: &'static str,
        /// The name given.
        param: String,
        /// Its parameters (TOML field names), comma-separated.
        params: String,
    },
    /// `physical.<key>` on a channel in the linear mode.
    #[error(
        "{actuator}.{param}: the actuator runs in the linear mode; set mode = \"physical\" in the rig file to vary its non-linearities"
    )]
    NotPhysical {
        /// The actuator.
        actuator: String,
        /// The parameter as given.
        param: String,
    },
    /// `physical.<key>` names no non-linearity.
    #[error("{actuator}: the physical mode has no parameter \"{key}\"; it has: {params}")]
    PhysicalParam {
        /// The actuator.
        actuator: String,
        /// The name given.
        key: String,
        /// [`actemu_core::Nonlinearities::parameters`], comma-separated.
        params: String,
    },
    /// The physical-mode plant does not build with the value (a case's
    /// own error in a sweep, like [`SetParamError::Model`]).
    #[error("{actuator}.physical.{key} = {value}: {why}")]
    Physical {
        /// The actuator.
        actuator: String,
        /// The parameter's name in `[actuator.physical]`.
        key: String,
        /// The value.
        value: f64,
        /// What is wrong.
        why: String,
    },
    /// A limit or failure target that does not exist (`limits.top`,
    /// `failure.jammed.start_s`).
    #[error("{actuator}: no parameter \"{param}\"; expected {expected}")]
    ConfigParam {
        /// The actuator.
        actuator: String,
        /// The parameter as given.
        param: String,
        /// The targets of that kind, in words.
        expected: String,
    },
    /// A limit or failure target this channel's rig file does not allow:
    /// one end of `limits` on an actuator without limits, a parameter of a
    /// failure it does not schedule, or of one it schedules twice.
    #[error("{actuator}: {why}")]
    Unavailable {
        /// The actuator.
        actuator: String,
        /// The parameter as given.
        param: String,
        /// Why, and what to write in the rig file instead.
        why: String,
    },
    /// The changed limits or failures break a rule of the rig file (limits
    /// out of order, a drift beyond the reach, an end before the start, …;
    /// a case's own error in a sweep, like [`SetParamError::Model`]).
    #[error("{actuator}.{param} = {value}: {why}")]
    Config {
        /// The actuator.
        actuator: String,
        /// The parameter as given.
        param: String,
        /// The value.
        value: f64,
        /// The rule broken.
        why: String,
    },
    /// The changed data set is not physical, not stable, or cannot be
    /// discretized.
    #[error("{actuator}.{param} = {value}: {why}")]
    Model {
        /// The actuator.
        actuator: String,
        /// The parameter.
        param: String,
        /// The value.
        value: f64,
        /// What is wrong with the model.
        why: String,
    },
}

/// `actuator.param` split at its first dot.
pub fn split_param(target: &str) -> Result<(&str, &str), SetParamError> {
    match target.split_once('.') {
        Some((a, p)) if !a.is_empty() && !p.is_empty() => Ok((a, p)),
        _ => Err(SetParamError::Syntax(target.to_string())),
    }
}

impl SetParamError {
    /// Whether the error is the value's (the parameter exists but refuses
    /// this value: [`SetParamError::Model`], [`SetParamError::Physical`],
    /// [`SetParamError::Config`]) rather than the target's. A sweep checks
    /// its targets once and makes a value's error that case's row.
    pub fn is_value_error(&self) -> bool {
        matches!(
            self,
            SetParamError::Model { .. }
                | SetParamError::Physical { .. }
                | SetParamError::Config { .. }
        )
    }
}

impl LoadedRig {
    /// Sets parameter `param` of the actuator `actuator` to `value`, the
    /// one function `sim --set`, `sweep --vary` and `sweep --random` go
    /// through:
    ///
    /// | `param` | sets |
    /// |---|---|
    /// | `kfb`, `KFB`, … | the model parameter (its TOML field name or Flixan symbol, case-insensitively); the model and plant are rebuilt at the rig's dt |
    /// | `physical.<key>` | the non-linearity `<key>` of a physical-mode channel |
    /// | `limits.max_deg`, `stops.min_rad`, `rate_limit.deg_s`, `deadband.width_deg`, `bias_rad`, … | the effects chain, by the rig file's keys |
    /// | `failure.<kind>.start_s`, `….end_s`, `failure.drift.rate_rad_s`, … | the rig file's one scheduled failure of that kind (`stuck` and `float` are added if absent) |
    ///
    /// Every change passes the checks loading does: a model that was
    /// stable must stay stable (one loaded with `allow_unstable` may be
    /// anything the builder accepts), a physical channel's plants must
    /// still build, a changed channel config must pass
    /// [`actemu_core::ChannelConfig::validate`] and the rig must build. The
    /// rig text is left as it was read; the description (and so an MCAP
    /// log) carries the changed matrices, parameters and config.
    ///
    /// # Errors
    /// An unknown actuator or parameter, a limit or failure the rig file
    /// lacks ([`SetParamError::Unavailable`]), or a value refused
    /// ([`SetParamError::is_value_error`]); the rig is then unchanged.
    pub fn set_param(
        &mut self,
        actuator: &str,
        param: &str,
        value: f64,
    ) -> Result<(), SetParamError> {
        let names = self.names().join(", ");
        let dt = self.dt_s;
        if is_config_param(param) {
            return self.set_config_param(actuator, param, value, names);
        }
        let a = self
            .actuators
            .iter_mut()
            .find(|a| a.name == actuator)
            .ok_or_else(|| SetParamError::Actuator {
                name: actuator.to_string(),
                names,
            })?;
        if let Some(key) = param.strip_prefix("physical.") {
            let perr = |why: String| SetParamError::Physical {
                actuator: actuator.to_string(),
                key: key.to_string(),
                value,
                why,
            };
            let Some(mut nl) = a.physical else {
                return Err(SetParamError::NotPhysical {
                    actuator: actuator.to_string(),
                    param: param.to_string(),
                });
            };
            if nl.get(key).is_none() {
                return Err(SetParamError::PhysicalParam {
                    actuator: actuator.to_string(),
                    key: key.to_string(),
                    params: actemu_core::Nonlinearities::parameters()
                        .iter()
                        .map(|(k, _)| *k)
                        .collect::<Vec<_>>()
                        .join(", "),
                });
            }
            if !value.is_finite() {
                return Err(perr("must be a finite number".into()));
            }
            nl.set(key, value).map_err(|e| perr(e.to_string()))?;
            physical_spec(&a.model, dt, &nl).map_err(|e| perr(e.to_string()))?;
            a.physical = Some(nl);
            return Ok(());
        }
        let mut data = a.model.data.clone();
        let kind = data.kind();
        let specs = kind.specs();
        let i = specs
            .iter()
            .position(|s| {
                s.field.eq_ignore_ascii_case(param) || s.symbol.eq_ignore_ascii_case(param)
            })
            .ok_or_else(|| SetParamError::Param {
                actuator: actuator.to_string(),
                kind: kind.id(),
                param: param.to_string(),
                params: specs.iter().map(|s| s.field).collect::<Vec<_>>().join(", "),
            })?;
        let model_err = |why: String| SetParamError::Model {
            actuator: actuator.to_string(),
            param: specs[i].field.to_string(),
            value,
            why,
        };
        let mut values = data.params.values();
        values[i] = value;
        data.params = actemu_models::ActuatorParams::from_values(kind, &values)
            .expect("the values of the same kind");
        let model = data.build().map_err(|e| model_err(e.to_string()))?;
        let stable = model.require_stable();
        if a.stable
            && let Err(e) = stable
        {
            return Err(model_err(e.to_string()));
        }
        let nominal = model
            .ss
            .discretize(dt)
            .map_err(|e| model_err(e.to_string()))?;
        let float = model
            .float_ss
            .discretize(dt)
            .map_err(|e| model_err(e.to_string()))?;
        if let Some(nl) = &a.physical {
            physical_spec(&model, dt, nl).map_err(|e| model_err(format!("physical mode: {e}")))?;
        }
        a.plant = PlantSpec {
            nominal,
            float: Some(float),
            delta_state: model.delta_state,
            delta_dot_state: model.delta_dot_state,
        };
        a.stable = model.is_stable();
        a.model = model;
        Ok(())
    }

    /// [`LoadedRig::set_param`] for a limit or failure target.
    fn set_config_param(
        &mut self,
        actuator: &str,
        param: &str,
        value: f64,
        names: String,
    ) -> Result<(), SetParamError> {
        let i = self
            .actuators
            .iter()
            .position(|a| a.name == actuator)
            .ok_or_else(|| SetParamError::Actuator {
                name: actuator.to_string(),
                names,
            })?;
        let c = with_config_param(&self.actuators[i].config, self.dt_s, actuator, param, value)?;
        let old = std::mem::replace(&mut self.actuators[i].config, c);
        // The rules that need the plant (a float variant for `float`), as
        // loading checks them: by building the rig.
        if let Err(e) = self.description().build_rig() {
            self.actuators[i].config = old;
            return Err(SetParamError::Config {
                actuator: actuator.to_string(),
                param: param.to_string(),
                value,
                why: e.to_string(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn elevons() -> LoadedRig {
        crate::rig::load("../../launch-configs/shuttle-elevons.toml".as_ref()).unwrap()
    }

    #[test]
    fn a_set_parameter_rebuilds_that_channel_only() {
        let mut rig = elevons();
        let before = rig.actuators[1].plant.nominal.phi().clone();
        let kfb = rig.actuators[1].model.data.params.values()[10];
        rig.set_param("elevon_li", "KFB", kfb * 1.1).unwrap();
        assert_eq!(rig.actuators[1].model.data.params.values()[10], kfb * 1.1);
        assert_ne!(rig.actuators[1].plant.nominal.phi(), &before);
        assert_eq!(rig.actuators[0].plant.nominal.phi(), &before);
        // The rebuilt rig builds and runs.
        let _ = rig.build_rig();
    }

    #[test]
    fn a_physical_parameter_is_set_by_name_and_checked_with_the_plant() {
        let mut rig =
            crate::rig::load("../../launch-configs/stage1-ema-tvc-physical.toml".as_ref()).unwrap();
        rig.set_param("tvc_yaw", "physical.screw_static_friction_ft_lb", 5.0)
            .unwrap();
        let get = |rig: &LoadedRig, i: usize| {
            rig.actuators[i]
                .physical
                .unwrap()
                .get("screw_static_friction_ft_lb")
        };
        assert_eq!(get(&rig, 1), Some(5.0));
        assert_eq!(get(&rig, 0), Some(2.0));
        let e = rig
            .set_param("tvc_yaw", "physical.screw_static_friction_ft_lb", -1.0)
            .unwrap_err();
        assert!(matches!(e, SetParamError::Physical { .. }), "{e}");
        let e = rig
            .set_param("tvc_yaw", "physical.stiction", 1.0)
            .unwrap_err();
        assert!(e.to_string().contains("hinge_coulomb_band"), "{e}");
        assert_eq!(get(&rig, 1), Some(5.0));
        // The description carries the new value (a log records it).
        let d = rig.description();
        let p = d.actuators[1].physical.as_ref().unwrap();
        assert!(
            p.parameters
                .contains(&("screw_static_friction_ft_lb".into(), 5.0))
        );
        // A model parameter of a physical channel rebuilds and stays physical.
        rig.set_param("tvc_yaw", "je", 40.0).unwrap();
        assert_eq!(get(&rig, 1), Some(5.0));
        rig.build_rig();
    }

    #[test]
    fn mistakes_name_what_there_is_and_change_nothing() {
        let mut rig = elevons();
        let e = rig.set_param("aileron", "kfb", 1.0).unwrap_err();
        assert!(e.to_string().contains("elevon_lo, elevon_li"), "{e}");
        let e = rig.set_param("elevon_lo", "zeta", 1.0).unwrap_err();
        assert!(e.to_string().contains("kfb"), "{e}");
        let phi = rig.actuators[0].plant.nominal.phi().clone();
        let e = rig.set_param("elevon_lo", "kfb", -5.0).unwrap_err();
        assert!(matches!(e, SetParamError::Model { .. }), "{e}");
        assert_eq!(rig.actuators[0].plant.nominal.phi(), &phi);
        assert!(split_param("nodot").is_err());
        let e = rig
            .set_param("elevon_lo", "physical.hinge_coulomb", 1.0)
            .unwrap_err();
        assert!(matches!(e, SetParamError::NotPhysical { .. }), "{e}");
        assert_eq!(split_param("a.b.c").unwrap(), ("a", "b.c"));
    }
}
