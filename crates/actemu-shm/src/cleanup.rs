//! Removal of the shared-memory resources of dead iceoryx2 nodes, for a
//! non-real-time thread.

use iceoryx2::node::{NodeCleanupFailure, NodeListFailure, NodeView};
use iceoryx2::prelude::*;

/// Why the dead nodes could not be listed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum CleanupError {
    /// iceoryx2 could not list the nodes.
    #[error("cannot list the iceoryx2 nodes ({0:?})")]
    List(NodeListFailure),
}

/// What [`cleanup_dead_nodes`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CleanupReport {
    /// Dead nodes found.
    pub dead: usize,
    /// Dead nodes whose resources this call removed.
    pub removed: usize,
    /// Dead nodes another process was already removing, or had removed.
    pub skipped: usize,
    /// Dead nodes that could not be removed (e.g. permissions).
    pub failed: usize,
}

/// One iceoryx2 node as [`list_nodes`] sees it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NodeSummary {
    /// The node's process id, if its details are readable.
    pub pid: Option<i32>,
    /// The node's name, if it has one and its details are readable.
    pub name: Option<String>,
    /// False if the process died without removing its node.
    pub alive: bool,
}

/// Removes the resources (shared memory, `/tmp/iceoryx2` files, service
/// registrations) of every dead iceoryx2 node on this machine (actemu's or
/// not, as iceoryx2's own cleanup does), so that a running rig stops counting
/// a killed client and its files go away.
///
/// # Real-time
/// Not for the tick: it walks directories and takes file locks. Call it at
/// start-up and then every few seconds from a supervisor thread (it needs no
/// node of its own, so the tick's port stays on the tick's thread).
pub fn cleanup_dead_nodes() -> Result<CleanupReport, CleanupError> {
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(CleanupError::List)?;
    let mut report = CleanupReport {
        dead: dead.len(),
        ..CleanupReport::default()
    };
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => report.removed += 1,
            Err(
                NodeCleanupFailure::ResourcesAlreadyCleanedUp
                | NodeCleanupFailure::AnotherInstanceIsCleaningUpTheNode,
            ) => report.skipped += 1,
            Err(_) => report.failed += 1,
        }
    }
    Ok(report)
}

/// Lists the iceoryx2 nodes on this machine, alive and dead (for status
/// output and tests; not for the tick).
pub fn list_nodes() -> Result<Vec<NodeSummary>, CleanupError> {
    let mut out = Vec::new();
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        let (details, alive) = match &state {
            NodeState::Alive(v) => (v.details().clone(), true),
            NodeState::Dead(v) => (v.details().clone(), false),
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => (None, true),
        };
        out.push(NodeSummary {
            pid: details.as_ref().map(|d| d.process_id().value()),
            name: details.as_ref().map(|d| d.name().as_str().to_string()),
            alive,
        });
        CallbackProgression::Continue
    })
    .map_err(CleanupError::List)?;
    Ok(out)
}
