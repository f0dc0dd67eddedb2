//! The launcher with a two-process pipeline: heartbeats and messages flow, a SIGKILLed role is
//! restarted and publishes again, and Ctrl-C leaves no process and no shared memory behind.

use srs_e2e::*;
use std::process::Command;
use std::time::Duration;

/// Heartbeats seen for a while: (role, pid, state).
fn heartbeats(prefix: &str) -> Vec<(String, u64, String)> {
    let out = run(
        &mut srs(
            prefix,
            &["echo", "heartbeat", "--json", "-n", "12", "--timeout", "3"],
        ),
        Duration::from_secs(20),
    );
    json_lines(&out)
        .iter()
        .map(|v| {
            (
                v["role"].as_str().unwrap_or("").to_owned(),
                v["pid"].as_u64().unwrap_or(0),
                v["state"].as_str().unwrap_or("").to_owned(),
            )
        })
        .collect()
}

fn ready_pid(hbs: &[(String, u64, String)], role: &str) -> Option<u64> {
    hbs.iter()
        .rev()
        .find(|(r, _, s)| r == role && s == "ready")
        .map(|(_, p, _)| *p)
}

fn command_seqs(prefix: &str, n: &str) -> Vec<u64> {
    let out = run(
        &mut srs(
            prefix,
            &["echo", "command", "--json", "-n", n, "--timeout", "10"],
        ),
        Duration::from_secs(20),
    );
    json_lines(&out)
        .iter()
        .map(|v| v["header"]["seq"].as_u64().unwrap())
        .collect()
}

#[test]
fn pipeline_runs_restarts_and_cleans_up() {
    let guard = PrefixGuard::new("launcher");
    let prefix = guard.prefix.clone();
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = srs_e2e::loadgen_pipeline("e2e")
        .role(echo_role("controller", "srs-loadgen"))
        .write(&dir);
    let log = std::fs::File::create(dir.join("launcher.log")).unwrap();
    let mut launcher = Proc::spawn(
        "srs up",
        Command::new(bin("srs"))
            .args(["up"])
            .arg(&pipeline)
            .args(["--prefix", &prefix])
            .stdout(log.try_clone().unwrap())
            .stderr(log),
    );

    // Both roles report ready in their heartbeats.
    let (link_pid, controller_pid) = wait_for(Duration::from_secs(30), || {
        let hbs = heartbeats(&prefix);
        Some((ready_pid(&hbs, "link")?, ready_pid(&hbs, "controller")?))
    })
    .expect("link and controller never reported ready");

    // Commands flow with consecutive sequence numbers.
    let seqs = command_seqs(&prefix, "5");
    assert_eq!(seqs.len(), 5);
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "seq not consecutive: {seqs:?}"
    );

    // Telemetry at its rate with no gap.
    let out = run(
        &mut srs(&prefix, &["hz", "telemetry", "--duration", "2", "--json"]),
        Duration::from_secs(20),
    );
    let hz = json_lines(&out).pop().expect("hz summary");
    assert!(hz["messages"].as_u64().unwrap() > 30, "{hz}");
    assert_eq!(hz["lost"], 0, "{hz}");
    let rate = hz["rate_hz"].as_f64().unwrap();
    assert!(
        (30.0..=90.0).contains(&rate),
        "telemetry at {rate} Hz, configured 60: {hz}"
    );

    // SIGKILL the controller: the launcher reaps and restarts it, and it publishes again.
    signal(controller_pid as u32, libc::SIGKILL);
    let new_pid = wait_for(Duration::from_secs(20), || {
        ready_pid(&heartbeats(&prefix), "controller").filter(|p| *p != controller_pid)
    })
    .expect("controller was not restarted");
    let after = command_seqs(&prefix, "3");
    assert_eq!(after.len(), 3);
    assert!(
        after[0] < seqs[0] + 1000 && after.windows(2).all(|w| w[1] == w[0] + 1),
        "restarted controller's seq: {after:?}"
    );
    assert!(
        !process_exists(controller_pid as u32),
        "killed controller still exists (zombie?)"
    );

    // Ctrl-C: everything stops and nothing of the prefix is left.
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop within 15 s");
    assert!(status.success(), "launcher exit: {status}");
    for pid in [link_pid, new_pid] {
        assert!(
            !process_exists(pid as u32),
            "role process {pid} survived the launcher"
        );
    }
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The two-role loadgen pipeline in a fresh directory of its own: (directory, pipeline file).
fn loadgen_pipeline(prefix: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = srs_e2e::loadgen_pipeline("e2e")
        .role(echo_role("controller", "srs-loadgen"))
        .write(&dir);
    (dir, pipeline)
}

/// The pids of both roles once they report ready.
fn ready_roles(prefix: &str) -> [u64; 2] {
    wait_for(Duration::from_secs(30), || {
        let hbs = heartbeats(prefix);
        Some([ready_pid(&hbs, "link")?, ready_pid(&hbs, "controller")?])
    })
    .expect("link and controller never reported ready")
}

/// Reaps `pid` if it has exited (the test is the subreaper of the launcher's orphans).
fn reaped(pid: u64) -> bool {
    let mut status = 0;
    // SAFETY: waiting for one pid without blocking; it is our child once orphaned.
    unsafe { libc::waitpid(pid as i32, &mut status, libc::WNOHANG) == pid as i32 }
}

