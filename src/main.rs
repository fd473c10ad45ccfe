//! The `actemu` command line: parse, run, exit code. Everything else lives
//! in the modules below and in the library crates.

mod cli;
mod cmd;
mod csvout;
mod profile;
mod rig;
mod run;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
