//! The Flixan actuator input-data (`.Inp`) reader.
//!
//! A file holds blocks, in any order, separated by blank lines if you like:
//!
//! ```text
//! BATCH MODE INSTRUCTIONS ...............
//! Batch set for creating a bunch of actuator models
//! ! comments
//! Actuator Model            : <title>
//! To Matlab Format          : <title>
//!
//! ACTUATOR INPUT DATA ............ HYDRAULIC TYPE B
//! <title>
//! ! comments
//! Symbol Parameter Description (Units) Value
//! C(s) Order of Compensat:(0,1,2), Coefficients (---) 0
//! Kav  Total Gain of Amplifier + Torque Motor (ft-lb/rad) 198.329
//! …
//!
//! CONVERT TO MATLAB FORMAT ....... (Title, System/Matrix, m-filename)
//! <title>
//! System
//! <m-filename>
//! ```
//!
//! A parameter row is `Symbol  Description (Units)  Value`: the symbol is the
//! first word (matched without regard to case), the value is what follows the
//! last `)` (or the last word, if the row has no units). Numbers may be
//! written in any Fortran-ish form: `0.16020E+07`, `1.0 e 7`, `0.11100e+06`,
//! `2.652 e6`, `16500.`, `1.0D+07`. The compensator row is `0`, `1, τn, τd`
//! or `2, ζn, ωn, ζd, ωd`. Unknown, missing or duplicate parameters, bad
//! numbers and bad compensator rows are errors naming the file, the line
//! and the parameter.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};

use crate::input::{InputFileError, read_input_file, strip_bom};
use crate::model::{ActuatorData, Source};
use crate::params::{ActuatorKind, ActuatorParams, Compensator};

/// A parsed `.Inp` file.
#[derive(Debug, Clone, PartialEq)]
pub struct InpFile {
    /// The path it was read from (as given).
    pub path: PathBuf,
    /// The batch block, if the file has one.
    pub batch: Option<Batch>,
    /// The actuator data sets, in file order.
    pub data_sets: Vec<ActuatorData>,
    /// The `CONVERT TO MATLAB FORMAT` blocks.
    pub matlab: Vec<MatlabConversion>,
}

/// The `BATCH MODE INSTRUCTIONS` block.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    /// Its title line.
    pub title: String,
    /// Its comments.
    pub comments: Vec<String>,
    /// Its instructions, in order.
    pub entries: Vec<BatchEntry>,
}

/// One batch instruction.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchEntry {
    /// What to do.
    pub op: BatchOp,
    /// With which data set.
    pub title: String,
    /// 1-based line.
    pub line: usize,
}

/// A batch operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BatchOp {
    /// `Actuator Model : <title>`: build the state-space system.
    ActuatorModel,
    /// `To Matlab Format : <title>`: write the system as a Matlab function.
    ToMatlab,
}

/// A `CONVERT TO MATLAB FORMAT` block.
#[derive(Debug, Clone, PartialEq)]
pub struct MatlabConversion {
    /// The system title.
    pub title: String,
    /// `System` or `Matrix`.
    pub what: String,
    /// The m-file (function) name.
    pub m_file: String,
    /// 1-based line of the block header.
    pub line: usize,
}

/// An error reading an `.Inp` file: where, and what.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}: {kind}", path.display())]
pub struct InpParseError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line (0 if the file could not be read).
    pub line: usize,
    /// What went wrong.
    pub kind: InpErrorKind,
}

/// What went wrong reading an `.Inp` file.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum InpErrorKind {
    /// The file could not be read.
    Io(String),
    /// The id line names no known actuator type.
    UnknownType(String),
    /// A block header is not followed by a title.
    MissingTitle,
    /// A parameter symbol this actuator type does not have.
    UnknownParameter {
        /// The symbol found.
        symbol: String,
        /// The actuator type.
        kind: ActuatorKind,
    },
    /// A parameter given twice.
    DuplicateParameter {
        /// The symbol.
        symbol: String,
        /// Line of the first occurrence.
        first_line: usize,
    },
    /// A parameter the data set lacks.
    MissingParameter {
        /// The symbol.
        symbol: &'static str,
        /// The data set title.
        title: String,
    },
    /// A row with no value.
    MissingValue {
        /// The symbol.
        symbol: String,
    },
    /// A value that is not a number.
    BadNumber {
        /// The symbol (or compensator coefficient).
        symbol: String,
        /// The text found.
        text: String,
    },
    /// A malformed compensator row.
    BadCompensator {
        /// The text found.
        text: String,
        /// Why it is wrong.
        reason: String,
    },
    /// Two data sets with the same title.
    DuplicateTitle {
        /// The title.
        title: String,
        /// Line of the first data set.
        first_line: usize,
    },
    /// A batch instruction names a title no data set has.
    BatchTitleNotFound {
        /// The title.
        title: String,
    },
    /// A batch line that is neither `Actuator Model :` nor `To Matlab Format :`.
    BadBatchLine(String),
    /// A `CONVERT TO MATLAB FORMAT` block with fewer than three lines.
    IncompleteMatlabBlock,
    /// A line outside any block.
    UnexpectedLine(String),
    /// A title longer than [`MAX_TITLE_CHARS`].
    TitleTooLong {
        /// Its length in characters.
        chars: usize,
    },
}

