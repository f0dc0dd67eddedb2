//! The chaos test (docs/supervision.md): `srs chaos` runs the fig10a navigation while every role is
//! SIGKILLed in turn (the link included) and one is SIGSTOPped. The snake must still reach the
//! goal without a collision, every fault must heal (a new process, publishing again), every
//! sequence gap must be a restarted publisher, and nothing of the run may remain.

use srs_e2e::*;
use std::process::Command;
use std::time::Duration;

#[test]
fn fig10a_survives_every_role_being_killed() {
    let out = std::env::temp_dir().join(unique_prefix("chaos"));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let result = run(
        Command::new(bin("srs"))
            .current_dir(&root)
            .env("RUST_BACKTRACE", "0")
            .args([
                "chaos",
                "deploy/scenarios/fig10a.toml",
                "--speed",
                "4",
                "--interval",
                "0.5",
                "--out",
            ])
            .arg(&out),
        Duration::from_secs(300),
    );
    let stdout = String::from_utf8_lossy(&result.stdout);
    eprintln!("{stdout}");
    assert!(
        result.status.success(),
        "srs chaos failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let text = std::fs::read_to_string(out.join("chaos.json")).expect("chaos.json");
    let c: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(c["exit_code"], 0, "{c}");
    assert!(c["safe_state"].is_null(), "{c}");
    assert_eq!(c["reached"], true, "{c}");
    assert_eq!(c["collision_samples"], 0, "{c}");
    assert_eq!(c["all_faults_healed"], true, "{c}");
    assert_eq!(c["seq_gaps_accounted"], true, "{c}");
    let faults = c["faults"].as_array().unwrap();
    for role in ["link", "sensing", "planner", "tracker", "controller"] {
        assert!(
            faults
                .iter()
                .any(|f| f["role"] == role && f["signal"] == "SIGKILL" && f["back_ms"].is_number()),
            "{role} was not killed and back: {c}"
        );
    }
    assert!(
        faults
            .iter()
            .any(|f| f["signal"] == "SIGSTOP" && f["new_pid"].is_number()),
        "the frozen role was not replaced: {c}"
    );
    let prefix = stdout
        .split("prefix ")
        .nth(1)
        .and_then(|r| r.split([',', ' ']).next())
        .expect("prefix in the banner");
    // Checkpoints included: the run directory is removed.
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_fault_plan_that_cannot_fit_the_run_is_refused_up_front() {
    let out = std::env::temp_dir().join(unique_prefix("chaos_refused"));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    // 51 faults need about 53 s of path following; fig10a's 29 s path takes 7 s at 4×.
    let result = run(
        Command::new(bin("srs"))
            .current_dir(&root)
            .args([
                "chaos",
                "deploy/scenarios/fig10a.toml",
                "--speed",
                "4",
                "--rounds",
                "10",
                "--interval",
                "1",
                "--out",
            ])
            .arg(&out),
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("the fault plan does not fit the run: 51 faults")
            && stderr.contains("need about 53.0 s of path following")
            && stderr.contains("7.3 s at --speed 4")
            && stderr.contains("Use --speed 0.54 or slower"),
        "{stderr}"
    );
    assert!(!out.exists(), "a refused plan started a run");
}
