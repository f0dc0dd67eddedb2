//! The run directory of a prefix: where a pipeline keeps its state (checkpoints, the
//! supervisor's lock), owner-only, never reached through a symlink (docs/run-state.md).
//!
//! It is `<base>/<prefix>`, with `<base>`:
//!
//! * `$XDG_RUNTIME_DIR/srs` when `XDG_RUNTIME_DIR` is an absolute directory owned by this user
//!   and writable by no one else;
//! * else `/run/srs` for root;
//! * else `$TMPDIR/srs-<uid>` (`/tmp/srs-<uid>` without `TMPDIR`).
//!
//! The base and the prefix's directory are created mode 0700 (set explicitly, whatever the
//! umask) and refused when they are symlinks, owned by another user, or group- or
//! world-writable. Every file operation goes through the directory's descriptor: writes create a
//! fresh temporary file (`O_CREAT|O_EXCL|O_NOFOLLOW`, 0600) and rename it into place, reads
//! open with `O_NOFOLLOW` and take only a regular file of ours of at most [`MAX_FILE_SIZE`].

use crate::prefix::{PrefixError, validate_prefix};
use rustix::fs::{AtFlags, FileType, FlockOperation, Mode, OFlags};
use rustix::io::Errno;
use std::io::{Read, Write};
use std::os::fd::OwnedFd;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest file read from a run directory.
pub const MAX_FILE_SIZE: u64 = 1 << 20;

/// The supervisor's lock file in a run directory.
pub const LOCK_FILE: &str = "supervisor.lock";

/// Why a run directory or a file in it cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    #[error(transparent)]
    Prefix(#[from] PrefixError),
    /// The directory (or its base) is not safe to use.
    #[error("run directory {dir}: {problem}; refusing to use it")]
    Unsafe { dir: PathBuf, problem: String },
    /// A file in the directory is not one of ours.
    #[error("{path}: {problem}; refusing to read it")]
    BadFile { path: PathBuf, problem: String },
    #[error("{what} {path}: {error}")]
    Io {
        what: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
    /// Another supervisor holds the prefix.
    #[error("prefix {prefix:?} is already run by {by} (pid {pid}) since {since}")]
    Busy {
        prefix: String,
        by: String,
        pid: String,
        since: String,
    },
}

type Result<T> = std::result::Result<T, RunDirError>;

fn io(what: &'static str, path: &Path, e: Errno) -> RunDirError {
    RunDirError::Io {
        what,
        path: path.to_owned(),
        error: e.into(),
    }
}

fn euid() -> u32 {
    rustix::process::geteuid().as_raw()
}

/// The directory that holds the run directories of this user (see the module docs).
pub fn run_base() -> PathBuf {
    use std::os::unix::fs::MetadataExt;
    let uid = euid();
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR").map(PathBuf::from)
        && x.is_absolute()
        && std::fs::metadata(&x)
            .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o022 == 0)
    {
        return x.join("srs");
    }
    if uid == 0 {
        return PathBuf::from("/run/srs");
    }
    std::env::temp_dir().join(format!("srs-{uid}"))
}

/// Where the run directory of `prefix` is (whether or not it exists).
pub fn run_dir_path(prefix: &str) -> std::result::Result<PathBuf, PrefixError> {
    validate_prefix(prefix)?;
    Ok(run_base().join(prefix))
}

