//! The canonical description of a rig: everything needed to build it again
//! without the files it came from — the rig config's path and text, the
//! version, dt, the seed, the time origin of its log and, per actuator, its
//! effects-chain configuration, model title, continuous and discrete
//! matrices and initial state.
//!
//! A rig loader produces one [`RigDescription`]; the rig a run steps is
//! built from it ([`RigDescription::build_rig`]) and the MCAP log stores it
//! (the `actemu-mcap` crate owns that encoding), so replay rebuilds the very
//! same rig by construction. The matrices are plain row-major `f64`s, so a
//! description copied through any lossless encoding builds a rig that steps
//! bit for bit like the original. With the `serde` feature every type here
//! derives `Serialize` and `Deserialize`.

use actemu_lti::{DMatrix, Discrete, StateSpace, StateSpaceError};

use crate::{
    ChannelConfig, ChannelPlantSpec, Law, NonlinearError, NonlinearPlant, Nonlinearities,
    PhysicalSpec, PlantSpec, Rig, RigBuildError, RigBuilder, Site,
};

/// A dense matrix, row-major.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RowMajorMatrix {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// `rows × cols` values, row after row.
    pub data: Vec<f64>,
}

impl RowMajorMatrix {
    /// Copies a nalgebra matrix.
    pub fn from_dmatrix(m: &DMatrix<f64>) -> RowMajorMatrix {
        let (rows, cols) = m.shape();
        let mut data = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                data.push(m[(i, j)]);
            }
        }
        RowMajorMatrix { rows, cols, data }
    }

    /// Back to a nalgebra matrix; `None` if `data` does not hold
    /// `rows × cols` values.
    pub fn to_dmatrix(&self) -> Option<DMatrix<f64>> {
        // Checked: a log's shape fields are only numbers, and a product
        // that wraps must not pass for the length of the data.
        (self.rows.checked_mul(self.cols) == Some(self.data.len()))
            .then(|| DMatrix::from_row_slice(self.rows, self.cols, &self.data))
    }

    /// [`RowMajorMatrix::to_dmatrix`], or the error naming matrix `what`.
    fn to_dmatrix_named(&self, what: &'static str) -> Result<DMatrix<f64>, DescriptionError> {
        self.to_dmatrix().ok_or(DescriptionError::Matrix {
            what,
            rows: self.rows,
            cols: self.cols,
            len: self.data.len(),
        })
    }
}

/// A discrete model `x ← Φx + Γu, y = Cx + Du` and its sample time.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DiscreteDescription {
    /// Φ (n×n).
    pub phi: RowMajorMatrix,
    /// Γ (n×2).
    pub gamma: RowMajorMatrix,
    /// C (p×n).
    pub c: RowMajorMatrix,
    /// D (p×2).
    pub d: RowMajorMatrix,
    /// Sample time, s.
    pub dt_s: f64,
}

impl DiscreteDescription {
    /// Describes a discrete model (its matrices and dt; not its names).
    pub fn from_discrete(d: &Discrete) -> DiscreteDescription {
        DiscreteDescription {
            phi: RowMajorMatrix::from_dmatrix(d.phi()),
            gamma: RowMajorMatrix::from_dmatrix(d.gamma()),
            c: RowMajorMatrix::from_dmatrix(d.c()),
            d: RowMajorMatrix::from_dmatrix(d.d()),
            dt_s: d.dt_s(),
        }
    }

    /// Rebuilds the discrete model, with the same bits in every matrix.
    ///
    /// Returns [`DescriptionError::Matrix`] if a matrix's data does not fit
    /// its shape and [`DescriptionError::Model`] if the shapes disagree or
    /// an entry is not finite.
    pub fn to_discrete(&self) -> Result<Discrete, DescriptionError> {
        Discrete::from_parts(
            self.phi.to_dmatrix_named("phi")?,
            self.gamma.to_dmatrix_named("gamma")?,
            self.c.to_dmatrix_named("c")?,
            self.d.to_dmatrix_named("d")?,
            self.dt_s,
        )
        .map_err(DescriptionError::Model)
    }
}

