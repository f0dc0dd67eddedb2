//! The output file: never through a symlink, created 0600, and what to do when it exists.

use anyhow::{Context, Result, bail};
use std::fs::File;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// What the recorder does when `--out` exists and is not empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum IfExists {
    /// Truncate it and record afresh (`srs record`'s default).
    Replace,
    /// Exit with an error naming it.
    Refuse,
    /// Write `<stem>.1.mcap` (`.2`, …: the first name free) beside it: a recorder restarted by
    /// the supervisor never truncates what the one before it recorded.
    Next,
}

/// The most `.N` names `next` tries.
const MAX_NEXT: u32 = 999;

fn open(path: &Path, truncate: bool, exclusive: bool) -> std::io::Result<File> {
    let mut o = std::fs::OpenOptions::new();
    o.write(true).mode(0o600).custom_flags(libc::O_NOFOLLOW);
    if exclusive {
        o.create_new(true);
    } else {
        o.create(true).truncate(truncate);
    }
    o.open(path)
}

/// Whether `path` is an existing regular file with nothing in it (a start that failed before
/// writing), which any policy may reuse.
fn empty_file(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.is_file() && m.len() == 0)
}

/// `run.mcap` → `run.<n>.mcap` (`run` → `run.<n>`).
fn numbered(path: &Path, n: u32) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    let name = match path.extension() {
        Some(e) => format!("{stem}.{n}.{}", e.to_string_lossy()),
        None => format!("{stem}.{n}"),
    };
    path.with_file_name(name)
}

/// Opens the recording: the file and the path it was opened at (another than `path` only for
/// [`IfExists::Next`]).
pub fn open_out(path: &Path, policy: IfExists) -> Result<(File, PathBuf)> {
    let what = |p: &Path| {
        format!(
            "opening {} for the recording (a symlink is refused)",
            p.display()
        )
    };
    match policy {
        IfExists::Replace => Ok((
            open(path, true, false).with_context(|| what(path))?,
            path.into(),
        )),
        IfExists::Refuse | IfExists::Next => {
            for n in 0..=MAX_NEXT {
                let p = if n == 0 {
                    path.to_owned()
                } else {
                    numbered(path, n)
                };
                if empty_file(&p) {
                    return Ok((open(&p, true, false).with_context(|| what(&p))?, p));
                }
                match open(&p, false, true) {
                    Ok(f) => return Ok((f, p)),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                        if policy == IfExists::Refuse {
                            bail!(
                                "{} exists and is not empty: the recorder does not replace a \
                                 recording (--if-exists replace or next to say otherwise)",
                                p.display()
                            );
                        }
                    }
                    Err(e) => return Err(e).with_context(|| what(&p)),
                }
            }
            bail!(
                "{} and {} numbered names beside it exist: no free name for the recording",
                path.display(),
                MAX_NEXT
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("srs-rec-out-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn next_never_truncates_and_refuse_refuses() {
        let d = dir("next");
        let run = d.join("run.mcap");
        let (_, p) = open_out(&run, IfExists::Next).unwrap();
        assert_eq!(p, run);
        assert_eq!(
            std::fs::metadata(&run).unwrap().permissions().mode() & 0o777,
            0o600
        );
        // Empty: reused.
        assert_eq!(open_out(&run, IfExists::Next).unwrap().1, run);
        std::fs::write(&run, b"kept").unwrap();
        let (_, p1) = open_out(&run, IfExists::Next).unwrap();
        assert_eq!(p1, d.join("run.1.mcap"));
        std::fs::write(&p1, b"kept too").unwrap();
        assert_eq!(
            open_out(&run, IfExists::Next).unwrap().1,
            d.join("run.2.mcap")
        );
        assert_eq!(std::fs::read(&run).unwrap(), b"kept");
        let e = open_out(&run, IfExists::Refuse).unwrap_err();
        assert!(
            format!("{e:#}").contains("run.mcap exists and is not empty"),
            "{e:#}"
        );
        assert_eq!(std::fs::read(&run).unwrap(), b"kept");
        open_out(&run, IfExists::Replace).unwrap();
        assert_eq!(std::fs::read(&run).unwrap(), b"");
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_symlink_is_refused_by_every_policy() {
        let d = dir("link");
        let target = d.join("target");
        std::fs::write(&target, b"precious").unwrap();
        let link = d.join("run.mcap");
        std::os::unix::fs::symlink(&target, &link).unwrap();
        for policy in [IfExists::Replace, IfExists::Refuse] {
            assert!(open_out(&link, policy).is_err(), "{policy:?}");
        }
        // `next` goes around it (the link is not empty), never through it.
        let (_, p) = open_out(&link, IfExists::Next).unwrap();
        assert_eq!(p, d.join("run.1.mcap"));
        assert_eq!(std::fs::read(&target).unwrap(), b"precious");
        std::fs::remove_dir_all(&d).ok();
    }
}
