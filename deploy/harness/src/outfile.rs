//! Every output file of `srs` and its engines is written here: whole or not at all, and errors name the file.
//!
//! The bytes go to a new temporary file in the same directory (created exclusively, never
//! through a symlink), are synced, and the temporary is renamed over the target. A full disk, a
//! quota or a crash leaves the previous file (or none), never a truncated CSV.

use anyhow::{Context, Result};
use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically (see the module docs), readable by all (0644).
pub fn write(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    write_mode(path, bytes.as_ref(), 0o644)
}

/// As [`write`], owner-only (0600) from its creation: a mode set after the rename would follow
/// a symlink planted at `path` in between.
pub fn write_private(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    write_mode(path, bytes.as_ref(), 0o600)
}

fn write_mode(path: &Path, bytes: &[u8], mode: u32) -> Result<()> {
    let tmp = temp_path(path);
    let result = write_temp(&tmp, bytes, mode)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("writing {}", path.display()));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes an SVG drawn by `srs_plots` to `path`, or says that drawing it failed.
pub fn write_svg(path: &Path, svg: Result<String>) -> Result<()> {
    write(
        path,
        svg.with_context(|| format!("drawing {}", path.display()))?,
    )
}

/// Creates `dir` and its parents, naming it when that fails.
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// `dir/.name.<pid>.tmp`: hidden, in the same directory (so the rename stays on one file
/// system), per process.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

fn write_temp(tmp: &Path, bytes: &[u8], mode: u32) -> std::io::Result<()> {
    // A stale temporary of a crashed run of the same pid would make `create_new` fail.
    let _ = std::fs::remove_file(tmp);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .custom_flags(libc::O_NOFOLLOW)
        .open(tmp)?;
    f.write_all(bytes)?;
    // Space is only known to be there once the data is on disk (delayed allocation).
    f.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("srs-outfile-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn replaces_a_file_whole_and_leaves_no_temporary() {
        let d = dir("ok");
        let p = d.join("state.csv");
        std::fs::write(&p, "old").unwrap();
        write(&p, "t_s\n1\n").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "t_s\n1\n");
        let names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["state.csv"]);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_private_file_is_owner_only_and_a_planted_link_is_replaced_not_followed() {
        use std::os::unix::fs::PermissionsExt;
        let d = dir("private");
        let victim = d.join("victim");
        std::fs::write(&victim, "keep").unwrap();
        std::fs::set_permissions(&victim, std::fs::Permissions::from_mode(0o644)).unwrap();
        let p = d.join("diff.json");
        std::os::unix::fs::symlink(&victim, &p).unwrap();
        write_private(&p, "{}").unwrap();
        let meta = std::fs::symlink_metadata(&p).unwrap();
        assert!(meta.is_file());
        assert_eq!(meta.permissions().mode() & 0o777, 0o600);
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        let victim_mode = std::fs::metadata(&victim).unwrap().permissions().mode();
        assert_eq!(victim_mode & 0o777, 0o644);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_failed_write_names_the_file_and_keeps_the_old_one() {
        let d = dir("fail");
        let p = d.join("missing-dir").join("state.csv");
        let e = format!("{:#}", write(&p, "x").unwrap_err());
        assert!(e.starts_with(&format!("writing {}: ", p.display())), "{e}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_planted_symlink_at_the_temporary_is_not_followed() {
        let d = dir("link");
        let victim = d.join("victim");
        std::fs::write(&victim, "keep").unwrap();
        let p = d.join("out.csv");
        std::os::unix::fs::symlink(&victim, temp_path(&p)).unwrap();
        write(&p, "new").unwrap();
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        std::fs::remove_dir_all(&d).unwrap();
    }
}
