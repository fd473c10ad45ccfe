//! `[internal]` Test support shared by the test suites of every actemu crate and of the
//! `actemu` binary: the pieces that each suite used to carry a copy of. It holds plain,
//! transport-neutral helpers only (allocation counting, finding the test Python, running and
//! signalling child processes, parsing what they print, writing applied-input profiles for
//! `actemu sim`); it starts no DDS participant, opens no port and knows no actemu type.
//!
//! # Overview
//!
//! - [`CountingAlloc`] is a global allocator that counts the allocations of armed threads:
//!   the allocation-freedom tests (`tests/rt_alloc.rs`) install it and assert a count of 0.
//! - [`python`] finds the Python interpreter with the packages an interop test needs
//!   (`ACTEMU_PYTHON`, else the workspace's `.venv`), or skips loudly, or fails when
//!   `ACTEMU_REQUIRE_PYTHON=1`.
//! - [`spawn_with_stderr_lines`], [`sigterm`], [`drain_lines`] and [`rerun_test`] run the
//!   second processes of end-to-end tests: the `actemu` binary, peers, this very test binary.
//! - [`Profile`] writes the applied inputs of a run as a profile for `actemu sim`, so a test
//!   can compare what a transport delivered with the offline simulation bit for bit;
//!   [`read_csv`] reads the per-tick CSV back.
//! - [`Ros2PeerLog`] parses what the ROS 2 test peer (`actemu-ros2-peer`) printed, bit-exact.
//!
//! # Which helpers live here
//!
//! This crate depends on no actemu crate, and must not. If it depended on `actemu-core`
//! while `actemu-core`'s own tests depended on it, those tests would be built against two
//! different copies of `actemu-core` (the crate under test, compiled with `cfg(test)`, and the
//! one this crate links), whose types do not unify. So:
//!
//! - a helper that produces or consumes an actemu type (a plant fixture, a `ChannelConfig`, a
//!   `ChannelStatus` comparison) lives in the crate that owns the type, behind its `testing`
//!   feature (`actemu_core::testing`);
//! - a helper that needs only `std` and `libc` (processes, Python, allocation counting, text,
//!   CSV) lives here, and any crate's tests may dev-depend on it.
//!
//! # Example
//!
//! ```
//! use actemu_testkit::{Profile, number_after, read_csv};
//!
//! let mut p = Profile::new(&["elevon_lo", "elevon_ro"]);
//! p.row(0.001, &[Some(0.05), None], &[None, Some(-500.0)]);
//! assert_eq!(p.text(), "t,elevon_lo.cmd,elevon_ro.cmd,elevon_lo.tl,elevon_ro.tl\n0.001,0.05,,,-500\n");
//!
//! let (header, rows) = read_csv("tick,t_s\n0,0\n1,0.001\n");
//! assert_eq!((header.len(), rows[1][1].as_str()), (2, "0.001"));
//! assert_eq!(number_after("stopped by signal after 812 ticks", "after "), 812);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![deny(missing_docs)]

mod alloc;
mod process;
mod profile;
mod python;
mod ros2_peer;
mod text;

pub use crate::alloc::CountingAlloc;
pub use crate::process::{
    drain_lines, lines_of, rerun_test, send_signal, serial, set_receive_buffer, sigint, sigterm,
    spawn_with_stderr_lines,
};
pub use crate::profile::Profile;
pub use crate::python::{PYTHON_ENV, REQUIRE_PYTHON_ENV, python, workspace_root};
pub use crate::ros2_peer::Ros2PeerLog;
pub use crate::text::{
    f64_from_hex_bits, hex_bytes, json_number, json_str, number_after, number_before, read_csv,
};
