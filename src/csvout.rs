//! The per-tick CSV written by `actemu sim --out` and by `actemu run` with
//! `[log] format = "csv"`: `tick,t,<a>.delta,<a>.delta_dot,<a>.delta_ddot,<a>.flags,…`.
//!
//! Floats are written in Rust's shortest round-trip form, so parsing a cell
//! with `str::parse::<f64>` gives back the very bits that were computed.

use std::fmt;
use std::io::{self, Write};

use actemu_core::ChannelStatus;

/// A float in the shortest form that parses back to the same bits: plain
/// (`0.0123`) for magnitudes in [1e-5, 1e16), exponent form (`1.5e-7`)
/// otherwise; `NaN`, `inf`, `-inf` as Rust writes them.
#[derive(Debug, Clone, Copy)]
pub struct Exact(pub f64);

impl fmt::Display for Exact {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if self.0 == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// The header line (without newline).
pub fn header(names: &[String]) -> String {
    let mut h = String::from("tick,t");
    for n in names {
        for col in ["delta", "delta_dot", "delta_ddot", "flags"] {
            h.push(',');
            h.push_str(n);
            h.push('.');
            h.push_str(col);
        }
    }
    h
}

/// Writes one tick's row: `t` is `tick·dt`.
pub fn write_row(
    w: &mut impl Write,
    tick: u64,
    dt_s: f64,
    status: &[ChannelStatus],
) -> io::Result<()> {
    write!(w, "{tick},{}", Exact(tick as f64 * dt_s))?;
    for s in status {
        write!(
            w,
            ",{},{},{},{}",
            Exact(s.delta),
            Exact(s.delta_dot),
            Exact(s.delta_ddot),
            s.flags.0
        )?;
    }
    writeln!(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_floats_parse_back_to_the_same_bits() {
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            1.0 / 3.0,
            1e-7,
            -2.5e-300,
            6.02e23,
            f64::MAX,
            f64::MIN_POSITIVE,
            5e-324,
            123456.789,
        ] {
            let s = Exact(x).to_string();
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
        }
        assert_eq!(Exact(0.25).to_string(), "0.25");
        assert_eq!(Exact(1.5e-7).to_string(), "1.5e-7");
    }
}
