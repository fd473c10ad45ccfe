//! `actemu plot`: pictures (SVG or PNG) of models (`step`, `bode`,
//! `pzmap`, from `actemu-lti`'s analysis, the numbers `actemu model show`
//! prints) and of runs (the time series of an MCAP log or a per-tick CSV).
//! The figures are built here; `actemu-plot` draws them.

use std::process::ExitCode;

use actemu_runtime::Exit;

use crate::cli::{PlotArgs, PlotModelCommand};

mod model;
mod run;

/// Runs `plot`. A mistake in the input (a file, a title, a signal) is
/// printed and exits 2 ([`Exit::BadInput`]).
pub fn run(a: PlotArgs) -> anyhow::Result<ExitCode> {
    let result = match a.model {
        Some(PlotModelCommand::Step(m)) => model::step(&m),
        Some(PlotModelCommand::Bode(m)) => model::bode(&m),
        Some(PlotModelCommand::Pzmap(m)) => model::pzmap(&m),
        None => run::series(&a.run),
    };
    match result {
        Ok(path) => {
            eprintln!("plot: wrote {}", path.display());
            Ok(Exit::Ok.into())
        }
        Err(e) => {
            eprintln!("error: {}", crate::error_text(&e));
            Ok(Exit::BadInput.into())
        }
    }
}

/// `text` cut into lines of at most `width` characters at spaces (a word
/// longer than that stands alone), for the notes under a figure.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
            line.push_str("    ");
        } else if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.trim().is_empty() {
        lines.push(line);
    }
    lines
}

/// The widest line of notes, characters (about 1000 px of 14 px text).
const NOTE_WIDTH: usize = 130;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_breaks_at_spaces_and_indents_what_follows() {
        assert_eq!(wrap("a bb ccc", 4), ["a bb", "    ccc"]);
        assert_eq!(wrap("short", 40), ["short"]);
    }
}
