//! The DroneCAN profile of the CAN port: a servo node that PX4 and
//! ArduPilot drive with `uavcan.equipment.actuator.ArrayCommand` and that
//! answers with `actuator.Status`, `NodeStatus` and `GetNodeInfo`.
//!
//! - [`transport`]: identifiers, tail byte, transfer CRC, splitting and
//!   reassembly (pure; the fuzzable part).
//! - [`dsdl`]: the four data types, by hand from their DSDL.

pub mod dsdl;
pub mod transport;

#[cfg(test)]
mod tests;
