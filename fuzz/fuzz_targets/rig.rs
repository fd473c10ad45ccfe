#![no_main]
//! `cargo +nightly fuzz run rig`: see fuzz/README.md. Model files are found
//! in the shipped rigs' directory, so the seeds' `models/actor_models.inp`
//! resolves.
use std::path::Path;
use std::sync::LazyLock;

static DIR: LazyLock<std::path::PathBuf> = LazyLock::new(|| {
    actemu_fuzz::targets::rig_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
});

libfuzzer_sys::fuzz_target!(|data: &[u8]| actemu_fuzz::targets::rig(data, &DIR));
