//! The non-linear physical mode of one loaded actuator: where a model's
//! continuous equations and its non-linearities become a
//! [`NonlinearPlant`]. `check`, the rig loader and the bench build the
//! physical plant only through [`physical_plant`], so what a model offers
//! to the mode is decided in one place.
//!
//! Each non-linearity parameter switched on in [`Nonlinearities`] finds
//! its [`PhysicalPoint`] among the model's [`PhysicalSite`]s (the models
//! crate exposes them from the same equations as the linear build) and
//! becomes a core [`Site`] with the parameter's [`Law`]; the hinge's
//! (Coulomb and static friction, along the TL column) come from
//! [`hinge_sites`]. A parameter whose point the model type does not have is
//! [`NonlinearError::Unavailable`], naming both.

use actemu_core::{
    Law, NonlinearError, NonlinearPlant, Nonlinearities, PhysicalSpec, Site, hinge_sites,
    positive_parameter,
};
use actemu_models::{ActuatorModel, PhysicalPoint, PhysicalSite};

/// A core site with the model point it acts at (none for the hinge's) and
/// the earlier point its signal reads, if any.
type Placed = (Option<PhysicalPoint>, Option<(PhysicalPoint, f64)>, Site);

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
    let sites = physical_sites(model, float, nl)?;
    NonlinearPlant::with_sites(
        sys,
        dt_s,
        model.delta_state,
        model.delta_dot_state,
        *nl,
        sites,
    )
}

/// The sites [`physical_plant`] steps, in their evaluation order: what a
/// rig's description records so that the run and its replay build the
/// same plant from the recorded continuous model.
pub fn physical_sites(
    model: &ActuatorModel,
    float: bool,
    nl: &Nonlinearities,
) -> Result<Vec<Site>, NonlinearError> {
    let sys = if float { &model.float_ss } else { &model.ss };
    let sites = model_sites(model, nl)?;
    let mut all: Vec<Placed> = sites
        .into_iter()
        .map(|(ps, site)| (Some(ps.point), ps.signal_after, site))
        .collect();
    all.extend(
        hinge_sites(sys, model.delta_dot_state, nl)?
            .into_iter()
            .map(|s| (None, None, s)),
    );
    // Evaluation order: limits first (in the model's order, so a current
    // comes after the voltage it sees), then Coulomb friction, then
    // stiction, whose driving torque includes every earlier correction.
    let order = |p: &Option<PhysicalPoint>| {
        model
            .physical
            .iter()
            .position(|s| Some(s.point) == *p)
            .unwrap_or(usize::MAX)
    };
    all.sort_by_key(|(p, _, s)| {
        let rank = match s.law {
            Law::Coulomb { .. } => 1,
            Law::Stiction { .. } => 2,
            _ => 0,
        };
        (rank, order(p))
    });
    let points: Vec<Option<PhysicalPoint>> = all.iter().map(|(p, _, _)| *p).collect();
    Ok(all
        .into_iter()
        .map(|(_, after, mut site)| {
            // A current behind a voltage limit sees the limited voltage;
            // with the limit off its correction is 0 and the term goes.
            if let Some((point, weight)) = after
                && let Some(j) = points.iter().position(|p| *p == Some(point))
            {
                site.signal_sites.push((j, weight));
            }
            site
        })
        .collect())
}

/// The points a parameter acts at, in preference order (the first the
/// model has is used).
fn points_of(parameter: &str) -> &'static [PhysicalPoint] {
    use PhysicalPoint::*;
    match parameter {
        "current_limit_a" => &[MotorCurrent, ControllerOutput],
        "voltage_limit_v" => &[AmplifierVoltage, ControllerOutput],
        "motor_coulomb_ft_lb" => &[MotorRate],
        "screw_static_friction_ft_lb" => &[ScrewRate],
        "gear_backlash_rad" => &[GearDeflection],
        "valve_max_flow_ft3_s" => &[ValveFlow],
        "relief_pressure_lb_ft2" => &[LoadPressure],
        "ram_max_rate_ft_s" => &[RamRate],
        "relief_force_lb" => &[RamForce],
        "piston_max_rate_ft_s" => &[PistonRate],
        _ => &[],
    }
}