/// The longest title a data set (or batch block) may have, in characters.
/// Flixan's own titles fit a printed line (the seed's longest has 56); the
/// bound keeps tables and messages that show a title readable.
pub const MAX_TITLE_CHARS: usize = 256;

impl fmt::Display for InpErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InpErrorKind::Io(e) => write!(f, "cannot read file: {e}"),
            InpErrorKind::UnknownType(t) => write!(
                f,
                "unknown actuator type \"{t}\" (expected one of: {})",
                ActuatorKind::ALL.map(|k| k.inp_name()).join(", ")
            ),
            InpErrorKind::MissingTitle => write!(f, "expected a title line after the block header"),
            InpErrorKind::UnknownParameter { symbol, kind } => write!(
                f,
                "unknown parameter \"{symbol}\" for {kind} (expected one of: C(s), {})",
                kind.specs()
                    .iter()
                    .map(|s| s.symbol)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            InpErrorKind::DuplicateParameter { symbol, first_line } => {
                write!(
                    f,
                    "parameter {symbol} given twice (first on line {first_line})"
                )
            }
            InpErrorKind::MissingParameter { symbol, title } => {
                write!(f, "data set \"{title}\" lacks parameter {symbol}")
            }
            InpErrorKind::MissingValue { symbol } => write!(f, "parameter {symbol} has no value"),
            InpErrorKind::BadNumber { symbol, text } => {
                write!(f, "parameter {symbol}: \"{}\" is not a number", clip(text))
            }
            InpErrorKind::BadCompensator { text, reason } => write!(
                f,
                "compensator C(s) \"{text}\": {reason} (expected 0 | 1, tn, td | 2, zn, wn, zd, wd)"
            ),
            InpErrorKind::DuplicateTitle { title, first_line } => write!(
                f,
                "title \"{title}\" is used twice (first data set on line {first_line})"
            ),
            InpErrorKind::BatchTitleNotFound { title } => {
                write!(
                    f,
                    "batch instruction names \"{title}\", which no data set has"
                )
            }
            InpErrorKind::BadBatchLine(l) => write!(
                f,
                "batch line \"{}\" is not \"Actuator Model : <title>\" or \"To Matlab Format : <title>\"",
                clip(l)
            ),
            InpErrorKind::IncompleteMatlabBlock => write!(
                f,
                "CONVERT TO MATLAB FORMAT needs three lines: title, System|Matrix, m-filename"
            ),
            InpErrorKind::TitleTooLong { chars } => write!(
                f,
                "title of {chars} characters is longer than the {MAX_TITLE_CHARS} a title may have"
            ),
            InpErrorKind::UnexpectedLine(l) => write!(
                f,
                "unexpected line \"{}\" (expected ACTUATOR INPUT DATA, BATCH MODE INSTRUCTIONS or CONVERT TO MATLAB FORMAT)",
                clip(l)
            ),
        }
    }
}

/// The first 80 characters of a text quoted in a message, so a
/// megabyte-long line makes a readable error.
fn clip(s: &str) -> String {
    match s.char_indices().nth(80) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_string(),
    }
}

impl InpFile {
    /// The data set with this title.
    pub fn get(&self, title: &str) -> Option<&ActuatorData> {
        self.data_sets.iter().find(|d| d.title == title)
    }

    /// The titles, in file order.
    pub fn titles(&self) -> Vec<&str> {
        self.data_sets.iter().map(|d| d.title.as_str()).collect()
    }
}

/// Reads and parses an `.Inp` file (through [`read_input_file`]: a regular
/// file of at most 16 MiB of UTF-8, a byte order mark allowed).
pub fn read_inp(path: impl AsRef<Path>) -> Result<InpFile, InpParseError> {
    let path = path.as_ref();
    let text = read_input_file(path).map_err(|e| InpParseError {
        path: path.to_path_buf(),
        line: match e {
            InputFileError::NotUtf8 { line, .. } => line,
            _ => 0,
        },
        kind: InpErrorKind::Io(e.to_string()),
    })?;
    parse_inp(&text, path)
}

