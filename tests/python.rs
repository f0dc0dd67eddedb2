//! The Python package (clients/python, in the venv `clients/python/venv.sh` makes) as a peer of
//! the Rust roles: its unit tests, the fig10a course navigated with the Python tracker
//! (`srs navigate --tracker python`), and a live swap of the tracker to Python and back under
//! `srs up` of the shipped navigation pipeline.

use srs_e2e::*;
use srs_msgs::{Heartbeat, Message, RoleState, Steering};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

fn stdout(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn the_package_unit_tests_pass_and_leave_nothing() {
    let guard = PrefixGuard::new("pyunit");
    let out = run(
        Command::new(venv_python())
            .args(["-m", "unittest", "discover", "-v", "-s"])
            .arg(repo().join("clients/python/tests"))
            .env("SRS_TEST_PREFIX", &guard.prefix),
        Duration::from_secs(120),
    );
    assert!(
        out.status.success(),
        "python unit tests failed:\n{}",
        stderr(&out)
    );
    assert!(stderr(&out).contains("OK"), "{}", stderr(&out));
    // Every port and node was released: only the prefix's management segment is left, which
    // the binding cannot remove; the station's tools do once no node is left (as `srs up` does
    // when it stops).
    let left: Vec<PathBuf> = leftover_files(&guard.prefix)
        .into_iter()
        .filter(|p| !p.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "the Python tests left {left:?}");
    srs_runtime::cleanup_prefix(&guard.prefix);
}

/// Every message of `topic` in an MCAP recording, as the payload `M`.
fn recorded<M: Message>(file: &Path, topic: &str) -> Vec<M> {
    let bytes = std::fs::read(file).unwrap();
    let mut found = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != topic {
            continue;
        }
        // The raw payload after the 4-byte CDR encapsulation header (docs/recording.md).
        let body = &m.data[4..];
        assert_eq!(body.len(), size_of::<M>(), "{topic}");
        let mut msg = M::zeroed();
        // SAFETY: Heartbeat and Steering are plain integers, floats and byte arrays (every bit
        // pattern is one), and `body` holds exactly their size.
        unsafe {
            std::ptr::copy_nonoverlapping(
                body.as_ptr(),
                (&mut msg as *mut M).cast::<u8>(),
                body.len(),
            )
        };
        found.push(msg);
    }
    found
}

