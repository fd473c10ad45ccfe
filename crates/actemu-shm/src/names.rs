//! Service names, the channel-count attribute and node creation, shared by
//! the port and the client.

use iceoryx2::node::NodeCreationFailure;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeSet, AttributeValue, AttributeVerifier};

use crate::payload::MAX_CHANNELS;

/// Name of the service attribute that carries a rig's channel count. The
/// emulator defines it when it creates a service; an opener that requires a
/// different value gets `IncompatibleAttributes` from iceoryx2.
pub const CHANNELS_ATTRIBUTE: &str = "actemu.channels";

/// The three services of a rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ServiceKind {
    /// `actemu/<rig>/command`: δc, client → emulator.
    Command,
    /// `actemu/<rig>/load_torque`: TL, client → emulator.
    LoadTorque,
    /// `actemu/<rig>/state`: δ, δ̇, δ̈, flags, seq echo, emulator → clients.
    State,
}

impl ServiceKind {
    /// The last path element of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            ServiceKind::Command => "command",
            ServiceKind::LoadTorque => "load_torque",
            ServiceKind::State => "state",
        }
    }
}

impl core::fmt::Display for ServiceKind {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.suffix())
    }
}

/// The full iceoryx2 service name of `kind` for `rig`:
/// `actemu/<rig>/<kind>`.
pub fn service_name(rig: &str, kind: ServiceKind) -> String {
    format!("actemu/{rig}/{}", kind.suffix())
}

pub use actemu_core::is_valid_rig_name;

/// True if `n` is a channel count a rig may have (1 ..= [`MAX_CHANNELS`]).
pub const fn is_valid_channel_count(n: usize) -> bool {
    n >= 1 && n <= MAX_CHANNELS
}

pub(crate) fn to_service_name(rig: &str, kind: ServiceKind) -> Option<ServiceName> {
    ServiceName::new(&service_name(rig, kind)).ok()
}

pub(crate) fn channels_verifier(n: usize) -> Option<AttributeVerifier> {
    let key = AttributeKey::new(CHANNELS_ATTRIBUTE.as_bytes()).ok()?;
    let value = AttributeValue::new(n.to_string().as_bytes()).ok()?;
    AttributeVerifier::new().require(&key, &value).ok()
}

/// The channel count an existing service declares, if it declares one.
pub(crate) fn channels_of(attributes: &AttributeSet) -> Option<usize> {
    let key = AttributeKey::new(CHANNELS_ATTRIBUTE.as_bytes()).ok()?;
    let value = attributes.key_value(&key, 0)?;
    core::str::from_utf8(value.as_bytes()).ok()?.parse().ok()
}

/// Creates an `ipc` node with iceoryx2's own signal handling switched off:
/// the emulator (and the clients) install their own SIGINT/SIGTERM handling,
/// and nothing on the tick path may ever consult iceoryx2's.
pub(crate) fn create_node(name: &str) -> Result<Node<ipc::Service>, NodeCreationFailure> {
    let mut builder = NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled);
    // A name that iceoryx2 refuses (too long) only costs the diagnostic label.
    if let Ok(n) = NodeName::new(name) {
        builder = builder.name(&n);
    }
    builder.create::<ipc::Service>()
}

/// CLOCK_MONOTONIC in ns, the clock of every timestamp on the wire
/// (`Command::t_ns`, `State::stamp_ns`; Python's `time.monotonic_ns()`).
///
/// # Real-time
/// A vDSO call: no syscall, no allocation.
pub fn monotonic_ns() -> u64 {
    actemu_core::clock::now_ns()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rig_names_are_restricted_to_file_safe_characters() {
        assert!(is_valid_rig_name("shuttle_elevons-2.a"));
        assert!(!is_valid_rig_name(""));
        assert!(!is_valid_rig_name("a/b"));
        assert!(!is_valid_rig_name("a b"));
        assert!(!is_valid_rig_name(&"x".repeat(65)));
    }

    #[test]
    fn service_names_live_under_actemu_rig() {
        assert_eq!(
            service_name("r1", ServiceKind::LoadTorque),
            "actemu/r1/load_torque"
        );
        assert!(to_service_name("r1", ServiceKind::State).is_some());
    }

    #[test]
    fn channel_attribute_round_trips() {
        let key = AttributeKey::new(CHANNELS_ATTRIBUTE.as_bytes()).unwrap();
        let value = AttributeValue::new(b"12").unwrap();
        let spec = iceoryx2::service::attribute::AttributeSpecifier::new()
            .define(&key, &value)
            .unwrap();
        assert_eq!(channels_of(spec.attributes()), Some(12));
        assert!(channels_verifier(12).is_some());
    }
}
