//! The supervisor of the shipped sim pipeline under `srs up`, driven from the CLI: `srs ps`,
//! a live swap of the controller (ILC → PID → ILC) while the snake keeps moving, clear refusals,
//! a frozen role found by its silent heartbeat and restarted, and the intensity limit: a role
//! that keeps dying is given up, the controller is held, the sim vents (safe state) until
//! `srs start`.

use srs_e2e::*;
use std::path::Path;
use std::time::Duration;

fn srs_ok(prefix: &str, args: &[&str]) -> String {
    let out = run(&mut srs(prefix, args), Duration::from_secs(30));
    assert!(
        out.status.success(),
        "srs {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn srs_refused(prefix: &str, args: &[&str]) -> String {
    let out = run(
        srs(prefix, args).env("RUST_BACKTRACE", "0"),
        Duration::from_secs(30),
    );
    assert!(
        !out.status.success(),
        "srs {args:?} should have been refused"
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// `srs ps --json`; `None` while the supervisor is not up (yet).
fn try_ps(prefix: &str) -> Option<serde_json::Value> {
    let out = run(&mut srs(prefix, &["ps", "--json"]), Duration::from_secs(30));
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).expect("ps --json is JSON"))
}

fn ps(prefix: &str) -> serde_json::Value {
    try_ps(prefix).expect("srs ps failed")
}

fn role(ps: &serde_json::Value, name: &str) -> serde_json::Value {
    ps["roles"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["role"] == name)
        .unwrap_or_else(|| panic!("no role {name} in {ps}"))
        .clone()
}

/// Waits until `role` is ready with implementation `implementation` and a pid other than `not`.
fn wait_ready(prefix: &str, name: &str, implementation: &str, not: u64) -> serde_json::Value {
    wait_for(Duration::from_secs(20), || {
        let r = role(&try_ps(prefix)?, name);
        (r["state"] == "ready"
            && r["implementation"] == implementation
            && r["pid"].as_u64().is_some_and(|p| p != not))
        .then_some(r)
    })
    .unwrap_or_else(|| {
        panic!(
            "{name} never became ready as {implementation}: {}",
            ps(prefix)
        )
    })
}

fn distance(a: &serde_json::Value, b: &serde_json::Value) -> f64 {
    let (pa, pb) = (&a["pose"], &b["pose"]);
    let d = |i: usize| pb[i].as_f64().unwrap() - pa[i].as_f64().unwrap();
    (d(0).powi(2) + d(1).powi(2)).sqrt()
}

#[test]
fn supervisor_swaps_restarts_and_holds_the_safe_state() {
    let prefix = unique_prefix("sup");
    let pipeline = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/pipelines/sim.toml")
        .canonicalize()
        .unwrap();
    let launcher = launch(&pipeline, &prefix, &[]);
    let ilc = wait_ready(&prefix, "controller", "ilc", 0);
    wait_ready(&prefix, "sensing", "srs-sensing", 0);
    let p = ps(&prefix);
    assert_eq!(p["pipeline"], "sim");
    assert!(p["safe_state"].is_null(), "{p}");
    assert_eq!(
        role(&p, "controller")["implementations"],
        serde_json::json!(["ilc", "pid"])
    );

    // Live swap: the PID takes over, the ILC goes, the snake keeps moving.
    let before = last(&prefix, "state");
    let said = srs_ok(&prefix, &["swap", "controller", "pid"]);
    assert!(said.contains("ilc → pid"), "{said}");
    let pid = wait_ready(&prefix, "controller", "pid", ilc["pid"].as_u64().unwrap());
    let cmd = wait_for(Duration::from_secs(10), || {
        try_last(&prefix, "command").filter(|c| c["controller"] != 1)
    })
    .expect("no command from the PID controller");
    assert_eq!(cmd["enable"], true, "{cmd}");
    std::thread::sleep(Duration::from_secs(3));
    let after = last(&prefix, "state");
    assert!(
        distance(&before, &after) > 0.05,
        "the snake stopped across the swap: {before} → {after}"
    );

    // Refusals name what was wrong.
    let e = srs_refused(&prefix, &["swap", "controller", "nope"]);
    assert!(
        e.contains("no implementation \"nope\"") && e.contains("ilc"),
        "{e}"
    );
    let e = srs_refused(&prefix, &["restart", "bogus"]);
    assert!(
        e.contains("unknown role \"bogus\"") && e.contains("sensing"),
        "{e}"
    );
    let e = srs_refused(&prefix, &["swap", "controller", "pid"]);
    assert!(e.contains("already runs pid"), "{e}");

    // Back to the ILC.
    let said = srs_ok(&prefix, &["swap", "controller", "ilc"]);
    assert!(said.contains("pid → ilc"), "{said}");
    let ilc = wait_ready(&prefix, "controller", "ilc", pid["pid"].as_u64().unwrap());

    // A frozen role keeps its node but falls silent: killed and restarted.
    let sensing = role(&ps(&prefix), "sensing");
    let frozen = sensing["pid"].as_u64().unwrap();
    signal(frozen as u32, libc::SIGSTOP);
    let back = wait_ready(&prefix, "sensing", "srs-sensing", frozen);
    assert_eq!(back["restarts"], 1, "{back}");

    // The intensity limit: the sixth death within 30 s gives the controller up.
    let mut victim = ilc["pid"].as_u64().unwrap();
    for _ in 0..5 {
        signal(victim as u32, libc::SIGKILL);
        victim = wait_ready(&prefix, "controller", "ilc", victim)["pid"]
            .as_u64()
            .unwrap();
    }
    signal(victim as u32, libc::SIGKILL);
    let safe = wait_for(Duration::from_secs(10), || {
        let p = ps(&prefix);
        (!p["safe_state"].is_null()).then_some(p)
    })
    .expect("no safe state after the sixth death");
    assert!(
        safe["safe_state"].as_str().unwrap().contains("controller"),
        "{safe}"
    );
    assert_eq!(role(&safe, "controller")["state"], "failed", "{safe}");
    // No commands: the sim's dead man vents the snake.
    let vented = wait_for(Duration::from_secs(5), || {
        try_last(&prefix, "telemetry").filter(|t| t["vented"] == true)
    });
    assert!(vented.is_some(), "the link never vented in the safe state");
    let said = srs_ok(&prefix, &["start", "controller"]);
    assert!(said.contains("starting ilc"), "{said}");
    wait_ready(&prefix, "controller", "ilc", victim);
    assert!(ps(&prefix)["safe_state"].is_null());

    stop_cleanly(launcher, &prefix);
}

/// Ctrl-C: the supervisor stops with success and leaves nothing of the prefix.
fn stop_cleanly(mut launcher: Proc, prefix: &str) {
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success(), "{status}");
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "{left:?}");
}

