//! The run's provenance: the `srs.provenance` metadata record the recorder writes at the start
//! of its file (before any chunk, so a file cut short keeps it), from `--meta key=value`
//! pairs given by whoever starts it (the pipeline and scenario files and their hashes) and what
//! the recorder knows itself (version, git revision of the build, host, start time).

/// Name of the metadata record written at the start of every recording.
pub const PROVENANCE_METADATA: &str = "srs.provenance";
/// Longest key of a `--meta` pair, bytes.
pub const MAX_KEY: usize = 64;
/// Longest value of a `--meta` pair, bytes.
pub const MAX_VALUE: usize = 1024;
/// Most `--meta` pairs one recording takes.
pub const MAX_ENTRIES: usize = 64;
/// Keys the recorder sets itself; a `--meta` naming one is refused.
pub const RECORDER_KEYS: &[&str] = &[
    "srs_version",
    "git_revision",
    "host",
    "start_time",
    "start_unix_ns",
    "file",
    "continues",
];

/// Parses and checks one `key=value`: the key 1 to [`MAX_KEY`] ASCII letters, digits, `_`,
/// `.` or `-`, not one of [`RECORDER_KEYS`]; the value at most [`MAX_VALUE`] bytes without
/// control characters.
pub fn parse_meta(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{:?}: expected key=value", clip(s)))?;
    if k.is_empty()
        || k.len() > MAX_KEY
        || !k
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_.-".contains(&b))
    {
        return Err(format!(
            "key {:?}: 1 to {MAX_KEY} ASCII letters, digits, _, . or -",
            clip(k)
        ));
    }
    if RECORDER_KEYS.contains(&k) {
        return Err(format!("key {k:?} is set by the recorder itself"));
    }
    if v.len() > MAX_VALUE {
        return Err(format!(
            "{k}: a value of {} bytes, at most {MAX_VALUE}",
            v.len()
        ));
    }
    if v.chars().any(char::is_control) {
        return Err(format!("{k}: the value has a control character"));
    }
    Ok((k.to_owned(), v.to_owned()))
}

/// `s` made a valid value: control characters escaped (`\n`, `\u{1b}`), cut to [`MAX_VALUE`]
/// bytes on a character boundary (for a path or a name taken from outside).
pub fn clean_value(s: &str) -> String {
    let mut out = String::new();
    for c in s.chars() {
        let piece: String = if c.is_control() {
            c.escape_default().collect()
        } else {
            c.into()
        };
        if out.len() + piece.len() > MAX_VALUE {
            break;
        }
        out.push_str(&piece);
    }
    out
}

fn clip(s: &str) -> String {
    s.chars().take(80).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meta_pairs_are_checked() {
        assert_eq!(
            parse_meta("pipeline=deploy/pipelines/sim.toml"),
            Ok(("pipeline".into(), "deploy/pipelines/sim.toml".into()))
        );
        assert_eq!(parse_meta("note="), Ok(("note".into(), String::new())));
        assert_eq!(parse_meta("a=b=c"), Ok(("a".into(), "b=c".into())));
        for bad in [
            "novalue",
            "=x",
            "sp ace=x",
            "git_revision=abc",
            "k=a\nb",
            "k=\u{1b}[31m",
            "k=\u{7f}",
        ] {
            assert!(parse_meta(bad).is_err(), "{bad:?} accepted");
        }
        assert!(parse_meta(&format!("{}=x", "k".repeat(MAX_KEY + 1))).is_err());
        assert!(parse_meta(&format!("k={}", "v".repeat(MAX_VALUE + 1))).is_err());
        assert!(parse_meta(&format!("k={}", "é".repeat(MAX_VALUE / 2))).is_ok());
    }

    #[test]
    fn cleaned_values_always_parse() {
        for raw in [
            "out/a\nb.mcap",
            "\u{1b}[31mred",
            &"é".repeat(2 * MAX_VALUE),
            &"\n".repeat(MAX_VALUE),
        ] {
            let v = clean_value(raw);
            assert!(v.len() <= MAX_VALUE, "{}", v.len());
            assert_eq!(parse_meta(&format!("k={v}")), Ok(("k".into(), v.clone())));
        }
        assert_eq!(clean_value("a\nb"), "a\\nb");
    }
}
