//! The chaos test (DESIGN §7): `srs chaos` runs the fig10a navigation while every role is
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
                "1.0",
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
    let left = leftovers(prefix);
    assert!(left.is_empty(), "files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}
