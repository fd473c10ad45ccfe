//! The plant a channel steps: the linear [`Plant`] (exact ZOH, the default)
//! or the non-linear physical mode's [`NonlinearPlant`] pair.
//!
//! The effects chain sees one small API ([`ChannelPlant`]: step, state, δ,
//! float variant) whatever the mode, so stuck, float, hardover, the stops
//! and the plant guard act on a physical channel exactly as on a linear
//! one. The linear arm forwards to [`Plant::step`] unchanged, so its bits
//! and its speed are those of the linear stepper.

use super::{NonlinearPlant, Plant, PlantError, PlantSpec};

/// A channel in the non-linear physical mode: the nominal plant and,
/// optionally, its float (servo loop open) variant over the same state
/// vector, both built for the rig's `dt_s` (e.g. by
/// `actemu_runtime::rig::physical_plant`).
#[derive(Debug, Clone)]
pub struct PhysicalSpec {
    /// The nominal physical plant.
    pub nominal: NonlinearPlant,
    /// The float variant, same states in the same order.
    pub float: Option<NonlinearPlant>,
}

/// What [`RigBuilder::channel`](crate::RigBuilder::channel) takes for one
/// channel's plant: a linear [`PlantSpec`] or a [`PhysicalSpec`] (both
/// convert with `into()`).
#[derive(Debug, Clone)]
// A spec lives only while a rig is built: the variants' sizes cost nothing.
#[allow(clippy::large_enum_variant)]
pub enum ChannelPlantSpec {
    /// The exact ZOH linear model (the default mode).
    Linear(PlantSpec),
    /// The non-linear physical mode.
    Physical(PhysicalSpec),
}

impl From<PlantSpec> for ChannelPlantSpec {
    fn from(s: PlantSpec) -> Self {
        ChannelPlantSpec::Linear(s)
    }
}

impl From<PhysicalSpec> for ChannelPlantSpec {
    fn from(s: PhysicalSpec) -> Self {
        ChannelPlantSpec::Physical(s)
    }
}

/// The physical pair at run time. One plant holds the live state; when the
/// float request changes, the state is copied to the other one first, so a
/// `float` failure starts and ends without a jump (as the linear plant's
/// shared state vector does).
#[derive(Debug, Clone)]
pub(crate) struct PhysicalPlant {
    nominal: NonlinearPlant,
    float: Option<NonlinearPlant>,
    /// The float plant holds the live state.
    on_float: bool,
}

impl PhysicalPlant {
    fn new(spec: PhysicalSpec) -> Result<PhysicalPlant, PlantError> {
        let n = spec.nominal.state().len();
        if n == 0 {
            return Err(PlantError::NoStates);
        }
        if let Some(f) = &spec.float {
            if f.state().len() != n {
                return Err(PlantError::FloatStates {
                    got: f.state().len(),
                    expected: n,
                });
            }
            if f.dt_s() != spec.nominal.dt_s() {
                return Err(PlantError::FloatDt {
                    got: f.dt_s(),
                    expected: spec.nominal.dt_s(),
                });
            }
        }
        Ok(PhysicalPlant {
            nominal: spec.nominal,
            float: spec.float,
            on_float: false,
        })
    }

    #[inline]
    fn live(&self) -> &NonlinearPlant {
        match (&self.float, self.on_float) {
            (Some(f), true) => f,
            _ => &self.nominal,
        }
    }

    #[inline]
    fn live_mut(&mut self) -> &mut NonlinearPlant {
        match (&mut self.float, self.on_float) {
            (Some(f), true) => f,
            _ => &mut self.nominal,
        }
    }

    #[inline]
    fn step(&mut self, float: bool, u: [f64; 2]) -> [f64; 3] {
        let float = float && self.float.is_some();
        if float != self.on_float
            && let Some(f) = &mut self.float
        {
            // Copy within preallocated state vectors: no allocation.
            if float {
                f.state_mut().copy_from_slice(self.nominal.state());
            } else {
                self.nominal.state_mut().copy_from_slice(f.state());
            }
            self.on_float = float;
        }
        self.live_mut().step(u)
    }
}

