//! The per-tick CSV of actemu, said once: written by `actemu sim --out`, by
//! `actemu run` with `[log] format = "csv"` and by `actemu log csv`, so the
//! CSVs of one run are byte-identical whichever wrote them.
//!
//! Columns: `tick,t,<a>.delta,<a>.delta_dot,<a>.delta_ddot,<a>.flags` per
//! actuator `<a>`. Floats are Rust's shortest round-trip `Display` form, so
//! `str::parse::<f64>` of a cell gives back the very bits computed; flags
//! are an unsigned integer ([`crate::Flags`]).

use core::fmt::Write as _;

use crate::status::ChannelStatus;

/// The header line (no newline).
pub fn csv_header(names: &[String]) -> String {
    let mut s = String::from("tick,t");
    for n in names {
        for c in ["delta", "delta_dot", "delta_ddot", "flags"] {
            let _ = write!(s, ",{n}.{c}");
        }
    }
    s
}

/// One row for tick `tick` at model time `t_s` into `out` (cleared first,
/// no newline). Allocation-free once `out` has grown to a row's length.
pub fn csv_row(out: &mut String, tick: u64, t_s: f64, status: &[ChannelStatus]) {
    out.clear();
    let _ = write!(out, "{tick},{t_s}");
    for s in status {
        let _ = write!(
            out,
            ",{},{},{},{}",
            s.delta, s.delta_dot, s.delta_ddot, s.flags.0
        );
    }
}
