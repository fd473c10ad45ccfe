#![no_main]
//! `cargo +nightly fuzz run dronecan_rx`: see fuzz/README.md.
libfuzzer_sys::fuzz_target!(|data: &[u8]| actemu_fuzz::targets::dronecan_rx(data));