/// Opens `name` in `parent` as a directory without following a symlink, creating it (0700)
/// when asked; `Ok(None)` when it does not exist and is not to be created. Refuses a directory
/// owned by another user or writable by group or others; an owner-only mode is restored on one
/// of ours that is merely readable by others.
fn open_dir(parent: &OwnedFd, name: &str, path: &Path, create: bool) -> Result<Option<OwnedFd>> {
    if create {
        match rustix::fs::mkdirat(parent, name, Mode::RWXU) {
            Ok(()) | Err(Errno::EXIST) => {}
            Err(e) => return Err(io("creating", path, e)),
        }
    }
    let flags = OFlags::RDONLY | OFlags::DIRECTORY | OFlags::NOFOLLOW | OFlags::CLOEXEC;
    let fd = match rustix::fs::openat(parent, name, flags, Mode::empty()) {
        Ok(fd) => fd,
        Err(Errno::NOENT) if !create => return Ok(None),
        Err(Errno::LOOP | Errno::NOTDIR) => {
            let what = match rustix::fs::statat(parent, name, AtFlags::SYMLINK_NOFOLLOW) {
                Ok(st) if FileType::from_raw_mode(st.st_mode) == FileType::Symlink => {
                    "it is a symlink"
                }
                _ => "it is not a directory",
            };
            return Err(RunDirError::Unsafe {
                dir: path.to_owned(),
                problem: what.into(),
            });
        }
        Err(e) => return Err(io("opening", path, e)),
    };
    let st = rustix::fs::fstat(&fd).map_err(|e| io("checking", path, e))?;
    let unsafe_dir = |problem: String| {
        Err(RunDirError::Unsafe {
            dir: path.to_owned(),
            problem,
        })
    };
    if st.st_uid != euid() {
        return unsafe_dir(format!(
            "it is owned by uid {}, not by this user (uid {})",
            st.st_uid,
            euid()
        ));
    }
    let mode = st.st_mode & 0o7777;
    if mode & 0o022 != 0 {
        return unsafe_dir(format!(
            "it is group- or world-writable (mode {mode:04o}, want 0700)"
        ));
    }
    if mode & 0o077 != 0 {
        rustix::fs::fchmod(&fd, Mode::RWXU).map_err(|e| io("making owner-only", path, e))?;
    }
    Ok(Some(fd))
}

/// A file name in a run directory: one plain component.
fn check_name(dir: &Path, name: &str) -> Result<()> {
    if name.is_empty() || name == "." || name == ".." || name.contains(['/', '\0']) {
        return Err(RunDirError::BadFile {
            path: dir.join(name),
            problem: "not a plain file name".into(),
        });
    }
    Ok(())
}

/// The run directory of one prefix, open.
#[derive(Debug)]
pub struct RunDir {
    /// The base (`…/srs`), for removing this directory.
    base: OwnedFd,
    fd: OwnedFd,
    prefix: String,
    path: PathBuf,
}

impl RunDir {
    /// Opens the run directory of `prefix`, creating it and its base (mode 0700) if needed.
    pub fn create(prefix: &str) -> Result<Self> {
        Self::open_with(prefix, true).map(|d| d.expect("created"))
    }

    /// Opens the run directory of `prefix` if it exists.
    pub fn open(prefix: &str) -> Result<Option<Self>> {
        Self::open_with(prefix, false)
    }

    fn open_with(prefix: &str, create: bool) -> Result<Option<Self>> {
        let path = run_dir_path(prefix)?;
        let base_path = path.parent().expect("a run dir has a base").to_owned();
        let top_path = base_path.parent().expect("the base has a parent");
        let base_name = base_path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("the base is srs or srs-<uid>");
        // The directory that holds the base is the system's or this user's own.
        let top = rustix::fs::open(
            top_path,
            OFlags::RDONLY | OFlags::DIRECTORY | OFlags::CLOEXEC,
            Mode::empty(),
        )
        .map_err(|e| io("opening", top_path, e))?;
        let Some(base) = open_dir(&top, base_name, &base_path, create)? else {
            return Ok(None);
        };
        let Some(fd) = open_dir(&base, prefix, &path, create)? else {
            return Ok(None);
        };
        Ok(Some(Self {
            base,
            fd,
            prefix: prefix.to_owned(),
            path,
        }))
    }

