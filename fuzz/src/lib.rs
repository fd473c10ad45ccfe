//! The fuzz targets' bodies ([`targets`]), shared with the root test
//! `tests/fuzz_props.rs`.
pub mod targets;
