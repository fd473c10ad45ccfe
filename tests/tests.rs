//! End-to-end tests of the `actemu` binary: one integration test binary
//! (ripgrep's layout), one module per area.

#[cfg(feature = "can")]
mod can;
mod chain;
mod cli;
mod conformance;
#[cfg(all(feature = "shm", feature = "mcap"))]
mod ctl;
#[cfg(all(feature = "dronecan", feature = "mcap"))]
mod dronecan;
mod fuzz_props;
#[cfg(feature = "live")]
mod live;
#[cfg(feature = "mcap")]
mod mcap;
mod model_cli;
mod physical;
#[cfg(feature = "plot")]
mod plot;
mod rigs;
#[cfg(feature = "ros2")]
mod ros2;
mod run;
#[cfg(feature = "mcap")]
mod scenario;
mod shm;
mod sweep;
mod util;