    /// The directory's path (for messages; every operation goes through its descriptor).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Replaces `name` with `bytes` atomically: a new temporary file (never an existing one,
    /// never through a symlink), renamed over `name`.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        static N: AtomicU64 = AtomicU64::new(0);
        check_name(&self.path, name)?;
        let tmp = format!(
            ".{name}.{}-{}.tmp",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        let tmp_path = self.path.join(&tmp);
        let flags =
            OFlags::WRONLY | OFlags::CREATE | OFlags::EXCL | OFlags::NOFOLLOW | OFlags::CLOEXEC;
        let fd = rustix::fs::openat(&self.fd, tmp.as_str(), flags, Mode::RUSR | Mode::WUSR)
            .map_err(|e| io("creating", &tmp_path, e))?;
        let written = std::fs::File::from(fd).write_all(bytes);
        let renamed = written
            .map_err(|e| RunDirError::Io {
                what: "writing",
                path: tmp_path.clone(),
                error: e,
            })
            .and_then(|()| {
                rustix::fs::renameat(&self.fd, tmp.as_str(), &self.fd, name)
                    .map_err(|e| io("replacing", &self.path.join(name), e))
            });
        if renamed.is_err() {
            let _ = rustix::fs::unlinkat(&self.fd, tmp.as_str(), AtFlags::empty());
        }
        renamed
    }

    /// The contents of `name`, `None` if there is no such file. Refuses a symlink, anything but
    /// a regular file of this user writable only by them, and a file over [`MAX_FILE_SIZE`].
    pub fn read(&self, name: &str) -> Result<Option<Vec<u8>>> {
        check_name(&self.path, name)?;
        let path = self.path.join(name);
        // NONBLOCK: opening a FIFO planted here must not hang.
        let flags = OFlags::RDONLY | OFlags::NOFOLLOW | OFlags::CLOEXEC | OFlags::NONBLOCK;
        let fd = match rustix::fs::openat(&self.fd, name, flags, Mode::empty()) {
            Ok(fd) => fd,
            Err(Errno::NOENT) => return Ok(None),
            Err(Errno::LOOP) => {
                return Err(RunDirError::BadFile {
                    path,
                    problem: "it is a symlink".into(),
                });
            }
            Err(e) => return Err(io("opening", &path, e)),
        };
        let st = rustix::fs::fstat(&fd).map_err(|e| io("checking", &path, e))?;
        let bad = |problem: String| {
            Err(RunDirError::BadFile {
                path: path.clone(),
                problem,
            })
        };
        if FileType::from_raw_mode(st.st_mode) != FileType::RegularFile {
            return bad("it is not a regular file".into());
        }
        if st.st_uid != euid() {
            return bad(format!(
                "it is owned by uid {}, not by this user",
                st.st_uid
            ));
        }
        if st.st_mode & 0o022 != 0 {
            return bad(format!(
                "it is group- or world-writable (mode {:04o})",
                st.st_mode & 0o7777
            ));
        }
        let size = st.st_size.max(0) as u64;
        if size > MAX_FILE_SIZE {
            return bad(format!(
                "it is {size} bytes, the limit is {MAX_FILE_SIZE} bytes"
            ));
        }
        let mut bytes = Vec::with_capacity(size as usize);
        std::fs::File::from(fd)
            .take(MAX_FILE_SIZE + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| RunDirError::Io {
                what: "reading",
                path: path.clone(),
                error: e,
            })?;
        if bytes.len() as u64 > MAX_FILE_SIZE {
            return bad(format!("it grew past the limit of {MAX_FILE_SIZE} bytes"));
        }
        Ok(Some(bytes))
    }

    /// Removes the file `name` if it exists (a symlink is removed itself, never its target).
    pub fn remove(&self, name: &str) -> Result<bool> {
        check_name(&self.path, name)?;
        match rustix::fs::unlinkat(&self.fd, name, AtFlags::empty()) {
            Ok(()) => Ok(true),
            Err(Errno::NOENT) => Ok(false),
            Err(e) => Err(io("removing", &self.path.join(name), e)),
        }
    }

