//! End-to-end tests of the `actemu` binary (one integration binary).

mod util;

mod cli;
mod rigs;
mod run;
