//! The non-linear physical mode of one loaded actuator: where a model's
//! continuous equations and its non-linearities become a
//! [`NonlinearPlant`]. `check`, the rig loader and the bench build the
//! physical plant only through [`physical_plant`], so what a model offers
//! to the mode is decided in one place.

use actemu_core::{NonlinearError, NonlinearPlant, Nonlinearities, PhysicalSpec};
use actemu_models::ActuatorModel;

/// The physical-mode plant of `model` at rig step `dt_s` with the
/// non-linearities `nl`: the nominal equations, or with `float` the float
/// variant (zero actuator torque, same state vector).
pub fn physical_plant(
    model: &ActuatorModel,
    float: bool,
    dt_s: f64,
    nl: &Nonlinearities,
) -> Result<NonlinearPlant, NonlinearError> {
    let sys = if float { &model.float_ss } else { &model.ss };
    NonlinearPlant::new(sys, dt_s, model.delta_state, model.delta_dot_state, *nl)
}

/// The physical-mode plants of a channel, nominal and float, both through
/// [`physical_plant`]: what loading and `sim --set` check a physical
/// channel with (the rig itself is built from its description, which
/// rebuilds the same plants from the recorded continuous model).
pub(crate) fn physical_spec(
    model: &ActuatorModel,
    dt_s: f64,
    nl: &Nonlinearities,
) -> Result<PhysicalSpec, NonlinearError> {
    Ok(PhysicalSpec {
        nominal: physical_plant(model, false, dt_s, nl)?,
        float: Some(physical_plant(model, true, dt_s, nl)?),
    })
}
