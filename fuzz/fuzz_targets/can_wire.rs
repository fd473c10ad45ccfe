#![no_main]
//! `cargo +nightly fuzz run can_wire`: see fuzz/README.md.
libfuzzer_sys::fuzz_target!(|data: &[u8]| actemu_fuzz::targets::can_wire(data));
