//! The run-time control service of a rig: iceoryx2 request-response on
//! `actemu/<rig>/ctl`, served by a thread of its own (never the real-time
//! one), and the client that `actemu ctl` uses.
//!
//! A request is one line of text:
//!
//! | request | answer |
//! |---|---|
//! | `status` | the newest tick, and per actuator δc, δ (deg) and the failures set by this service |
//! | `fail <failure request>` | the [`FailureRequest`] syntax (`elevon_lo stuck`, `* clear`, …); acts at the next tick and is answered with that tick |
//! | `limits <limits request>` | the [`LimitsRequest`] syntax (`elevon_lo --rate-deg-s 10`, `elevon_lo reset`); checked against the rig file's channel, acts at the next tick and is answered with that tick |
//! | `stop` | raises the run's stop flag; answered with the newest tick seen |
//!
//! Failures and limits changes go to the tick through one acknowledged
//! command queue ([`actemu_core::failure_queue_acked`]): the executive logs
//! every command it applies (the MCAP log's failure and `limits_set`
//! events, which `replay` re-applies), and reports back the tick it acted
//! at, which is the tick of the answer.
//!
//! # Authorisation
//! iceoryx2 (built without its `dev_permissions` feature, as here) creates
//! its directories `0750`, a service's shared memory `0600` and its static
//! files owner-read-only, so only the user who runs the rig can open the
//! service; another user's client fails to create its node (a member of
//! the rig user's group may enter the root but not write the node
//! directory) or to open the service, which [`CtlError::NotPermitted`]
//! reports. The kernel enforces it: root, with `CAP_DAC_OVERRIDE`, is not
//! refused. A configured group is not possible with iceoryx2 0.10 (no
//! setting for the modes; both sides create objects the other must open),
//! see the README.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use actemu_core::{
    Applied, ChannelConfig, FailureAcks, FailureAction, FailureRequest, FailureSender,
    LimitsRequest, OutputReceiver, TickBuf,
};
use iceoryx2::node::NodeCreationFailure;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::{
    RequestResponseCreateError, RequestResponseOpenError,
};

use crate::names::create_node;

/// Longest request text, bytes.
pub const MAX_REQUEST: usize = 248;
/// Longest answer text, bytes (longer answers are cut at a character).
pub const MAX_ANSWER: usize = 4080;

/// A control request (`actemu.CtlRequest.v1`): `len` bytes of UTF-8 text.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("actemu.CtlRequest.v1")]
#[repr(C)]
pub struct CtlRequest {
    len: u32,
    _reserved: u32,
    text: [u8; MAX_REQUEST],
}

/// A control answer (`actemu.CtlResponse.v1`).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("actemu.CtlResponse.v1")]
#[repr(C)]
pub struct CtlResponse {
    ok: u32,
    len: u32,
    tick: u64,
    text: [u8; MAX_ANSWER],
}

impl CtlResponse {
    fn new(ok: bool, tick: u64, text: &str) -> CtlResponse {
        let mut n = text.len().min(MAX_ANSWER);
        while !text.is_char_boundary(n) {
            n -= 1;
        }
        let mut r = CtlResponse {
            ok: ok as u32,
            len: n as u32,
            tick,
            text: [0; MAX_ANSWER],
        };
        r.text[..n].copy_from_slice(&text.as_bytes()[..n]);
        r
    }
}

/// The service name of `rig`'s control service: `actemu/<rig>/ctl`.
pub fn ctl_service_name(rig: &str) -> String {
    format!("actemu/{rig}/ctl")
}

/// An answer of the control service.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CtlReply {
    /// The rig did what was asked.
    pub ok: bool,
    /// The tick the request took effect at (`fail`), or the newest tick
    /// the service had seen (`status`, `stop`, a refusal).
    pub tick: u64,
    /// What happened, or why it was refused.
    pub text: String,
}

/// Why a control request got no answer.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CtlError {
    /// The request does not fit [`MAX_REQUEST`] bytes.
    #[error("request too long ({0} bytes, at most {MAX_REQUEST})")]
    TooLong(usize),
    /// The rig name is not valid.
    #[error("rig name {0:?} is invalid: use 1 to 64 characters of A-Z a-z 0-9 _ - .")]
    InvalidRigName(String),
    /// No running rig serves the control service.
    #[error("rig {0:?} is not running (no service actemu/{0}/ctl)")]
    NotRunning(String),
    /// The operating system refused access: another user runs the rig.
    #[error(
        "not permitted to control rig {rig:?}: its iceoryx2 files belong to another user (only the user running the rig may control it; {what})"
    )]
    NotPermitted {
        /// The rig.
        rig: String,
        /// What iceoryx2 could not do.
        what: String,
    },
    /// Another iceoryx2 error.
    #[error("control service of rig {rig:?}: {what}")]
    Ipc {
        /// The rig.
        rig: String,
        /// What failed.
        what: String,
    },
    /// No answer within the timeout (a stopped or stalled rig).
    #[error("rig {0:?} did not answer within {1:?}")]
    Timeout(String, Duration),
}

