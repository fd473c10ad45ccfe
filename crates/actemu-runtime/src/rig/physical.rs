//! The non-linear physical mode of one loaded actuator: where a model's
//! continuous equations and its non-linearities become a
//! [`NonlinearPlant`]. `check`, the rig loader and the bench build the
//! physical plant only through [`physical_plant`], so what a model offers
//! to the mode is decided in one place.

use actemu_core::{NonlinearError, NonlinearPlant, Nonlinearities};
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
