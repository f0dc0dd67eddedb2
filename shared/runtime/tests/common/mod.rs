//! A test's own iceoryx2 prefix, cleaned up when the test ends, even by a panic.

use srs_runtime::{cleanup_prefix, prefix_files};

/// Declare it before the shell and ports of the test, so it drops after them: then no node of
/// the prefix is left and its management segment can go too. Checks that nothing remains.
pub struct PrefixGuard(pub String);

impl PrefixGuard {
    pub fn new(tag: &str) -> Self {
        Self(format!("rt_{tag}_{}_", std::process::id()))
    }
}

impl Drop for PrefixGuard {
    fn drop(&mut self) {
        cleanup_prefix(&self.0);
        let left = prefix_files(&self.0);
        if !std::thread::panicking() {
            assert!(left.is_empty(), "files of {} left: {left:?}", self.0);
        }
    }
}