#[test]
fn fig10a_navigated_with_the_python_tracker_reaches_the_goal() {
    let _ = venv_python();
    let out = std::env::temp_dir().join(unique_prefix("pynav"));
    let result = run(
        Command::new(bin("srs"))
            .current_dir(repo())
            .args(["navigate", "deploy/scenarios/fig10a.toml", "--speed", "4"])
            .args(["--tracker", "python", "--out"])
            .arg(&out),
        Duration::from_secs(240),
    );
    let text = stdout(&result);
    assert!(
        result.status.success(),
        "srs navigate --tracker python failed:\n{text}\n{}",
        stderr(&result)
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["reached"], true, "{s}");
    assert_eq!(s["tracker_status"], "done", "{s}");
    assert_eq!(s["collision_samples"], 0, "{s}");
    assert_eq!(s["restarts"], 0, "{s}");

    // Who tracked: the recording's heartbeats of the tracker role are the Python one's only,
    // ending with its clean stop; its steering is numbered from 1 without a gap.
    let run_file = out.join("run.mcap");
    let beats: Vec<Heartbeat> = recorded::<Heartbeat>(&run_file, "srs/heartbeat")
        .into_iter()
        .filter(|h| h.role.as_str() == "tracker")
        .collect();
    assert!(!beats.is_empty(), "no tracker heartbeat recorded");
    assert!(
        beats.iter().all(|h| h.implementation.as_str() == "python"),
        "{beats:?}"
    );
    let pids: std::collections::BTreeSet<u32> = beats.iter().map(|h| h.pid).collect();
    assert_eq!(pids.len(), 1, "{pids:?}");
    assert_eq!(
        beats.last().unwrap().state(),
        Some(RoleState::Stopping),
        "{:?}",
        beats.last()
    );
    let steering = recorded::<Steering>(&run_file, "srs/0/steering");
    assert!(steering.len() > 100, "{} steering messages", steering.len());
    let first = steering[0].header.seq;
    for (k, st) in steering.iter().enumerate() {
        assert_eq!(st.header.seq, first + k as u64, "steering seq gap at {k}");
    }
    assert!(
        steering
            .iter()
            .any(|st| st.status == srs_msgs::TrackStatus::Done as u8),
        "never done"
    );

    let prefix = banner_prefix(&text);
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_unknown_tracker_is_refused_naming_the_choices() {
    let out = std::env::temp_dir().join(unique_prefix("pynav_bad"));
    let result = run(
        Command::new(bin("srs"))
            .current_dir(repo())
            .args([
                "navigate",
                "deploy/scenarios/fig10a.toml",
                "--tracker",
                "matlab",
            ])
            .arg("--out")
            .arg(&out)
            .env("RUST_BACKTRACE", "0"),
        Duration::from_secs(60),
    );
    let _ = std::fs::remove_dir_all(&out);
    assert!(!result.status.success());
    let e = stderr(&result);
    assert!(
        e.contains("--tracker matlab")
            && e.contains("no implementation \"matlab\"")
            && e.contains("waypoint, python"),
        "{e}"
    );
}

/// The shipped navigation pipeline with the values `srs navigate` fills in (`{scenario}`,
/// `{speed}`, `{tracker_config}`) and its relative paths made absolute, in `dir`.
fn navigate_pipeline(dir: &Path) -> PathBuf {
    let repo = repo();
    let shipped = std::fs::read_to_string(repo.join("deploy/pipelines/navigate.toml")).unwrap();
    let tracker_config = dir.join("tracker.toml");
    std::fs::write(&tracker_config, "").unwrap();
    let text = shipped
        .replace(
            "{scenario}",
            &repo
                .join("deploy/scenarios/fig10a.toml")
                .display()
                .to_string(),
        )
        .replace("{speed}", "4")
        .replace("{tracker_config}", &tracker_config.display().to_string())
        .replace(
            "\"../config/",
            &format!("\"{}/deploy/config/", repo.display()),
        )
        .replace(
            "\"../../clients/",
            &format!("\"{}/clients/", repo.display()),
        );
    assert!(
        !text.contains("\"../") && !text.contains("\"{"),
        "navigate.toml has a path or placeholder this test does not fill: {text}"
    );
    let file = dir.join("navigate.toml");
    std::fs::write(&file, text).unwrap();
    file
}

fn ps_role(prefix: &str, name: &str) -> Option<serde_json::Value> {
    try_ps(prefix)?["roles"]
        .as_array()?
        .iter()
        .find(|r| r["role"] == name)
        .cloned()
}

/// Waits until the tracker is ready as `implementation` with a pid other than `not`.
fn tracker_ready(prefix: &str, implementation: &str, not: u64) -> serde_json::Value {
    wait_for(Duration::from_secs(30), || {
        ps_role(prefix, "tracker").filter(|r| {
            r["state"] == "ready"
                && r["implementation"] == implementation
                && r["pid"].as_u64().is_some_and(|p| p != not)
        })
    })
    .unwrap_or_else(|| panic!("the tracker never became ready as {implementation}"))
}

fn swap(prefix: &str, implementation: &str) -> String {
    let out = run(
        &mut srs(prefix, &["swap", "tracker", implementation]),
        Duration::from_secs(30),
    );
    assert!(out.status.success(), "srs swap failed: {}", stderr(&out));
    stdout(&out)
}

#[test]
fn a_live_swap_to_the_python_tracker_keeps_steering_published() {
    let _ = venv_python();
    let guard = PrefixGuard::new("pyswap");
    let prefix = guard.prefix.as_str();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = navigate_pipeline(&dir);
    let log = dir.join("up.log");
    let mut launcher = launch_logged(&pipeline, prefix, &[], &log);
    let rust = tracker_ready(prefix, "waypoint", 0);
    assert_eq!(
        rust["implementations"],
        serde_json::json!(["waypoint", "python"])
    );
    last(prefix, "steering");

    let said = swap(prefix, "python");
    assert!(said.contains("tracker: waypoint → python"), "{said}");
    let py = tracker_ready(prefix, "python", rust["pid"].as_u64().unwrap());
    let py_pid = py["pid"].as_u64().unwrap() as u32;
    // The supervisor counts the Python tracker's messages from its heartbeats.
    let counted = wait_for(Duration::from_secs(10), || {
        ps_role(prefix, "tracker").filter(|r| {
            r["pid"] == py_pid
                && r["msgs_in_hz"].as_f64() > Some(0.0)
                && r["msgs_out_hz"].as_f64() > Some(0.0)
        })
    });
    assert!(counted.is_some(), "{:?}", ps_role(prefix, "tracker"));
    let hb = wait_for(Duration::from_secs(10), || {
        let out = run(
            &mut srs(
                prefix,
                &["echo", "heartbeat", "--json", "-n", "40", "--timeout", "10"],
            ),
            Duration::from_secs(30),
        );
        json_lines(&out)
            .into_iter()
            .find(|h| h["pid"] == py_pid && h["state"] == "ready")
    })
    .expect("no ready heartbeat of the Python tracker");
    assert_eq!(hb["role"], "tracker", "{hb}");
    assert_eq!(hb["implementation"], "python", "{hb}");
    // Once the Rust tracker is gone, steering still comes: from the Python one.
    let old = rust["pid"].as_u64().unwrap() as u32;
    assert!(
        wait_for(Duration::from_secs(10), || (!process_exists(old))
            .then_some(()))
        .is_some(),
        "the swapped-out tracker {old} did not exit"
    );
    let s = last(prefix, "steering");
    assert_eq!(s["status"], "idle", "{s}");
    assert!(process_exists(py_pid));

    // And back.
    let said = swap(prefix, "waypoint");
    assert!(said.contains("tracker: python → waypoint"), "{said}");
    tracker_ready(prefix, "waypoint", u64::from(py_pid));
    assert!(
        wait_for(Duration::from_secs(10), || (!process_exists(py_pid))
            .then_some(()))
        .is_some(),
        "the Python tracker {py_pid} did not exit"
    );
    let stopped = log_lines(&log, "tracker", "srs_station.tracker: stopped");
    assert_eq!(stopped.len(), 1, "{stopped:?}");
    last(prefix, "steering");
    let status = launcher.interrupt_and_wait(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "srs up: {status:?}");
}

/// The subscriber of clients/python/README.md, as written but for the prefix, against the
/// simulator pipeline: it prints the state as it comes and ends cleanly on Ctrl-C.
#[test]
fn the_readme_subscriber_prints_the_state_and_stops_on_ctrl_c() {
    let python = venv_python();
    let guard = PrefixGuard::new("pyreadme");
    let prefix = guard.prefix.as_str();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let readme = std::fs::read_to_string(repo().join("clients/python/README.md")).unwrap();
    let code = readme
        .split("```python\n")
        .nth(1)
        .and_then(|r| r.split("```").next())
        .expect("a python block in the README");
    assert!(code.lines().count() <= 15, "{code}");
    assert_eq!(code.matches("prefix=\"srs_\"").count(), 1, "{code}");
    let script = dir.join("example.py");
    std::fs::write(
        &script,
        code.replace("prefix=\"srs_\"", &format!("prefix=\"{prefix}\"")),
    )
    .unwrap();
    let log = dir.join("up.log");
    let _launcher = launch_logged(&repo().join("deploy/pipelines/sim.toml"), prefix, &[], &log);
    wait_for(Duration::from_secs(60), || ready_pids(prefix)).unwrap_or_else(|| {
        panic!(
            "the sim pipeline never became ready; its log: {}",
            log.display()
        )
    });
    last(prefix, "state");
    let out = dir.join("example.out");
    let mut example = Proc::spawn(
        "README example",
        Command::new(python)
            .arg(&script)
            .stdout(std::fs::File::create(&out).unwrap())
            .stderr(std::process::Stdio::inherit()),
    );
    let lines = wait_for(Duration::from_secs(20), || {
        let text = std::fs::read_to_string(&out).ok()?;
        (text.lines().count() >= 5).then_some(text)
    })
    .expect("the example printed no state");
    let status = example.interrupt_and_wait(Duration::from_secs(10));
    assert!(status.is_some_and(|s| s.success()), "{status:?}");
    for l in lines.lines().take(5) {
        assert!(
            l.starts_with('#')
                && l.contains(" x=")
                && l.contains(" speed=")
                && l.ends_with("ms before)"),
            "{l}"
        );
    }
}
