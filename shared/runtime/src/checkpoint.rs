//! Checkpoints for warm restarts (DESIGN §7): a role saves the little state it needs to carry on
//! (the ILC's learned duties, the tracker's waypoint, the simulator's pose and clock) and a
//! restarted process of the same role loads it. iceoryx2 history cannot serve here: it lives in
//! the publisher, and the publisher is the process that died.
//!
//! One JSON file per role and snake under `<tmp>/srs-state/<prefix>/`, replaced atomically
//! (write, then rename), so a crash mid-save leaves the previous checkpoint. The launcher
//! removes the prefix's directory when a pipeline starts and when it stops
//! ([`remove_checkpoints`]): a checkpoint never outlives the run it belongs to.

use anyhow::{Context, Result};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::PathBuf;

fn dir(prefix: &str) -> PathBuf {
    std::env::temp_dir().join("srs-state").join(prefix)
}

/// The checkpoint of one role of one snake in a prefix.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    path: PathBuf,
}

impl Checkpoint {
    pub fn new(prefix: &str, role: &str, snake: u16) -> Self {
        Self {
            path: dir(prefix).join(format!("{role}-{snake}.json")),
        }
    }

    pub fn path(&self) -> &std::path::Path {
        &self.path
    }

    /// Replaces the checkpoint with `state`.
    pub fn save<T: Serialize>(&self, state: &T) -> Result<()> {
        let parent = self
            .path
            .parent()
            .context("checkpoint path has no parent")?;
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
        let tmp = self.path.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_vec(state)?)
            .with_context(|| format!("writing {}", tmp.display()))?;
        std::fs::rename(&tmp, &self.path)
            .with_context(|| format!("replacing {}", self.path.display()))
    }

    /// The saved state: `Ok(None)` when there is none, an error when it is unreadable (the
    /// caller then starts fresh, and says so).
    pub fn load<T: DeserializeOwned>(&self) -> Result<Option<T>> {
        match std::fs::read(&self.path) {
            Ok(b) => serde_json::from_slice(&b)
                .map(Some)
                .with_context(|| format!("checkpoint {} is not valid", self.path.display())),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", self.path.display())),
        }
    }
}

/// Removes every checkpoint of a prefix.
pub fn remove_checkpoints(prefix: &str) {
    let d = dir(prefix);
    if d.exists()
        && let Err(e) = std::fs::remove_dir_all(&d)
    {
        tracing::warn!(dir = %d.display(), error = %e, "could not remove the checkpoints");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct S {
        waypoint: u16,
        duties: Vec<f32>,
    }

    #[test]
    fn save_load_replace_and_remove() {
        let prefix = format!("ckpt_test_{}_", std::process::id());
        let c = Checkpoint::new(&prefix, "tracker", 0);
        assert_eq!(c.load::<S>().unwrap(), None);
        let a = S {
            waypoint: 3,
            duties: vec![0.5, 1.0],
        };
        c.save(&a).unwrap();
        assert_eq!(c.load::<S>().unwrap(), Some(a));
        c.save(&S {
            waypoint: 4,
            duties: vec![],
        })
        .unwrap();
        assert_eq!(c.load::<S>().unwrap().unwrap().waypoint, 4);
        std::fs::write(c.path(), b"{ not json").unwrap();
        let e = c.load::<S>().unwrap_err();
        assert!(format!("{e:#}").contains("is not valid"), "{e:#}");
        remove_checkpoints(&prefix);
        assert_eq!(c.load::<S>().unwrap(), None);
        assert!(!dir(&prefix).exists());
    }
}
