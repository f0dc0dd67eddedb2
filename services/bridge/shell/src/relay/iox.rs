//! iceoryx2 plumbing shared by the relay threads: nodes, the event service of a topic, port names.

use anyhow::{Context, Result, anyhow};
use iceoryx2::port::port_name::PortName;
use iceoryx2::prelude::*;
use srs_runtime::iox_config;

/// A node of its own for a relay thread (iceoryx2 nodes and ports stay on the thread that made
/// them).
pub fn node(prefix: &str, name: &str) -> Result<Node<ipc::Service>> {
    let cfg = iox_config(prefix)?;
    NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| anyhow!("bad node name {name:?}: {e:?}"))?)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))
        .with_context(|| format!("creating iceoryx2 node {name} in prefix {prefix:?}"))
}

/// The event service that wakes subscribers of a topic in event mode: the runtime's, so the
/// settings are the ones its ports use (a service is opened with settings no larger than it was
/// created with).
pub use srs_runtime::open_event as event;

pub fn port_name(name: &str) -> Result<PortName> {
    PortName::new(name).map_err(|e| anyhow!("bad port name {name:?}: {e:?}"))
}
