//! The fig10a obstacle course (paper Fig. 10A) navigated by the real pipeline: sim, sensing,
//! planner, tracker and ILC as processes. It must reach the goal pose within its tolerances
//! without the body touching an obstacle or a wall, and leave nothing behind.

use srs_e2e::*;
use std::process::Command;
use std::time::Duration;

#[test]
fn fig10a_reaches_the_goal_without_collision() {
    let out = std::env::temp_dir().join(unique_prefix("navigate"));
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let result = run(
        Command::new(bin("srs"))
            .current_dir(&root)
            .args([
                "navigate",
                "deploy/scenarios/fig10a.toml",
                "--speed",
                "4",
                "--out",
            ])
            .arg(&out),
        Duration::from_secs(240),
    );
    let stdout = String::from_utf8_lossy(&result.stdout);
    assert!(
        result.status.success(),
        "srs navigate failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let text = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(s["reached"], true, "{s}");
    assert_eq!(s["collision_samples"], 0, "{s}");
    assert!(s["mocap_samples"].as_u64().unwrap() > 1000, "{s}");
    for f in [
        "navigate.svg",
        "angles.svg",
        "state.csv",
        "body.csv",
        "path.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The embedded pipeline ran under nav_<pid>_: nothing of it may remain.
    let prefix = stdout
        .split("prefix ")
        .nth(1)
        .and_then(|r| r.split([',', ' ']).next())
        .expect("prefix in the banner");
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}
