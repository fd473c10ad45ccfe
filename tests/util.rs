//! Running the `actemu` binary from tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The shipped model file.
pub fn models_inp() -> PathBuf {
    root().join("launch-configs/models/actor_models.inp")
}

/// `actemu <args>`, run from the repository root.
pub fn actemu(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_actemu"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("actemu runs")
}

/// Stdout of a run that must succeed; shows stderr otherwise.
pub fn ok(args: &[&str]) -> String {
    let out = actemu(args);
    assert!(
        out.status.success(),
        "actemu {args:?} failed ({}):\n--- stderr\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 stdout")
}

/// Stderr of a run that must fail.
pub fn fails(args: &[&str]) -> String {
    let out = actemu(args);
    assert!(
        !out.status.success(),
        "actemu {args:?} should fail but exited 0"
    );
    String::from_utf8(out.stderr).expect("utf-8 stderr")
}