    /// Removes every regular file in the directory but the lock file; what else is there
    /// (a directory, a symlink, …: nothing a run writes) is left and logged. Returns the names
    /// removed.
    pub fn remove_files(&self) -> Vec<String> {
        let mut removed = Vec::new();
        let names = match rustix::fs::Dir::read_from(&self.fd) {
            Ok(dir) => dir
                .filter_map(|e| e.ok())
                .filter_map(|e| e.file_name().to_str().ok().map(str::to_owned))
                .filter(|n| n != "." && n != ".." && n != LOCK_FILE)
                .collect::<Vec<_>>(),
            Err(e) => {
                tracing::warn!(dir = %self.path.display(), error = %e, "could not list the run directory");
                return removed;
            }
        };
        for name in names {
            let regular = rustix::fs::statat(&self.fd, name.as_str(), AtFlags::SYMLINK_NOFOLLOW)
                .is_ok_and(|st| FileType::from_raw_mode(st.st_mode) == FileType::RegularFile);
            if !regular {
                tracing::warn!(dir = %self.path.display(), file = %name,
                    "not a regular file; leaving it in the run directory");
                continue;
            }
            match self.remove(&name) {
                Ok(_) => removed.push(name),
                Err(e) => tracing::warn!(error = %e, "could not remove a run file"),
            }
        }
        removed
    }

    /// Removes the directory if it is empty (and is still the one opened); `Ok(false)` when
    /// something is left in it.
    pub fn remove_if_empty(&self) -> Result<bool> {
        let here = rustix::fs::fstat(&self.fd).map_err(|e| io("checking", &self.path, e))?;
        match rustix::fs::statat(&self.base, self.prefix.as_str(), AtFlags::SYMLINK_NOFOLLOW) {
            Ok(st) if st.st_dev == here.st_dev && st.st_ino == here.st_ino => {}
            // Gone or replaced: not ours to remove.
            _ => return Ok(false),
        }
        match rustix::fs::unlinkat(&self.base, self.prefix.as_str(), AtFlags::REMOVEDIR) {
            Ok(()) => Ok(true),
            Err(Errno::NOTEMPTY | Errno::EXIST | Errno::NOENT) => Ok(false),
            Err(e) => Err(io("removing", &self.path, e)),
        }
    }
}

/// The exclusive claim of one supervisor on a prefix: an `flock` on [`LOCK_FILE`] in the run
/// directory, held as long as this value lives. The file says who holds it. Dropping it (also
/// on an error or a panic) is [`PrefixLock::release`].
#[derive(Debug)]
pub struct PrefixLock {
    dir: RunDir,
    /// `None` once released.
    file: Option<std::fs::File>,
    inherited: Option<String>,
}

/// What the lock file holds.
#[derive(serde::Serialize, serde::Deserialize)]
struct Holder {
    pid: u32,
    since_unix_s: u64,
    by: String,
}

