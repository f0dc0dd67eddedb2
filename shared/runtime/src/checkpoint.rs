//! Checkpoints for warm restarts (docs/run-state.md#checkpoints): a role saves the little state it
//! needs to carry on (the ILC's learned duties, the tracker's waypoint, the simulator's pose and
//! clock) and a restarted process of the same role loads it. iceoryx2 history cannot serve here: it
//! lives in the publisher, and the publisher is the process that died.
//!
//! One JSON file per role and snake, `<role>-<snake>.json` in the prefix's run directory
//! ([`crate::RunDir`]: owner-only, never through a symlink), replaced atomically, so a crash
//! mid-save leaves the previous checkpoint. The state sits in an envelope
//! `{"format": 1, "role": …, "snake": …, "state": …}`; a file of another format, role or snake
//! is refused. The supervisor removes the files when a pipeline starts and when it stops
//! ([`crate::PrefixLock`]): a checkpoint never outlives the run it belongs to. Whether the state
//! itself is plausible is for the role to check.

use crate::rundir::RunDir;
use anyhow::{Context, Result, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// The envelope's format; a file of another is refused.
pub const CHECKPOINT_FORMAT: u32 = 1;

#[derive(Serialize)]
struct Envelope<'a, T> {
    format: u32,
    role: &'a str,
    snake: u16,
    state: &'a T,
}

/// The envelope without its state, read first: a mismatch is named before the state is parsed.
#[derive(serde::Deserialize)]
struct Head {
    format: u32,
    role: String,
    snake: u16,
}

#[derive(serde::Deserialize)]
struct Body<T> {
    state: T,
}

/// The checkpoint of one role of one snake in a prefix.
#[derive(Debug, Clone)]
pub struct Checkpoint {
    prefix: String,
    role: String,
    snake: u16,
    file: String,
    path: PathBuf,
}

impl Checkpoint {
    /// The checkpoint of `role` (a plain name such as `controller`) of `snake` in `prefix`. An
    /// invalid prefix or role surfaces as an error of [`Checkpoint::save`] and
    /// [`Checkpoint::load`].
    pub fn new(prefix: &str, role: &str, snake: u16) -> Self {
        let file = format!("{role}-{snake}.json");
        let path = match crate::rundir::run_dir_path(prefix) {
            Ok(d) => d.join(&file),
            Err(_) => PathBuf::from(&file),
        };
        Self {
            prefix: prefix.to_owned(),
            role: role.to_owned(),
            snake,
            file,
            path,
        }
    }

