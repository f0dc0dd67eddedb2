//! `srs systemd install`: renders the unit templates of deploy/systemd (one unit per role under
//! `srs.target`) with real paths and writes them where systemd reads units.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Subcommand)]
pub enum SystemdCmd {
    /// Write srs.target and one unit per role (deploy/systemd) with this install's paths.
    Install(InstallArgs),
}

#[derive(Debug, Clone, Args)]
pub struct InstallArgs {
    /// Where the units go (default: ~/.config/systemd/user with --user, else /etc/systemd/system).
    #[arg(long)]
    pub dest: Option<PathBuf>,
    /// Directory of the role binaries (default: the directory of this `srs`).
    #[arg(long)]
    pub bin: Option<PathBuf>,
    /// Directory with scenarios/ and config/ (default: the repository's deploy directory).
    #[arg(long)]
    pub share: Option<PathBuf>,
    /// iceoryx2 prefix of the pipeline; the tools need the same `--prefix`.
    #[arg(long, default_value = "srs_")]
    pub prefix: String,
    /// Units for the user's service manager (`systemctl --user`) instead of the system's.
    #[arg(long)]
    pub user: bool,
}

/// The templates, in start order; `srs.target` first. Each role unit is named after its role
/// (not its binary) so an implementation can be swapped with a drop-in, as in a pipeline file.
const UNITS: &[(&str, &str)] = &[
    ("srs.target", include_str!("../../systemd/srs.target")),
    (
        "srs-link.service",
        include_str!("../../systemd/srs-link.service"),
    ),
    (
        "srs-sensing.service",
        include_str!("../../systemd/srs-sensing.service"),
    ),
    (
        "srs-planner.service",
        include_str!("../../systemd/srs-planner.service"),
    ),
    (
        "srs-tracker.service",
        include_str!("../../systemd/srs-tracker.service"),
    ),
    (
        "srs-controller.service",
        include_str!("../../systemd/srs-controller.service"),
    ),
];

const TARGET: &str = "srs.target";

pub fn run(cmd: &SystemdCmd) -> Result<()> {
    match cmd {
        SystemdCmd::Install(a) => {
            let done = install(a)?;
            print_next_steps(a, &done);
            Ok(())
        }
    }
}

/// What an install wrote.
#[derive(Debug)]
pub struct Installed {
    pub dest: PathBuf,
    pub bin: PathBuf,
    pub share: PathBuf,
    /// The unit files, `srs.target` first.
    pub units: Vec<PathBuf>,
}

