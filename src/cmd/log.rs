//! `actemu log info|csv|recover` and `actemu replay`, thin
//! wrappers over the `actemu-mcap` tools.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::process::ExitCode;

use anyhow::Context;

use actemu_runtime::Exit;

use crate::cli::{LogCommand, ReplayArgs};

/// Runs `log …`.
pub fn run(c: LogCommand) -> anyhow::Result<ExitCode> {
    match c {
        LogCommand::Info { log } => {
            let info = actemu_mcap::log_info(&log)?;
            println!("{info}");
        }
        LogCommand::Csv { log, out } => {
            let rows = if out.as_os_str() == "-" {
                let mut w = BufWriter::new(std::io::stdout().lock());
                let rows = actemu_mcap::log_csv(&log, &mut w)?;
                w.flush()?;
                rows
            } else {
                let mut w = BufWriter::new(
                    File::create(&out).with_context(|| format!("creating {}", out.display()))?,
                );
                let rows = actemu_mcap::log_csv(&log, &mut w)?;
                w.flush()
                    .with_context(|| format!("writing {}", out.display()))?;
                rows
            };
            eprintln!(
                "log csv: {rows} ticks from {} to {}",
                log.display(),
                out.display()
            );
        }
        LogCommand::Recover { input, output } => {
            if input == output {
                anyhow::bail!("log recover: IN and OUT must be different files");
            }
            let s = actemu_mcap::recover(&input, &output)?;
            println!("recovered {}: {s}", input.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `replay`: re-runs the log and prints the verification report;
/// with `--verify` a mismatch (or a log that cannot be replayed) exits
/// [`Exit::Failed`].
pub fn replay(a: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let report = actemu_mcap::verify(&a.log)?;
    println!("{report}");
    Ok(if a.verify && !report.passed() {
        Exit::Failed.into()
    } else {
        ExitCode::SUCCESS
    })
}