/// Parses `.Inp` text; `path` is only used in error messages and
/// [`Source`]s. A leading byte order mark is ignored.
pub fn parse_inp(text: &str, path: impl AsRef<Path>) -> Result<InpFile, InpParseError> {
    Parser {
        lines: strip_bom(text).lines().collect(),
        pos: 0,
        path: path.as_ref().to_path_buf(),
    }
    .file()
}

/// Parses a Fortran-ish number: blanks anywhere are ignored, `d`/`D`
/// exponents are accepted, and only finite values are numbers.
pub fn parse_number(text: &str) -> Option<f64> {
    let s: String = text
        .chars()
        .filter(|c| !c.is_whitespace())
        .map(|c| if c == 'd' || c == 'D' { 'e' } else { c })
        .collect();
    if s.is_empty()
        || !s.chars().any(|c| c.is_ascii_digit())
        || !s
            .chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '.' | '+' | '-' | 'e' | 'E'))
    {
        return None;
    }
    s.parse::<f64>().ok().filter(|v| v.is_finite())
}

#[derive(Clone, Copy, PartialEq)]
enum Header {
    Actuator,
    Batch,
    Matlab,
    End,
}

fn header(line: &str) -> Option<Header> {
    let t = line.trim_start().to_ascii_uppercase();
    if t.starts_with("ACTUATOR INPUT DATA") {
        Some(Header::Actuator)
    } else if t.starts_with("BATCH MODE INSTRUCTIONS") {
        Some(Header::Batch)
    } else if t.starts_with("CONVERT TO MATLAB FORMAT") {
        Some(Header::Matlab)
    } else if t.starts_with("END-END") {
        Some(Header::End)
    } else {
        None
    }
}

fn comment(line: &str) -> Option<String> {
    line.trim_start()
        .strip_prefix('!')
        .map(|c| c.trim().to_string())
}

