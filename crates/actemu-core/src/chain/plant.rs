//! Stages 11 and 12: the plant (nominal, float, or stuck) and the
//! mechanical stops on δ.

use crate::config::Stops;
use crate::plant::ChannelPlant;
use crate::status::Flags;

/// Stage 11: `x ← Φx + Γu` with the nominal or float matrices, or the
/// `stuck` latch.
#[derive(Debug, Clone)]
pub(crate) struct PlantStage {
    pub(crate) plant: ChannelPlant,
    /// `stuck`: δ latched at this value.
    pub(crate) stuck: Option<f64>,
    /// The `float` failure.
    pub(crate) float: bool,
}

impl PlantStage {
    pub(crate) fn new(plant: ChannelPlant) -> PlantStage {
        PlantStage {
            plant,
            stuck: None,
            float: false,
        }
    }

    /// Starts `stuck`: latches δ and brings δ̇ to rest in the state itself,
    /// so the state matches what is published and clearing resumes from it
    /// without a jump (JSBSim #119). A second `stuck` keeps the first latch.
    pub(crate) fn latch(&mut self) {
        if self.stuck.is_none() {
            let d = self.plant.delta();
            self.plant.set_delta(d, 0.0);
            self.stuck = Some(d);
        }
    }

    /// True if this tick steps the float variant: the `float` failure, or
    /// `stale_float`, the timeout's float action.
    #[inline(always)]
    pub(crate) fn variant(&self, stale_float: bool) -> bool {
        self.float || stale_float
    }

    /// Steps the plant with `u = [δc applied, TL]` (the float variant if
    /// `float`, from [`PlantStage::variant`]), then `stops`; returns
    /// (δ, δ̇, δ̈). Stuck returns the latch, δ̇ = δ̈ = 0.
    #[inline]
    pub(crate) fn apply(
        &mut self,
        u: [f64; 2],
        float: bool,
        stops: &mut Option<MechanicalStops>,
        flags: &mut Flags,
    ) -> [f64; 3] {
        if let Some(latched) = self.stuck {
            return [latched, 0.0, 0.0];
        }
        // Advance and output in one dispatch; a stop overrides the output.
        let y = self.plant.step(float, u);
        Self::stop(&mut self.plant, y, stops, flags)
    }

    /// [`PlantStage::apply`] when the plant was already stepped (in a
    /// batch) and `y` is what its step returned: the latch if `stuck`
    /// (the batch then left the state alone), else `stops` on `y`.
    #[inline]
    pub(crate) fn apply_stepped(
        &mut self,
        y: [f64; 3],
        stops: &mut Option<MechanicalStops>,
        flags: &mut Flags,
    ) -> [f64; 3] {
        if let Some(latched) = self.stuck {
            return [latched, 0.0, 0.0];
        }
        Self::stop(&mut self.plant, y, stops, flags)
    }

    #[inline(always)]
    fn stop(
        plant: &mut ChannelPlant,
        y: [f64; 3],
        stops: &mut Option<MechanicalStops>,
        flags: &mut Flags,
    ) -> [f64; 3] {
        match stops {
            Some(s) => s.apply(plant, y, flags),
            None => y,
        }
    }
}

/// Stage 12: past a stop δ is clamped and δ̇ zeroed in the state (no
/// wind-up beyond the stop), δ̈ published as 0; [`Flags::SATURATED`].
#[derive(Debug, Clone)]
pub(crate) struct MechanicalStops {
    stops: Stops,
    pub(crate) saturated_ticks: u64,
}

impl MechanicalStops {
    pub(crate) fn new(stops: Stops) -> MechanicalStops {
        MechanicalStops {
            stops,
            saturated_ticks: 0,
        }
    }

    /// The output `y` of `plant`, or the stop it ran into.
    #[inline]
    pub(crate) fn apply(
        &mut self,
        plant: &mut ChannelPlant,
        y: [f64; 3],
        flags: &mut Flags,
    ) -> [f64; 3] {
        let d = plant.delta();
        let stop = if d > self.stops.max_rad {
            self.stops.max_rad
        } else if d < self.stops.min_rad {
            self.stops.min_rad
        } else {
            return y;
        };
        plant.set_delta(stop, 0.0);
        flags.insert(Flags::SATURATED);
        self.saturated_ticks += 1;
        [stop, 0.0, 0.0]
    }
}
