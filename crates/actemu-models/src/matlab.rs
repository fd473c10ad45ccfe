//! The Matlab/Octave function writer (Flixan's "To Matlab Format").

use std::fmt::Write as _;

use actemu_lti::DMatrix;

use crate::qdr::QdrSystem;

/// A valid Matlab function name made from a title: lower case, runs of
/// other characters turned into `_`, a leading letter guaranteed.
pub fn function_name(title: &str) -> String {
    let mut s = String::new();
    for c in title.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('_') {
            s.push('_');
        }
    }
    let s = s.trim_matches('_').to_string();
    match s.chars().next() {
        Some(c) if c.is_ascii_alphabetic() => s,
        _ => format!("act_{s}"),
    }
}

/// A Matlab/Octave function `function [a,b,c,d] = <name>` returning the
/// system's matrices, with the title, comments, sample time and variable
/// names as comments. Entries are written with the shortest decimal form
/// that reads back to the same `f64`, so nothing is lost.
pub fn to_matlab(sys: &QdrSystem, name: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "function [a,b,c,d] = {name}");
    let _ = writeln!(s, "% {}", sys.title);
    for c in &sys.comments {
        let _ = writeln!(s, "% {c}");
    }
    if sys.dt_s > 0.0 {
        let _ = writeln!(
            s,
            "% Discrete system (zero-order hold), sample time dT = {} s",
            sys.dt_s
        );
    } else {
        let _ = writeln!(s, "% Continuous system");
    }
    for (what, names) in [
        ("Inputs", &sys.inputs),
        ("Outputs", &sys.outputs),
        ("States", &sys.states),
    ] {
        let _ = writeln!(s, "% {what}:");
        for (i, n) in names.iter().enumerate() {
            let _ = writeln!(s, "%   {}: {n}", i + 1);
        }
    }
    for (name, m) in [("a", &sys.a), ("b", &sys.b), ("c", &sys.c), ("d", &sys.d)] {
        write_matrix(&mut s, name, m);
    }
    s.push_str("end\n");
    s
}

fn write_matrix(s: &mut String, name: &str, m: &DMatrix<f64>) {
    let _ = writeln!(s, "{name} = [ ...");
    for i in 0..m.nrows() {
        s.push_str("  ");
        for j in 0..m.ncols() {
            let _ = write!(s, " {:e}", m[(i, j)]);
        }
        s.push_str(if i + 1 == m.nrows() { "];\n" } else { ";\n" });
    }
}