/// Renders every unit and writes it to the destination, plus `srs.target.wants/` links for the
/// roles (what `systemctl enable` would make), so that starting the target starts them all.
/// Checks every binary and file the units reference before writing anything.
pub fn install(a: &InstallArgs) -> Result<Installed> {
    let bin = match &a.bin {
        Some(b) => b.clone(),
        None => std::env::current_exe()
            .context("locating the srs executable")?
            .parent()
            .map(Path::to_owned)
            .unwrap_or_default(),
    };
    let bin =
        std::fs::canonicalize(&bin).with_context(|| format!("bin directory {}", bin.display()))?;
    let share = match &a.share {
        Some(s) => s.clone(),
        None => {
            let marker = crate::repo_file("deploy/systemd/srs.target");
            let Some(deploy) = marker
                .is_file()
                .then(|| marker.parent()?.parent())
                .flatten()
            else {
                bail!(
                    "cannot find the repository's deploy directory (no deploy/systemd/srs.target \
                     in the working directory or beside the srs executable); pass --share DIR"
                );
            };
            deploy.to_owned()
        }
    };
    let share = std::fs::canonicalize(&share)
        .with_context(|| format!("share directory {}", share.display()))?;
    check_prefix(&a.prefix)?;
    let vars = [
        ("@BIN@", unit_path(&bin)?),
        ("@SHARE@", unit_path(&share)?),
        ("@PREFIX@", a.prefix.clone()),
        (
            "@WANTEDBY@",
            if a.user {
                "default.target"
            } else {
                "multi-user.target"
            }
            .to_owned(),
        ),
    ];
    for (name, template) in UNITS {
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

    let rendered = UNITS
        .iter()
        .map(|(name, template)| Ok((*name, render(template, &vars)?)))
        .collect::<Result<Vec<_>>>()?;

    let dest = match &a.dest {
        Some(d) => d.clone(),
        None => default_dest(a.user)?,
    };
    // Writing /etc/systemd/system is the usual failure: say what to do about it.
    let hint = if a.user {
        ""
    } else {
        " (system units need root; or pass --user)"
    };
    std::fs::create_dir_all(&dest).with_context(|| format!("creating {}{hint}", dest.display()))?;
    let wants = dest.join(format!("{TARGET}.wants"));
    std::fs::create_dir_all(&wants).with_context(|| format!("creating {}", wants.display()))?;
    let mut units = Vec::new();
    for (name, text) in rendered {
        let path = dest.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}{hint}", path.display()))?;
        units.push(path);
        if name != TARGET {
            // Relative, so the units still work when DEST is a staging directory copied elsewhere.
            let link = wants.join(name);
            if link.symlink_metadata().is_ok() {
                std::fs::remove_file(&link)
                    .with_context(|| format!("replacing {}", link.display()))?;
            }
            std::os::unix::fs::symlink(Path::new("..").join(name), &link)
                .with_context(|| format!("linking {}", link.display()))?;
        }
    }
    Ok(Installed {
        dest: std::fs::canonicalize(&dest).unwrap_or(dest),
        bin,
        share,
        units,
    })
}

fn print_next_steps(a: &InstallArgs, done: &Installed) {
    let (ctl, journal) = if a.user {
        ("systemctl --user", "journalctl --user")
    } else {
        ("systemctl", "journalctl")
    };
    println!(
        "srs systemd install: wrote {} units to {}",
        done.units.len(),
        done.dest.display()
    );
    for u in &done.units {
        println!("  {}", u.file_name().unwrap_or_default().to_string_lossy());
    }
    println!(
        "binaries from {}, scenarios and config from {}, prefix {}",
        done.bin.display(),
        done.share.display(),
        a.prefix
    );
    if let Ok(std_dest) = default_dest(a.user)
        && std::fs::canonicalize(&std_dest).ok().as_ref() != Some(&done.dest)
    {
        println!(
            "note: systemd reads {} units from {}; copy the files (and {TARGET}.wants/) there",
            if a.user { "user" } else { "system" },
            std_dest.display()
        );
    }
    println!("next:");
    println!("  {ctl} daemon-reload && {ctl} start {TARGET}");
    println!("  {ctl} status {TARGET} 'srs-*'");
    println!("  {journal} -u 'srs-*' -f");
    println!(
        "  srs nodes --prefix {}   # the roles, as with `srs up`",
        a.prefix
    );
    if a.user {
        println!(
            "  loginctl enable-linger   # keep the pipeline (and its shared memory) after logout"
        );
    }
}

/// `~/.config/systemd/user` (honouring XDG_CONFIG_HOME, as systemd does) or `/etc/systemd/system`.
fn default_dest(user: bool) -> Result<PathBuf> {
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

/// The arguments of the template's `ExecStart=` lines that start with `prefix` (`@BIN@/`,
/// `@SHARE@/`), without it.
fn referenced<'a>(template: &'a str, prefix: &'a str) -> impl Iterator<Item = &'a str> + 'a {
    template
        .lines()
        .filter_map(|l| l.trim().strip_prefix("ExecStart="))
        .flat_map(str::split_whitespace)
        .filter_map(move |w| w.strip_prefix(prefix))
}

