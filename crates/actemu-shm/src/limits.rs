//! Service limits, set in this one place. Whoever creates an iceoryx2
//! service first fixes its QoS; an opener that asks for more fails. So the
//! emulator creates all three services with these values, and clients open
//! them without asking for any.

/// The iceoryx2 QoS of the three services of a rig.
///
/// The defaults suit one emulator, a handful of clients and a tick of
/// 1–10 kHz; the iceoryx2 defaults (2 publishers, buffer 2) are too small
/// for a flight-software client plus a vehicle-simulation client plus a
/// monitor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShmLimits {
    /// Publishers allowed on `command` (clients). Default 4.
    pub max_command_publishers: usize,
    /// Publishers allowed on `load_torque` (clients). Default 4.
    pub max_load_torque_publishers: usize,
    /// Subscribers allowed on `state` (clients). Default 8.
    pub max_state_subscribers: usize,
    /// Nodes (processes' iceoryx2 nodes) allowed per service. Default 16.
    pub max_nodes: usize,
    /// Queue depth per publisher of the emulator's `command` and
    /// `load_torque` subscribers. The tick drains them every period, so this
    /// is the burst a client may send within one tick; beyond it the oldest
    /// message is overwritten (safe overflow), never blocked on. Default 16.
    pub input_buffer_size: usize,
    /// Queue depth of each client's `state` subscriber. A client that falls
    /// behind loses the oldest states, and the emulator never waits.
    /// Default 8.
    pub state_buffer_size: usize,
    /// States kept for a late-joining subscriber. Default 1 (a client sees
    /// the latest state at once).
    pub state_history_size: usize,
}

impl Default for ShmLimits {
    fn default() -> Self {
        ShmLimits {
            max_command_publishers: 4,
            max_load_torque_publishers: 4,
            max_state_subscribers: 8,
            max_nodes: 16,
            input_buffer_size: 16,
            state_buffer_size: 8,
            state_history_size: 1,
        }
    }
}

impl ShmLimits {
    /// Checks the limits: every count ≥ 1 and the state history within the
    /// state buffer; `Err((field, value))` names the first bad one.
    pub fn validate(&self) -> Result<(), (&'static str, usize)> {
        let fields = [
            ("max_command_publishers", self.max_command_publishers),
            (
                "max_load_torque_publishers",
                self.max_load_torque_publishers,
            ),
            ("max_state_subscribers", self.max_state_subscribers),
            ("max_nodes", self.max_nodes),
            ("input_buffer_size", self.input_buffer_size),
            ("state_buffer_size", self.state_buffer_size),
        ];
        for (field, value) in fields {
            if value == 0 {
                return Err((field, value));
            }
        }
        if self.state_history_size > self.state_buffer_size {
            return Err(("state_history_size", self.state_history_size));
        }
        Ok(())
    }
}
