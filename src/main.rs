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
            eprintln!("error: {e:#}");
            actemu_runtime::Exit::Failed.into()
        }
    }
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
