//! A pipeline as systemd units (`srs systemd install`, deploy/systemd/README.md): one
//! `srs-<role>.service` per role under `srs.target`, generated from the pipeline file (its
//! roles, binaries, args, configs, `depends_on` and `[supervision]`), then installed with
//! real paths where systemd reads units.
//!
//! A unit is first rendered with placeholders (`@BIN@`, `@SHARE@`, `@PREFIX@`, `@WANTEDBY@`):
//! that text is the template (deploy/systemd/ holds those of deploy/pipelines/systemd.toml),
//! which [`install`] checks (every binary and file it names exists) and fills in.
//!
//! The mapping: `depends_on` → `Wants=` + `After=` (a unit starts after its dependencies are
//! ready, `Type=notify`); `max_restarts`/`within_s` → `StartLimitBurst=`/`StartLimitIntervalSec=`;
//! `heartbeat_timeout_s` → `WatchdogSec=`; `ready_timeout` → `TimeoutStartSec=`; `restart =
//! "temporary"` → `Restart=no`, otherwise `Restart=on-failure`. Alternatives are not rendered
//! (a drop-in swaps them). Roles with `{vars}` other than `{pipeline_dir}` and `{prefix}` in
//! their args (those `srs navigate` or `srs loadtest` fill in) are refused.

use crate::pipeline::{Pipeline, RestartPolicy, RoleSpec};
use anyhow::{Context, Result, bail};
use std::path::{Component, Path, PathBuf};

/// The target every role unit is part of.
pub const TARGET: &str = "srs.target";

/// The pipeline installed by default, relative to the share directory.
pub const DEFAULT_PIPELINE: &str = "pipelines/systemd.toml";

/// The unit of role `role`: named after the role, not its binary, so an implementation can be
/// swapped with a drop-in.
pub fn unit_name(role: &str) -> String {
    format!("srs-{role}.service")
}

/// `2s`, `500ms`: seconds as systemd reads a time span.
fn span(s: f64) -> String {
    if s.fract() == 0.0 {
        format!("{}s", s as u64)
    } else {
        format!("{}ms", (s * 1e3).round() as u64)
    }
}

