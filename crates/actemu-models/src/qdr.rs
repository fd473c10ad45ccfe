//! Flixan systems files (`.Qdr`): the writer, in the layout of the seed's
//! printed systems (§4.4, §4.7), and a reader so written files round-trip.
//!
//! ```text
//! STATE-SPACE SYSTEM ...
//! <title>
//! ! <comments>
//! Number of Inputs, States, Outputs, Sample Time dT (for discrete)=    2    4    3   0.0000
//! Matrices: (A,B,C,D)
//! Matrix A                                     Size =  4 X  4
//!                   1-Column            2-Column  …
//!     1-Row  -0.476444909333E+02 -0.847340446418E+04 …
//! ------------------------------------------------------------------------
//! Matrix B …
//! Definition of System Variables
//! Inputs =  2
//!    <input names>
//! Outputs =  3
//!    …
//! States =  4
//!    …
//! ```
//!
//! Entries are written as `±0.dddddddddddd E±XX` (12 significant digits);
//! matrices wider than [`COLUMNS_PER_GROUP`] columns are written in column
//! groups, each with its own `k-Column` header.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use actemu_lti::{DMatrix, Discrete, StateSpace};

/// How many columns a matrix block shows before it continues in the next
/// column group.
pub const COLUMNS_PER_GROUP: usize = 6;

/// The most inputs, states or outputs [`parse_qdr`] takes (Flixan's
/// actuator systems have at most 9 states; a vehicle model a few hundred).
pub const MAX_QDR_SIZE: usize = 1000;

/// A system as a `.Qdr` file holds it: continuous (`dt_s == 0`) or discrete.
#[derive(Debug, Clone, PartialEq)]
pub struct QdrSystem {
    /// The title.
    pub title: String,
    /// Comment lines, without the leading `!`.
    pub comments: Vec<String>,
    /// Sample time; 0 for a continuous system.
    pub dt_s: f64,
    /// A (or Φ for a discrete system).
    pub a: DMatrix<f64>,
    /// B (or Γ).
    pub b: DMatrix<f64>,
    /// C.
    pub c: DMatrix<f64>,
    /// D.
    pub d: DMatrix<f64>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// State names.
    pub states: Vec<String>,
}

impl QdrSystem {
    /// A continuous system.
    pub fn continuous(title: &str, comments: &[String], ss: &StateSpace) -> QdrSystem {
        QdrSystem {
            title: title.to_string(),
            comments: comments.to_vec(),
            dt_s: 0.0,
            a: ss.a().clone(),
            b: ss.b().clone(),
            c: ss.c().clone(),
            d: ss.d().clone(),
            inputs: ss.input_names().to_vec(),
            outputs: ss.output_names().to_vec(),
            states: ss.state_names().to_vec(),
        }
    }

    /// A discrete system (Φ, Γ in the A, B blocks and dT filled in).
    pub fn discrete(title: &str, comments: &[String], sys: &Discrete) -> QdrSystem {
        QdrSystem {
            title: title.to_string(),
            comments: comments.to_vec(),
            dt_s: sys.dt_s(),
            a: sys.phi().clone(),
            b: sys.gamma().clone(),
            c: sys.c().clone(),
            d: sys.d().clone(),
            inputs: sys.input_names().to_vec(),
            outputs: sys.output_names().to_vec(),
            states: sys.state_names().to_vec(),
        }
    }

    /// The system as `.Qdr` text.
    pub fn to_qdr(&self) -> String {
        let mut s = String::new();
        s.push_str("STATE-SPACE SYSTEM ...\n");
        s.push_str(&self.title);
        s.push('\n');
        for c in &self.comments {
            let _ = writeln!(s, "! {c}");
        }
        let _ = writeln!(
            s,
            "Number of Inputs, States, Outputs, Sample Time dT (for discrete)= {:4} {:4} {:4} {:>9}",
            self.b.ncols(),
            self.a.nrows(),
            self.c.nrows(),
            format_dt(self.dt_s)
        );
        s.push_str("Matrices: (A,B,C,D)\n");
        for (name, m) in [
            ("A", &self.a),
            ("B", &self.b),
            ("C", &self.c),
            ("D", &self.d),
        ] {
            write_matrix(&mut s, name, m);
        }
        s.push_str("Definition of System Variables\n");
        for (what, names) in [
            ("Inputs", &self.inputs),
            ("Outputs", &self.outputs),
            ("States", &self.states),
        ] {
            let _ = writeln!(s, "{what} = {:2}", names.len());
            for n in names {
                let _ = writeln!(s, "   {n}");
            }
        }
        s
    }
}

