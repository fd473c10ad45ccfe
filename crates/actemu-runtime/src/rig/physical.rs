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

#[cfg(test)]
mod tests {
    use super::*;
    use actemu_core::{ChannelPlantSpec, Failure, InputFrame, RigBuilder, Sample};

    /// The rig a run steps is built from its description, which rebuilds
    /// a physical channel from the recorded continuous model: it must step
    /// exactly as the plants [`physical_spec`] builds from the loaded model
    /// (run = replay = the one place a model becomes a physical plant).
    #[test]
    fn the_described_physical_channel_steps_like_physical_plant_bit_for_bit() {
        let rig =
            crate::rig::load("../../launch-configs/stage1-ema-tvc-physical.toml".as_ref()).unwrap();
        let a = &rig.actuators[0];
        let nl = a.physical.expect("a physical actuator");
        let direct = physical_spec(&a.model, rig.dt_s, &nl).unwrap();
        let described = rig.description().actuators[0].channel_plant_spec().unwrap();
        assert!(matches!(described, ChannelPlantSpec::Physical(_)));
        let run = |spec: ChannelPlantSpec| {
            let mut r = RigBuilder::new(rig.dt_s)
                .channel(a.config.clone(), spec)
                .build()
                .unwrap();
            let mut frame = InputFrame::new(1);
            let mut bits = Vec::new();
            for k in 0..400u64 {
                if k == 150 {
                    r.set_failure(0, Failure::Float).unwrap();
                }
                if k == 250 {
                    r.clear_all_failures(0).unwrap();
                }
                let s = |value| Sample {
                    value,
                    seq: k + 1,
                    stamp_ns: k,
                };
                frame.offer_cmd(0, s(0.05));
                frame.offer_load(0, s(300.0));
                let st = r.step(&frame)[0];
                bits.extend([st.delta, st.delta_dot, st.delta_ddot].map(f64::to_bits));
            }
            bits
        };
        assert_eq!(run(direct.into()), run(described));
    }
}
