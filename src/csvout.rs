//! The per-tick CSV written by `actemu sim --out`, by `actemu run` with
//! `[log] format = "csv"` and by `actemu log csv`:
//! `tick,t,<a>.delta,<a>.delta_dot,<a>.delta_ddot,<a>.flags,…`.
//!
//! With the `mcap` feature the rows are written by `actemu_mcap::csv_row`,
//! the very function `actemu log csv` uses, so `sim --out` and `log csv` of
//! the same run are byte-identical. Floats are Rust's shortest round-trip
//! `Display` form, so parsing a cell with `str::parse::<f64>` gives back
//! the very bits that were computed.

use actemu_core::ChannelStatus;

/// The header line (without newline).
pub fn header(names: &[String]) -> String {
    #[cfg(feature = "mcap")]
    {
        actemu_mcap::csv_header(names)
    }
    #[cfg(not(feature = "mcap"))]
    {
        let mut h = String::from("tick,t");
        for n in names {
            for col in ["delta", "delta_dot", "delta_ddot", "flags"] {
                h.push_str(&format!(",{n}.{col}"));
            }
        }
        h
    }
}

/// One tick's row into `line` (cleared first, no newline): `t` is `tick·dt`.
pub fn row(line: &mut String, tick: u64, dt_s: f64, status: &[ChannelStatus]) {
    let t_s = tick as f64 * dt_s;
    #[cfg(feature = "mcap")]
    actemu_mcap::csv_row(line, tick, t_s, status);
    #[cfg(not(feature = "mcap"))]
    {
        use std::fmt::Write as _;
        line.clear();
        let _ = write!(line, "{tick},{t_s}");
        for s in status {
            let _ = write!(
                line,
                ",{},{},{},{}",
                s.delta, s.delta_dot, s.delta_ddot, s.flags.0
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_back_to_the_same_bits() {
        let xs = [0.1, 1.0 / 3.0, 1e-7, -2.5e-300, 6.02e23, 5e-324];
        let status: Vec<ChannelStatus> = xs
            .iter()
            .map(|&x| ChannelStatus {
                delta: x,
                delta_dot: -x,
                delta_ddot: x * 3.0,
                ..Default::default()
            })
            .collect();
        let mut line = String::new();
        row(&mut line, 7, 1e-3, &status);
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), 2 + 4 * xs.len());
        assert_eq!(cells[0], "7");
        assert_eq!(cells[1].parse::<f64>().unwrap(), 7.0 * 1e-3);
        for (i, s) in status.iter().enumerate() {
            let c = &cells[2 + 4 * i..];
            assert_eq!(c[0].parse::<f64>().unwrap().to_bits(), s.delta.to_bits());
            assert_eq!(
                c[1].parse::<f64>().unwrap().to_bits(),
                s.delta_dot.to_bits()
            );
            assert_eq!(
                c[2].parse::<f64>().unwrap().to_bits(),
                s.delta_ddot.to_bits()
            );
        }
    }
}
