//! Linear time-invariant state-space systems: the continuous model
//! `ẋ = Ax + Bu, y = Cx + Du`, its exact zero-order-hold (ZOH) discretization
//! `x[k+1] = Φx[k] + Γu[k], y[k] = Cx[k] + Du[k]`, and the analysis an actuator
//! engineer asks of it (eigenvalues, DC gains, frequency response, bandwidth,
//! step metrics). This crate does no I/O and knows nothing of actuators or time.
//!
//! # Overview
//! - [`StateSpace`]: a continuous system with named states, inputs and outputs.
//! - [`zoh`] / [`StateSpace::discretize`]: the exact ZOH, from the balanced
//!   exponential of `[[A, B], [0, 0]]·dt`; fails with a [`ZohError`].
//! - [`Discrete`]: its ZOH discretization for a sample time `dt_s`.
//! - Analysis, as methods of [`StateSpace`] and [`Discrete`]:
//!   [`modes`](StateSpace::modes) ([`Mode`]), [`dc_gain`](StateSpace::dc_gain),
//!   [`frequency_response`](StateSpace::frequency_response) ([`FreqPoint`]),
//!   [`bandwidth_rad_s`](StateSpace::bandwidth_rad_s) and
//!   [`step_info`](StateSpace::step_info) ([`StepInfo`]),
//!   [`step_response`](StateSpace::step_response) ([`StepResponse`]),
//!   [`zeros`](StateSpace::zeros) and [`Margins`].
//!
//! # Example
//! ```
//! use actemu_lti::{DMatrix, StateSpace};
//! // A first-order lag 1/(τs + 1) with τ = 0.05 s.
//! let tau = 0.05;
//! let lag = StateSpace::new(
//!     DMatrix::from_element(1, 1, -1.0 / tau),
//!     DMatrix::from_element(1, 1, 1.0 / tau),
//!     DMatrix::from_element(1, 1, 1.0),
//!     DMatrix::from_element(1, 1, 0.0),
//! )?;
//! let dt_s = 0.001;
//! let disc = lag.discretize(dt_s)?;
//! let phi = disc.phi()[(0, 0)];
//! assert!((phi - (-dt_s / tau).exp()).abs() < 1e-15);
//! assert!(lag.is_stable()?);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Real-time
//! Nothing here is meant for the real-time loop: [`zoh`] and the analysis
//! allocate and run in O(n³) or worse. Discretize once at start-up and step
//! the resulting Φ, Γ, C, D with pre-allocated storage.
#![deny(missing_docs)]

mod analysis;
mod balance;
mod expm;
mod margins;
mod ss;
mod zoh;

// The double-double reference and test systems of the integration tests,
// shared with the unit tests.
#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod test_common;

pub use crate::analysis::{
    BandwidthError, DcGainError, EigenError, FreqPoint, FreqResponseError, Mode, StepInfo,
    StepInfoError, StepOptions, StepResponse,
};
pub use crate::margins::{Margins, ZerosError, unity_feedback_loop};
pub use crate::ss::{Discrete, StateSpace, StateSpaceError};
pub use crate::zoh::{Balancing, ZohError, zoh, zoh_with};
pub use nalgebra::{Complex, DMatrix};
