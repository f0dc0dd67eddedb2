//! Reading input files with a size limit, refused before anything is parsed.
//!
//! Scenario, pipeline and role config files are small hand-written TOML; a file of tens of MB is
//! a mistake or an attack, and a TOML parser holds many times the file's size in memory. This
//! lives here, in the crate every loader already depends on (the scenario crate has no runtime
//! dependency), rather than in a crate of its own that eight manifests would have to name.

use std::io::Read;
use std::path::{Path, PathBuf};

/// The limit for scenario, pipeline and config files: 1 MiB.
pub const INPUT_LIMIT: u64 = 1 << 20;

/// An input file that could not be read, or was too large to read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    // The cause is in the message, not a `#[source]`: loaders print it with `{}`, and a chain
    // printer (anyhow's `{:#}`) would show it twice.
    #[error("reading {}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// `size` is the file's length, or `None` when it grew past the limit while being read (or
    /// is a pipe or device without a length).
    #[error("{} is {}; {what} files are limited to {}", path.display(),
        size.map_or_else(|| format!("over {}", human(*limit)), human), human(*limit))]
    TooLarge {
        path: PathBuf,
        what: &'static str,
        size: Option<u64>,
        limit: u64,
    },
    #[error("{} is not UTF-8 text: {error}", path.display())]
    NotText {
        path: PathBuf,
        error: std::string::FromUtf8Error,
    },
}

/// Reads `path` as text if it holds at most `limit` bytes. `what` names the kind of file in the
/// refusal ("scenario" → "scenario files are limited to 1 MiB"). The length is checked first,
/// then at most `limit + 1` bytes are read, so a file that grows meanwhile, a FIFO or a device
/// cannot get more than that into memory either.
pub fn read_limited(path: &Path, what: &'static str, limit: u64) -> Result<String, ReadError> {
    let io = |error| ReadError::Io {
        path: path.to_owned(),
        error,
    };
    let too_large = |size| ReadError::TooLarge {
        path: path.to_owned(),
        what,
        size,
        limit,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let meta = file.metadata().map_err(io)?;
    if meta.is_file() && meta.len() > limit {
        return Err(too_large(Some(meta.len())));
    }
    let mut bytes = Vec::with_capacity(if meta.is_file() {
        meta.len() as usize
    } else {
        0
    });
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(None));
    }
    String::from_utf8(bytes).map_err(|error| ReadError::NotText {
        path: path.to_owned(),
        error,
    })
}

/// Reads an input file (scenario, pipeline, config) with the [`INPUT_LIMIT`].
pub fn read_input(path: &Path, what: &'static str) -> Result<String, ReadError> {
    read_limited(path, what, INPUT_LIMIT)
}

/// `1 MiB`, `52.4 MiB`, `3.0 KiB`, `17 bytes`.
fn human(n: u64) -> String {
    const KIB: u64 = 1 << 10;
    const MIB: u64 = 1 << 20;
    match n {
        n if n >= MIB && n % MIB == 0 => format!("{} MiB", n / MIB),
        n if n >= MIB => format!("{:.1} MiB", n as f64 / MIB as f64),
        n if n >= KIB && n % KIB == 0 => format!("{} KiB", n / KIB),
        n if n >= KIB => format!("{:.1} KiB", n as f64 / KIB as f64),
        n => format!("{n} bytes"),
    }
}

/// The identity of an input file a run was started with (a scenario, a role's config): its name
/// as given and an FNV-1a hash of its content. A checkpoint carries it so a restarted role
/// resumes only the run it belongs to; it identifies, it does not authenticate (the run
/// directory's ownership does that).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileId {
    /// The file as given (empty: none, the built-in defaults).
    pub name: String,
    /// `fnv1a64:<16 hex digits>` of the file's content.
    pub hash: String,
}

impl FileId {
    /// The identity of the file `name` of these bytes.
    pub fn of_file(name: &str, content: &[u8]) -> Self {
        use std::hash::Hasher as _;
        let mut h = fnv::FnvHasher::default();
        h.write(content);
        Self {
            name: name.to_owned(),
            hash: format!("fnv1a64:{:016x}", h.finish()),
        }
    }

    /// No file: the built-in defaults.
    pub fn builtin() -> Self {
        Self::of_file("", b"")
    }
}

impl std::fmt::Display for FileId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.name.is_empty() {
            write!(f, "built-in ({})", self.hash)
        } else {
            write!(f, "{:?} ({})", self.name, self.hash)
        }
    }
}

/// A versioned file of another version than the one expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("version {found}, expected {expected}")]
pub struct VersionError {
    /// The version the file has, as written (`missing` when it has none).
    pub found: String,
    pub expected: u32,
}

/// Whether the JSON object `value` says `"version": expected`; otherwise the version it has
/// (`"missing"` when none), for the refusal. A versioned file is checked for its version before
/// its fields are parsed: another version may have other fields.
pub fn check_version(value: &serde_json::Value, expected: u32) -> Result<(), VersionError> {
    let found = match value.get("version") {
        Some(v) if v.as_u64() == Some(u64::from(expected)) => return Ok(()),
        Some(v) => v.to_string(),
        None => "missing".into(),
    };
    Err(VersionError { found, expected })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn another_version_is_refused_naming_both() {
        assert_eq!(check_version(&serde_json::json!({"version": 2}), 2), Ok(()));
        let e = check_version(&serde_json::json!({"version": 3}), 2).unwrap_err();
        assert_eq!(e.found, "3");
        assert_eq!(e.to_string(), "version 3, expected 2");
        let e = check_version(&serde_json::json!({"state": {}}), 2).unwrap_err();
        assert_eq!(e.found, "missing");
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("srs-files-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_file_over_the_limit_is_refused_naming_file_size_and_limit() {
        let dir = temp("big");
        let p = dir.join("x.toml");
        // Sparse: the length is what counts, and nothing of it is read.
        let f = std::fs::File::create(&p).unwrap();
        f.set_len((52.4 * 1048576.0) as u64).unwrap();
        let e = read_input(&p, "scenario").unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "{} is 52.4 MiB; scenario files are limited to 1 MiB",
                p.display()
            )
        );
        std::fs::write(&p, vec![b'#'; INPUT_LIMIT as usize]).unwrap();
        assert_eq!(read_input(&p, "scenario").unwrap().len(), 1 << 20);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_device_without_a_length_is_cut_at_the_limit() {
        // /dev/zero reports length 0 and never ends: only the bounded read stops it.
        let e = read_limited(Path::new("/dev/zero"), "config", 4096).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero is over 4 KiB; config files are limited to 4 KiB"
        );
    }

    #[test]
    fn missing_and_binary_files_name_the_file() {
        let dir = temp("bad");
        let missing = dir.join("nope.toml");
        let e = read_input(&missing, "pipeline").unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("reading {}: ", missing.display())),
            "{e}"
        );
        let bin = dir.join("bin.toml");
        std::fs::write(&bin, [0xff, 0xfe]).unwrap();
        let e = read_input(&bin, "pipeline").unwrap_err().to_string();
        assert!(e.contains("bin.toml is not UTF-8"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sizes_read_as_people_write_them() {
        assert_eq!(human(17), "17 bytes");
        assert_eq!(human(3 * 1024), "3 KiB");
        assert_eq!(human(1536), "1.5 KiB");
        assert_eq!(human(1 << 20), "1 MiB");
        assert_eq!(human(2 * (1 << 20) + 1), "2.0 MiB");
    }
}