/// Whether `model`'s type has a place for the non-linearity `parameter`
/// (a switch of [`Nonlinearities`]): the hinge's every model has; the
/// others where the model exposes their physical point. What
/// [`physical_plant`] refuses as [`NonlinearError::Unavailable`] is exactly
/// what this says no to.
pub fn offers(model: &ActuatorModel, parameter: &str) -> bool {
    is_hinge(parameter) || model_point(model, parameter).is_some()
}

/// The hinge's parameters, acting along the TL column of every model.
fn is_hinge(parameter: &str) -> bool {
    matches!(parameter, "hinge_coulomb" | "gimbal_static_friction_ft_lb")
}

/// The model's physical site a parameter acts at: the first of its
/// points (in preference order) the model has.
fn model_point<'m>(model: &'m ActuatorModel, parameter: &str) -> Option<&'m PhysicalSite> {
    points_of(parameter)
        .iter()
        .find_map(|pt| model.physical.iter().find(|s| s.point == *pt))
}

/// The model's own sites for the parameters of `nl` switched on (the
/// hinge's excepted), each with the model's physical site it acts at.
fn model_sites<'m>(
    model: &'m ActuatorModel,
    nl: &Nonlinearities,
) -> Result<Vec<(&'m PhysicalSite, Site)>, NonlinearError> {
    let mut out: Vec<(&PhysicalSite, Site)> = Vec::new();
    for (parameter, value) in nl.switched_on() {
        if is_hinge(parameter) {
            continue;
        }
        let ps = model_point(model, parameter).ok_or(NonlinearError::Unavailable {
            parameter,
            model_type: model.kind().id(),
        })?;
        let law = law_of(parameter, value, ps, nl)?;
        // Two limits on one signal (EMA-B's vi: the voltage and the
        // current through Kamp) are one saturation at the smaller limit.
        if let Law::Saturation { limit } = law
            && let Some((_, s)) = out.iter_mut().find(|(p, _)| p.point == ps.point)
            && let Law::Saturation { limit: old } = s.law
        {
            if limit < old {
                s.law = law;
                s.name = parameter;
            }
            continue;
        }
        out.push((
            ps,
            Site {
                name: parameter,
                law,
                signal_state: ps.signal_state.clone(),
                signal_input: ps.signal_input,
                signal_sites: vec![],
                column: ps.column.clone(),
            },
        ));
    }
    Ok(out)
}

/// The law of `parameter` at `value` on the site `ps`, its qualifying
/// parameters checked.
fn law_of(
    parameter: &'static str,
    value: f64,
    ps: &PhysicalSite,
    nl: &Nonlinearities,
) -> Result<Law, NonlinearError> {
    let value = positive_parameter(parameter, value)?;
    let rate_state = || {
        ps.rate_state.ok_or(NonlinearError::SiteShape {
            site: parameter,
            what: "the signal (not a rate)",
            n_states: ps.column.len(),
        })
    };
    Ok(match parameter {
        // EMA-B: the amplifier makes Kamp·vi amperes, so |vi| ≤ I/Kamp
        // (the seed's Simulink Alim = 2 A, Kamp = 5 A/V).
        "current_limit_a" if ps.point == PhysicalPoint::ControllerOutput => Law::Saturation {
            limit: value / positive_parameter("amp_gain_a_per_v", nl.amp_gain_a_per_v)?,
        },
        "motor_coulomb_ft_lb" => Law::Coulomb {
            torque: value,
            band: positive_parameter("motor_coulomb_band_rad_s", nl.motor_coulomb_band_rad_s)?,
        },
        "screw_static_friction_ft_lb" => Law::Stiction {
            torque: value,
            rate_threshold: nl.screw_stiction_rate_rad_s,
            rate_state: rate_state()?,
        },
        // The parameter is the total play; the dead band is ± half of it.
        "gear_backlash_rad" => Law::DeadZone {
            half_width: value / 2.0,
        },
        _ if ps.bound => Law::Bound { limit: value },
        _ => Law::Saturation { limit: value },
    })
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
