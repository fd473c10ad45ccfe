#![no_main]
//! `cargo +nightly fuzz run inp`: see fuzz/README.md.
libfuzzer_sys::fuzz_target!(|data: &[u8]| actemu_fuzz::targets::inp(data));