/// A continuous model `ẋ = Ax + Bu, y = Cx + Du` and its state names (for
/// reference and analysis; a rig is built from the discrete matrices).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ContinuousDescription {
    /// A.
    pub a: RowMajorMatrix,
    /// B.
    pub b: RowMajorMatrix,
    /// C.
    pub c: RowMajorMatrix,
    /// D.
    pub d: RowMajorMatrix,
    /// State names.
    pub states: Vec<String>,
}

impl ContinuousDescription {
    /// Describes a continuous model (its matrices and state names).
    pub fn from_state_space(ss: &StateSpace) -> ContinuousDescription {
        ContinuousDescription {
            a: RowMajorMatrix::from_dmatrix(ss.a()),
            b: RowMajorMatrix::from_dmatrix(ss.b()),
            c: RowMajorMatrix::from_dmatrix(ss.c()),
            d: RowMajorMatrix::from_dmatrix(ss.d()),
            states: ss.state_names().to_vec(),
        }
    }

    /// Rebuilds the continuous model with its state names (inputs and
    /// outputs get [`StateSpace::new`]'s default names, which a
    /// description does not keep).
    ///
    /// Returns [`DescriptionError::Matrix`] if a matrix's data does not fit
    /// its shape and [`DescriptionError::Model`] if the shapes or the
    /// number of state names disagree or an entry is not finite.
    pub fn to_state_space(&self) -> Result<StateSpace, DescriptionError> {
        let ss = StateSpace::new(
            self.a.to_dmatrix_named("a")?,
            self.b.to_dmatrix_named("b")?,
            self.c.to_dmatrix_named("c")?,
            self.d.to_dmatrix_named("d")?,
        )
        .map_err(DescriptionError::Model)?;
        let (inputs, outputs) = (ss.input_names().to_vec(), ss.output_names().to_vec());
        ss.with_names(self.states.clone(), inputs, outputs)
            .map_err(DescriptionError::Model)
    }
}

/// One actuator (channel) of a [`RigDescription`].
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ActuatorDescription {
    /// Actuator name (= `channel.name`).
    pub name: String,
    /// What model it runs, free text (e.g. `"ema_b from models/actor_models.inp"`).
    pub model: String,
    /// The effects-chain configuration, scheduled failures included.
    pub channel: ChannelConfig,
    /// Index of δ in the state vector.
    pub delta_state: usize,
    /// Index of δ̇ in the state vector.
    pub delta_dot_state: usize,
    /// The nominal discrete model (Φ, Γ, C, D, dt).
    pub nominal: DiscreteDescription,
    /// The float (servo loop open) variant, if the model has one.
    pub float: Option<DiscreteDescription>,
    /// The nominal continuous model, if the loader gave it.
    pub continuous: Option<ContinuousDescription>,
    /// The continuous float variant, if the loader gave it.
    pub continuous_float: Option<ContinuousDescription>,
    /// The plant state at tick 0 (empty = all zero).
    pub initial_state: Vec<f64>,
    /// The non-linear physical mode, if the channel runs it (`None`: the
    /// linear mode, stepping `nominal` and `float`).
    pub physical: Option<PhysicalDescription>,
}

/// A channel in the non-linear physical mode: every parameter of
/// [`Nonlinearities`] by name, with its value. The plant is rebuilt from
/// the description's continuous matrices ([`ActuatorDescription::continuous`]
/// and `continuous_float`) with these parameters, so a log says what ran
/// and replays it.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct PhysicalDescription {
    /// `(name, value)` for every [`Nonlinearities::parameters`] name, in
    /// that order.
    pub parameters: Vec<(String, f64)>,
    /// The sites the nominal plant steps, in evaluation order (where the
    /// model's physical points put them; the loader resolves them from the
    /// model, a replay takes them from here). Empty: the hinge sites of
    /// [`NonlinearPlant::new`].
    #[cfg_attr(feature = "serde", serde(default))]
    pub sites: Vec<SiteDescription>,
    /// The sites of the float variant's plant.
    #[cfg_attr(feature = "serde", serde(default))]
    pub float_sites: Vec<SiteDescription>,
}