/// A private copy of srs-loadgen (a role binary a test may delete or make non-executable, as a
/// redeploy would) in `dir`.
fn copy_of_loadgen(dir: &Path) -> std::path::PathBuf {
    let copy = dir.join("srs-loadgen-copy");
    std::fs::copy(bin("srs-loadgen"), &copy).expect("copying srs-loadgen");
    copy
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).expect("chmod");
}

/// Waits until `srs ps` shows `name` given up and the pipeline in the safe state.
fn wait_given_up(prefix: &str, name: &str) -> serde_json::Value {
    wait_for(Duration::from_secs(20), || {
        let p = try_ps(prefix)?;
        (role(&p, name)["state"] == "failed" && !p["safe_state"].is_null()).then_some(p)
    })
    .unwrap_or_else(|| panic!("{name} was never given up: {:?}", try_ps(prefix)))
}

#[test]
fn a_binary_gone_at_restart_is_a_failed_restart_not_a_dead_pipeline() {
    let prefix = unique_prefix("redeploy");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let copy = copy_of_loadgen(&dir);
    let pipeline = loadgen_pipeline("redeploy")
        .role(echo_role("controller", &copy.display().to_string()))
        .supervision("max_restarts", "2")
        .supervision("within_s", "60")
        .write(&dir);
    let mut launcher = launch(&pipeline, &prefix, &[]);
    let link = wait_ready(&prefix, "link", "loadgen", 0);
    let mut victim = wait_ready(&prefix, "controller", "echo", 0)["pid"]
        .as_u64()
        .unwrap();

    // Deleted mid-redeploy, then chmod -x: each time the restarts fail, are counted and backed
    // off, the role is given up (safe state) with the path and the OS error, and the supervisor
    // and the link run on; once the binary is back, `srs start` brings the role back.
    for (break_it, os_error) in [
        (
            Box::new(|| std::fs::remove_file(&copy).unwrap()) as Box<dyn Fn()>,
            "No such file or directory",
        ),
        (Box::new(|| set_mode(&copy, 0o644)), "Permission denied"),
    ] {
        break_it();
        signal(victim as u32, libc::SIGKILL);
        let p = wait_given_up(&prefix, "controller");
        let c = role(&p, "controller");
        let reason = c["reason"].as_str().unwrap_or_default();
        assert!(
            reason.contains("given up after 3 restarts") && reason.contains("limit 2 within 60 s"),
            "{p}"
        );
        let last = c["last_exit"].as_str().unwrap_or_default();
        assert!(
            last.contains(&copy.display().to_string()) && last.contains(os_error),
            "the failed start does not name the binary and the OS error: {p}"
        );
        assert!(
            p["safe_state"]
                .as_str()
                .is_some_and(|s| s.starts_with("role controller given up after 3 restarts")),
            "{p}"
        );
        assert_eq!(
            role(&p, "link")["pid"],
            link["pid"],
            "the link was stopped: {p}"
        );
        assert_eq!(role(&p, "link")["state"], "ready", "{p}");
        assert!(
            launcher.child.try_wait().unwrap().is_none(),
            "the supervisor exited"
        );

        std::fs::copy(bin("srs-loadgen"), &copy).unwrap();
        set_mode(&copy, 0o755);
        let said = srs_ok(&prefix, &["start", "controller"]);
        assert!(said.contains("starting echo"), "{said}");
        victim = wait_ready(&prefix, "controller", "echo", victim)["pid"]
            .as_u64()
            .unwrap();
        assert!(ps(&prefix)["safe_state"].is_null());
    }

    stop_cleanly(launcher, &prefix);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_role_that_cannot_start_at_all_is_given_up_alone() {
    let prefix = unique_prefix("nostart");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let copy = copy_of_loadgen(&dir);
    // There, so the pipeline loads, but not executable: the very first start fails.
    set_mode(&copy, 0o644);
    // No controller: nothing else is held by the safe state.
    let pipeline = loadgen_pipeline("nostart")
        .role(echo_role("tracker", &copy.display().to_string()))
        .supervision("max_restarts", "1")
        .write(&dir);
    let mut launcher = launch(&pipeline, &prefix, &[]);
    let p = wait_given_up(&prefix, "tracker");
    let last = role(&p, "tracker")["last_exit"]
        .as_str()
        .unwrap_or_default()
        .to_owned();
    assert!(last.contains("Permission denied (os error 13)"), "{p}");
    wait_ready(&prefix, "link", "loadgen", 0);
    assert!(
        launcher.child.try_wait().unwrap().is_none(),
        "the supervisor exited"
    );
    stop_cleanly(launcher, &prefix);
    let _ = std::fs::remove_dir_all(&dir);
}
