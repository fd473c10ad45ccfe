//! The `actemu` command line: parse, call the library crates, print, exit
//! code. The logic lives in `actemu-runtime` and the crates below it.

mod cli;
mod cmd;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    init_logging(cli.verbose, cli.quiet);
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", error_text(&e));
            actemu_runtime::Exit::Failed.into()
        }
    }
}

/// An error and its causes, each said once: `outer: cause: cause`. Many
/// library errors already print their source (`#[error("…: {source}")]`)
/// and also return it from `source()`; a cause whose text the message
/// already holds is skipped, so an OS message is never printed twice.
pub(crate) fn error_text(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if out.is_empty() {
            out = c;
        } else if !out.contains(&c) {
            out.push_str(": ");
            out.push_str(&c);
        }
    }
    out
}

/// Installs the `tracing` subscriber on stderr: warnings by default, `-v`
/// info, `-vv` debug, `-vvv` trace, `-q` errors only; `RUST_LOG` decides
/// when set. What the ports log (tracing, and RustDDS through `log`)
/// reaches the terminal, and their warnings the MCAP log's events; the
/// real-time thread logs nothing.
fn init_logging(verbose: u8, quiet: bool) {
    use tracing_subscriber::EnvFilter;
    let level = match (quiet, verbose) {
        (true, _) => "error",
        (false, 0) => "warn",
        (false, 1) => "info",
        (false, 2) => "debug",
        _ => "trace",
    };
    // RustDDS warns about every UDP message larger than it likes (through
    // `log`): noise at the default level, shown from -vv on.
    let dds = if verbose >= 2 { level } else { "error" };
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new(format!("{level},rustdds={dds}")));
    use tracing_subscriber::prelude::*;
    let terminal = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(true)
        .with_filter(filter);
    let registry = tracing_subscriber::registry().with(terminal);
    // The ports' warnings and errors also go to the run's MCAP log.
    #[cfg(feature = "mcap")]
    let registry = registry.with(actemu_runtime::log_events::EventLayer);
    let _ = registry.try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shape of thiserror's `#[error("…: {source}")]` with a `source`.
    #[derive(Debug)]
    struct Wrapped {
        source: std::io::Error,
    }

    impl std::fmt::Display for Wrapped {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "reading log x.mcap: {}", self.source)
        }
    }

    impl std::error::Error for Wrapped {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn error_text_says_a_source_the_message_already_holds_once() {
        let io = std::io::Error::from_raw_os_error(2);
        let os = io.to_string();
        let e = anyhow::Error::new(Wrapped { source: io }).context("replaying");
        let text = error_text(&e);
        assert_eq!(text.matches(&os).count(), 1, "{text}");
        assert_eq!(text, format!("replaying: reading log x.mcap: {os}"));
        // A source the message does not hold is still shown.
        let e = anyhow::Error::new(std::io::Error::from_raw_os_error(13)).context("opening y");
        assert_eq!(
            error_text(&e),
            format!("opening y: {}", std::io::Error::from_raw_os_error(13))
        );
    }
}
