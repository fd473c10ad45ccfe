//! End-to-end tests of the `actemu` binary: one integration test binary
//! (ripgrep's layout), one module per area.

mod model_cli;
mod util;