/// Sends `request` to the control service of the running rig `rig` and
/// waits up to `timeout` for the answer.
pub fn ctl_request(rig: &str, request: &str, timeout: Duration) -> Result<CtlReply, CtlError> {
    if request.len() > MAX_REQUEST {
        return Err(CtlError::TooLong(request.len()));
    }
    if !crate::is_valid_rig_name(rig) {
        return Err(CtlError::InvalidRigName(rig.into()));
    }
    let ipc = |what: String| CtlError::Ipc {
        rig: rig.into(),
        what,
    };
    let node = create_node(&format!("actemu-ctl-{rig}")).map_err(|e| {
        // iceoryx2 reports a root directory it may not enter, or a node
        // directory it may not create its node in (a member of the rig
        // user's group: `nodes/` is 0750), as an internal error; say what
        // the kernel said.
        let global = &iceoryx2::config::Config::global_config().global;
        // The root is entered, the node directory written.
        let denied = [
            (global.root_path().to_string(), libc::R_OK | libc::X_OK),
            (global.node_dir().to_string(), libc::W_OK | libc::X_OK),
        ]
        .into_iter()
        .find(|(d, mode)| !may(d, *mode))
        .map(|(d, _)| d);
        match (e, denied) {
            (NodeCreationFailure::InsufficientPermissions, _) => CtlError::NotPermitted {
                rig: rig.into(),
                what: "cannot create an iceoryx2 node".into(),
            },
            (_, Some(d)) => CtlError::NotPermitted {
                rig: rig.into(),
                what: format!("permission denied on {d}"),
            },
            (e, None) => ipc(format!("cannot create an iceoryx2 node: {e:?}")),
        }
    })?;
    let name = ServiceName::new(&ctl_service_name(rig))
        .map_err(|_| CtlError::InvalidRigName(rig.into()))?;
    let service = node
        .service_builder(&name)
        .request_response::<CtlRequest, CtlResponse>()
        .open()
        .map_err(|e| match e {
            RequestResponseOpenError::DoesNotExist => CtlError::NotRunning(rig.into()),
            RequestResponseOpenError::InsufficientPermissions => CtlError::NotPermitted {
                rig: rig.into(),
                what: "cannot open the service".into(),
            },
            e => ipc(format!("cannot open the service: {e:?}")),
        })?;
    let client = service
        .client_builder()
        .create()
        .map_err(|e| ipc(format!("cannot create a client: {e:?}")))?;
    let mut req = CtlRequest {
        len: request.len() as u32,
        _reserved: 0,
        text: [0; MAX_REQUEST],
    };
    req.text[..request.len()].copy_from_slice(request.as_bytes());
    let pending = client
        .send_copy(req)
        .map_err(|e| ipc(format!("cannot send: {e:?}")))?;
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(r) = pending
            .receive()
            .map_err(|e| ipc(format!("cannot receive: {e:?}")))?
        {
            let p = r.payload();
            let n = (p.len as usize).min(MAX_ANSWER);
            return Ok(CtlReply {
                ok: p.ok != 0,
                tick: p.tick,
                text: String::from_utf8_lossy(&p.text[..n]).into_owned(),
            });
        }
        if Instant::now() >= deadline {
            return Err(CtlError::Timeout(rig.into(), timeout));
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// True if this process may do `mode` (`access(2)` bits) on the existing
/// directory `dir`, as the kernel answers; a missing directory counts as
/// allowed (iceoryx2 creates it).
fn may(dir: &str, mode: libc::c_int) -> bool {
    let Ok(c) = std::ffi::CString::new(dir.trim_end_matches('/')) else {
        return true;
    };
    if !std::path::Path::new(dir).exists() {
        return true;
    }
    // SAFETY: `c` is a valid NUL-terminated path for the call's duration.
    unsafe { libc::access(c.as_ptr(), mode) == 0 }
}

/// What the control thread is given by the port.
pub(crate) struct CtlServer {
    pub rig: String,
    pub actuators: Vec<String>,
    /// The rig file's channels (limits requests are checked against them).
    pub channels: Vec<ChannelConfig>,
    pub dt_s: f64,
    pub failures: FailureSender,
    pub acks: FailureAcks,
    pub ticks: OutputReceiver,
    pub stop: actemu_core::StopRequester,
    pub shutdown: Arc<AtomicBool>,
}

/// How long a `fail` or `limits` request waits for the tick to apply it.
const APPLY_TIMEOUT: Duration = Duration::from_secs(10);
/// The control thread's poll period (it never touches the real-time thread).
const POLL: Duration = Duration::from_millis(2);

impl CtlServer {
    /// Creates the service; the error says why it could not.
    pub(crate) fn spawn(self) -> Result<std::thread::JoinHandle<()>, String> {
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("actemu-ctl".into())
            .spawn(move || self.serve(tx))
            .map_err(|e| format!("iceoryx2 control service: thread: {e}"))?;
        rx.recv()
            .map_err(|_| "iceoryx2 control service: its thread ended".to_string())??;
        Ok(handle)
    }

    fn serve(mut self, opened: std::sync::mpsc::Sender<Result<(), String>>) {
        let open = || -> Result<_, String> {
            let node = create_node(&format!("actemu-ctl-server-{}", self.rig))
                .map_err(|e| format!("iceoryx2 control service: node: {e:?}"))?;
            let name =
                ServiceName::new(&ctl_service_name(&self.rig)).map_err(|e| format!("{e:?}"))?;
            let service = node
                .service_builder(&name)
                .request_response::<CtlRequest, CtlResponse>()
                .max_servers(1)
                .create()
                .map_err(|e| match e {
                    // The service of a rig already running: say it as the
                    // state service would.
                    RequestResponseCreateError::AlreadyExists => format!(
                        "iceoryx2 port: {}",
                        crate::PortOpenError::RigAlreadyRunning {
                            rig: self.rig.clone(),
                            pid: crate::port::running_instance_pid(&self.rig),
                        }
                    ),
                    e => format!(
                        "iceoryx2 control service {}: {e:?}",
                        ctl_service_name(&self.rig)
                    ),
                })?;
            let server = service
                .server_builder()
                .create()
                .map_err(|e| format!("iceoryx2 control service: server: {e:?}"))?;
            Ok((node, service, server))
        };
        let (_node, _service, server) = match open() {
            Ok(o) => {
                let _ = opened.send(Ok(()));
                o
            }
            Err(e) => {
                let _ = opened.send(Err(e));
                return;
            }
        };
        let mut tick = TickBuf::new(self.actuators.len());
        let mut seen = false;
        let mut set: Vec<Vec<&'static str>> = vec![Vec::new(); self.actuators.len()];
        while !self.shutdown.load(Ordering::Relaxed) {
            while self.ticks.pop_tick(&mut tick) {
                seen = true;
            }
            match server.receive() {
                Ok(Some(active)) => {
                    let p = active.payload();
                    let n = (p.len as usize).min(MAX_REQUEST);
                    let text = String::from_utf8_lossy(&p.text[..n]).into_owned();
                    let (ok, k, answer) = self.handle(text.trim(), &mut tick, seen, &mut set);
                    tracing::info!("ctl: {text:?}: {answer}");
                    let _ = active.send_copy(CtlResponse::new(ok, k, &answer));
                }
                Ok(None) => std::thread::sleep(POLL),
                Err(e) => {
                    tracing::warn!("ctl: receive: {e:?}");
                    std::thread::sleep(POLL);
                }
            }
        }
    }

    fn handle(
        &mut self,
        text: &str,
        tick: &mut TickBuf,
        seen: bool,
        set: &mut [Vec<&'static str>],
    ) -> (bool, u64, String) {
        let (word, rest) = text.split_once(' ').unwrap_or((text, ""));
        match word {
            "status" => (true, tick.tick(), self.status(tick, seen, set)),
            "stop" => {
                self.stop.request();
                (
                    true,
                    tick.tick(),
                    format!("stopping rig {} after tick {}", self.rig, tick.tick()),
                )
            }
            "fail" => match self.fail(rest, tick, set) {
                Ok((k, a)) => (true, k, a),
                Err(e) => (false, tick.tick(), e),
            },
            "limits" => match self.limits(rest, tick) {
                Ok((k, a)) => (true, k, a),
                Err(e) => (false, tick.tick(), e),
            },
            _ => (
                false,
                tick.tick(),
                format!(
                    "unknown request {text:?} (expected status, fail <failure request>, limits <limits request> or stop)"
                ),
            ),
        }
    }

    fn status(&self, tick: &TickBuf, seen: bool, set: &[Vec<&'static str>]) -> String {
        if !seen {
            return format!("rig {}: no tick yet", self.rig);
        }
        let mut s = format!(
            "rig {} tick {} t {:.6} s",
            self.rig,
            tick.tick(),
            tick.t_s()
        );
        for ((name, st), f) in self.actuators.iter().zip(tick.status()).zip(set) {
            s.push_str(&format!(
                "\n{name}: cmd {:.4} deg, delta {:.4} deg, failures: {}",
                st.cmd_applied.to_degrees(),
                st.delta.to_degrees(),
                if f.is_empty() {
                    "none".to_string()
                } else {
                    f.join(" ")
                }
            ));
        }
        s
    }

    /// Sends the request's commands and waits for the tick to apply them:
    /// the tick they acted at and what was done, or why not.
    fn fail(
        &mut self,
        text: &str,
        tick: &mut TickBuf,
        set: &mut [Vec<&'static str>],
    ) -> Result<(u64, String), String> {
        let req = FailureRequest::parse(text).map_err(|e| e.to_string())?;
        let channels = req.channels(&self.actuators).map_err(|e| e.to_string())?;
        // Acks of earlier requests that timed out.
        while self.acks.pop().is_some() {}
        let mut sent = 0;
        for channel in channels {
            let cmd = actemu_core::FailureCommand {
                channel,
                action: req.action,
            };
            if self.failures.send(cmd).is_err() {
                break;
            }
            sent += 1;
        }
        if sent == 0 {
            return Err("the failure queue is full; try again".into());
        }
        let (k, acks) = self.await_acks(sent, tick)?;
        let mut errors = Vec::new();
        for a in acks {
            let Applied::Failure(a) = a else { continue };
            let ch = a.command.channel as usize;
            match a.result {
                Ok(()) => match a.command.action {
                    FailureAction::Set(f) => {
                        let k = f.kind().as_str();
                        if !set[ch].contains(&k) {
                            set[ch].push(k);
                        }
                    }
                    FailureAction::Clear(k) => set[ch].retain(|x| *x != k.as_str()),
                    FailureAction::ClearAll => set[ch].clear(),
                },
                Err(e) => errors.push(format!("{}: {e}", self.actuators[ch])),
            }
        }
        if errors.is_empty() {
            Ok((k, format!("{} at tick {k}", req)))
        } else {
            Err(format!("{req} refused at tick {k}: {}", errors.join("; ")))
        }
    }

    /// Checks a limits request against the rig file's channel (the check a
    /// scenario's `limits` action gets at load), sends it and waits for the
    /// tick to apply it: the tick it acted at and the change, or why not.
    fn limits(&mut self, text: &str, tick: &mut TickBuf) -> Result<(u64, String), String> {
        let refused = |e| format!("limits request {:?}: {e}", text.trim());
        let req = LimitsRequest::parse(text).map_err(refused)?;
        let cmd = req.command(&self.channels, self.dt_s).map_err(refused)?;
        while self.acks.pop().is_some() {}
        if self.failures.send_limits(cmd).is_err() {
            return Err("the command queue is full; try again".into());
        }
        let (k, acks) = self.await_acks(1, tick)?;
        let what = cmd.describe(req.actuator);
        match acks.first() {
            Some(Applied::Limits(a)) => match a.result {
                Ok(()) => Ok((k, format!("{what} at tick {k}"))),
                Err(e) => Err(format!("{what} refused at tick {k}: {e}")),
            },
            _ => Err(format!("{what}: the tick acknowledged another command")),
        }
    }

    /// Waits for the tick to acknowledge `sent` commands (keeping `tick`
    /// fresh): the tick of the first and every acknowledgement, or why not.
    fn await_acks(
        &mut self,
        sent: usize,
        tick: &mut TickBuf,
    ) -> Result<(u64, Vec<Applied>), String> {
        let deadline = Instant::now() + APPLY_TIMEOUT;
        let mut acks = Vec::with_capacity(sent);
        while acks.len() < sent {
            while self.ticks.pop_tick(tick) {}
            match self.acks.pop() {
                Some(a) => acks.push(a),
                None if Instant::now() >= deadline => {
                    return Err(format!(
                        "queued, but the tick applied {} of {sent} command(s) within {APPLY_TIMEOUT:?}",
                        acks.len()
                    ));
                }
                None => std::thread::sleep(Duration::from_micros(200)),
            }
        }
        Ok((acks.first().map_or(0, Applied::tick), acks))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_answer_is_cut_at_a_character_boundary() {
        let text = "δ".repeat(MAX_ANSWER); // 2 bytes each
        let r = CtlResponse::new(true, 7, &text);
        let n = r.len as usize;
        assert!(n <= MAX_ANSWER && n > MAX_ANSWER - 2);
        assert!(core::str::from_utf8(&r.text[..n]).is_ok());
        assert_eq!((r.ok, r.tick), (1, 7));
    }

    #[test]
    fn a_request_too_long_or_for_a_bad_rig_name_is_refused_before_any_ipc() {
        let long = "x".repeat(MAX_REQUEST + 1);
        assert!(matches!(
            ctl_request("r", &long, Duration::from_secs(1)),
            Err(CtlError::TooLong(_))
        ));
        assert!(matches!(
            ctl_request("a/b", "status", Duration::from_secs(1)),
            Err(CtlError::InvalidRigName(_))
        ));
    }
}
