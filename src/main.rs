//! The `actemu` command line.
fn main() {}
