//! `actemu can dbc RIG.toml`: the rig's CAN protocol as a DBC file.

use std::io::Write;
use std::process::ExitCode;

use crate::cli::CanCommand;
use actemu_runtime::Exit;

use crate::cmd::load_rig;

/// Runs `can …`.
pub fn run(c: CanCommand) -> anyhow::Result<ExitCode> {
    match c {
        CanCommand::Dbc(a) => {
            let rig = match load_rig(&a.rig) {
                Ok(r) => r,
                Err(code) => return Ok(code),
            };
            let Some(cfg) = rig.port_config::<actemu_can::CanConfig>() else {
                eprintln!(
                    "error: {}: [can]: the rig has no [can] section, so no CAN protocol to export",
                    a.rig.display()
                );
                return Ok(Exit::BadInput.into());
            };
            let text = actemu_can::dbc(cfg, &rig.names(), rig.rate_hz);
            let mut out = std::io::stdout().lock();
            // A closed pipe (`| head`) is not an error worth a panic.
            if out
                .write_all(text.as_bytes())
                .and_then(|_| out.flush())
                .is_err()
            {
                return Ok(Exit::Failed.into());
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
