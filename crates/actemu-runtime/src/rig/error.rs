//! Rig file errors: every one names the file, the line and column of the
//! offending key's value, the key's dotted path, and what was expected.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// What class of mistake an error is (for tests and for callers that react
/// differently, e.g. to a missing file).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum RigErrorKind {
    /// The rig file cannot be read.
    Io,
    /// Not TOML.
    Syntax,
    /// An unknown key, a missing key, a value of the wrong type.
    Schema,
    /// A value out of range, or keys that contradict each other.
    Value,
    /// The model cannot be found, read or built, or is unstable.
    Model,
    /// A section for a transport this build does not have.
    NotAvailable,
}

/// One mistake in a rig file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RigError {
    /// The rig file.
    pub path: PathBuf,
    /// 1-based line (0 if unknown).
    pub line: usize,
    /// 1-based column, in characters (0 if unknown).
    pub col: usize,
    /// The key's dotted path, e.g. `actuator[1].limits.max_deg` (empty if
    /// none applies).
    pub key: String,
    /// The class of mistake.
    pub kind: RigErrorKind,
    /// What is wrong and what was expected.
    pub message: String,
}

impl fmt::Display for RigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.path.display())?;
        if self.line > 0 {
            write!(f, ":{}:{}", self.line, self.col)?;
        }
        if self.key.is_empty() {
            write!(f, ": {}", self.message)
        } else {
            write!(f, ": {}: {}", self.key, self.message)
        }
    }
}

/// Every mistake found in one rig file (at least one).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct RigErrors(pub Vec<RigError>);

impl fmt::Display for RigErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

/// Turns byte spans of one file into errors.
#[derive(Debug)]
pub struct Locator<'a> {
    /// The file.
    pub path: &'a Path,
    /// Its text.
    pub text: &'a str,
}

impl Locator<'_> {
    /// 1-based line and column (in characters) of byte `offset`.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let before = &self.text[..offset];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let col = before[line_start..].chars().count() + 1;
        (line, col)
    }

    /// An error at `span`.
    pub fn error(
        &self,
        span: Range<usize>,
        key: impl Into<String>,
        kind: RigErrorKind,
        message: impl Into<String>,
    ) -> RigError {
        let (line, col) = self.line_col(span.start);
        RigError {
            path: self.path.to_path_buf(),
            line,
            col,
            key: key.into(),
            kind,
            message: message.into(),
        }
    }

    /// Maps a toml (syntax or serde) error: its span gives the place, and
    /// the key is found by looking the span up in the document's own tree
    /// (toml's messages name the expected type, but not the key's path).
    pub fn toml_error(&self, e: &toml::de::Error) -> RigError {
        let span = e.span().unwrap_or(0..0);
        let mut message = e.message().trim().to_string();
        let kind = if toml::de::DeTable::parse(self.text).is_err() {
            RigErrorKind::Syntax
        } else {
            RigErrorKind::Schema
        };
        let mut key = if kind == RigErrorKind::Schema {
            key_path_at(self.text, span.clone()).unwrap_or_default()
        } else {
            String::new()
        };
        // "missing field `x`" points at the table that lacks it.
        if let Some(field) = between(&message, "missing field `", "`") {
            key = if key.is_empty() {
                field.to_string()
            } else {
                format!("{key}.{field}")
            };
            message = format!("missing key `{field}`");
        } else if let Some(field) = between(&message, "unknown field `", "`") {
            message = message.replacen(
                &format!("unknown field `{field}`"),
                &format!("unknown key `{field}`"),
                1,
            );
        }
        for (rust, plain) in [
            ("expected f64", "expected a number"),
            ("expected u64", "expected a whole number >= 0"),
            ("expected u32", "expected a whole number >= 0"),
            ("expected i64", "expected a whole number"),
            ("expected a boolean", "expected true or false"),
        ] {
            if message.ends_with(rust) {
                message = format!("{}{plain}", &message[..message.len() - rust.len()]);
            }
        }
        if message.contains("did not match any variant of untagged enum ModelValue") {
            message = "expected a number, a string or an array of numbers".into();
        }
        if message == "expected `.`, `=`" || message.is_empty() {
            message = e.to_string().lines().next().unwrap_or("").to_string();
        }
        self.error(span, key, kind, message)
    }
}

fn between<'m>(s: &'m str, start: &str, end: &str) -> Option<&'m str> {
    let i = s.find(start)? + start.len();
    let j = s[i..].find(end)? + i;
    Some(&s[i..j])
}

/// The dotted path of the key at `span` (`actuator[2].limits.max_rad`):
/// the deepest key whose own span contains it, else the key whose value
/// span is the smallest one containing it. (toml's spans of `[table]`
/// values do not always enclose their bodies, so every node is visited.)
pub fn key_path_at(text: &str, span: Range<usize>) -> Option<String> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut nodes = Vec::new();
    collect_table(doc.get_ref(), "", &mut nodes);
    let by_key = nodes
        .iter()
        .filter(|n| contains(&n.1, &span))
        .max_by_key(|n| n.0.len());
    if let Some(n) = by_key {
        return Some(n.0.clone());
    }
    nodes
        .iter()
        .filter(|n| contains(&n.2, &span))
        .min_by_key(|n| (n.2.end - n.2.start, usize::MAX - n.0.len()))
        .map(|n| n.0.clone())
}

/// The span of the value of the dotted `key` (`ros2.states_qos.depth`), if
/// the file spells it out.
pub fn value_span_of(text: &str, key: &str) -> Option<Range<usize>> {
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut nodes = Vec::new();
    collect_table(doc.get_ref(), "", &mut nodes);
    nodes.into_iter().find(|n| n.0 == key).map(|n| n.2)
}

fn contains(outer: &Range<usize>, inner: &Range<usize>) -> bool {
    outer.start <= inner.start && inner.end <= outer.end && outer.start < outer.end
}

type Node = (String, Range<usize>, Range<usize>);

fn collect_table(t: &toml::de::DeTable<'_>, prefix: &str, out: &mut Vec<Node>) {
    for (k, v) in t.iter() {
        let path = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        out.push((path.clone(), k.span(), v.span()));
        collect_value(v.get_ref(), &path, out);
    }
}

fn collect_value(v: &toml::de::DeValue<'_>, path: &str, out: &mut Vec<Node>) {
    match v {
        toml::de::DeValue::Table(t) => collect_table(t, path, out),
        toml::de::DeValue::Array(a) => {
            for (i, e) in a.iter().enumerate() {
                let p = format!("{path}[{i}]");
                out.push((p.clone(), 0..0, e.span()));
                collect_value(e.get_ref(), &p, out);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths_name_arrays_of_tables_by_index() {
        let text = "[rig]\nname = \"a\"\n\n[[actuator]]\nname = \"x\"\n\n[[actuator]]\nname = \"y\"\n[actuator.limits]\nmax_rad = 3\n";
        let at = text.find("3").unwrap();
        assert_eq!(
            key_path_at(text, at..at + 1).as_deref(),
            Some("actuator[1].limits.max_rad")
        );
        let at = text.find("\"a\"").unwrap();
        assert_eq!(key_path_at(text, at..at + 3).as_deref(), Some("rig.name"));
    }

    #[test]
    fn line_and_column_are_one_based_characters() {
        let l = Locator {
            path: Path::new("r.toml"),
            text: "a = 1\nδ = 2\n",
        };
        assert_eq!(l.line_col(0), (1, 1));
        let at = l.text.find('2').unwrap();
        assert_eq!(l.line_col(at), (2, 5));
    }
}
