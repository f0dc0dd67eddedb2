//! Removing what processes of a prefix left in shared memory.

use crate::ports::iox_config;
use iceoryx2::prelude::*;
use std::path::{Path, PathBuf};

/// Every file of a prefix in /dev/shm and under /tmp/iceoryx2 (what [`cleanup_prefix`] should
/// have removed once the prefix's processes are gone).
pub fn prefix_files(prefix: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(e.path());
            }
        }
    }
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
        if let Ok(rd) = std::fs::read_dir(dir) {
            for e in rd.flatten() {
                let p = e.path();
                if e.file_name().to_string_lossy().contains(prefix) {
                    found.push(p.clone());
                }
                // Not through a symlink: only iceoryx2's own tree.
                if e.file_type().is_ok_and(|t| t.is_dir()) {
                    walk(&p, prefix, found);
                }
            }
        }
    }
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut found);
    found
}

/// Removes the resources of every dead node in the prefix; returns how many were cleaned.
pub fn cleanup_dead_nodes(prefix: &str) -> usize {
    let Ok(cfg) = iox_config(prefix) else {
        return 0;
    };
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let n = dead.len();
    for view in dead {
        if let Err(e) = view.try_remove_stale_resources() {
            tracing::warn!(error = ?e, "could not remove a dead node's resources");
        }
    }
    n
}

/// After a pipeline stopped: dead nodes' resources, and once no node is left in the prefix, its
/// global management segment too, so nothing of the prefix remains in /dev/shm or /tmp/iceoryx2.
pub fn cleanup_prefix(prefix: &str) {
    cleanup_dead_nodes(prefix);
    let Ok(cfg) = iox_config(prefix) else { return };
    let mut nodes = 0;
    let _ = Node::<ipc::Service>::list(&cfg, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if nodes == 0 {
        // SAFETY: no node is left in this prefix, so no process uses the segment.
        let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&cfg) };
    } else {
        tracing::info!(
            prefix,
            nodes,
            "nodes still alive in the prefix; leaving its management segment"
        );
    }
}
