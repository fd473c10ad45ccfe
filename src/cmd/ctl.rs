//! `actemu ctl RIG status|fail|limits|stop`: one request to a running rig's
//! control service ([`actemu_shm::ctl_request`]), the answer on stdout.

use std::process::ExitCode;
use std::time::Duration;

use actemu_runtime::Exit;

use crate::cli::{CtlArgs, CtlCommand};

/// Sends the request; exit 0 if the rig did it, 1 if it refused or did not
/// answer (the reason on stderr).
pub fn run(a: &CtlArgs) -> anyhow::Result<ExitCode> {
    let request = match &a.request {
        CtlCommand::Status => "status".to_string(),
        CtlCommand::Stop => "stop".to_string(),
        // The rest is the `~/set_failure` syntax, parsed by the rig.
        CtlCommand::Fail { actuator, failure } => {
            format!("fail {actuator} {}", failure.join(" "))
        }
        // The rest is `actemu_core::LimitsRequest`'s syntax, parsed by the rig.
        CtlCommand::Limits { actuator, change } => {
            format!("limits {actuator} {}", change.join(" "))
        }
    };
    if !(a.timeout.is_finite() && a.timeout > 0.0) {
        eprintln!("error: --timeout must be a positive number of seconds");
        return Ok(Exit::BadInput.into());
    }
    actemu_shm::set_iceoryx2_log_level(actemu_shm::LogLevel::Fatal);
    match actemu_shm::ctl_request(&a.rig, &request, Duration::from_secs_f64(a.timeout)) {
        Ok(r) if r.ok => {
            println!("tick {}: {}", r.tick, r.text);
            Ok(Exit::Ok.into())
        }
        Ok(r) => {
            eprintln!(
                "error: refused by rig {:?} (tick {}): {}",
                a.rig, r.tick, r.text
            );
            Ok(Exit::Failed.into())
        }
        Err(e) => {
            eprintln!("error: {e}");
            Ok(Exit::Failed.into())
        }
    }
}