/// A [`Site`] as described: its parameter's name as text.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct SiteDescription {
    /// The parameter that switches it on.
    pub name: String,
    /// What it does.
    pub law: Law,
    /// `r`, one entry per state.
    pub signal_state: Vec<f64>,
    /// `q`, on `[δc, TL]`.
    pub signal_input: [f64; 2],
    /// `(j, p_j)`: earlier sites' corrections in the signal.
    pub signal_sites: Vec<(usize, f64)>,
    /// The column of ẋ per unit of the correction.
    pub column: Vec<f64>,
}

impl SiteDescription {
    /// Describes `site`.
    pub fn new(site: &Site) -> SiteDescription {
        SiteDescription {
            name: site.name.to_string(),
            law: site.law,
            signal_state: site.signal_state.clone(),
            signal_input: site.signal_input,
            signal_sites: site.signal_sites.clone(),
            column: site.column.clone(),
        }
    }

    /// The site described; a name that is not a parameter is refused.
    pub fn to_site(&self) -> Result<Site, NonlinearError> {
        let name = Nonlinearities::parameters()
            .iter()
            .map(|(k, _)| *k)
            .find(|k| *k == self.name)
            .ok_or_else(|| NonlinearError::UnknownParameter(self.name.clone()))?;
        Ok(Site {
            name,
            law: self.law,
            signal_state: self.signal_state.clone(),
            signal_input: self.signal_input,
            signal_sites: self.signal_sites.clone(),
            column: self.column.clone(),
        })
    }
}

impl PhysicalDescription {
    /// Describes `nl` (every parameter by name) and the sites of the
    /// nominal and float plants.
    pub fn new(nl: &Nonlinearities, sites: &[Site], float_sites: &[Site]) -> PhysicalDescription {
        PhysicalDescription {
            parameters: Nonlinearities::parameters()
                .iter()
                .map(|(k, _)| (k.to_string(), nl.get(k).unwrap_or(f64::NAN)))
                .collect(),
            sites: sites.iter().map(SiteDescription::new).collect(),
            float_sites: float_sites.iter().map(SiteDescription::new).collect(),
        }
    }

    /// The non-linearities described (parameters not named keep their
    /// default); an unknown name is refused.
    pub fn nonlinearities(&self) -> Result<Nonlinearities, NonlinearError> {
        let mut nl = Nonlinearities::default();
        for (k, v) in &self.parameters {
            nl.set(k, *v)?;
        }
        Ok(nl)
    }
}

impl ActuatorDescription {
    /// Describes a channel exactly as it would be handed to
    /// [`RigBuilder::channel`]; no model title, continuous matrices or
    /// initial state yet.
    pub fn new(channel: &ChannelConfig, plant: &PlantSpec) -> ActuatorDescription {
        ActuatorDescription {
            name: channel.name.clone(),
            model: String::new(),
            channel: channel.clone(),
            delta_state: plant.delta_state,
            delta_dot_state: plant.delta_dot_state,
            nominal: DiscreteDescription::from_discrete(&plant.nominal),
            float: plant.float.as_ref().map(DiscreteDescription::from_discrete),
            continuous: None,
            continuous_float: None,
            initial_state: Vec::new(),
            physical: None,
        }
    }

    /// Runs the channel in the non-linear physical mode with `nl` and the
    /// sites of its nominal and float plants (as
    /// `actemu_runtime::rig::physical_sites` resolves them; empty: the
    /// hinge sites of [`NonlinearPlant::new`]). The continuous matrices
    /// must be set too, [`Self::continuous`].
    pub fn physical(
        mut self,
        nl: &Nonlinearities,
        sites: Vec<Site>,
        float_sites: Vec<Site>,
    ) -> ActuatorDescription {
        self.physical = Some(PhysicalDescription::new(nl, &sites, &float_sites));
        self
    }

