//! Input profiles for `actemu sim`: a CSV of δc and TL per actuator over
//! time, applied with a zero-order hold.
//!
//! # Format
//! - The first non-blank, non-`#` line is the header: `t` first, then any of
//!   `<actuator>.cmd` (δc, rad) and `<actuator>.tl` (TL, the model's torque
//!   unit), in any order, each at most once. Spaces around cells are ignored.
//!   An unknown column is an error naming it.
//! - Every other non-blank, non-`#` line is a row: `t` in seconds (finite,
//!   ≥ 0, at most [`MAX_T_S`], strictly increasing), then one cell per
//!   column. An empty cell
//!   means "no new value" (the channel keeps its last one).
//! - A row is a message: its values are staged at the **first tick k with
//!   k·dt ≥ t** (the rule of the core's `Trigger::TimeS`: a t within 1e-9
//!   ticks of a whole tick counts as that tick), and held until a later row
//!   changes them (zero-order hold). Rows that fall on the same tick are
//!   applied in order, so the last one wins. Every row that has a value for
//!   a column gives it the sequence number of the row (data rows numbered
//!   from 1), so the core sees a fresh command exactly at the ticks where a
//!   row applies one: a command timeout configured on the actuator fires if
//!   the rows stop coming.
//! - Before the first row that sets it, a channel has no command (the
//!   actuator's `initial_cmd_*`) and zero load torque.

use std::fmt;
use std::path::{Path, PathBuf};

use actemu_core::{ChannelInput, InputFrame, Trigger};

/// The largest row time a profile may give, s (about 31.7 years). It keeps
/// every row's tick far inside `u64` (and exact in `f64`) at any rate a rig
/// can have, so a typo such as `4e28` is an error on its line, not a tick
/// count that overflows or a run that never ends.
pub const MAX_T_S: f64 = 1e9;

/// Why a profile was refused; names the file, line and (where one applies)
/// the column.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct ProfileError {
    /// The profile file.
    pub path: PathBuf,
    /// 1-based line (0 if none applies).
    pub line: usize,
    /// The column header, if the error is about one column.
    pub column: Option<String>,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for ProfileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if let Some(c) = &self.column {
            write!(f, ": column `{c}`")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// What a column feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Target {
    Cmd(usize),
    Load(usize),
}

/// One row: when, and the values it sets.
#[derive(Debug, Clone, PartialEq)]
pub struct ProfileRow {
    /// The row's time, s.
    pub t_s: f64,
    /// Its sequence number (data rows from 1).
    pub seq: u64,
    /// (channel, δc) pairs.
    pub cmds: Vec<(usize, f64)>,
    /// (channel, TL) pairs.
    pub loads: Vec<(usize, f64)>,
}

/// A parsed profile.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The rows, by increasing time.
    pub rows: Vec<ProfileRow>,
}

/// Reads a profile for a rig whose actuators are `names` (channel order),
/// through [`actemu_models::read_input_file`] (a regular file of at most
/// 16 MiB of UTF-8).
pub fn read(path: &Path, names: &[String]) -> Result<Profile, ProfileError> {
    let text = actemu_models::read_input_file(path).map_err(|e| ProfileError {
        path: path.to_path_buf(),
        line: 0,
        column: None,
        message: format!("cannot read the profile: {e}"),
    })?;
    parse(path, &text, names)
}

