//! The per-tick CSV of actemu, said once: written by `actemu sim --out`, by
//! `actemu run` with `[log] format = "csv"` and by `actemu log csv`, so the
//! CSVs of one run are byte-identical whichever wrote them.
//!
//! Columns: `tick,t,<a>.delta,<a>.delta_dot,<a>.delta_ddot,<a>.flags` per
//! actuator `<a>`. Floats are Rust's shortest round-trip `Display` form, so
//! `str::parse::<f64>` of a cell gives back the very bits computed; flags
//! are an unsigned integer ([`crate::Flags`]).
//!
//! `actemu sim --states` appends, after those, every model state of every
//! actuator as `<a>.<state>` ([`csv_state_columns`], [`csv_state_cells`]):
//! the plant's state vector after the tick. Only such a header quotes a
//! cell (a state name with a comma); [`csv_cells`] reads both forms.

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

/// The `--states` columns of the actuator `name`, one `<name>.<state>` per
/// model state in the model's order (`actemu model show`'s names),
/// appended to `header` (each after a comma). A cell holding a comma or a
/// quote (the Flixan state names have commas: "Load Rotation, (Delta)
/// (radians)") is quoted as RFC 4180 says, so Python's `csv`, pandas and
/// [`csv_cells`] read the name back whole.
pub fn csv_state_columns<S: AsRef<str>>(header: &mut String, name: &str, states: &[S]) {
    for s in states {
        header.push(',');
        push_cell(header, &format!("{name}.{}", s.as_ref()));
    }
}

/// Appends the `--states` cells of one channel (its state vector after the
/// tick, shortest round-trip floats) to a row from [`csv_row`].
pub fn csv_state_cells(out: &mut String, x: &[f64]) {
    for v in x {
        let _ = write!(out, ",{v}");
    }
}

/// `cell`, quoted if it holds a comma, a quote or a line break.
fn push_cell(out: &mut String, cell: &str) {
    if cell.contains([',', '"', '\n', '\r']) {
        out.push('"');
        out.push_str(&cell.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(cell);
    }
}

/// The cells of one CSV line (no line break), unquoting RFC 4180 quoted
/// cells (`"a, b"` → `a, b`, `""` → `"`); cells are not trimmed. `None` if
/// a quoted cell is not closed on the line.
pub fn csv_cells(line: &str) -> Option<Vec<String>> {
    let mut cells = Vec::new();
    let mut cell = String::new();
    let mut chars = line.chars().peekable();
    let mut quoted = false;
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                cell.push('"');
            }
            (true, '"') => quoted = false,
            (false, '"') if cell.is_empty() => quoted = true,
            (false, ',') => cells.push(std::mem::take(&mut cell)),
            (_, c) => cell.push(c),
        }
    }
    if quoted {
        return None;
    }
    cells.push(cell);
    Some(cells)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_columns_quote_names_with_commas_and_cells_read_them_back() {
        let mut h = csv_header(&["rudder".to_string()]);
        csv_state_columns(
            &mut h,
            "rudder",
            &[
                "First Order Compensator State",
                "Load Rotation, (Delta) (radians)",
                "say \"hi\"",
            ],
        );
        assert_eq!(
            h,
            "tick,t,rudder.delta,rudder.delta_dot,rudder.delta_ddot,rudder.flags,\
             rudder.First Order Compensator State,\"rudder.Load Rotation, (Delta) (radians)\",\"rudder.say \"\"hi\"\"\""
        );
        let cells = csv_cells(&h).unwrap();
        assert_eq!(cells.len(), 9);
        assert_eq!(cells[7], "rudder.Load Rotation, (Delta) (radians)");
        assert_eq!(cells[8], "rudder.say \"hi\"");
    }

    #[test]
    fn state_cells_are_shortest_round_trip_floats() {
        let mut row = String::new();
        csv_row(&mut row, 3, 0.003, &[ChannelStatus::default()]);
        csv_state_cells(&mut row, &[0.1 + 0.2, -0.0, 1.5e-3]);
        let cells = csv_cells(&row).unwrap();
        assert_eq!(cells[6..], ["0.30000000000000004", "-0", "0.0015"]);
        assert_eq!(cells[6].parse::<f64>().unwrap(), 0.1 + 0.2);
    }

    #[test]
    fn an_unclosed_quote_is_refused() {
        assert_eq!(csv_cells("a,\"b,c"), None);
        assert_eq!(csv_cells("a,,b").unwrap(), ["a", "", "b"]);
    }
}