    /// Sets the model title.
    pub fn model(mut self, model: impl Into<String>) -> ActuatorDescription {
        self.model = model.into();
        self
    }

    /// Sets the continuous matrices (nominal and float variant).
    pub fn continuous(
        mut self,
        nominal: &StateSpace,
        float: Option<&StateSpace>,
    ) -> ActuatorDescription {
        self.continuous = Some(ContinuousDescription::from_state_space(nominal));
        self.continuous_float = float.map(ContinuousDescription::from_state_space);
        self
    }

    /// Sets the initial plant state (as given to [`Rig::set_state`]).
    pub fn initial_state(mut self, x: &[f64]) -> ActuatorDescription {
        self.initial_state = x.to_vec();
        self
    }

    /// The plant the channel steps: [`Self::plant_spec`] in the linear
    /// mode; in the physical mode a [`NonlinearPlant`] of the continuous
    /// model (and one of the float variant, if described) at the nominal
    /// model's `dt_s`, built exactly as
    /// `actemu_runtime::rig::physical_plant` builds it at load.
    pub fn channel_plant_spec(&self) -> Result<ChannelPlantSpec, DescriptionError> {
        let Some(p) = &self.physical else {
            return Ok(self.plant_spec()?.into());
        };
        let physical = |e| DescriptionError::Physical {
            actuator: self.name.clone(),
            source: e,
        };
        let nl = p.nonlinearities().map_err(physical)?;
        let dt = self.nominal.dt_s;
        let build = |c: &ContinuousDescription,
                     sites: &[SiteDescription]|
         -> Result<NonlinearPlant, DescriptionError> {
            let sys = c.to_state_space()?;
            if sites.is_empty() {
                return NonlinearPlant::new(&sys, dt, self.delta_state, self.delta_dot_state, nl)
                    .map_err(physical);
            }
            let sites = sites
                .iter()
                .map(SiteDescription::to_site)
                .collect::<Result<Vec<_>, _>>()
                .map_err(physical)?;
            NonlinearPlant::with_sites(&sys, dt, self.delta_state, self.delta_dot_state, nl, sites)
                .map_err(physical)
        };
        let nominal = self
            .continuous
            .as_ref()
            .ok_or(DescriptionError::NoContinuous {
                actuator: self.name.clone(),
            })?;
        Ok(PhysicalSpec {
            nominal: build(nominal, &p.sites)?,
            float: self
                .continuous_float
                .as_ref()
                .map(|c| build(c, &p.float_sites))
                .transpose()?,
        }
        .into())
    }

    /// The linear plant as described: the discrete models, bit for bit,
    /// and the indices of δ and δ̇. Fails as
    /// [`DiscreteDescription::to_discrete`].
    pub fn plant_spec(&self) -> Result<PlantSpec, DescriptionError> {
        Ok(PlantSpec {
            nominal: self.nominal.to_discrete()?,
            float: self.float.as_ref().map(|f| f.to_discrete()).transpose()?,
            delta_state: self.delta_state,
            delta_dot_state: self.delta_dot_state,
        })
    }
}

/// Everything needed to build a rig again, without its files: the one
/// description a loader produces, a run builds its rig from and a log
/// stores.
///
/// ```
/// use actemu_core::{ActuatorDescription, ChannelConfig, RigDescription};
/// use actemu_core::testing::servo_with_float;
/// let cfg = ChannelConfig { name: "elevon".into(), ..Default::default() };
/// let plant = servo_with_float(1e-3, 60.0);
/// let desc = RigDescription::new("bench", 1e-3, 7).actuator(ActuatorDescription::new(&cfg, &plant));
/// let rig = desc.build_rig()?;
/// assert_eq!(rig.n_channels(), 1);
/// assert_eq!(desc.period_ns(), 1_000_000);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct RigDescription {
    /// Rig name.
    pub rig: String,
    /// The rig config file's path as given ("" if none).
    pub config_path: String,
    /// The rig config file's text ("" if none).
    pub config_text: String,
    /// The actemu version that described the rig.
    pub actemu_version: String,
    /// Tick period, s.
    pub dt_s: f64,
    /// The rig seed ([`RigBuilder::seed`]).
    pub seed: u64,
    /// Log time of tick 0, ns since the Unix epoch; tick k is logged at
    /// `time_origin_ns + k·round(dt·1e9)`.
    pub time_origin_ns: u64,
    /// The actuators, in channel order.
    pub actuators: Vec<ActuatorDescription>,
}