/// Parses profile `text` (see the module docs); a leading UTF-8 byte order
/// mark is ignored.
pub fn parse(path: &Path, text: &str, names: &[String]) -> Result<Profile, ProfileError> {
    let err = |line: usize, column: Option<&str>, message: String| ProfileError {
        path: path.to_path_buf(),
        line,
        column: column.map(str::to_string),
        message,
    };
    // A spreadsheet's "CSV UTF-8" starts with a byte order mark.
    let mut lines = actemu_models::strip_bom(text)
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let Some((hline, header)) = lines.next() else {
        return Err(err(
            0,
            None,
            "the profile is empty: expected a header `t, <actuator>.cmd, <actuator>.tl, …`".into(),
        ));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols[0] != "t" {
        return Err(err(
            hline,
            Some(cols[0]),
            "the first column must be `t` (seconds)".into(),
        ));
    }
    let mut targets = Vec::new();
    for c in &cols[1..] {
        let target = c.rsplit_once('.').and_then(|(name, field)| {
            let ch = names.iter().position(|n| n == name)?;
            match field {
                "cmd" => Some(Target::Cmd(ch)),
                "tl" => Some(Target::Load(ch)),
                _ => None,
            }
        });
        let Some(target) = target else {
            return Err(err(
                hline,
                Some(c),
                format!(
                    "unknown column: expected `<actuator>.cmd` or `<actuator>.tl` with <actuator> one of {}",
                    names.join(", ")
                ),
            ));
        };
        if targets.contains(&target) {
            return Err(err(hline, Some(c), "column given twice".into()));
        }
        targets.push(target);
    }
    let mut rows: Vec<ProfileRow> = Vec::new();
    for (seq, (line, l)) in lines.enumerate() {
        let cells: Vec<&str> = l.split(',').map(str::trim).collect();
        if cells.len() != cols.len() {
            return Err(err(
                line,
                None,
                format!(
                    "expected {} cells (as in the header), got {}",
                    cols.len(),
                    cells.len()
                ),
            ));
        }
        let t: f64 = cells[0].parse().map_err(|_| {
            err(
                line,
                Some("t"),
                format!("expected a time in seconds, got {:?}", cells[0]),
            )
        })?;
        if !(t.is_finite() && (0.0..=MAX_T_S).contains(&t)) {
            return Err(err(
                line,
                Some("t"),
                format!("must be finite, >= 0 and <= {MAX_T_S:e} s (got {t})"),
            ));
        }
        if let Some(prev) = rows.last()
            && t <= prev.t_s
        {
            return Err(err(
                line,
                Some("t"),
                format!("must increase from row to row ({t} after {})", prev.t_s),
            ));
        }
        let mut row = ProfileRow {
            t_s: t,
            seq: seq as u64 + 1,
            cmds: Vec::new(),
            loads: Vec::new(),
        };
        for ((cell, target), col) in cells[1..].iter().zip(&targets).zip(&cols[1..]) {
            if cell.is_empty() {
                continue;
            }
            // NaN and inf are passed on: the rig rejects them and flags REJECTED.
            let v: f64 = cell
                .parse()
                .map_err(|_| err(line, Some(col), format!("expected a number, got {cell:?}")))?;
            match *target {
                Target::Cmd(ch) => row.cmds.push((ch, v)),
                Target::Load(ch) => row.loads.push((ch, v)),
            }
        }
        rows.push(row);
    }
    Ok(Profile { rows })
}

impl Profile {
    /// The tick at which row `i` applies for sample time `dt_s`.
    pub fn row_tick(&self, i: usize, dt_s: f64) -> u64 {
        Trigger::TimeS(self.rows[i].t_s).tick(dt_s)
    }

    /// The number of ticks that run through the tick of the last row.
    pub fn ticks_through_last_row(&self, dt_s: f64) -> u64 {
        if self.rows.is_empty() {
            0
        } else {
            self.row_tick(self.rows.len() - 1, dt_s).saturating_add(1)
        }
    }
}

/// Stages a profile's rows tick by tick into the sampled inputs.
#[derive(Debug)]
pub struct Stager<'a> {
    profile: &'a Profile,
    dt_s: f64,
    next: usize,
    frame: InputFrame,
}

