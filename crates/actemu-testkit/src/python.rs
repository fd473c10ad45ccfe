//! The Python interpreter of the interop tests.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `ACTEMU_PYTHON=PATH`: the interpreter to use instead of the workspace's `.venv`.
pub const PYTHON_ENV: &str = "ACTEMU_PYTHON";

/// `ACTEMU_REQUIRE_PYTHON=1`: a test that would skip for want of Python fails instead (CI
/// sets it). Any other value, or none, lets it skip.
pub const REQUIRE_PYTHON_ENV: &str = "ACTEMU_REQUIRE_PYTHON";

/// The root of the actemu workspace (where `Cargo.lock`, `.venv` and `python/` are).
pub fn workspace_root() -> PathBuf {
    // This crate sits at <root>/crates/actemu-testkit.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("crates/actemu-testkit has a grandparent")
        .to_path_buf()
}

/// The Python interpreter that can `import` every one of `modules`, for a test that drives
/// or checks actemu from Python.
///
/// The candidate is `$ACTEMU_PYTHON` if set, else `<workspace>/.venv/bin/python3` (the
/// venv's own interpreter, not a pyenv shim, so it also runs inside the vcan micro-VM). If
/// it is missing or lacks a module, this prints a loud `SKIPPED` line naming the current test
/// (its thread's name), the interpreter and how to install the packages from
/// `requirements` (a path relative to the workspace root, e.g.
/// `crates/actemu-can/tests/requirements.txt`) and returns `None`; the test then returns
/// early and counts as passed. With [`REQUIRE_PYTHON_ENV`]` = 1` it panics instead.
///
/// ```
/// // A module no interpreter has: None after the skip line (unless CI requires Python).
/// # if std::env::var_os(actemu_testkit::REQUIRE_PYTHON_ENV).is_none() {
/// assert!(actemu_testkit::python(&["no_such_module_xyz"], "python/requirements.txt").is_none());
/// # }
/// ```
pub fn python(modules: &[&str], requirements: &str) -> Option<PathBuf> {
    let py = std::env::var_os(PYTHON_ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".venv/bin/python3"));
    let imports = format!("import {}", modules.join(", "));
    let ok = py.exists()
        && Command::new(&py)
            .args(["-c", &imports])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
    if ok {
        return Some(py);
    }
    let thread = std::thread::current();
    let test = thread.name().filter(|n| *n != "main").unwrap_or("test");
    let why = format!(
        "{test}: no Python with {} at {} (set {PYTHON_ENV}, or \
         `python3 -m venv .venv && .venv/bin/pip install -r {requirements}`)",
        modules.join(" + "),
        py.display()
    );
    if std::env::var_os(REQUIRE_PYTHON_ENV).is_some_and(|v| v == "1") {
        panic!("{REQUIRE_PYTHON_ENV}=1: {why}");
    }
    eprintln!("SKIPPED (no python): {why}");
    None
}