impl RigDescription {
    /// A description of rig `rig` ticking every `dt_s` with `seed`, no
    /// actuator yet, no config file, time origin = now (CLOCK_REALTIME),
    /// version = this crate's (the workspace's).
    pub fn new(rig: &str, dt_s: f64, seed: u64) -> RigDescription {
        RigDescription {
            rig: rig.to_string(),
            config_path: String::new(),
            config_text: String::new(),
            actemu_version: env!("CARGO_PKG_VERSION").to_string(),
            dt_s,
            seed,
            time_origin_ns: crate::clock::realtime_ns(),
            actuators: Vec::new(),
        }
    }

    /// Adds an actuator (in channel order).
    pub fn actuator(mut self, a: ActuatorDescription) -> RigDescription {
        self.actuators.push(a);
        self
    }

    /// Sets the rig config file's path and text.
    pub fn config(mut self, path: impl Into<String>, text: impl Into<String>) -> RigDescription {
        self.config_path = path.into();
        self.config_text = text.into();
        self
    }

    /// Sets the time origin (e.g. 0 for logs that must be byte-reproducible).
    pub fn time_origin_ns(mut self, ns: u64) -> RigDescription {
        self.time_origin_ns = ns;
        self
    }

    /// The actuator names in channel order.
    pub fn names(&self) -> Vec<String> {
        self.actuators.iter().map(|a| a.name.clone()).collect()
    }

    /// The tick period in ns, `round(dt·1e9)` (what the scheduler uses).
    pub fn period_ns(&self) -> u64 {
        (self.dt_s * 1e9).round() as u64
    }

    /// Builds the rig exactly as described, at tick 0: the same channels,
    /// discrete models (bit for bit), seed and initial states.
    ///
    /// Fails if a model does not rebuild
    /// ([`DiscreteDescription::to_discrete`]), the core refuses the rig
    /// ([`DescriptionError::Rig`]) or an initial state does not fit its
    /// model ([`DescriptionError::InitialState`]).
    pub fn build_rig(&self) -> Result<Rig, DescriptionError> {
        let mut b = RigBuilder::new(self.dt_s).seed(self.seed);
        for a in &self.actuators {
            b = b.channel(a.channel.clone(), a.channel_plant_spec()?);
        }
        let mut rig = b.build().map_err(DescriptionError::Rig)?;
        for (i, a) in self.actuators.iter().enumerate() {
            let finite = a.initial_state.iter().all(|x| x.is_finite());
            if !a.initial_state.is_empty() && (!finite || !rig.set_state(i, &a.initial_state)) {
                return Err(DescriptionError::InitialState {
                    actuator: a.name.clone(),
                    len: a.initial_state.len(),
                });
            }
        }
        Ok(rig)
    }
}

