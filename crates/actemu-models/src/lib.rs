//! The five Flixan servo-actuator models (Flixan manual, chapter 4): the
//! `.Inp` input-data reader, builders to a continuous state space with inputs
//! `[δc (rad), TL]` and outputs `[δ, δ̇, δ̈]`, validation of the data, and the
//! `.Qdr` systems-file and Matlab writers. This crate knows files and
//! physics, not time: discretization is [`actemu_lti::zoh`]'s job and stepping
//! is `actemu-core`'s.
//!
//! # Overview
//! - [`read_inp`] / [`parse_inp`] → [`InpFile`] of [`ActuatorData`] sets.
//! - [`ActuatorData::build`] validates a set and returns an [`ActuatorModel`]
//!   (nominal and float state spaces, the indices of δ and δ̇).
//! - [`read_input_file`] reads any file a user names (a regular file of at
//!   most 16 MiB, UTF-8, BOM dropped); the rig and profile readers use it too.
//! - [`QdrSystem`] writes (and [`read_qdr`] reads) Flixan `.Qdr` systems;
//!   [`to_matlab`] writes a Matlab/Octave function.
//!
//! # Example
//! ```
//! let text = "\
//! ACTUATOR INPUT DATA ............ HYDRAULIC TYPE B
//! Shuttle Elevon Actuator (without filter)
//! ! Hydraulic Actuator Type (B) for the Space Shuttle Elevon
//! Symbol Parameter Description (Units) Value
//! C(s) Order of Compensat:(0,1,2), Coefficients (---) 0
//! Kav  Total Gain of Amplifier + Torque Motor (ft-lb/rad) 198.329
//! Kact Actuator Gain ........................(ft/s/ft-lb) 0.09438
//! Kt   Piston Ram Stiffness ................... (lb/ft) 0.16020E+07
//! R    Moment Arm of Actuator Ram from Gimbal (feet) 0.7226
//! Ie   Elevon Inertia about Gimbal ............(ft-lb-s^2) 268.67
//! Be   Elevon Viscous Damping ................(ft-lb-sec) 1250.0
//! Kb   Elevon Gimbal Bearing Spring Constant (ft-lb/rad) 0.0
//! Kl   Elevon Mount Structural Stiffness ...... (lb/ft) 0.204E+07
//! Tc   Different. Pressure Feedbk Time Constant (seconds) 0.12
//! Kdpf Differ Pressure Feedbk Linearizat. Gain (ft-lb/lb) 0.26E-03
//! Kfb  Position Feedback Gain ................ (rad/feet) 1.38396
//! ";
//! let file = actemu_models::parse_inp(text, "elevon.inp")?;
//! let model = file.data_sets[0].build()?;
//! assert_eq!(model.ss.n_states(), 4);
//! // A(1,4) = −Kdpf·Kt·R, printed as −0.300977352000E+03 in the manual.
//! assert!((model.ss.a()[(0, 3)] + 300.977352).abs() < 1e-9);
//! assert!(model.is_stable());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod build;
mod inp;
mod input;
mod matlab;
mod model;
mod params;
mod physical;
mod qdr;
#[cfg(feature = "testing")]
pub mod testing;

pub use crate::build::{Hinge, Stiffness};
pub use crate::inp::{
    Batch, BatchEntry, BatchOp, InpErrorKind, InpFile, InpParseError, MAX_TITLE_CHARS,
    MatlabConversion, parse_inp, parse_number, read_inp,
};
pub use crate::input::{InputFileError, MAX_INPUT_FILE_BYTES, read_input_file, strip_bom};
pub use crate::matlab::{function_name, to_matlab};
pub use crate::model::{
    ActuatorData, ActuatorModel, MAX_MATRIX_ENTRY, Source, UnstableError, ValidationError,
};
pub use crate::params::{
    ActuatorKind, ActuatorParams, Compensator, EmaAParams, EmaBParams, HydraulicAParams,
    HydraulicBParams, ParamSpec, Rule, SimpleParams,
};
pub use crate::physical::{PhysicalPoint, PhysicalSite};
pub use crate::qdr::{
    COLUMNS_PER_GROUP, MAX_QDR_SIZE, QdrParseError, QdrSystem, format_entry, parse_qdr, read_qdr,
};
