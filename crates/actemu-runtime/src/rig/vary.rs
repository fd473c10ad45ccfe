//! Changing one model parameter of a loaded rig (`sim --set`, `sweep
//! --vary`): the actuator's data set with one value replaced, rebuilt,
//! checked and discretized as loading does, so a run with the change is
//! the run of a rig file holding that value. `physical.<key>` sets a
//! non-linearity of a physical-mode channel (`[actuator.physical]`).

use actemu_core::PlantSpec;

use super::LoadedRig;
use super::physical::physical_spec;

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

impl LoadedRig {
    /// Sets the model parameter `param` (its TOML field name, e.g. `kfb`,
    /// or its Flixan symbol, case-insensitively) of the actuator `actuator`
    /// to `value`, and rebuilds that channel's model and plant at the rig's
    /// dt. A model that was stable must stay stable (one loaded with
    /// `allow_unstable` may be anything the builder accepts); a physical
    /// channel's plants must still build. `param` = `physical.<key>` sets
    /// the non-linearity `<key>` of a physical-mode channel instead. The
    /// rig text is left as it was read; the description (and so an MCAP
    /// log) carries the changed matrices and parameters.
    ///
    /// # Errors
    /// An unknown actuator or parameter, or a value the model refuses; the
    /// rig is then unchanged.
    pub fn set_model_param(
        &mut self,
        actuator: &str,
        param: &str,
        value: f64,
    ) -> Result<(), SetParamError> {
        let names = self.names().join(", ");
        let dt = self.dt_s;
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
        rig.set_model_param("elevon_li", "KFB", kfb * 1.1).unwrap();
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
        rig.set_model_param("tvc_yaw", "physical.screw_static_friction_ft_lb", 5.0)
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
            .set_model_param("tvc_yaw", "physical.screw_static_friction_ft_lb", -1.0)
            .unwrap_err();
        assert!(matches!(e, SetParamError::Physical { .. }), "{e}");
        let e = rig
            .set_model_param("tvc_yaw", "physical.stiction", 1.0)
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
        rig.set_model_param("tvc_yaw", "je", 40.0).unwrap();
        assert_eq!(get(&rig, 1), Some(5.0));
        rig.build_rig();
    }

    #[test]
    fn mistakes_name_what_there_is_and_change_nothing() {
        let mut rig = elevons();
        let e = rig.set_model_param("aileron", "kfb", 1.0).unwrap_err();
        assert!(e.to_string().contains("elevon_lo, elevon_li"), "{e}");
        let e = rig.set_model_param("elevon_lo", "zeta", 1.0).unwrap_err();
        assert!(e.to_string().contains("kfb"), "{e}");
        let phi = rig.actuators[0].plant.nominal.phi().clone();
        let e = rig.set_model_param("elevon_lo", "kfb", -5.0).unwrap_err();
        assert!(matches!(e, SetParamError::Model { .. }), "{e}");
        assert_eq!(rig.actuators[0].plant.nominal.phi(), &phi);
        assert!(split_param("nodot").is_err());
        let e = rig
            .set_model_param("elevon_lo", "physical.hinge_coulomb", 1.0)
            .unwrap_err();
        assert!(matches!(e, SetParamError::NotPhysical { .. }), "{e}");
        assert_eq!(split_param("a.b.c").unwrap(), ("a", "b.c"));
    }
}
