//! What the ports log reaches the MCAP log as well as the terminal: a
//! `tracing` layer that turns every warning and error of actemu's crates
//! into an `/<rig>/events` note of the run's recorder (`log_warn`,
//! `log_error`, with the target and message as detail).
//!
//! The binary installs [`EventLayer`] beside its terminal output; a run
//! with an MCAP log points it at the recorder with [`record_events_to`]
//! and detaches it with [`stop_recording_events`]. Nothing here runs on
//! the real-time thread, which never logs.

use std::fmt::Write as _;
use std::sync::Mutex;
use std::sync::mpsc::Sender;

use actemu_mcap::Note;
use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer};

static SINK: Mutex<Option<Sender<Note>>> = Mutex::new(None);

/// Sends every warning and error logged from now on to `notes` (the
/// recorder's [`actemu_mcap::RecorderHandle::note_sender`]).
pub fn record_events_to(notes: Sender<Note>) {
    if let Ok(mut s) = SINK.lock() {
        *s = Some(notes);
    }
}

/// Stops sending log events to the recorder (before it finishes).
pub fn stop_recording_events() {
    if let Ok(mut s) = SINK.lock() {
        *s = None;
    }
}

/// The `tracing` layer that feeds [`record_events_to`].
#[derive(Debug, Default, Clone, Copy)]
pub struct EventLayer;

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        } else {
            let _ = write!(self.0, " {}={value:?}", field.name());
        }
    }
}

impl<S: Subscriber> Layer<S> for EventLayer {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        let kind = match *meta.level() {
            Level::ERROR => "log_error",
            Level::WARN => "log_warn",
            _ => return,
        };
        // Only actemu's own crates: a dependency's warnings (RustDDS's
        // message sizes) would flood the log.
        if !meta.target().starts_with("actemu") {
            return;
        }
        let Ok(sink) = SINK.lock() else { return };
        let Some(tx) = sink.as_ref() else { return };
        let mut m = Message(String::new());
        event.record(&mut m);
        let _ = tx.send(Note {
            kind: kind.to_string(),
            channel: None,
            count: 1,
            detail: format!("{}: {}", meta.target(), m.0),
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tracing_subscriber::layer::SubscriberExt;

    #[test]
    fn warnings_of_actemu_crates_become_notes_and_others_do_not() {
        let (tx, rx) = std::sync::mpsc::channel();
        let subscriber = tracing_subscriber::registry().with(EventLayer);
        tracing::subscriber::with_default(subscriber, || {
            record_events_to(tx);
            tracing::warn!(target: "actemu_can", iface = "vcan0", "interface down");
            tracing::info!(target: "actemu_can", "not recorded: below warn");
            tracing::error!(target: "rustdds::network", "not recorded: not ours");
            stop_recording_events();
            tracing::error!(target: "actemu_ros2", "not recorded: detached");
        });
        let notes: Vec<Note> = rx.try_iter().collect();
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert_eq!(notes[0].kind, "log_warn");
        assert_eq!(
            notes[0].detail,
            "actemu_can: interface down iface=\"vcan0\""
        );
    }
}