/// SIGKILLs and reaps the given processes on drop, then removes what the prefix left: a failed
/// assertion still leaves nothing running.
struct Orphans(Vec<u64>, String);

impl Drop for Orphans {
    fn drop(&mut self) {
        for &pid in &self.0 {
            if process_exists(pid as u32) {
                signal(pid as u32, libc::SIGKILL);
                let mut status = 0;
                // SAFETY: reaping a process orphaned to this test.
                unsafe { libc::waitpid(pid as i32, &mut status, 0) };
            }
        }
        srs_runtime::cleanup_prefix(&self.1);
        // The killed supervisor's run directory (its lock file); the next `srs up` of the prefix
        // would clean it (tests/safety.rs), but there is none here.
        let _ = std::fs::remove_dir_all(run_dir(&self.1));
    }
}

#[test]
fn roles_die_with_a_killed_supervisor_even_when_stopped() {
    // Orphans come to this process instead of init (which may never reap them), so that a
    // dead role is seen as gone and its node as dead.
    // SAFETY: a process attribute; no memory is involved.
    assert_eq!(
        unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1) },
        0,
        "PR_SET_CHILD_SUBREAPER"
    );
    let prefix = unique_prefix("orphan");
    let (dir, pipeline) = loadgen_pipeline(&prefix);
    let mut launcher = launch(&pipeline, &prefix, &[]);
    let [link, controller] = ready_roles(&prefix);
    let orphans = Orphans(vec![link, controller], prefix.clone());
    // A frozen role cannot act on a SIGTERM; only a SIGKILL ends it.
    signal(controller as u32, libc::SIGSTOP);
    signal(launcher.pid(), libc::SIGKILL);
    let _ = launcher.child.wait();
    // Reaped by us: each exited (a process that is stopped is not reapable). A pid is reaped
    // once; after that it is no child of ours any more.
    let mut left = orphans.0.clone();
    let gone = wait_for(Duration::from_secs(2), || {
        left.retain(|&p| !reaped(p));
        left.is_empty().then_some(())
    });
    assert!(
        gone.is_some(),
        "roles outlived their SIGKILLed supervisor: {left:?}"
    );
    // Nothing holds the prefix any more: its files can all be removed.
    drop(orphans);
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sighup_and_sigquit_stop_the_pipeline_cleanly() {
    for sig in [libc::SIGHUP, libc::SIGQUIT] {
        let prefix = unique_prefix("hangup");
        let (dir, pipeline) = loadgen_pipeline(&prefix);
        let mut launcher = launch(&pipeline, &prefix, &[]);
        let pids = ready_roles(&prefix);
        signal(launcher.pid(), sig);
        let status = wait_for(Duration::from_secs(15), || {
            launcher.child.try_wait().ok().flatten()
        })
        .unwrap_or_else(|| panic!("srs up ignored signal {sig}"));
        assert!(status.success(), "signal {sig}: srs up ended with {status}");
        for pid in pids {
            assert!(
                !process_exists(pid as u32),
                "signal {sig}: role {pid} survived"
            );
        }
        let left = leftover_files(&prefix);
        assert!(left.is_empty(), "signal {sig}: left {left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `srs ps --json` of a running pipeline, if the supervisor answers.
fn ps_role(prefix: &str, name: &str) -> Option<serde_json::Value> {
    let out = run(&mut srs(prefix, &["ps", "--json"]), Duration::from_secs(30));
    let ps: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    ps["roles"]
        .as_array()?
        .iter()
        .find(|r| r["role"] == name)
        .cloned()
}

#[test]
fn a_role_killed_after_a_healthy_run_restarts_at_once_every_time() {
    let prefix = unique_prefix("backoff");
    let (dir, pipeline) = loadgen_pipeline(&prefix);
    let log = dir.join("pipeline.log");
    let mut launcher = launch_logged(&pipeline, &prefix, &[], &log);
    let mut victim = 0;
    // Three kills, each once the controller has been ready 1.2 s (over the 1 s that makes a run
    // healthy; from the ready heartbeat, not the start: a loaded machine takes a while to get
    // ready) and well within the 5 s after which the old backoff reset.
    for _ in 0..3 {
        victim = wait_for(Duration::from_secs(20), || {
            let r = ps_role(&prefix, "controller")?;
            let pid = r["pid"].as_u64().filter(|&p| p != victim)?;
            (r["state"] == "ready" && r["ready_s"].as_f64()? >= 1.2).then_some(pid)
        })
        .expect("the controller did not come (back) up");
        signal(victim as u32, libc::SIGKILL);
    }
    wait_for(Duration::from_secs(20), || {
        let r = ps_role(&prefix, "controller")?;
        (r["state"] == "ready" && r["pid"].as_u64()? != victim).then_some(())
    })
    .expect("the controller did not come back after the third kill");
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success(), "{status}");
    // The supervisor logs each restart's delay: a crash after a healthy run is no crash loop.
    let text = std::fs::read_to_string(&log).unwrap();
    let delays: Vec<f64> = text
        .lines()
        .filter(|l| l.contains("role=controller") && l.contains("restart_in_ms="))
        .filter_map(|l| field(l, "restart_in_ms"))
        .collect();
    assert_eq!(
        delays,
        [0.0, 0.0, 0.0],
        "restart delays in ms (log {})",
        log.display()
    );
    assert!(leftover_files(&prefix).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