impl PrefixLock {
    /// Takes the prefix, or says who has it. `by` names the holder in the message a second
    /// supervisor gets (`srs up`).
    pub fn acquire(prefix: &str, by: &str) -> Result<Self> {
        // A holder that is stopping unlinks the lock file and may remove the directory between
        // our open and our flock; then the lock we got is on a file nobody else will find:
        // try again on the new one.
        for _ in 0..8 {
            let dir = RunDir::create(prefix)?;
            let path = dir.path.join(LOCK_FILE);
            let symlink = || RunDirError::BadFile {
                path: path.clone(),
                problem: "it is a symlink".into(),
            };
            let flags = OFlags::RDWR | OFlags::NOFOLLOW | OFlags::CLOEXEC;
            let mode = Mode::RUSR | Mode::WUSR;
            // A lock file that is already there and not held was left by a holder that died.
            let (fd, existed) = match rustix::fs::openat(
                &dir.fd,
                LOCK_FILE,
                flags | OFlags::CREATE | OFlags::EXCL,
                mode,
            ) {
                Ok(fd) => (fd, false),
                Err(Errno::EXIST) => match rustix::fs::openat(&dir.fd, LOCK_FILE, flags, mode) {
                    Ok(fd) => (fd, true),
                    Err(Errno::NOENT) => continue,
                    Err(Errno::LOOP) => return Err(symlink()),
                    Err(e) => return Err(io("opening", &path, e)),
                },
                // The directory was removed under us.
                Err(Errno::NOENT) => continue,
                Err(e) => return Err(io("creating", &path, e)),
            };
            let st = rustix::fs::fstat(&fd).map_err(|e| io("checking", &path, e))?;
            if FileType::from_raw_mode(st.st_mode) != FileType::RegularFile || st.st_uid != euid() {
                return Err(RunDirError::BadFile {
                    path,
                    problem: "it is not a regular file of this user".into(),
                });
            }
            match rustix::fs::flock(&fd, FlockOperation::NonBlockingLockExclusive) {
                Ok(()) => {}
                Err(Errno::WOULDBLOCK) => return Err(busy(prefix, fd)),
                Err(e) => return Err(io("locking", &path, e)),
            }
            let linked = rustix::fs::statat(&dir.fd, LOCK_FILE, AtFlags::SYMLINK_NOFOLLOW)
                .is_ok_and(|now| now.st_dev == st.st_dev && now.st_ino == st.st_ino);
            if !linked {
                continue;
            }
            let file = std::fs::File::from(fd);
            let inherited = existed.then(|| {
                let mut text = Vec::new();
                let _ = (&file).take(4096).read_to_end(&mut text);
                describe(serde_json::from_slice::<Holder>(&text).ok())
            });
            let holder = Holder {
                pid: std::process::id(),
                since_unix_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs()),
                by: by.to_owned(),
            };
            let text = serde_json::to_vec(&holder).expect("plain struct");
            // At 0: reading the previous holder moved the file offset.
            file.set_len(0)
                .and_then(|()| file.write_all_at(&text, 0))
                .map_err(|e| RunDirError::Io {
                    what: "writing",
                    path: path.clone(),
                    error: e,
                })?;
            return Ok(Self {
                dir,
                file: Some(file),
                inherited,
            });
        }
        Err(RunDirError::Unsafe {
            dir: run_dir_path(prefix)?,
            problem: "its lock file kept being replaced while taking it".into(),
        })
    }

    /// Who held the prefix before and died without releasing it (SIGKILL, a crash), as
    /// `srs up (pid N) since T`: then what is left of its run is stale. `None` after a clean
    /// stop (the lock file is removed then).
    pub fn inherited(&self) -> Option<&str> {
        self.inherited.as_deref()
    }

    /// The run directory, held.
    pub fn dir(&self) -> &RunDir {
        &self.dir
    }

    /// Removes what a run left in the directory (checkpoints, temporary files) while nobody can
    /// be running the prefix; returns the names removed.
    pub fn remove_stale(&self) -> Vec<String> {
        self.dir.remove_files()
    }

    /// At the end of a run: removes its files and the lock file, releases the lock and removes
    /// the directory if nothing else is in it.
    pub fn release(self) {
        drop(self);
    }
}

impl Drop for PrefixLock {
    fn drop(&mut self) {
        let Some(file) = self.file.take() else { return };
        self.dir.remove_files();
        if let Err(e) = self.dir.remove(LOCK_FILE) {
            tracing::warn!(error = %e, "could not remove the lock file");
        }
        // Unlinked before unlocking: a supervisor that opened it meanwhile sees it unlinked
        // after its flock and starts over on a new file.
        drop(file);
        match self.dir.remove_if_empty() {
            Ok(true) => {}
            Ok(false) => tracing::warn!(dir = %self.dir.path.display(),
                "the run directory is not empty; leaving it"),
            Err(e) => tracing::warn!(error = %e, "could not remove the run directory"),
        }
    }
}

