#![no_main]
//! `cargo +nightly fuzz run shm_payload`: see fuzz/README.md.
libfuzzer_sys::fuzz_target!(|data: &[u8]| actemu_fuzz::targets::shm_payload(data));
