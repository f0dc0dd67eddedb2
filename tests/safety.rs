//! Run state on a shared PC (issue 16): a prefix is checked before any file is touched, the run
//! directory is owner-only and never reached through a symlink, one supervisor runs a prefix,
//! and what a SIGKILLed supervisor left is cleaned up by the next `srs up` on its prefix.

use srs_e2e::*;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

/// A private `XDG_RUNTIME_DIR` and `TMPDIR` for the `srs up` a test starts: whatever that does
/// to them touches nothing of other runs.
struct Sandbox {
    root: PathBuf,
    xdg: PathBuf,
    tmp: PathBuf,
}

impl Sandbox {
    fn new(tag: &str) -> Self {
        let root = std::env::temp_dir().join(unique_prefix(tag));
        let (xdg, tmp) = (root.join("xdg"), root.join("tmp"));
        for d in [&root, &xdg, &tmp] {
            std::fs::create_dir_all(d).unwrap();
            set_mode(d, 0o700);
        }
        Self { root, xdg, tmp }
    }

    /// `srs up PIPELINE ARGS…` in the sandbox.
    fn up(&self, pipeline: &Path, args: &[&str]) -> Command {
        let mut c = Command::new(bin("srs"));
        c.arg("up")
            .arg(pipeline)
            .args(args)
            .env("XDG_RUNTIME_DIR", &self.xdg)
            .env("TMPDIR", &self.tmp)
            .env_remove("SRS_PREFIX")
            .env("RUST_BACKTRACE", "0");
        c
    }
}