/// `a/b/../c` → `a/c`, without touching the file system (the path need not exist here).
fn normalise(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir if out.file_name().is_some() => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// `path` as a unit writes it: `@SHARE@/<rel>` inside `share`, else absolute.
fn in_share(path: &Path, share: &Path) -> String {
    let path = normalise(path);
    match path.strip_prefix(share) {
        Ok(rel) if rel.as_os_str().is_empty() => "@SHARE@".into(),
        Ok(rel) => format!("@SHARE@/{}", rel.display()),
        Err(_) => path.display().to_string(),
    }
}

/// The templates of `pipeline` (its `base_dir` and `share` canonical): `srs.target` first,
/// then one unit per role in start order, as `(file name, text)`.
pub fn templates(pipeline: &Pipeline, file: &Path, share: &Path) -> Result<Vec<(String, String)>> {
    let order = pipeline.start_order()?;
    let base = normalise(&pipeline.base_dir);
    let from = in_share(file, share).replace("@SHARE@", "deploy");
    let names: Vec<&str> = order
        .iter()
        .map(|&i| pipeline.roles[i].name.as_str())
        .collect();
    let mut units = vec![(
        TARGET.to_owned(),
        format!(
            "# The SRS pipeline {name:?} under systemd: one unit per role (srs-*.service), all \
             PartOf this\n# target, so `systemctl start|stop|restart srs.target` acts on the \
             whole pipeline, like `srs up`.\n# Generated from {from} by `srs systemd install`\n# \
             (deploy/systemd/README.md), which fills in the @…@ paths.\n[Unit]\n\
             Description=SRS base station pipeline ({roles})\n\
             Documentation=file://@SHARE@/systemd/README.md\n\n[Install]\nWantedBy=@WANTEDBY@\n",
            name = pipeline.name,
            roles = names.join(", "),
        ),
    )];
    for &i in &order {
        let r = &pipeline.roles[i];
        units.push((
            unit_name(&r.name),
            role_unit(pipeline, r, &base, share, &from)?,
        ));
    }
    Ok(units)
}

fn role_unit(p: &Pipeline, r: &RoleSpec, base: &Path, share: &Path, from: &str) -> Result<String> {
    let sup = &p.supervision;
    let pipeline_dir = in_share(base, share);
    let binary = Path::new(&r.binary);
    let binary = if binary.components().count() == 1 {
        format!("@BIN@/{}", r.binary)
    } else {
        in_share(&base.join(binary), share)
    };
    let mut exec = vec![binary, "--prefix".into(), "@PREFIX@".into()];
    if let Some(k) = r.snake {
        exec.extend(["--snake".into(), k.to_string()]);
    }
    for a in &r.args {
        let a = a
            .replace("{pipeline_dir}", &pipeline_dir)
            .replace("{prefix}", "@PREFIX@");
        if let Some(open) = a.find('{')
            && let Some(len) = a[open..].find('}')
        {
            bail!(
                "pipeline {:?}: role {:?}: argument {a:?} has {}, which only the command that \
                 runs this pipeline fills in (a unit has {{pipeline_dir}} and {{prefix}})",
                p.name,
                r.name,
                &a[open..=open + len]
            );
        }
        // `@SHARE@/pipelines/../scenarios/x` → `@SHARE@/scenarios/x`.
        let a = match a.strip_prefix("@SHARE@") {
            Some(rest) if rest.is_empty() || rest.starts_with('/') => {
                in_share(&share.join(rest.trim_start_matches('/')), share)
            }
            _ => a,
        };
        exec.push(a);
    }
    if let Some(c) = &r.config {
        exec.extend(["--config".into(), in_share(&base.join(c), share)]);
    }
    let implementation = if r.implementation() == r.binary {
        String::new()
    } else {
        format!(", implementation {}", r.implementation())
    };
    let mut u = format!(
        "# Role `{role}` of pipeline {name:?} ({binary}{implementation}).\n\
         # Generated from {from} by `srs systemd install`\n# (deploy/systemd/README.md), \
         which fills in the @…@ paths.\n[Unit]\nDescription=SRS {role} role ({binary})\n\
         Documentation=file://@SHARE@/systemd/README.md\nPartOf={TARGET}\n",
        role = r.name,
        name = p.name,
        binary = r.binary,
    );
    if !r.depends_on.is_empty() {
        let deps: Vec<String> = r.depends_on.iter().map(|d| unit_name(d)).collect();
        let quoted: Vec<String> = r.depends_on.iter().map(|d| format!("{d:?}")).collect();
        u.push_str(&format!(
            "# depends_on = [{}]\nWants={}\nAfter={}\n",
            quoted.join(", "),
            deps.join(" "),
            deps.join(" ")
        ));
    }
    let restart = match r.restart {
        RestartPolicy::Temporary => "no",
        RestartPolicy::Permanent | RestartPolicy::Transient => "on-failure",
    };
    u.push_str(&format!(
        "# The first start and {max} restarts in {within}, then the role stays failed: the \
         pipeline's\n# [supervision] (max_restarts = {max}, within_s = {within_s}).\n\
         StartLimitIntervalSec={within}\nStartLimitBurst={burst}\n\n[Service]\n\
         # The runtime (shared/runtime/src/shell.rs) sends READY=1 with its first Ready \
         heartbeat, so\n# roles ordered After= this one start only once it is up, as `srs up` \
         gates on readiness.\nType=notify\nNotifyAccess=main\nExecStart={exec}\n\
         Environment=RUST_LOG=info\n\
         # WATCHDOG=1 comes with every 10 Hz heartbeat: {watchdog} of silence is a hung role \
         (the\n# pipeline's heartbeat_timeout_s).\nWatchdogSec={watchdog}\n\
         TimeoutStartSec={ready}\nTimeoutStopSec=3s\nRestart={restart}\nRestartSec=200ms\n\
         # iceoryx2 shared memory is shared with the other roles and the tools: never remove \
         it here.\nRemoveIPC=no\n\n[Install]\nWantedBy={TARGET}\n",
        max = sup.max_restarts,
        within = span(sup.within_s),
        within_s = sup.within_s,
        burst = sup.max_restarts + 1,
        exec = exec.join(" "),
        watchdog = span(sup.heartbeat_timeout_s),
        ready = span(r.ready_timeout),
    ));
    Ok(u)
}

/// The arguments of a unit's `ExecStart=` lines that start with `prefix` (`@BIN@/`,
/// `@SHARE@/`), without it.
pub fn referenced<'a>(template: &'a str, prefix: &'a str) -> impl Iterator<Item = &'a str> + 'a {
    template
        .lines()
        .filter_map(|l| l.trim().strip_prefix("ExecStart="))
        .flat_map(str::split_whitespace)
        .filter_map(move |w| w.strip_prefix(prefix))
}

/// Fills in the placeholders; one left without a value is an error (systemd would read it as
/// a literal path).
pub fn render(template: &str, vars: &[(&str, String)]) -> Result<String> {
    let mut text = template.to_owned();
    for (key, value) in vars {
        text = text.replace(key, value);
    }
    for (i, _) in text.match_indices('@') {
        let rest = &text[i + 1..];
        if let Some(end) = rest.find('@') {
            let name = &rest[..end];
            if !name.is_empty() && name.bytes().all(|b| b.is_ascii_uppercase() || b == b'_') {
                bail!("unit template placeholder @{name}@ has no value");
            }
        }
    }
    Ok(text)
}

/// A path as it can stand in a unit file unquoted: systemd splits `ExecStart=` at whitespace
/// and expands `%` and `$`, so such paths are refused rather than half-escaped.
pub fn unit_path(p: &Path) -> Result<String> {
    let s = p
        .to_str()
        .with_context(|| format!("{} is not valid UTF-8", p.display()))?;
    if let Some(c) = s
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || "\"'\\%$;".contains(*c))
    {
        bail!(
            "{s}: a path in a systemd unit may not contain {c:?} here; use a directory without it"
        );
    }
    Ok(s.to_owned())
}