/// The plant of one channel at run time. The physical pair is boxed so a
/// linear channel stays the size it was (the channel array's footprint is
/// part of the linear path's speed).
#[derive(Debug, Clone)]
pub(crate) enum ChannelPlant {
    Linear(Plant),
    Physical(Box<PhysicalPlant>),
}

impl ChannelPlant {
    /// Checks and builds the plant of `spec`.
    pub(crate) fn new(spec: ChannelPlantSpec) -> Result<ChannelPlant, PlantError> {
        Ok(match spec {
            ChannelPlantSpec::Linear(s) => ChannelPlant::Linear(Plant::new(&s)?),
            ChannelPlantSpec::Physical(s) => {
                ChannelPlant::Physical(Box::new(PhysicalPlant::new(s)?))
            }
        })
    }

    /// One rig step with `u = [δc, TL]` held, on the float variant if
    /// `float` and there is one; `[δ, δ̇, δ̈]` at its end.
    ///
    /// # Real-time
    /// Allocation-free: [`Plant::step`], or the physical plant's sub-steps.
    #[inline]
    pub(crate) fn step(&mut self, float: bool, u: [f64; 2]) -> [f64; 3] {
        match self {
            ChannelPlant::Linear(p) => p.step(float, u),
            ChannelPlant::Physical(p) => p.step(float, u),
        }
    }

    /// The linear plant, `None` in physical mode.
    pub(crate) fn linear(&self) -> Option<&Plant> {
        match self {
            ChannelPlant::Linear(p) => Some(p),
            ChannelPlant::Physical(_) => None,
        }
    }

    /// The state a batch lane copies: [`Plant::kernel_state`] (a physical
    /// plant, never in a batch, gives its state).
    #[inline]
    pub(crate) fn kernel_state(&self) -> &[f64] {
        match self {
            ChannelPlant::Linear(p) => p.kernel_state(),
            ChannelPlant::Physical(p) => p.live().state(),
        }
    }

    /// [`ChannelPlant::kernel_state`], writable.
    #[inline]
    pub(crate) fn kernel_state_mut(&mut self) -> &mut [f64] {
        match self {
            ChannelPlant::Linear(p) => p.kernel_state_mut(),
            ChannelPlant::Physical(p) => p.live_mut().state_mut(),
        }
    }

    /// The live state vector.
    pub(crate) fn state(&self) -> &[f64] {
        match self {
            ChannelPlant::Linear(p) => p.state(),
            ChannelPlant::Physical(p) => p.live().state(),
        }
    }

    /// The live state vector, writable.
    pub(crate) fn state_mut(&mut self) -> &mut [f64] {
        match self {
            ChannelPlant::Linear(p) => p.state_mut(),
            ChannelPlant::Physical(p) => p.live_mut().state_mut(),
        }
    }

    /// δ in the live state.
    #[inline]
    pub(crate) fn delta(&self) -> f64 {
        match self {
            ChannelPlant::Linear(p) => p.delta(),
            ChannelPlant::Physical(p) => p.live().delta(),
        }
    }

    /// Writes δ and δ̇ into the live state.
    pub(crate) fn set_delta(&mut self, delta: f64, delta_dot: f64) {
        match self {
            ChannelPlant::Linear(p) => p.set_delta(delta, delta_dot),
            ChannelPlant::Physical(p) => p.live_mut().set_delta(delta, delta_dot),
        }
    }

    /// Number of states.
    pub(crate) fn n_states(&self) -> usize {
        self.state().len()
    }

    /// True if there is a float variant.
    pub(crate) fn has_float(&self) -> bool {
        match self {
            ChannelPlant::Linear(p) => p.has_float(),
            ChannelPlant::Physical(p) => p.float.is_some(),
        }
    }

    /// The rig step the plant was built for, s.
    pub(crate) fn dt_s(&self) -> f64 {
        match self {
            ChannelPlant::Linear(p) => p.dt_s(),
            ChannelPlant::Physical(p) => p.nominal.dt_s(),
        }
    }
}
