//! `actemu log info|csv|recover` and `actemu replay`, thin
//! wrappers over the `actemu-mcap` tools.
//!
//! Exit codes: a log that is not a readable actemu log, or is damaged (a
//! CRC mismatch) or unfinished where the tool needs an intact one, is bad
//! input: exit 2 with the reason; a file that cannot be written is exit 1.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::process::ExitCode;

use anyhow::Context;

use actemu_mcap::{CsvError, ReadError, VerifyError};
use actemu_runtime::Exit;

use crate::cli::{LogCommand, ReplayArgs};

/// The exit code for a log that cannot be read as needed: 2 (bad input)
/// unless the failure is the OS's (1).
fn read_exit(e: &ReadError) -> Exit {
    match e {
        ReadError::Io { .. } | ReadError::Write(_) | ReadError::Open(_) => Exit::Failed,
        _ => Exit::BadInput,
    }
}

/// Prints `e` and returns its exit code.
fn fail(e: &ReadError) -> ExitCode {
    eprintln!("error: {e}");
    read_exit(e).into()
}

/// Runs `log …`.
pub fn run(c: LogCommand) -> anyhow::Result<ExitCode> {
    match c {
        LogCommand::Info { log } => match actemu_mcap::log_info(&log) {
            Ok(info) => println!("{info}"),
            Err(e) => return Ok(fail(&e)),
        },
        LogCommand::Csv { log, out, partial } => {
            let report = if out.as_os_str() == "-" {
                let mut w = BufWriter::new(std::io::stdout().lock());
                let r = actemu_mcap::log_csv(&log, &mut w, partial);
                w.flush()?;
                r
            } else {
                // Written next to OUT and renamed into place on success: a
                // refused or failed export leaves no partial CSV behind.
                let name = out
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "out.csv".into());
                let tmp = out.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
                let f =
                    File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
                let mut w = BufWriter::new(f);
                let r = actemu_mcap::log_csv(&log, &mut w, partial).and_then(|r| {
                    w.flush().map_err(CsvError::Write)?;
                    Ok(r)
                });
                drop(w);
                match r {
                    Ok(r) => {
                        std::fs::rename(&tmp, &out)
                            .with_context(|| format!("writing {}", out.display()))?;
                        Ok(r)
                    }
                    Err(e) => {
                        let _ = std::fs::remove_file(&tmp);
                        Err(e)
                    }
                }
            };
            let report = match report {
                Ok(r) => r,
                Err(CsvError::Read(e)) => return Ok(fail(&e)),
                Err(e) => return Err(e.into()),
            };
            for l in &report.left_out {
                eprintln!("log csv: left out: {l}");
            }
            eprintln!(
                "log csv: {} ticks from {} to {}{}",
                report.rows,
                log.display(),
                out.display(),
                if report.left_out.is_empty() {
                    ""
                } else {
                    " (partial)"
                }
            );
        }
        LogCommand::Recover { input, output } => {
            if input == output {
                anyhow::bail!("log recover: IN and OUT must be different files");
            }
            match actemu_mcap::recover(&input, &output) {
                Ok(s) => println!("recovered {}: {s}", input.display()),
                Err(e) => return Ok(fail(&e)),
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `replay`: re-runs the log and prints the verification report;
/// with `--verify` a mismatch exits [`Exit::Failed`]; a log that is not
/// readable, or damaged, exits [`Exit::BadInput`].
pub fn replay(a: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let report = match actemu_mcap::verify(&a.log) {
        Ok(r) => r,
        Err(VerifyError::Read(e)) => return Ok(fail(&e)),
        Err(e) => return Err(e.into()),
    };
    println!("{report}");
    Ok(if a.verify && !report.passed() {
        Exit::Failed.into()
    } else {
        ExitCode::SUCCESS
    })
}
