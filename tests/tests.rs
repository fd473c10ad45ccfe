//! End-to-end tests of the `actemu` binary.
