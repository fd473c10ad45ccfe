//! One module per command.

use std::process::ExitCode;

use crate::cli::{Cli, Command};

mod model;

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Model(m) => model::run(m),
    }
}
