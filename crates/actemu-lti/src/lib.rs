//! Linear time-invariant state-space systems: the continuous model
//! `ẋ = Ax + Bu, y = Cx + Du`, its exact zero-order-hold (ZOH) discretization
//! `x[k+1] = Φx[k] + Γu[k], y[k] = Cx[k] + Du[k]`, and the analysis an actuator
//! engineer asks of it (eigenvalues, DC gains, frequency response, bandwidth,
//! step metrics). This crate does no I/O and knows nothing of actuators or time.
//!
//! # Overview
//! - [`StateSpace`]: a continuous system with named states, inputs and outputs.
//! - [`Discrete`]: its ZOH discretization for a sample time `dt_s`.
#![deny(missing_docs)]

mod ss;

pub use crate::ss::{Discrete, StateSpace, StateSpaceError};
pub use nalgebra::DMatrix;