/// Collapses runs of blanks and dots, for matching labels like
/// `Actuator Model   :` or `ACTUATOR INPUT DATA .... HYDRAULIC TYPE B`.
fn squash(s: &str) -> String {
    s.split(|c: char| c.is_whitespace() || c == '.')
        .filter(|w| !w.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

struct Parser<'a> {
    lines: Vec<&'a str>,
    pos: usize,
    path: PathBuf,
}

impl<'a> Parser<'a> {
    fn err(&self, line: usize, kind: InpErrorKind) -> InpParseError {
        InpParseError {
            path: self.path.clone(),
            line,
            kind,
        }
    }

    /// The next line that is not blank, without consuming it, with its
    /// 1-based number.
    fn peek(&mut self) -> Option<(usize, &'a str)> {
        while self.pos < self.lines.len() && self.lines[self.pos].trim().is_empty() {
            self.pos += 1;
        }
        self.lines.get(self.pos).map(|l| (self.pos + 1, *l))
    }

    fn next(&mut self) -> Option<(usize, &'a str)> {
        let r = self.peek();
        if r.is_some() {
            self.pos += 1;
        }
        r
    }

    /// A title line: the next non-blank line, which must not be a header
    /// or a comment.
    fn title(&mut self, header_line: usize) -> Result<String, InpParseError> {
        match self.peek() {
            Some((n, l)) if header(l).is_none() && comment(l).is_none() => {
                self.pos += 1;
                let title = l.trim();
                let chars = title.chars().count();
                if chars > MAX_TITLE_CHARS {
                    return Err(self.err(n, InpErrorKind::TitleTooLong { chars }));
                }
                Ok(title.to_string())
            }
            _ => Err(self.err(header_line, InpErrorKind::MissingTitle)),
        }
    }

    fn file(mut self) -> Result<InpFile, InpParseError> {
        let mut batch = None;
        let mut data_sets: Vec<ActuatorData> = Vec::new();
        let mut matlab = Vec::new();
        while let Some((n, line)) = self.next() {
            match header(line) {
                Some(Header::Actuator) => {
                    let d = self.data_set(n, line)?;
                    if let Some(first) = data_sets.iter().find(|x| x.title == d.title) {
                        return Err(self.err(
                            n,
                            InpErrorKind::DuplicateTitle {
                                title: d.title.clone(),
                                first_line: first.source.as_ref().map_or(0, |s| s.line),
                            },
                        ));
                    }
                    data_sets.push(d);
                }
                Some(Header::Batch) => batch = Some(self.batch(n)?),
                Some(Header::Matlab) => matlab.push(self.matlab(n)?),
                Some(Header::End) => {}
                None if comment(line).is_some() => {}
                None => {
                    return Err(self.err(n, InpErrorKind::UnexpectedLine(line.trim().to_string())));
                }
            }
        }
        let has = |t: &str| data_sets.iter().any(|d| d.title == t);
        if let Some(b) = &batch {
            for e in &b.entries {
                if !has(&e.title) {
                    return Err(self.err(
                        e.line,
                        InpErrorKind::BatchTitleNotFound {
                            title: e.title.clone(),
                        },
                    ));
                }
            }
        }
        for m in &matlab {
            if !has(&m.title) {
                return Err(self.err(
                    m.line + 1,
                    InpErrorKind::BatchTitleNotFound {
                        title: m.title.clone(),
                    },
                ));
            }
        }
        Ok(InpFile {
            path: self.path,
            batch,
            data_sets,
            matlab,
        })
    }

    fn batch(&mut self, header_line: usize) -> Result<Batch, InpParseError> {
        let title = self.title(header_line)?;
        let mut comments = Vec::new();
        let mut entries = Vec::new();
        while let Some((n, line)) = self.peek() {
            if header(line).is_some() {
                break;
            }
            self.pos += 1;
            if let Some(c) = comment(line) {
                comments.push(c);
                continue;
            }
            let Some((op, t)) = line.split_once(':') else {
                return Err(self.err(n, InpErrorKind::BadBatchLine(line.trim().to_string())));
            };
            let op = match squash(op).to_ascii_lowercase().as_str() {
                "actuator model" => BatchOp::ActuatorModel,
                "to matlab format" => BatchOp::ToMatlab,
                _ => {
                    return Err(self.err(n, InpErrorKind::BadBatchLine(line.trim().to_string())));
                }
            };
            entries.push(BatchEntry {
                op,
                title: t.trim().to_string(),
                line: n,
            });
        }
        Ok(Batch {
            title,
            comments,
            entries,
        })
    }

    fn matlab(&mut self, header_line: usize) -> Result<MatlabConversion, InpParseError> {
        let mut fields = Vec::new();
        while fields.len() < 3 {
            match self.peek() {
                Some((_, l)) if header(l).is_none() => {
                    self.pos += 1;
                    if comment(l).is_none() {
                        fields.push(l.trim().to_string());
                    }
                }
                _ => return Err(self.err(header_line, InpErrorKind::IncompleteMatlabBlock)),
            }
        }
        let m_file = fields.pop().unwrap_or_default();
        let what = fields.pop().unwrap_or_default();
        let title = fields.pop().unwrap_or_default();
        Ok(MatlabConversion {
            title,
            what,
            m_file,
            line: header_line,
        })
    }

    fn data_set(&mut self, header_line: usize, id: &str) -> Result<ActuatorData, InpParseError> {
        let type_name = squash(&id.trim_start()["ACTUATOR INPUT DATA".len()..]);
        let kind = ActuatorKind::ALL
            .into_iter()
            .find(|k| k.inp_name().eq_ignore_ascii_case(&type_name))
            .ok_or_else(|| self.err(header_line, InpErrorKind::UnknownType(type_name.clone())))?;
        let title = self.title(header_line)?;
        let specs = kind.specs();
        let mut comments = Vec::new();
        let mut values: Vec<Option<(f64, usize)>> = vec![None; specs.len()];
        let mut compensator: Option<(Compensator, usize)> = None;
        let index: HashMap<String, usize> = specs
            .iter()
            .enumerate()
            .map(|(i, s)| (s.symbol.to_ascii_lowercase(), i))
            .collect();

        while let Some((n, line)) = self.peek() {
            if header(line).is_some() {
                break;
            }
            self.pos += 1;
            if let Some(c) = comment(line) {
                comments.push(c);
                continue;
            }
            let row = line.trim();
            if let Some(rest) = compensator_row(row) {
                if let Some((_, first)) = compensator {
                    return Err(self.err(
                        n,
                        InpErrorKind::DuplicateParameter {
                            symbol: "C(s)".into(),
                            first_line: first,
                        },
                    ));
                }
                compensator = Some((self.compensator(n, value_text(rest))?, n));
                continue;
            }
            let symbol = row.split_whitespace().next().unwrap_or_default();
            if symbol.eq_ignore_ascii_case("symbol") {
                continue; // the column header
            }
            let Some(&i) = index.get(&symbol.to_ascii_lowercase()) else {
                return Err(self.err(
                    n,
                    InpErrorKind::UnknownParameter {
                        symbol: symbol.to_string(),
                        kind,
                    },
                ));
            };
            if let Some((_, first_line)) = values[i] {
                return Err(self.err(
                    n,
                    InpErrorKind::DuplicateParameter {
                        symbol: specs[i].symbol.to_string(),
                        first_line,
                    },
                ));
            }
            let text = value_text(&row[symbol.len()..]);
            if text.is_empty() {
                return Err(self.err(
                    n,
                    InpErrorKind::MissingValue {
                        symbol: specs[i].symbol.to_string(),
                    },
                ));
            }
            let v = parse_number(text).ok_or_else(|| {
                self.err(
                    n,
                    InpErrorKind::BadNumber {
                        symbol: specs[i].symbol.to_string(),
                        text: text.to_string(),
                    },
                )
            })?;
            values[i] = Some((v, n));
        }

        let Some((compensator, compensator_line)) = compensator else {
            return Err(self.err(
                header_line,
                InpErrorKind::MissingParameter {
                    symbol: "C(s)",
                    title,
                },
            ));
        };
        let mut vals = Vec::with_capacity(specs.len());
        let mut param_lines = Vec::with_capacity(specs.len());
        for (spec, v) in specs.iter().zip(&values) {
            let Some((v, l)) = v else {
                return Err(self.err(
                    header_line,
                    InpErrorKind::MissingParameter {
                        symbol: spec.symbol,
                        title,
                    },
                ));
            };
            vals.push(*v);
            param_lines.push(*l);
        }
        let params = ActuatorParams::from_values(kind, &vals).expect("one value per spec");
        Ok(ActuatorData {
            title,
            comments,
            params,
            compensator,
            source: Some(Source {
                path: self.path.clone(),
                line: header_line,
                param_lines,
                compensator_line,
            }),
        })
    }

    fn compensator(&self, line: usize, text: &str) -> Result<Compensator, InpParseError> {
        let bad = |reason: String| {
            self.err(
                line,
                InpErrorKind::BadCompensator {
                    text: text.to_string(),
                    reason,
                },
            )
        };
        let mut nums = Vec::new();
        for part in text.split(',') {
            let v = parse_number(part)
                .ok_or_else(|| bad(format!("\"{}\" is not a number", part.trim())))?;
            nums.push(v);
        }
        let order = nums[0];
        let expected = match order {
            0.0 => 1,
            1.0 => 3,
            2.0 => 5,
            o => return Err(bad(format!("order {o} is not 0, 1 or 2"))),
        };
        if nums.len() != expected {
            return Err(bad(format!(
                "order {order} takes {} coefficients, found {}",
                expected - 1,
                nums.len() - 1
            )));
        }
        let c = match expected {
            1 => Compensator::None,
            3 => Compensator::FirstOrder {
                tau_n_s: nums[1],
                tau_d_s: nums[2],
            },
            _ => Compensator::SecondOrder {
                zeta_n: nums[1],
                wn_rad_s: nums[2],
                zeta_d: nums[3],
                wd_rad_s: nums[4],
            },
        };
        c.check()
            .map_err(|(coef, expectation, v)| bad(format!("{coef} {expectation} (got {v})")))?;
        Ok(c)
    }
}

/// `C(s)` or `C (s)` at the start of a row: returns the rest of the row.
fn compensator_row(row: &str) -> Option<&str> {
    let lower = row.to_ascii_lowercase();
    for p in ["c(s)", "c (s)"] {
        if lower.starts_with(p) {
            return Some(&row[p.len()..]);
        }
    }
    None
}

/// The value part of a row: what follows the last `)`; in a row without
/// units, the trailing run of words made only of number characters (so
/// `1.0 e 7` stays whole).
fn value_text(rest: &str) -> &str {
    if let Some(i) = rest.rfind(')') {
        return rest[i + 1..].trim();
    }
    let numeric = |w: &str| {
        w.chars().all(|c| {
            c.is_ascii_digit() || matches!(c, '.' | '+' | '-' | 'e' | 'E' | 'd' | 'D' | ',')
        })
    };
    let rest = rest.trim_end();
    let mut start = rest.len();
    for (i, w) in rest
        .split_whitespace()
        .rev()
        .map(|w| (w.as_ptr() as usize - rest.as_ptr() as usize, w))
    {
        if !numeric(w) {
            break;
        }
        start = i;
    }
    rest[start..].trim()
}