impl<'a> Stager<'a> {
    /// A stager for a rig of `n_channels` channels ticking every `dt_s`.
    pub fn new(profile: &'a Profile, n_channels: usize, dt_s: f64) -> Stager<'a> {
        Stager {
            profile,
            dt_s,
            next: 0,
            frame: InputFrame::new(n_channels),
        }
    }

    /// The sampled inputs of tick `k` (call with k = 0, 1, 2, …): every row
    /// whose tick is ≤ k and that was not applied yet is applied, in order.
    pub fn inputs(&mut self, k: u64) -> &[ChannelInput] {
        while self.next < self.profile.rows.len()
            && self.profile.row_tick(self.next, self.dt_s) <= k
        {
            let r = &self.profile.rows[self.next];
            let stamp_ns = (r.t_s * 1e9).round() as u64;
            for &(ch, v) in &r.cmds {
                self.frame.set_cmd(ch, v, r.seq, stamp_ns);
            }
            for &(ch, v) in &r.loads {
                self.frame.set_load(ch, v, r.seq, stamp_ns);
            }
            self.next += 1;
        }
        self.frame.channels()
    }
}

impl actemu_core::InputSource for Stager<'_> {
    fn inputs(&mut self, k: u64) -> Option<&[ChannelInput]> {
        Some(Stager::inputs(self, k))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        vec!["a".into(), "b".into()]
    }

    #[test]
    fn rows_apply_at_the_first_tick_at_or_after_their_time_and_hold() {
        let p = parse(
            Path::new("p.csv"),
            "t, a.cmd, b.tl\n0, 0.1,\n0.0025, , 5\n0.003, 0.2, \n",
            &names(),
        )
        .unwrap();
        let mut s = Stager::new(&p, 2, 1e-3);
        assert_eq!(s.inputs(0)[0].cmd.value, 0.1);
        assert_eq!(s.inputs(1)[0].cmd.value, 0.1);
        assert_eq!(s.inputs(2)[1].load.seq, 0);
        let i3 = s.inputs(3);
        // Row 2 (t = 2.5 ms) and row 3 (t = 3 ms) both fall on tick 3.
        assert_eq!((i3[1].load.value, i3[1].load.seq), (5.0, 2));
        assert_eq!((i3[0].cmd.value, i3[0].cmd.seq), (0.2, 3));
        assert_eq!(s.inputs(10)[0].cmd.value, 0.2);
        assert_eq!(p.ticks_through_last_row(1e-3), 4);
    }

    #[test]
    fn a_byte_order_mark_before_the_header_is_ignored() {
        // Spreadsheets write "CSV UTF-8" with a BOM; the header's first
        // cell must still be `t`.
        let bom = parse(Path::new("p.csv"), "\u{feff}t, a.cmd\n0, 0.1\n", &names()).unwrap();
        let plain = parse(Path::new("p.csv"), "t, a.cmd\n0, 0.1\n", &names()).unwrap();
        assert_eq!(bom, plain);
        let dir = std::env::temp_dir().join(format!("actemu-profile-bom-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("p.csv");
        std::fs::write(&file, b"\xEF\xBB\xBFt, a.cmd\n0, 0.1\n").unwrap();
        assert_eq!(read(&file, &names()).unwrap(), plain);
        // A directory is not a profile, and says so.
        let e = read(&dir, &names()).unwrap_err();
        assert!(
            e.to_string()
                .contains("not a regular file (it is a directory)"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unknown_columns_are_named() {
        let e = parse(Path::new("p.csv"), "t,a.cmd,c.cmd\n", &names()).unwrap_err();
        assert_eq!(e.column.as_deref(), Some("c.cmd"));
        assert!(
            e.to_string()
                .starts_with("p.csv:1: column `c.cmd`: unknown column")
        );
        let e = parse(Path::new("p.csv"), "t,a.cmd\n0,1\n0,2\n", &names()).unwrap_err();
        assert_eq!(e.line, 3);
    }

    // Found by `cargo fuzz run profile` (issue 11): a row time of 4.4e28 s
    // made `ticks_through_last_row` overflow (a panic in debug builds, 0
    // ticks run by `sim` in release).
    #[test]
    fn fuzz_profile_1_huge_row_time_is_refused_on_its_line() {
        let e = parse(
            Path::new("p.csv"),
            "t\n44444444444444444444444444446\n",
            &names(),
        )
        .unwrap_err();
        assert_eq!((e.line, e.column.as_deref()), (2, Some("t")));
        assert!(e.to_string().contains("<= 1e9 s"), "{e}");
        let p = parse(Path::new("p.csv"), "t,a.cmd\n0,0\n1e9,1\n", &names()).unwrap();
        assert_eq!(p.ticks_through_last_row(1e-3), 1_000_000_000_001);
    }
}