/// `dT` with at least 4 decimals, and exactly when 4 are not enough.
fn format_dt(dt: f64) -> String {
    let short = format!("{dt:.4}");
    if short.parse::<f64>().ok() == Some(dt) {
        short
    } else {
        format!("{dt}")
    }
}

/// One entry in the Flixan form `±0.dddddddddddd E±XX`. A non-finite
/// value (which no built model has) is written as `NaN`, `Infinity` or
/// `-Infinity`, right-aligned in the same 19 columns; [`parse_qdr`] refuses
/// it, as a system with such an entry describes nothing.
pub fn format_entry(v: f64) -> String {
    if v == 0.0 {
        return " 0.000000000000E+00".to_string();
    }
    if !v.is_finite() {
        let word = if v.is_nan() {
            "NaN"
        } else if v > 0.0 {
            "Infinity"
        } else {
            "-Infinity"
        };
        return format!("{word:>19}");
    }
    // Rust's `{:.11e}` rounds correctly to 12 significant digits as
    // d.ddddddddddd e X; move the point one place left.
    let e = format!("{:.11e}", v.abs());
    // Finite and non-zero: `{:e}` always writes `<mantissa>e<exponent>`.
    let (mant, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let digits: String = mant.chars().filter(|c| *c != '.').collect();
    let exp: i32 = exp.parse::<i32>().unwrap_or(0) + 1;
    let sign = if v < 0.0 { '-' } else { ' ' };
    let esign = if exp < 0 { '-' } else { '+' };
    format!("{sign}0.{digits}E{esign}{:02}", exp.abs())
}

fn write_matrix(s: &mut String, name: &str, m: &DMatrix<f64>) {
    let _ = writeln!(
        s,
        "Matrix {name}{:>44}",
        format!("Size = {:2} X {:2}", m.nrows(), m.ncols())
    );
    let mut c0 = 0;
    while c0 < m.ncols() || (c0 == 0 && m.ncols() == 0) {
        let c1 = (c0 + COLUMNS_PER_GROUP).min(m.ncols());
        s.push_str("        ");
        for j in c0..c1 {
            let _ = write!(s, "{:>20}", format!("{}-Column", j + 1));
        }
        s.push('\n');
        for i in 0..m.nrows() {
            let _ = write!(s, "{:>7} ", format!("{}-Row", i + 1));
            for j in c0..c1 {
                let _ = write!(s, " {}", format_entry(m[(i, j)]));
            }
            s.push('\n');
        }
        if m.ncols() == 0 {
            break;
        }
        c0 = c1;
    }
    s.push_str(&"-".repeat(72));
    s.push('\n');
}

/// An error reading a `.Qdr` file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: {message}", path.display())]
pub struct QdrParseError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line (0 if the file could not be read).
    pub line: usize,
    /// What was expected.
    pub message: String,
}

/// Reads every system of a `.Qdr` file.
pub fn read_qdr(path: impl AsRef<Path>) -> Result<Vec<QdrSystem>, QdrParseError> {
    let path = path.as_ref();
    let text = crate::input::read_input_file(path).map_err(|e| QdrParseError {
        path: path.to_path_buf(),
        line: match e {
            crate::input::InputFileError::NotUtf8 { line, .. } => line,
            _ => 0,
        },
        message: format!("cannot read file: {e}"),
    })?;
    parse_qdr(&text, path)
}

/// Parses `.Qdr` text; `path` is only used in error messages.
pub fn parse_qdr(text: &str, path: impl AsRef<Path>) -> Result<Vec<QdrSystem>, QdrParseError> {
    let mut r = QdrReader {
        lines: crate::input::strip_bom(text).lines().collect(),
        pos: 0,
        path: path.as_ref().to_path_buf(),
    };
    let mut out = Vec::new();
    while let Some((n, l)) = r.next() {
        if l.trim_start().starts_with("STATE-SPACE SYSTEM") {
            out.push(r.system()?);
        } else {
            return Err(r.err(
                n,
                format!("expected STATE-SPACE SYSTEM, found \"{}\"", l.trim()),
            ));
        }
    }
    Ok(out)
}

struct QdrReader<'a> {
    lines: Vec<&'a str>,
    pos: usize,
    path: PathBuf,
}

impl<'a> QdrReader<'a> {
    fn err(&self, line: usize, message: String) -> QdrParseError {
        QdrParseError {
            path: self.path.clone(),
            line,
            message,
        }
    }