    /// Where the checkpoint is.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn check_role(&self) -> Result<()> {
        if self.role.is_empty()
            || !self
                .role
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"_-".contains(&b))
        {
            bail!(
                "checkpoint role {:?}: use letters, digits, `_` and `-` only",
                self.role
            );
        }
        Ok(())
    }

    /// Replaces the checkpoint with `state`.
    pub fn save<T: Serialize>(&self, state: &T) -> Result<()> {
        self.check_role()?;
        let dir = RunDir::create(&self.prefix)?;
        let bytes = serde_json::to_vec(&Envelope {
            format: CHECKPOINT_FORMAT,
            role: &self.role,
            snake: self.snake,
            state,
        })
        .with_context(|| format!("encoding checkpoint {}", self.path.display()))?;
        dir.write(&self.file, &bytes)?;
        Ok(())
    }

    /// The saved state: `Ok(None)` when there is none, an error when it is unreadable or not
    /// this role's (the caller then starts fresh, and says so).
    pub fn load<T: DeserializeOwned>(&self) -> Result<Option<T>> {
        self.check_role()?;
        let Some(dir) = RunDir::open(&self.prefix)? else {
            return Ok(None);
        };
        let Some(bytes) = dir.read(&self.file)? else {
            return Ok(None);
        };
        let p = self.path.display();
        let head: Head = serde_json::from_slice(&bytes).with_context(|| {
            format!("checkpoint {p} is not valid: not a checkpoint envelope {{format, role, snake, state}}")
        })?;
        if head.format != CHECKPOINT_FORMAT {
            bail!(
                "checkpoint {p} is not valid: format {}, this build reads format {CHECKPOINT_FORMAT}",
                head.format
            );
        }
        if head.role != self.role || head.snake != self.snake {
            bail!(
                "checkpoint {p} is not valid: it is of role {:?} snake {}, expected role {:?} snake {}",
                head.role,
                head.snake,
                self.role,
                self.snake
            );
        }
        let body: Body<T> = serde_json::from_slice(&bytes)
            .with_context(|| format!("checkpoint {p} is not valid: its state"))?;
        Ok(Some(body.state))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rundir::run_dir_path;

    #[derive(Debug, PartialEq, serde::Serialize, serde::Deserialize)]
    struct S {
        waypoint: u16,
        duties: Vec<f32>,
    }

    /// Removes a test's run directory whatever happened.
    struct Gone(String);
    impl Drop for Gone {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(run_dir_path(&self.0).unwrap());
        }
    }

    #[test]
    fn save_load_replace_and_refuse() {
        let prefix = format!("ckpt_test_{}_", std::process::id());
        let _g = Gone(prefix.clone());
        let c = Checkpoint::new(&prefix, "tracker", 0);
        assert_eq!(
            c.path(),
            run_dir_path(&prefix).unwrap().join("tracker-0.json")
        );
        assert_eq!(c.load::<S>().unwrap(), None);
        let a = S {
            waypoint: 3,
            duties: vec![0.5, 1.0],
        };
        c.save(&a).unwrap();
        let text = std::fs::read_to_string(c.path()).unwrap();
        assert_eq!(
            text,
            r#"{"format":1,"role":"tracker","snake":0,"state":{"waypoint":3,"duties":[0.5,1.0]}}"#
        );
        assert_eq!(c.load::<S>().unwrap(), Some(a));
        c.save(&S {
            waypoint: 4,
            duties: vec![],
        })
        .unwrap();
        assert_eq!(c.load::<S>().unwrap().unwrap().waypoint, 4);
        let p = c.path().display().to_string();
        for (content, why) in [
            ("{ not json", "not a checkpoint envelope".to_owned()),
            (
                r#"{"waypoint":4,"duties":[]}"#,
                "not a checkpoint envelope".into(),
            ),
            (
                r#"{"format":2,"role":"tracker","snake":0,"state":{}}"#,
                "format 2, this build reads format 1".into(),
            ),
            (
                r#"{"format":1,"role":"controller","snake":0,"state":{"waypoint":4,"duties":[]}}"#,
                r#"it is of role "controller" snake 0, expected role "tracker" snake 0"#.into(),
            ),
            (
                r#"{"format":1,"role":"tracker","snake":3,"state":{"waypoint":4,"duties":[]}}"#,
                r#"it is of role "tracker" snake 3, expected role "tracker" snake 0"#.into(),
            ),
            (
                r#"{"format":1,"role":"tracker","snake":0,"state":{"waypoint":-1}}"#,
                "its state".into(),
            ),
        ] {
            std::fs::write(c.path(), content).unwrap();
            let e = format!("{:#}", c.load::<S>().unwrap_err());
            assert!(
                e.starts_with(&format!("checkpoint {p} is not valid: {why}")),
                "{content}: {e}"
            );
        }
    }

    /// A symlink planted at the old temporary name (or at the checkpoint's own name) is never
    /// written through: its target stays as it was.
    #[test]
    fn a_planted_symlink_is_never_written_through() {
        let prefix = format!("ckpt_link_{}_", std::process::id());
        let _g = Gone(prefix.clone());
        let c = Checkpoint::new(&prefix, "controller", 0);
        c.save(&1u8).unwrap();
        let dir = run_dir_path(&prefix).unwrap();
        let target = std::env::temp_dir().join(format!("{prefix}victim"));
        std::fs::write(&target, b"precious").unwrap();
        std::os::unix::fs::symlink(&target, dir.join("controller-0.json.tmp")).unwrap();
        c.save(&2u8).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"precious");
        assert_eq!(c.load::<u8>().unwrap(), Some(2));
        // At the checkpoint's own name: load refuses it, save replaces the link, not the target.
        std::fs::remove_file(c.path()).unwrap();
        std::os::unix::fs::symlink(&target, c.path()).unwrap();
        let e = format!("{:#}", c.load::<u8>().unwrap_err());
        assert!(
            e.ends_with("controller-0.json: it is a symlink; refusing to read it"),
            "{e}"
        );
        c.save(&3u8).unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"precious");
        assert!(!std::fs::symlink_metadata(c.path()).unwrap().is_symlink());
        let _ = std::fs::remove_file(&target);
    }

    #[test]
    fn a_bad_prefix_or_role_is_an_error_not_a_path() {
        let e = format!(
            "{:#}",
            Checkpoint::new("..", "tracker", 0).save(&1u8).unwrap_err()
        );
        assert!(e.starts_with(r#"prefix ".." is not allowed: "#), "{e}");
        let e = format!(
            "{:#}",
            Checkpoint::new("", "tracker", 0).load::<u8>().unwrap_err()
        );
        assert!(e.starts_with(r#"prefix "" is not allowed: "#), "{e}");
        let e = format!(
            "{:#}",
            Checkpoint::new("ok_", "../x", 0).save(&1u8).unwrap_err()
        );
        assert!(e.contains(r#"checkpoint role "../x""#), "{e}");
    }
}
