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
    let pipeline = write_loadgen_pipeline(&dir, "e2e");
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
    let left = leftovers(&prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