/// Why a [`RigDescription`] (or one of its models) does not build.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DescriptionError {
    /// A matrix's data length does not match its shape.
    #[error("matrix {what} is {rows}x{cols} but has {len} values")]
    Matrix {
        /// Which matrix (`"phi"`, `"gamma"`, `"a"`, …).
        what: &'static str,
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Values found.
        len: usize,
    },
    /// A model's matrices do not fit together, or an entry is not finite.
    #[error("model: {0}")]
    Model(StateSpaceError),
    /// The core refuses the rig.
    #[error(transparent)]
    Rig(RigBuildError),
    /// A physical-mode actuator without its continuous model.
    #[error(
        "actuator {actuator:?}: the physical mode needs the continuous model, and none is described"
    )]
    NoContinuous {
        /// Actuator name.
        actuator: String,
    },
    /// A physical-mode plant does not build.
    #[error("actuator {actuator:?}: physical mode: {source}")]
    Physical {
        /// Actuator name.
        actuator: String,
        /// Why.
        source: NonlinearError,
    },
    /// An initial state has the wrong length or a non-finite entry.
    #[error(
        "actuator {actuator:?}: initial state of length {len} does not fit the model or is not finite"
    )]
    InitialState {
        /// Actuator name.
        actuator: String,
        /// Length found.
        len: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::servo_with_float;

    fn bits(m: &DMatrix<f64>) -> Vec<u64> {
        m.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn discrete_description_rebuilds_the_same_bits() {
        let plant = servo_with_float(1e-3, 60.0);
        let back = DiscreteDescription::from_discrete(&plant.nominal)
            .to_discrete()
            .unwrap();
        assert_eq!(bits(back.phi()), bits(plant.nominal.phi()));
        assert_eq!(bits(back.gamma()), bits(plant.nominal.gamma()));
        assert_eq!(bits(back.c()), bits(plant.nominal.c()));
        assert_eq!(bits(back.d()), bits(plant.nominal.d()));
        assert_eq!(back.dt_s(), 1e-3);
    }

    #[test]
    fn matrix_with_wrong_data_length_is_named_in_the_error() {
        let plant = servo_with_float(1e-3, 60.0);
        let mut d = DiscreteDescription::from_discrete(&plant.nominal);
        d.gamma.data.pop();
        assert_eq!(
            d.to_discrete().unwrap_err(),
            DescriptionError::Matrix {
                what: "gamma",
                rows: 3,
                cols: 2,
                len: 5
            }
        );
    }

    #[test]
    fn continuous_description_keeps_matrices_and_state_names() {
        let ss = StateSpace::new(
            DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.4]),
            DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 4.0, 1.0]),
            DMatrix::identity(2, 2),
            DMatrix::zeros(2, 2),
        )
        .unwrap()
        .with_names(
            vec!["delta".into(), "delta_dot".into()],
            vec!["u1".into(), "u2".into()],
            vec!["y1".into(), "y2".into()],
        )
        .unwrap();
        let back = ContinuousDescription::from_state_space(&ss)
            .to_state_space()
            .unwrap();
        assert_eq!(back, ss);
    }

    #[test]
    fn rig_is_built_as_described_with_its_initial_state() {
        let cfg = ChannelConfig {
            name: "elevon".into(),
            ..Default::default()
        };
        let plant = servo_with_float(1e-3, 60.0);
        let desc = RigDescription::new("r", 1e-3, 9).actuator(
            ActuatorDescription::new(&cfg, &plant)
                .model("servo")
                .initial_state(&[0.0, 0.01, 0.0]),
        );
        assert_eq!(desc.names(), ["elevon"]);
        let rig = desc.build_rig().unwrap();
        assert_eq!(rig.state(0).unwrap(), &[0.0, 0.01, 0.0]);
        assert_eq!(rig.config(0), Some(&cfg));
    }

    #[test]
    fn initial_state_of_the_wrong_length_is_refused() {
        let cfg = ChannelConfig {
            name: "elevon".into(),
            ..Default::default()
        };
        let desc = RigDescription::new("r", 1e-3, 9).actuator(
            ActuatorDescription::new(&cfg, &servo_with_float(1e-3, 60.0)).initial_state(&[0.0]),
        );
        assert_eq!(
            desc.build_rig().unwrap_err(),
            DescriptionError::InitialState {
                actuator: "elevon".into(),
                len: 1
            }
        );
    }

    #[test]
    fn period_is_dt_rounded_to_whole_nanoseconds() {
        assert_eq!(
            RigDescription::new("r", 1.0 / 3000.0, 0).period_ns(),
            333_333
        );
    }
}