fn render(template: &str, vars: &[(&str, String)]) -> Result<String> {
    let mut text = template.to_owned();
    for (key, value) in vars {
        text = text.replace(key, value);
    }
    // A placeholder without a value would reach systemd as a literal path.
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

/// A path as it can stand in a unit file unquoted: systemd splits `ExecStart=` at whitespace and
/// expands `%` and `$`, so such paths are refused rather than half-escaped.
fn unit_path(p: &Path) -> Result<String> {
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

fn check_prefix(prefix: &str) -> Result<()> {
    // The same rules as every other place a prefix reaches the file system.
    srs_runtime::validate_prefix(prefix)?;
    Ok(())
}

fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    /// `target/<profile>/`: the test binary lives in its `deps/`.
    fn bin_dir() -> PathBuf {
        let exe = std::env::current_exe().unwrap();
        exe.parent().and_then(Path::parent).unwrap().to_owned()
    }

    /// The role binaries the units run, built if missing (`cargo test -p srs` builds only `srs`).
    fn role_binaries() -> PathBuf {
        let dir = bin_dir();
        let names: Vec<&str> = UNITS
            .iter()
            .flat_map(|(_, t)| referenced(t, "@BIN@/"))
            .collect();
        if names.iter().any(|n| !dir.join(n).is_file()) {
            let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
            let mut cmd = Command::new(cargo);
            cmd.args(["build", "--workspace", "--bins"])
                .current_dir(env!("CARGO_MANIFEST_DIR"));
            if dir.file_name().is_some_and(|n| n == "release") {
                cmd.arg("--release");
            }
            assert!(
                cmd.status().expect("running cargo build").success(),
                "cargo build --workspace --bins failed"
            );
        }
        dir
    }

    fn share_dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
    }

    /// A fresh temporary directory, removed when dropped (also when the test fails).
    struct Scratch(PathBuf);

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn scratch(tag: &str) -> Scratch {
        let d = std::env::temp_dir().join(format!("srs-systemd-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    fn args(dest: &Path, bin: &Path, user: bool) -> InstallArgs {
        InstallArgs {
            dest: Some(dest.to_owned()),
            bin: Some(bin.to_owned()),
            share: Some(share_dir()),
            prefix: "srs_".into(),
            user,
        }
    }

    fn unit(name: &str) -> &'static str {
        UNITS.iter().find(|(n, _)| *n == name).unwrap().1
    }

    fn directive<'a>(text: &'a str, key: &str) -> Vec<&'a str> {
        text.lines()
            .filter_map(|l| l.trim().strip_prefix(key)?.strip_prefix('='))
            .flat_map(str::split_whitespace)
            .collect()
    }

    /// Renders all units (system and user flavour) with the real binaries and runs
    /// `systemd-analyze verify` on them; any complaint about one of our units fails.
    #[test]
    fn systemd_units_pass_systemd_analyze_verify() {
        let bin = role_binaries();
        let scratch = scratch("verify");
        let root = &scratch.0;
        for user in [false, true] {
            let dest = root.join(if user { "user" } else { "system" });
            let done = install(&args(&dest, &bin, user)).unwrap();
            assert_eq!(done.units.len(), UNITS.len());
            for (name, _) in UNITS.iter().filter(|(n, _)| *n != TARGET) {
                let link = dest.join(format!("{TARGET}.wants")).join(name);
                assert!(
                    link.is_file(),
                    "{} does not lead to the unit",
                    link.display()
                );
            }
            let mut cmd = Command::new("systemd-analyze");
            if user {
                // The user manager needs a runtime directory; a test one is enough for verify.
                let rt = root.join("runtime");
                std::fs::create_dir_all(&rt).unwrap();
                std::fs::set_permissions(&rt, std::os::unix::fs::PermissionsExt::from_mode(0o700))
                    .unwrap();
                cmd.env("XDG_RUNTIME_DIR", &rt).arg("--user");
            }
            // No man pages or generators in a container; exit status only for the units named.
            cmd.args([
                "--man=no",
                "--generators=no",
                "--recursive-errors=no",
                "verify",
            ])
            .args(&done.units)
            .env_remove("SYSTEMD_LOG_LEVEL")
            .env("SYSTEMD_COLORS", "0");
            let out = match cmd.output() {
                Ok(o) => o,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                    println!("skipped: systemd-analyze not found");
                    return;
                }
                Err(e) => panic!("running systemd-analyze: {e}"),
            };
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            let dest_s = done.dest.to_string_lossy().into_owned();
            let ours: Vec<&str> = text
                .lines()
                .filter(|l| l.contains(&dest_s) || UNITS.iter().any(|(n, _)| l.contains(n)))
                .collect();
            let mode = if user { "--user" } else { "system" };
            println!("systemd-analyze verify ({mode}): {}", out.status);
            print!("{text}");
            assert!(
                out.status.success() && ours.is_empty(),
                "systemd-analyze verify ({mode}) of {dest_s}: {}\n{text}",
                out.status
            );
        }
    }

    /// The units run the shipped pipelines: same binaries, same --config, and After=/Wants= for
    /// every depends_on.
    #[test]
    fn systemd_units_match_the_pipelines() {
        let sim = srs_supervisor::Pipeline::load(&share_dir().join("pipelines/sim.toml")).unwrap();
        let nav =
            srs_supervisor::Pipeline::load(&share_dir().join("pipelines/navigate.toml")).unwrap();
        for (pipeline, check_config) in [(&sim, true), (&nav, false)] {
            for role in &pipeline.roles {
                let name = format!("srs-{}.service", role.name);
                let text = unit(&name);
                let run: Vec<&str> = referenced(text, "@BIN@/").collect();
                assert_eq!(run, [role.binary.as_str()], "{name} vs {}", pipeline.name);
                for dep in &role.depends_on {
                    let dep = format!("srs-{dep}.service");
                    assert!(directive(text, "After").contains(&dep.as_str()), "{name}");
                    assert!(directive(text, "Wants").contains(&dep.as_str()), "{name}");
                }
                if check_config {
                    let exec = directive(text, "ExecStart");
                    let cfg = exec
                        .iter()
                        .position(|w| *w == "--config")
                        .map(|i| exec[i + 1].replace("@SHARE@/", "../"));
                    let want = role
                        .config
                        .as_ref()
                        .map(|c| c.to_string_lossy().into_owned());
                    assert_eq!(cfg, want, "{name}: --config vs {}", pipeline.name);
                }
                for key in ["PartOf", "WantedBy"] {
                    assert_eq!(directive(text, key), [TARGET], "{name}: {key}");
                }
            }
        }
    }

    #[test]
    fn systemd_install_refuses_a_missing_binary() {
        let scratch = scratch("missing");
        let root = &scratch.0;
        let empty = root.join("bin");
        std::fs::create_dir_all(&empty).unwrap();
        let err = install(&args(&root.join("units"), &empty, true)).unwrap_err();
        let msg = format!("{err:#}");
        let missing = std::fs::canonicalize(&empty).unwrap().join("srs-sim");
        assert!(msg.contains(&*missing.to_string_lossy()), "{msg}");
        assert!(
            !root.join("units").exists(),
            "nothing is written after a failed check"
        );
    }

    #[test]
    fn systemd_render_leaves_no_placeholder() {
        let vars = [("@BIN@", "/b".to_owned())];
        assert!(render("ExecStart=@BIN@/x --a @SHARE@/y", &vars).is_err());
        assert_eq!(
            render("ExecStart=@BIN@/x", &vars).unwrap(),
            "ExecStart=/b/x"
        );
        assert!(unit_path(Path::new("/a b")).is_err());
        assert!(unit_path(Path::new("/opt/srs%i")).is_err());
        assert!(check_prefix("srs_").is_ok() && check_prefix("a/b").is_err());
    }
}
