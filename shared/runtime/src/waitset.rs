//! Listeners attached to a WaitSet, and which of them a wake-up came from.

use anyhow::{Result, anyhow};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use std::collections::HashMap;

/// Listeners attached to a WaitSet for as long as this lives, with the index of each
/// attachment, so that a wake-up looks only at the listeners that fired: O(events), not
/// O(listeners) syscalls per wake (a relay for hundreds of snakes has hundreds).
pub struct Attached<'w, 'a> {
    _guards: Vec<WaitSetGuard<'w, 'a, ipc::Service>>,
    index: HashMap<WaitSetAttachmentId<ipc::Service>, usize>,
}

impl<'w, 'a> Attached<'w, 'a> {
    pub fn new(
        waitset: &'w WaitSet<ipc::Service>,
        listeners: &'a [Listener<ipc::Service>],
    ) -> Result<Self> {
        let guards = listeners
            .iter()
            .map(|l| {
                waitset
                    .attach_notification(l)
                    .map_err(|e| anyhow!("attaching a listener to the WaitSet: {e:?}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let index = guards
            .iter()
            .enumerate()
            .map(|(k, g)| (WaitSetAttachmentId::from_guard(g), k))
            .collect();
        Ok(Self {
            _guards: guards,
            index,
        })
    }

    /// The position in `listeners` of the attachment a wake-up names, if it is one of them.
    pub fn listener(&self, id: &WaitSetAttachmentId<ipc::Service>) -> Option<usize> {
        self.index.get(id).copied()
    }
}