/// Where and what to install.
#[derive(Debug, Clone)]
pub struct InstallOptions {
    /// Where the units go.
    pub dest: PathBuf,
    /// Directory of the role binaries.
    pub bin: PathBuf,
    /// Directory with scenarios/ and config/.
    pub share: PathBuf,
    /// The pipeline file; `None`: [`DEFAULT_PIPELINE`] in `share`.
    pub pipeline: Option<PathBuf>,
    /// The iceoryx2 prefix.
    pub prefix: String,
    /// Units for the user's service manager (`default.target`) instead of the system's.
    pub user: bool,
}

/// What an install wrote.
#[derive(Debug)]
pub struct Installed {
    pub dest: PathBuf,
    pub bin: PathBuf,
    pub share: PathBuf,
    pub pipeline: PathBuf,
    /// The unit files, `srs.target` first.
    pub units: Vec<PathBuf>,
}

/// Renders every unit of the pipeline and writes it to the destination, plus
/// `srs.target.wants/` links for the roles (what `systemctl enable` would make), so that
/// starting the target starts them all. Checks every binary and file the units reference
/// before writing anything.
pub fn install(o: &InstallOptions) -> Result<Installed> {
    let bin = std::fs::canonicalize(&o.bin)
        .with_context(|| format!("bin directory {}", o.bin.display()))?;
    let share = std::fs::canonicalize(&o.share)
        .with_context(|| format!("share directory {}", o.share.display()))?;
    srs_runtime::validate_prefix(&o.prefix)?;
    let file = o
        .pipeline
        .clone()
        .unwrap_or_else(|| share.join(DEFAULT_PIPELINE));
    let file =
        std::fs::canonicalize(&file).with_context(|| format!("pipeline {}", file.display()))?;
    let pipeline = Pipeline::load(&file)?;
    let templates = templates(&pipeline, &file, &share)?;
    let vars = [
        ("@BIN@", unit_path(&bin)?),
        ("@SHARE@", unit_path(&share)?),
        ("@PREFIX@", o.prefix.clone()),
        (
            "@WANTEDBY@",
            if o.user {
                "default.target"
            } else {
                "multi-user.target"
            }
            .to_owned(),
        ),
    ];
    for (name, template) in &templates {
        for b in referenced(template, "@BIN@/") {
            let p = bin.join(b);
            if !is_executable(&p) {
                bail!(
                    "{name} runs {}, which is not an executable file (build it with \
                     `cargo build --release --workspace`, or pass --bin DIR)",
                    p.display()
                );
            }
        }
        for f in referenced(template, "@SHARE@/") {
            let p = share.join(f);
            if !p.is_file() {
                bail!(
                    "{name} reads {}, which does not exist (pass --share DIR: the directory \
                     with scenarios/ and config/)",
                    p.display()
                );
            }
        }
    }
    let rendered = templates
        .iter()
        .map(|(name, template)| Ok((name.clone(), render(template, &vars)?)))
        .collect::<Result<Vec<_>>>()?;

    let dest = &o.dest;
    // Writing /etc/systemd/system is the usual failure: say what to do about it.
    let hint = if o.user {
        ""
    } else {
        " (system units need root; or pass --user)"
    };
    std::fs::create_dir_all(dest).with_context(|| format!("creating {}{hint}", dest.display()))?;
    let wants = dest.join(format!("{TARGET}.wants"));
    std::fs::create_dir_all(&wants).with_context(|| format!("creating {}", wants.display()))?;
    let mut units = Vec::new();
    for (name, text) in rendered {
        let path = dest.join(&name);
        std::fs::write(&path, text).with_context(|| format!("writing {}{hint}", path.display()))?;
        units.push(path);
        if name != TARGET {
            // Relative, so the units still work when DEST is a staging directory copied elsewhere.
            let link = wants.join(&name);
            if link.symlink_metadata().is_ok() {
                std::fs::remove_file(&link)
                    .with_context(|| format!("replacing {}", link.display()))?;
            }
            std::os::unix::fs::symlink(Path::new("..").join(&name), &link)
                .with_context(|| format!("linking {}", link.display()))?;
        }
    }
    Ok(Installed {
        dest: std::fs::canonicalize(dest).unwrap_or_else(|_| dest.clone()),
        bin,
        share,
        pipeline: file,
        units,
    })
}

/// `~/.config/systemd/user` (honouring XDG_CONFIG_HOME, as systemd does) or `/etc/systemd/system`.
pub fn default_dest(user: bool) -> Result<PathBuf> {
    if !user {
        return Ok(PathBuf::from("/etc/systemd/system"));
    }
    let config = match std::env::var_os("XDG_CONFIG_HOME").map(PathBuf::from) {
        Some(c) if c.is_absolute() => c,
        _ => PathBuf::from(
            std::env::var_os("HOME").context("HOME is not set; pass --dest DIR for the units")?,
        )
        .join(".config"),
    };
    Ok(config.join("systemd/user"))
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

#[cfg(test)]
mod tests;