    /// Next line that is neither blank nor a dashed separator.
    fn next(&mut self) -> Option<(usize, &'a str)> {
        while let Some(l) = self.lines.get(self.pos) {
            self.pos += 1;
            let t = l.trim();
            if !t.is_empty() && !t.chars().all(|c| c == '-') {
                return Some((self.pos, l));
            }
        }
        None
    }

    fn expect(&mut self, what: &str) -> Result<(usize, &'a str), QdrParseError> {
        let last = self.pos;
        self.next()
            .ok_or_else(|| self.err(last, format!("unexpected end of file, expected {what}")))
    }

    fn system(&mut self) -> Result<QdrSystem, QdrParseError> {
        let (_, title) = self.expect("a title")?;
        let mut comments = Vec::new();
        let (n, mut line) = self.expect("the size line")?;
        let mut n = n;
        while let Some(c) = line.trim_start().strip_prefix('!') {
            comments.push(c.trim().to_string());
            (n, line) = self.expect("the size line")?;
        }
        let Some((_, sizes)) = line.split_once('=') else {
            return Err(self.err(
                n,
                "expected \"Number of Inputs, States, Outputs, Sample Time dT (for discrete)= …\""
                    .into(),
            ));
        };
        let f: Vec<&str> = sizes.split_whitespace().collect();
        let parse_usize = |s: &str| s.parse::<usize>().ok();
        let (Some(m), Some(ns), Some(p), Some(dt_s)) = (
            f.first().and_then(|s| parse_usize(s)),
            f.get(1).and_then(|s| parse_usize(s)),
            f.get(2).and_then(|s| parse_usize(s)),
            f.get(3).and_then(|s| s.parse::<f64>().ok()),
        ) else {
            return Err(self.err(n, format!("bad size line \"{}\"", line.trim())));
        };
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Err(self.err(
                n,
                format!("sample time dT must be finite and >= 0 (got {dt_s})"),
            ));
        }
        // Each size allocates a matrix before its rows are read.
        if let Some(big) = [m, ns, p].into_iter().find(|&k| k > MAX_QDR_SIZE) {
            return Err(self.err(
                n,
                format!(
                    "a system of {big} inputs, states or outputs is more than the {MAX_QDR_SIZE} this reader takes"
                ),
            ));
        }
        let (n, l) = self.expect("\"Matrices: (A,B,C,D)\"")?;
        if !l.trim_start().starts_with("Matrices") {
            return Err(self.err(
                n,
                format!("expected \"Matrices: (A,B,C,D)\", found \"{}\"", l.trim()),
            ));
        }
        let a = self.matrix("A", ns, ns)?;
        let b = self.matrix("B", ns, m)?;
        let c = self.matrix("C", p, ns)?;
        let d = self.matrix("D", p, m)?;
        let (n, l) = self.expect("\"Definition of System Variables\"")?;
        if !l.trim_start().starts_with("Definition of System Variables") {
            return Err(self.err(
                n,
                format!(
                    "expected \"Definition of System Variables\", found \"{}\"",
                    l.trim()
                ),
            ));
        }
        let inputs = self.names("Inputs", m)?;
        let outputs = self.names("Outputs", p)?;
        let states = self.names("States", ns)?;
        Ok(QdrSystem {
            title: title.trim().to_string(),
            comments,
            dt_s,
            a,
            b,
            c,
            d,
            inputs,
            outputs,
            states,
        })
    }

    fn matrix(
        &mut self,
        name: &str,
        rows: usize,
        cols: usize,
    ) -> Result<DMatrix<f64>, QdrParseError> {
        let (n, l) = self.expect(&format!("Matrix {name}"))?;
        let head: Vec<&str> = l.split_whitespace().collect();
        if head.first() != Some(&"Matrix") || head.get(1) != Some(&name) {
            return Err(self.err(
                n,
                format!("expected \"Matrix {name}\", found \"{}\"", l.trim()),
            ));
        }
        let mut m = DMatrix::zeros(rows, cols);
        let mut done = 0;
        while done < cols {
            let (n, l) = self.expect("a k-Column header")?;
            let group: Vec<usize> = l
                .split_whitespace()
                .map(|w| {
                    w.strip_suffix("-Column")
                        .and_then(|k| k.parse::<usize>().ok())
                })
                .collect::<Option<Vec<_>>>()
                .filter(|g| !g.is_empty() && g.iter().all(|&k| k >= 1 && k <= cols))
                .ok_or_else(|| {
                    self.err(
                        n,
                        format!(
                            "expected k-Column headers of Matrix {name}, found \"{}\"",
                            l.trim()
                        ),
                    )
                })?;
            for i in 0..rows {
                let (n, l) = self.expect(&format!("row {} of Matrix {name}", i + 1))?;
                let mut w = l.split_whitespace();
                let label = w.next().unwrap_or_default();
                if label != format!("{}-Row", i + 1) {
                    return Err(self.err(
                        n,
                        format!("expected {}-Row of Matrix {name}, found \"{label}\"", i + 1),
                    ));
                }
                let vals: Vec<f64> = w
                    .map(|v| v.parse::<f64>().ok().filter(|v| v.is_finite()))
                    .collect::<Option<_>>()
                    .ok_or_else(|| {
                        self.err(n, format!("bad number in row {} of Matrix {name}", i + 1))
                    })?;
                if vals.len() != group.len() {
                    return Err(self.err(
                        n,
                        format!(
                            "row {} of Matrix {name} has {} values, expected {}",
                            i + 1,
                            vals.len(),
                            group.len()
                        ),
                    ));
                }
                for (k, v) in group.iter().zip(vals) {
                    m[(i, k - 1)] = v;
                }
            }
            done += group.len();
        }
        Ok(m)
    }

    fn names(&mut self, what: &str, count: usize) -> Result<Vec<String>, QdrParseError> {
        let (n, l) = self.expect(what)?;
        let ok = l
            .split_once('=')
            .filter(|(w, _)| w.trim() == what)
            .and_then(|(_, k)| k.trim().parse::<usize>().ok());
        if ok != Some(count) {
            return Err(self.err(
                n,
                format!("expected \"{what} = {count}\", found \"{}\"", l.trim()),
            ));
        }
        (0..count)
            .map(|_| {
                self.expect(&format!("a name in {what}"))
                    .map(|(_, l)| l.trim().to_string())
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_entry_writes_non_finite_values_without_panicking() {
        assert_eq!(format_entry(f64::NAN), "                NaN");
        assert_eq!(format_entry(f64::INFINITY), "           Infinity");
        assert_eq!(format_entry(f64::NEG_INFINITY), "          -Infinity");
        assert_eq!(format_entry(f64::NAN).len(), format_entry(1.0).len());
    }

    #[test]
    fn format_entry_writes_extreme_finite_values_in_flixan_form() {
        assert_eq!(format_entry(1e300), " 0.100000000000E+301");
        assert_eq!(format_entry(-f64::MAX), "-0.179769313486E+309");
        assert_eq!(format_entry(5e-324), " 0.494065645841E-323");
        assert_eq!(format_entry(1.0), " 0.100000000000E+01");
    }

    fn one_state(entry: &str, dt: &str, states: &str) -> String {
        format!(
            "STATE-SPACE SYSTEM ...\nT\n\
             Number of Inputs, States, Outputs, Sample Time dT (for discrete)=    1 {states}    1 {dt}\n\
             Matrices: (A,B,C,D)\n\
             Matrix A  Size =  1 X  1\n 1-Column\n 1-Row {entry}\n\
             Matrix B  Size =  1 X  1\n 1-Column\n 1-Row 1.0\n\
             Matrix C  Size =  1 X  1\n 1-Column\n 1-Row 1.0\n\
             Matrix D  Size =  1 X  1\n 1-Column\n 1-Row 0.0\n\
             Definition of System Variables\nInputs =  1\n u\nOutputs =  1\n y\nStates =  1\n x\n"
        )
    }

    #[test]
    fn parse_qdr_refuses_non_finite_entries_and_sizes_it_would_not_allocate() {
        assert!(parse_qdr(&one_state("-1.0", "0.0", "1"), "t.qdr").is_ok());
        for bad in ["Infinity", "NaN", "-inf"] {
            let e = parse_qdr(&one_state(bad, "0.0", "1"), "t.qdr").unwrap_err();
            assert_eq!(e.line, 7, "{bad}: {e}");
            assert!(e.message.contains("bad number in row 1 of Matrix A"), "{e}");
        }
        let e = parse_qdr(&one_state("-1.0", "NaN", "1"), "t.qdr").unwrap_err();
        assert!(e.message.contains("sample time dT"), "{e}");
        let e = parse_qdr(&one_state("-1.0", "0.0", "1000000000"), "t.qdr").unwrap_err();
        assert_eq!(e.line, 3);
        assert!(e.message.contains("more than the 1000"), "{e}");
    }

    #[test]
    fn a_bom_before_the_first_system_is_ignored() {
        let text = format!("\u{feff}{}", one_state("-1.0", "0.0", "1"));
        assert_eq!(parse_qdr(&text, "t.qdr").unwrap()[0].a[(0, 0)], -1.0);
    }
}