/// The pid of the supervisor that holds `prefix` (its lock file, in the owner-only run directory),
/// for tools that must tell the supervisor's node from one that only takes its name. `None` when
/// no supervisor runs there or the file cannot be read.
pub fn supervisor_pid(prefix: &str) -> Option<u32> {
    let dir = RunDir::open(prefix).ok().flatten()?;
    let text = dir.read(LOCK_FILE).ok().flatten()?;
    serde_json::from_slice::<Holder>(&text).ok().map(|h| h.pid)
}

/// The refusal for a prefix whose lock file `fd` someone else holds.
fn busy(prefix: &str, fd: OwnedFd) -> RunDirError {
    let mut text = Vec::new();
    let _ = std::fs::File::from(fd).take(4096).read_to_end(&mut text);
    let holder = serde_json::from_slice::<Holder>(&text).ok();
    RunDirError::Busy {
        prefix: prefix.to_owned(),
        by: holder
            .as_ref()
            .map_or("another supervisor".into(), |h| h.by.clone()),
        pid: holder
            .as_ref()
            .map_or("unknown".into(), |h| h.pid.to_string()),
        since: holder.map_or("an unknown time".into(), |h| utc(h.since_unix_s)),
    }
}

/// A holder as `srs up (pid N) since T`.
fn describe(holder: Option<Holder>) -> String {
    match holder {
        Some(h) => format!("{} (pid {}) since {}", h.by, h.pid, utc(h.since_unix_s)),
        None => "a supervisor that left no record".into(),
    }
}

