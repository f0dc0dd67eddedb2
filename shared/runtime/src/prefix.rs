//! What an iceoryx2 `global.prefix` may be. The prefix starts the name of every file a pipeline
//! makes in `/dev/shm` and `/tmp/iceoryx2`, and names the pipeline's run directory
//! (`<run base>/srs/<prefix>`), so it is checked before any of those is touched: `..` as a
//! directory name once removed the parent of the state folder.

use iceoryx2::prelude::{FileName, SemanticString};

/// Longest prefix, in bytes. iceoryx2 allows a file name of 255 bytes and appends a hash and a
/// suffix of up to about 100 bytes to the prefix; 64 leaves room for both.
pub const MAX_PREFIX_LEN: usize = 64;

/// A prefix that is refused, and the rule it breaks.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("prefix {value:?} is not allowed: {rule}")]
pub struct PrefixError {
    /// The refused value.
    pub value: String,
    /// Which rule it breaks.
    pub rule: String,
}

/// Checks a prefix: not empty, not `.` or `..`, no `/` or NUL, at most [`MAX_PREFIX_LEN`]
/// bytes, only ASCII letters, digits, `_`, `-` and `.`, not starting with `-` or `.`, and a
/// valid iceoryx2 file name.
pub fn validate_prefix(prefix: &str) -> Result<(), PrefixError> {
    let refuse = |rule: String| {
        Err(PrefixError {
            value: prefix.to_owned(),
            rule,
        })
    };
    if prefix.is_empty() {
        return refuse("it is empty (every file of a pipeline starts with its prefix)".into());
    }
    if prefix == "." || prefix == ".." {
        return refuse("`.` and `..` name directories, and the prefix names files".into());
    }
    if prefix.contains('/') {
        return refuse("it contains `/`: a prefix is part of one file name, not a path".into());
    }
    if prefix.contains('\0') {
        return refuse("it contains a NUL byte".into());
    }
    if prefix.len() > MAX_PREFIX_LEN {
        return refuse(format!(
            "it is {} bytes long, at most {MAX_PREFIX_LEN} are allowed",
            prefix.len()
        ));
    }
    if let Some(c) = prefix
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || "_-.".contains(*c)))
    {
        return refuse(format!(
            "it contains {c:?}; use ASCII letters, digits, `_`, `-` and `.` only"
        ));
    }
    if let Some(c @ ('-' | '.')) = prefix.chars().next() {
        return refuse(format!(
            "it starts with {c:?} (an option to a child process, or a hidden file)"
        ));
    }
    // iceoryx2's own rules (the ones above are stricter; this keeps them in step).
    if let Err(e) = FileName::new(prefix.as_bytes()) {
        return refuse(format!("iceoryx2 refuses it as a file name ({e:?})"));
    }
    Ok(())
}

/// [`validate_prefix`] as a clap `value_parser`, so `--prefix` and `SRS_PREFIX` both pass it.
pub fn parse_prefix(s: &str) -> Result<String, PrefixError> {
    validate_prefix(s).map(|()| s.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_prefixes_are_refused_with_their_rule() {
        for (p, rule) in [
            ("", "empty"),
            (".", "name directories"),
            ("..", "name directories"),
            ("../../..", "`/`"),
            ("a/b", "`/`"),
            ("a\0b", "NUL"),
            ("a b", "' '"),
            ("a\nb", "'\\n'"),
            ("é", "'é'"),
            ("-rf", "starts with '-'"),
            (".hidden", "starts with '.'"),
        ] {
            let e = validate_prefix(p).unwrap_err();
            assert_eq!(e.value, p);
            let text = e.to_string();
            assert!(
                text.starts_with(&format!("prefix {p:?} is not allowed: ")),
                "{text}"
            );
            assert!(text.contains(rule), "{p:?}: {text}");
        }
        let long = "a".repeat(MAX_PREFIX_LEN + 1);
        assert!(
            validate_prefix(&long)
                .unwrap_err()
                .to_string()
                .contains("65 bytes long, at most 64")
        );
    }

    #[test]
    fn prefixes_in_use_pass() {
        for p in [
            "srs_",
            "e2e_launcher_123_0_",
            "lt_42_3p_",
            "a",
            "x.y-z_",
            "0",
        ] {
            assert_eq!(parse_prefix(p).as_deref(), Ok(p));
        }
        assert!(validate_prefix(&"a".repeat(MAX_PREFIX_LEN)).is_ok());
    }
}
