//! The DroneCAN profile of the CAN port: a servo node that PX4 and
//! ArduPilot drive with `uavcan.equipment.actuator.ArrayCommand` and that
//! answers with `actuator.Status`, `NodeStatus`, `GetNodeInfo` and a
//! read-only `param.GetSet`.
//!
//! - [`transport`]: identifiers, tail byte, transfer CRC, splitting and
//!   reassembly (pure; the fuzzable part).
//! - [`dsdl`]: the five data types, by hand from their DSDL.
//! - [`DroneCanConfig`]: the rig's `[dronecan]` section; [`NodeDecoder`]:
//!   the receive decision (pure); [`spawn`]: the node's I/O;
//!   [`dronecan_bus_load`]: its bus budget.

mod budget;
mod config;
pub mod dsdl;
mod node;
mod port;
mod section;
pub mod transport;

pub use budget::dronecan_bus_load;
pub use config::{ActuatorMap, DroneCanConfig, DroneCanConfigError, MappedActuator};
pub use node::{CommandReject, NodeDecoder, NodeEvent};
pub use port::{
    DroneCanActuatorStats, DroneCanHandle, DroneCanStats, NODE_STATUS_PRIORITY, NodeSetup,
    STATUS_PRIORITY, param_table, spawn,
};

#[cfg(test)]
mod tests;
