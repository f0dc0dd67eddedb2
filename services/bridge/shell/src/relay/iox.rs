//! iceoryx2 plumbing shared by the relay threads: nodes, the event service of a topic, port names.

use anyhow::{Result, anyhow};
use iceoryx2::port::port_name::PortName;

/// A node of its own for a relay thread (iceoryx2 nodes and ports stay on the thread that made
/// them): the runtime's.
pub use srs_runtime::open_node as node;

/// The event service that wakes subscribers of a topic in event mode: the runtime's, so the
/// settings are the ones its ports use (a service is opened with settings no larger than it was
/// created with).
pub use srs_runtime::open_event as event;

pub fn port_name(name: &str) -> Result<PortName> {
    PortName::new(name).map_err(|e| anyhow!("bad port name {name:?}: {e:?}"))
}
