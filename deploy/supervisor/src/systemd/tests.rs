use super::*;
use std::process::Command;

/// `target/<profile>/`: the test binary lives in its `deps/`.
fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    exe.parent().and_then(Path::parent).unwrap().to_owned()
}

fn share_dir() -> PathBuf {
    std::fs::canonicalize(Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).unwrap()
}

/// The templates of the default pipeline, as the checked-in deploy/systemd/ files must be.
fn shipped() -> Vec<(String, String)> {
    let share = share_dir();
    let file = share.join(DEFAULT_PIPELINE);
    templates(&Pipeline::load(&file).unwrap(), &file, &share).unwrap()
}

/// The role binaries the units run, built if missing (`cargo test -p srs-supervisor` builds
/// none of them).
fn role_binaries() -> PathBuf {
    let dir = bin_dir();
    let units = shipped();
    let names: Vec<&str> = units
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

fn options(dest: &Path, bin: &Path, user: bool) -> InstallOptions {
    InstallOptions {
        dest: dest.to_owned(),
        bin: bin.to_owned(),
        share: share_dir(),
        pipeline: None,
        prefix: "srs_".into(),
        user,
    }
}

fn directive<'a>(text: &'a str, key: &str) -> Vec<&'a str> {
    text.lines()
        .filter_map(|l| l.trim().strip_prefix(key)?.strip_prefix('='))
        .flat_map(str::split_whitespace)
        .collect()
}

/// deploy/systemd/ holds exactly what the renderer makes of deploy/pipelines/systemd.toml.
#[test]
fn the_checked_in_units_are_generated() {
    let dir = share_dir().join("systemd");
    let units = shipped();
    for (name, text) in &units {
        let file = std::fs::read_to_string(dir.join(name))
            .unwrap_or_else(|e| panic!("deploy/systemd/{name}: {e}"));
        assert_eq!(
            &file, text,
            "deploy/systemd/{name} is not what `srs systemd install` renders from \
             {DEFAULT_PIPELINE}: regenerate it (SRS_WRITE_UNITS=1 cargo test -p srs-supervisor \
             the_checked_in_units)"
        );
    }
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".service") || n.ends_with(".target"))
        .collect();
    on_disk.sort();
    let mut want: Vec<String> = units.iter().map(|(n, _)| n.clone()).collect();
    want.sort();
    assert_eq!(
        on_disk, want,
        "units in deploy/systemd/ that the pipeline has no role for"
    );
}

/// Regenerates deploy/systemd/ when SRS_WRITE_UNITS is set (then the test above holds).
#[test]
fn write_units_when_asked() {
    if std::env::var_os("SRS_WRITE_UNITS").is_none() {
        return;
    }
    for (name, text) in shipped() {
        std::fs::write(share_dir().join("systemd").join(name), text).unwrap();
    }
}

/// Renders all units (system and user flavour) with the real binaries and runs
/// `systemd-analyze verify` on them; any complaint about one of our units fails.
#[test]
fn systemd_units_pass_systemd_analyze_verify() {
    let bin = role_binaries();
    let scratch = scratch("verify");
    let root = &scratch.0;
    let units = shipped();
    for user in [false, true] {
        let dest = root.join(if user { "user" } else { "system" });
        let done = install(&options(&dest, &bin, user)).unwrap();
        assert_eq!(done.units.len(), units.len());
        for (name, _) in units.iter().filter(|(n, _)| n != TARGET) {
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
            .filter(|l| l.contains(&dest_s) || units.iter().any(|(n, _)| l.contains(n.as_str())))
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
    let units = shipped();
    let unit = |name: &str| -> &str { &units.iter().find(|(n, _)| n == name).unwrap().1 };
    let sim = Pipeline::load(&share_dir().join("pipelines/sim.toml")).unwrap();
    let nav = Pipeline::load(&share_dir().join("pipelines/navigate.toml")).unwrap();
    for (pipeline, check_config) in [(&sim, true), (&nav, false)] {
        for role in &pipeline.roles {
            let name = unit_name(&role.name);
            let text = unit(&name);
            let run: Vec<&str> = referenced(text, "@BIN@/").collect();
            assert_eq!(run, [role.binary.as_str()], "{name} vs {}", pipeline.name);
            for dep in &role.depends_on {
                let dep = unit_name(dep);
                assert!(directive(text, "After").contains(&dep.as_str()), "{name}");
                assert!(directive(text, "Wants").contains(&dep.as_str()), "{name}");
            }
            let exec = directive(text, "ExecStart");
            if check_config {
                let cfg = exec
                    .iter()
                    .position(|w| *w == "--config")
                    .map(|i| exec[i + 1].replace("@SHARE@/", "../"));
                let want = role
                    .config
                    .as_ref()
                    .map(|c| c.to_string_lossy().into_owned());
                assert_eq!(cfg, want, "{name}: --config vs {}", pipeline.name);
                let scenario = exec.iter().position(|w| *w == "--scenario");
                if let Some(i) = scenario {
                    assert_eq!(exec[i + 1], "@SHARE@/scenarios/ilc-straight.toml");
                }
            }
            for key in ["PartOf", "WantedBy"] {
                assert_eq!(directive(text, key), [TARGET], "{name}: {key}");
            }
            // The hardening and supervision lines of every unit.
            for (key, want) in [
                ("Type", "notify"),
                ("NotifyAccess", "main"),
                ("WatchdogSec", "2s"),
                ("TimeoutStartSec", "10s"),
                ("TimeoutStopSec", "3s"),
                ("Restart", "on-failure"),
                ("RestartSec", "200ms"),
                ("RemoveIPC", "no"),
                ("StartLimitIntervalSec", "30s"),
                ("StartLimitBurst", "6"),
            ] {
                assert_eq!(directive(text, key), [want], "{name}: {key}");
            }
            assert_eq!(&exec[1..3], ["--prefix", "@PREFIX@"], "{name}");
        }
    }
}

#[test]
fn systemd_install_refuses_a_missing_binary() {
    let scratch = scratch("missing");
    let root = &scratch.0;
    let empty = root.join("bin");
    std::fs::create_dir_all(&empty).unwrap();
    let err = install(&options(&root.join("units"), &empty, true)).unwrap_err();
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
    assert!(srs_runtime::validate_prefix("srs_").is_ok());
    assert!(srs_runtime::validate_prefix("a/b").is_err());
}

/// Any pipeline renders: its snake, its supervision, a temporary role; a variable only a
/// command fills in is refused, naming the role.
#[test]
fn units_follow_the_pipeline() {
    let share = share_dir();
    let file = share.join("pipelines/loadgen.toml");
    let mut p = Pipeline::load(&file).unwrap();
    p.supervision.heartbeat_timeout_s = 0.5;
    p.roles[1].snake = Some(3);
    p.roles[1].restart = RestartPolicy::Temporary;
    let units = templates(&p, &file, &share).unwrap();
    let names: Vec<&str> = units.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [TARGET, "srs-link.service", "srs-controller.service"]
    );
    let c = &units[2].1;
    assert!(
        c.contains("ExecStart=@BIN@/srs-loadgen --prefix @PREFIX@ --snake 3 echo\n"),
        "{c}"
    );
    assert!(
        c.contains("WatchdogSec=500ms\n") && c.contains("Restart=no\n"),
        "{c}"
    );
    assert!(
        c.contains("Generated from deploy/pipelines/loadgen.toml"),
        "{c}"
    );
    let nav = share.join("pipelines/navigate.toml");
    let e = templates(&Pipeline::load(&nav).unwrap(), &nav, &share)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("role \"link\"") && e.contains("{scenario}"),
        "{e}"
    );
}