/// Seconds since the epoch as `YYYY-MM-DDTHH:MM:SSZ`.
pub fn utc(secs: u64) -> String {
    // Days to civil date (H. Hinnant's algorithm), valid for any date after 1970.
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// Whoever runs a prefix, in the lock file: the program and its subcommand (`srs up`).
pub fn this_command() -> String {
    let mut args = std::env::args();
    let prog = args
        .next()
        .map(|a| {
            Path::new(&a)
                .file_name()
                .map_or(a.clone(), |f| f.to_string_lossy().into_owned())
        })
        .unwrap_or_else(|| "?".into());
    match args.next() {
        Some(sub) if !sub.starts_with('-') && sub.len() < 32 => format!("{prog} {sub}"),
        _ => prog,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::{MetadataExt, PermissionsExt, symlink};

    fn prefix(tag: &str) -> String {
        format!("rundir_{tag}_{}_", std::process::id())
    }

    /// Removes a directory tree (a test's run directory) whatever happened.
    struct Gone(PathBuf);
    impl Drop for Gone {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// The guard of the run directory of `p`.
    fn gone(p: &str) -> Gone {
        Gone(run_dir_path(p).unwrap())
    }

    #[test]
    fn civil_time() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_797_500_000), "2026-12-17T09:33:20Z");
        assert_eq!(utc(4_107_542_399), "2100-02-28T23:59:59Z");
    }

    #[test]
    fn created_owner_only_whatever_the_umask() {
        let p = prefix("umask");
        let _g = gone(&p);
        // SAFETY: umask only changes this process's file creation mask.
        let old = unsafe { libc::umask(0) };
        let d = RunDir::create(&p);
        unsafe { libc::umask(old) };
        let d = d.unwrap();
        let m = std::fs::symlink_metadata(d.path()).unwrap();
        assert_eq!(m.mode() & 0o7777, 0o700);
        assert_eq!(m.uid(), euid());
        d.write("a.json", b"1").unwrap();
        let f = std::fs::symlink_metadata(d.path().join("a.json")).unwrap();
        assert_eq!(f.mode() & 0o777, 0o600);
        assert_eq!(d.read("a.json").unwrap().as_deref(), Some(&b"1"[..]));
        assert!(d.remove_files() == ["a.json"]);
        assert!(d.remove_if_empty().unwrap());
    }

    #[test]
    fn unsafe_directories_and_files_are_refused() {
        let p = prefix("unsafe");
        let _g = gone(&p);
        let d = RunDir::create(&p).unwrap();
        let path = d.path().to_owned();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = RunDir::create(&p).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "run directory {}: it is group- or world-writable (mode 0777, want 0700); refusing to use it",
                path.display()
            )
        );
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        // Merely readable by others: made owner-only again.
        RunDir::create(&p).unwrap();
        assert_eq!(
            std::fs::metadata(&path).unwrap().mode() & 0o777,
            0o700,
            "mode restored"
        );

        // Reads take only a regular file, never through a symlink, within the size limit.
        let target = std::env::temp_dir().join(format!("{p}target"));
        std::fs::write(&target, b"{}").unwrap();
        symlink(&target, path.join("link.json")).unwrap();
        let e = d.read("link.json").unwrap_err().to_string();
        assert!(
            e.ends_with("link.json: it is a symlink; refusing to read it"),
            "{e}"
        );
        std::fs::write(
            path.join("big.json"),
            vec![b' '; MAX_FILE_SIZE as usize + 1],
        )
        .unwrap();
        let e = d.read("big.json").unwrap_err().to_string();
        assert!(
            e.contains("is 1048577 bytes, the limit is 1048576 bytes"),
            "{e}"
        );
        std::fs::create_dir(path.join("sub")).unwrap();
        let e = d.read("sub").unwrap_err().to_string();
        assert!(e.contains("not a regular file"), "{e}");
        // Only regular files are removed: the symlink and the directory stay, the target too.
        assert_eq!(d.remove_files(), ["big.json"]);
        assert!(path.join("sub").is_dir() && target.is_file());
        let _ = std::fs::remove_file(&target);

        // A run directory that is a symlink is not followed.
        drop(d);
        std::fs::remove_dir_all(&path).unwrap();
        let elsewhere = std::env::temp_dir().join(format!("{p}elsewhere"));
        std::fs::create_dir_all(&elsewhere).unwrap();
        symlink(&elsewhere, &path).unwrap();
        let e = RunDir::create(&p).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "run directory {}: it is a symlink; refusing to use it",
                path.display()
            )
        );
        std::fs::remove_file(&path).unwrap();
        std::fs::remove_dir_all(&elsewhere).unwrap();
    }

    #[test]
    fn a_directory_of_another_user_is_refused() {
        if euid() != 0 {
            // Only root can give a directory away; CI runs as root.
            eprintln!("skipped: needs root to chown");
            return;
        }
        let p = prefix("owner");
        let _g = gone(&p);
        let d = RunDir::create(&p).unwrap();
        std::os::unix::fs::chown(d.path(), Some(65534), None).unwrap();
        let e = RunDir::create(&p).unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "run directory {}: it is owned by uid 65534, not by this user (uid 0); refusing to use it",
                d.path().display()
            )
        );
    }

    /// A user without an `XDG_RUNTIME_DIR` of their own (nor root) gets `$TMPDIR/srs-<uid>`,
    /// created 0700; one planted there first by another user is refused. In a child process
    /// run as uid 65534.
    #[test]
    fn a_user_without_a_runtime_dir_uses_tmpdir_and_refuses_a_planted_one() {
        const CHILD: &str = "SRS_RUNDIR_CHILD";
        if let Ok(p) = std::env::var(CHILD) {
            println!("BASE {}", run_base().display());
            match RunDir::create(&p) {
                Ok(d) => {
                    d.write("x.json", b"1").unwrap();
                    println!("CREATED {}", d.path().display());
                }
                Err(e) => println!("REFUSED {e}"),
            }
            return;
        }
        if euid() != 0 {
            eprintln!("skipped: needs root to run a child as another user");
            return;
        }
        let p = prefix("nobody");
        // A sticky, world-writable TMPDIR, like /tmp.
        let tmp = std::env::temp_dir().join(format!("{p}tmp"));
        let _g = Gone(tmp.clone());
        std::fs::create_dir_all(&tmp).unwrap();
        std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o1777)).unwrap();
        let child = |tag: &str, xdg: Option<&Path>| {
            use std::os::unix::process::CommandExt;
            let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
            match xdg {
                Some(x) => cmd.env("XDG_RUNTIME_DIR", x),
                None => cmd.env_remove("XDG_RUNTIME_DIR"),
            };
            let out = cmd
                .args([
                    "rundir::tests::a_user_without_a_runtime_dir_uses_tmpdir_and_refuses_a_planted_one",
                    "--exact",
                    "--nocapture",
                ])
                .env(CHILD, &p)
                .env("TMPDIR", &tmp)
                .uid(65534)
                .gid(65534)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout).into_owned();
            assert!(
                out.status.success(),
                "{tag}: {text}{}",
                String::from_utf8_lossy(&out.stderr)
            );
            text
        };
        let base = tmp.join("srs-65534");
        // Not its own XDG_RUNTIME_DIR (root's, 0700, as after `sudo -E`): ignored.
        let roots = std::env::temp_dir().join(format!("{p}xdg"));
        let _r = Gone(roots.clone());
        std::fs::create_dir_all(&roots).unwrap();
        std::fs::set_permissions(&roots, std::fs::Permissions::from_mode(0o700)).unwrap();
        let text = child("fresh", Some(&roots));
        assert!(
            text.contains(&format!("BASE {}\n", base.display())),
            "{text}"
        );
        assert!(
            text.contains(&format!("CREATED {}\n", base.join(&p).display())),
            "{text}"
        );
        for d in [&base, &base.join(&p)] {
            let m = std::fs::symlink_metadata(d).unwrap();
            assert_eq!(
                (m.uid(), m.mode() & 0o7777),
                (65534, 0o700),
                "{}",
                d.display()
            );
        }
        // Another user (root, here) made srs-65534 first.
        std::fs::remove_dir_all(&base).unwrap();
        std::fs::create_dir(&base).unwrap();
        std::fs::set_permissions(&base, std::fs::Permissions::from_mode(0o755)).unwrap();
        let text = child("planted", None);
        let want = format!(
            "REFUSED run directory {}: it is owned by uid 0, not by this user (uid 65534); refusing to use it",
            base.display()
        );
        assert!(text.contains(&want), "{text}");
        assert_eq!(std::fs::read_dir(&base).unwrap().count(), 0);
    }

    #[test]
    fn one_holder_per_prefix() {
        let p = prefix("lock");
        let _g = gone(&p);
        let lock = PrefixLock::acquire(&p, "srs up").unwrap();
        let e = PrefixLock::acquire(&p, "srs up").unwrap_err().to_string();
        let want = format!(
            "prefix {p:?} is already run by srs up (pid {}) since ",
            std::process::id()
        );
        assert!(e.starts_with(&want), "{e}");
        assert_eq!(lock.inherited(), None);
        lock.dir().write("controller-0.json", b"{}").unwrap();
        let path = lock.dir().path().to_owned();
        lock.release();
        assert!(!path.exists(), "run directory left");
        // Free again. A lock file nobody holds was left by a holder that died: named.
        let d = RunDir::create(&p).unwrap();
        d.write(LOCK_FILE, br#"{"pid":1,"since_unix_s":0,"by":"srs up"}"#)
            .unwrap();
        let lock = PrefixLock::acquire(&p, "srs navigate").unwrap();
        assert_eq!(
            lock.inherited(),
            Some("srs up (pid 1) since 1970-01-01T00:00:00Z")
        );
        let e = PrefixLock::acquire(&p, "srs up").unwrap_err().to_string();
        assert!(e.contains("already run by srs navigate (pid "), "{e}");
    }
}