impl Drop for Sandbox {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

fn set_mode(p: &Path, mode: u32) {
    std::fs::set_permissions(p, std::fs::Permissions::from_mode(mode)).unwrap();
}

/// Runs `cmd` (an `srs up` that must be refused) and returns its stderr.
fn refused(cmd: &mut Command) -> String {
    let out = run(cmd, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{cmd:?} was not refused: {err}");
    eprintln!("refused: {}", err.trim());
    err
}

fn write(p: &Path, text: &str) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

/// `..` once removed all of `$TMPDIR`, `.` and an empty `SRS_PREFIX` every pipeline's
/// checkpoints: now each is refused, naming the value and the rule, and nothing is removed.
#[test]
fn a_bad_prefix_is_refused_before_any_file_is_touched() {
    let sb = Sandbox::new("badprefix");
    let pipeline = srs_e2e::loadgen_pipeline("bad")
        .role(echo_role("controller", "srs-loadgen"))
        .write(&sb.root);
    // Where the old state folder was ($TMPDIR/srs-state) and where run state is now.
    std::fs::create_dir_all(sb.xdg.join("srs")).unwrap();
    set_mode(&sb.xdg.join("srs"), 0o700);
    let sentinels = [
        sb.tmp.join("sentinel"),
        sb.tmp.join("srs-state/other_/controller-0.json"),
        sb.xdg.join("sentinel"),
        sb.xdg.join("srs/other_/controller-0.json"),
    ];
    for s in &sentinels {
        write(s, "keep");
    }
    for (args, env, shown) in [
        (&["--prefix", ".."][..], None, ".."),
        (&["--prefix", "."][..], None, "."),
        (&["--prefix", "../../.."][..], None, "../../.."),
        (&["--prefix", "a/../.."][..], None, "a/../.."),
        (&[][..], Some(""), ""),
        (&[][..], Some(".."), ".."),
    ] {
        let mut cmd = sb.up(&pipeline, args);
        if let Some(v) = env {
            cmd.env("SRS_PREFIX", v);
        }
        let err = refused(&mut cmd);
        assert!(
            err.contains(&format!("prefix {shown:?} is not allowed: ")),
            "{args:?} SRS_PREFIX={env:?}: {err}"
        );
        for s in &sentinels {
            assert!(
                s.is_file(),
                "{} was removed by srs up {args:?} SRS_PREFIX={env:?}",
                s.display()
            );
        }
    }
}

/// A run directory (or its base) that is writable by others, owned by another user, or a
/// symlink is refused with its path and the reason, before iceoryx2 is touched.
#[test]
fn an_unsafe_run_directory_is_refused() {
    let sb = Sandbox::new("unsafe");
    let prefix = unique_prefix("unsafe");
    let pipeline = srs_e2e::loadgen_pipeline("unsafe")
        .role(echo_role("controller", "srs-loadgen"))
        .write(&sb.root);
    let base = sb.xdg.join("srs");
    let dir = base.join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    set_mode(&base, 0o700);
    let expect = |what: &Path, problem: &str| {
        let err = refused(&mut sb.up(&pipeline, &["--prefix", &prefix]));
        let want = format!(
            "run directory {}: {problem}; refusing to use it",
            what.display()
        );
        assert!(err.contains(&want), "want {want:?} in {err}");
        assert!(
            leftover_files(&prefix).is_empty(),
            "iceoryx2 was touched: {:?}",
            leftover_files(&prefix)
        );
    };

    set_mode(&dir, 0o777);
    expect(
        &dir,
        "it is group- or world-writable (mode 0777, want 0700)",
    );
    set_mode(&dir, 0o700);
    set_mode(&base, 0o777);
    expect(
        &base,
        "it is group- or world-writable (mode 0777, want 0700)",
    );
    set_mode(&base, 0o700);

    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } == 0 {
        // Only root can give a directory away; CI runs as root.
        std::os::unix::fs::chown(&dir, Some(65534), Some(65534)).unwrap();
        expect(&dir, "it is owned by uid 65534, not by this user (uid 0)");
        std::os::unix::fs::chown(&base, Some(65534), Some(65534)).unwrap();
        expect(&base, "it is owned by uid 65534, not by this user (uid 0)");
        std::os::unix::fs::chown(&base, Some(0), Some(0)).unwrap();
    } else {
        eprintln!("not root: the ownership case is left out");
    }

    std::fs::remove_dir_all(&dir).unwrap();
    let elsewhere = sb.root.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    set_mode(&elsewhere, 0o700);
    std::os::unix::fs::symlink(&elsewhere, &dir).unwrap();
    expect(&dir, "it is a symlink");
    assert_eq!(
        std::fs::read_dir(&elsewhere).unwrap().count(),
        0,
        "written through the symlink"
    );
}

/// Two `srs up` on one prefix once both ran (two sims, two ILCs on one snake); the second is
/// refused with who runs it, and the first keeps running.
#[test]
fn a_second_supervisor_on_a_prefix_is_refused() {
    let guard = PrefixGuard::new("second");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = srs_e2e::loadgen_pipeline("second")
        .role(echo_role("controller", "srs-loadgen"))
        .write(&dir);
    let mut first = launch(&pipeline, &prefix, &[]);
    let pids = wait_for(Duration::from_secs(30), || ready_pids(&prefix))
        .expect("the first pipeline never became ready");
    assert!(run_dir(&prefix).join("supervisor.lock").is_file());

    let err = refused(
        Command::new(bin("srs"))
            .arg("up")
            .arg(&pipeline)
            .args(["--prefix", &prefix])
            .env("RUST_BACKTRACE", "0"),
    );
    let want = format!(
        "prefix {prefix:?} is already run by srs up (pid {}) since 20",
        first.pid()
    );
    assert!(err.contains(&want), "want {want:?} in {err}");

    assert!(
        first.child.try_wait().unwrap().is_none(),
        "the first supervisor stopped"
    );
    assert_eq!(
        ready_pids(&prefix).as_ref(),
        Some(&pids),
        "the first pipeline's roles changed"
    );
    let status = first
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("the first supervisor did not stop");
    assert!(status.success(), "{status}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A SIGKILLed supervisor leaves its checkpoints, its lock file and the prefix's iceoryx2
/// management segment; the next `srs up` on the prefix takes the (released) lock, removes the
/// stale checkpoints before any role starts, and at its end nothing of the prefix is left.
#[test]
fn a_sigkilled_supervisors_leftovers_are_cleaned_by_the_next() {
    let guard = PrefixGuard::new("leftover");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = write_ilc_pipeline(&dir, "leftover");
    let state = run_dir(&prefix);
    let mut first = launch(&pipeline, &prefix, &[]);
    let pids = wait_for(Duration::from_secs(60), || {
        let pids = ready_pids(&prefix)?;
        (state.join("link-sim-0.json").is_file() && state.join("controller-0.json").is_file())
            .then_some(pids)
    })
    .expect("no checkpoints of the sim and the ILC");
    signal(first.pid(), libc::SIGKILL);
    first.child.wait().unwrap();
    wait_for(Duration::from_secs(20), || {
        pids.iter().all(|p| !process_exists(*p)).then_some(())
    })
    .expect("the roles outlived their supervisor");
    let left = leftover_files(&prefix);
    assert!(
        left.iter()
            .any(|p| p.to_string_lossy().ends_with(".global_mgmt")),
        "the killed supervisor left no management segment: {left:?}"
    );
    for f in ["supervisor.lock", "controller-0.json", "link-sim-0.json"] {
        assert!(state.join(f).is_file(), "{f} not left by the killed run");
    }

    let log = dir.join("second.log");
    let mut second = launch_logged(&pipeline, &prefix, &[], &log);
    wait_for(Duration::from_secs(60), || ready_pids(&prefix))
        .expect("the next pipeline never became ready");
    let text = std::fs::read_to_string(&log).unwrap();
    let cleaned = text
        .lines()
        .find(|l| l.contains("removed what an earlier run of this prefix left"))
        .unwrap_or_else(|| panic!("no cleanup at start:\n{text}"));
    assert!(
        cleaned.contains("controller-0.json") && cleaned.contains("link-sim-0.json"),
        "{cleaned}"
    );
    assert!(
        !text.contains("resumed"),
        "a role resumed the killed run's checkpoint:\n{text}"
    );
    let status = second
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("the next supervisor did not stop");
    assert!(status.success(), "{status}");
    let _ = std::fs::remove_dir_all(&dir);
}
