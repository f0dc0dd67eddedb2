//! The fig10a obstacle course (paper Fig. 10A) navigated by the real pipeline: sim, sensing,
//! planner, tracker and ILC as processes. It must reach the goal pose within its tolerances
//! without the body touching an obstacle or a wall, and leave nothing behind. A run that misses,
//! times out or cannot write its outputs says why and exits with its code (docs/exit-codes.md).

use srs_e2e::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `srs navigate fig10a --speed 4 EXTRA --out OUT`; its output and summary.json.
fn navigate_fig10a(tag: &str, extra: &[&str]) -> (Output, serde_json::Value) {
    let out = std::env::temp_dir().join(unique_prefix(tag));
    let result = run(
        Command::new(bin("srs"))
            .current_dir(repo())
            .args(["navigate", "deploy/scenarios/fig10a.toml", "--speed", "4"])
            .args(extra)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(120),
    );
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap_or_else(|e| {
        panic!(
            "summary.json: {e}\n{}\n{}",
            String::from_utf8_lossy(&result.stdout),
            String::from_utf8_lossy(&result.stderr)
        )
    });
    let _ = std::fs::remove_dir_all(&out);
    let left = leftover_files(banner_prefix(&String::from_utf8_lossy(&result.stdout)));
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    (result, serde_json::from_str(&text).unwrap())
}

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
    let prefix = banner_prefix(&stdout);
    let left = leftover_files(prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_run_past_its_timeout_exits_3_and_says_so() {
    let (r, s) = navigate_fig10a("nav_timeout", &["--timeout", "1"]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr),
    );
    assert_eq!(r.status.code(), Some(3), "{stdout}\n{stderr}");
    assert_eq!(s["outcome"], "timed_out", "{s}");
    assert_eq!(s["reached"], false, "{s}");
    let why = s["failure"].as_str().expect("failure in summary.json");
    assert!(
        why.starts_with("timed out after 1.0 s (sim) following the path"),
        "{why}"
    );
    assert!(why.ends_with("m from the goal)"), "{why}");
    assert!(s["safe_state"].is_null(), "{s}");
    // The summary and the reason on stdout, the reason again on stderr.
    assert!(
        stdout.contains("reached the goal                   NO"),
        "{stdout}"
    );
    assert!(
        stdout.contains(&format!("why not                            {why}")),
        "{stdout}"
    );
    assert!(stderr.contains(&format!("srs: {why}")), "{stderr}");
}

#[test]
fn a_missed_goal_exits_1_and_says_by_how_much() {
    // Steering that can hardly turn: the snake runs straight off the curved path and the
    // tracker gives up on the cross-track error, far from the goal.
    let (r, s) = navigate_fig10a("nav_missed", &["--phi-rate-limit", "0.001"]);
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert_eq!(
        r.status.code(),
        Some(1),
        "{stdout}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert_eq!(s["outcome"], "missed", "{s}");
    assert_eq!(s["tracker_status"], "failed", "{s}");
    let why = s["failure"].as_str().expect("failure in summary.json");
    let missed_by: f64 = why
        .strip_prefix("goal missed by ")
        .and_then(|r| r.split(' ').next())
        .and_then(|d| d.parse().ok())
        .unwrap_or_else(|| panic!("{why}"));
    assert!(
        (missed_by - s["final_position_error_m"].as_f64().unwrap()).abs() < 1e-3,
        "{why} vs {s}"
    );
    assert!(missed_by > 0.1, "{why}");
    assert!(
        stdout.contains(&format!("why not                            {why}")),
        "{stdout}"
    );
}

/// `sh -c SCRIPT` in a private mount namespace, with `OUT` a 256 KiB tmpfs filled to the last
/// page before `srs` runs and `COPY` where its files are copied afterwards (the tmpfs goes
/// with the namespace). `state.csv` holds "previous run" before.
#[test]
fn a_full_disk_names_the_file_keeps_the_summary_and_truncates_nothing() {
    for tool in ["unshare", "mount", "dd", "cp"] {
        assert!(
            ["/usr/bin", "/bin", "/usr/sbin", "/sbin"]
                .iter()
                .any(|d| Path::new(d).join(tool).exists()),
            "{tool} is needed for the full-disk test"
        );
    }
    let base = std::env::temp_dir().join(unique_prefix("nav_full"));
    let (out, copy) = (base.join("out"), base.join("copy"));
    std::fs::create_dir_all(&out).unwrap();
    std::fs::create_dir_all(&copy).unwrap();
    let script = r#"
        set -u
        mount -t tmpfs -o size=256k tmpfs "$OUT" || exit 90
        printf 'previous run\n' > "$OUT/state.csv"
        dd if=/dev/zero of="$OUT/filler" bs=4096 2>/dev/null
        [ -s "$OUT/filler" ] || exit 91
        "$@"
        rc=$?
        cp -a "$OUT/." "$COPY/"
        exit $rc
    "#;
    let r = run(
        Command::new("unshare")
            .current_dir(repo())
            .env("OUT", &out)
            .env("COPY", &copy)
            .args(["-m", "--propagation", "private", "sh", "-c", script, "sh"])
            .arg(bin("srs"))
            .args([
                "navigate",
                "deploy/scenarios/fig10a.toml",
                "--speed",
                "4",
                "--timeout",
                "1",
                "--out",
            ])
            .arg(&out),
        Duration::from_secs(120),
    );
    let (stdout, stderr) = (
        String::from_utf8_lossy(&r.stdout),
        String::from_utf8_lossy(&r.stderr),
    );
    assert_eq!(r.status.code(), Some(4), "{stdout}\n{stderr}");
    // What the run did is on stdout although no file could hold it.
    assert!(
        stdout.contains("reached the goal                   NO"),
        "{stdout}"
    );
    assert!(
        stdout.contains("why not                            timed out"),
        "{stdout}"
    );
    // Every file that did not fit is named, with the cause.
    for f in ["summary.json", "state.csv", "body.csv", "navigate.svg"] {
        let named = format!("writing {}: No space left on device", out.join(f).display());
        assert!(stderr.contains(&named), "{named} not in:\n{stderr}");
    }
    // The earlier state.csv is whole; no temporary is left.
    assert_eq!(
        std::fs::read_to_string(copy.join("state.csv")).unwrap(),
        "previous run\n"
    );
    let mut names: Vec<String> = std::fs::read_dir(&copy)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["filler", "state.csv", "tracker.toml"], "{stderr}");
    let left = leftover_files(banner_prefix(&stdout));
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    std::fs::remove_dir_all(&base).unwrap();
}

#[test]
fn a_2_mib_scenario_is_refused_before_anything_starts() {
    let base = std::env::temp_dir().join(unique_prefix("nav_big"));
    std::fs::create_dir_all(&base).unwrap();
    let scenario = base.join("big.toml");
    // Valid TOML all through: only its size can refuse it before the parser holds it.
    let table = "[[obstacle]]\ncenter = [1.0, 1.0]\ndiameter = 0.1\n";
    let mut text = String::from("name = \"big\"\n");
    while text.len() < 2 << 20 {
        text.push_str(table);
    }
    text.truncate(2 << 20);
    std::fs::write(&scenario, text).unwrap();
    let out = base.join("out");
    let r = run(
        Command::new(bin("srs"))
            .args(["navigate"])
            .arg(&scenario)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(30),
    );
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(4), "{stderr}");
    let refusal = format!(
        "{} is 2 MiB; scenario files are limited to 1 MiB",
        scenario.display()
    );
    assert!(stderr.contains(&refusal), "{stderr}");
    assert!(!out.exists(), "the output directory was made");
    std::fs::remove_dir_all(&base).unwrap();
}

/// `--calibration FILE`: the planner plans with the table's boxes (×1.5, the paper's safety
/// factor) instead of the scenario's `box_width`, and the summary names the file and the sides.
#[test]
fn a_calibration_gives_the_planner_its_boxes_and_the_summary_says_so() {
    let base = std::env::temp_dir().join(unique_prefix("nav_cal"));
    std::fs::create_dir_all(&base).unwrap();
    let cal = base.join("calibration.toml");
    // As `srs calibrate` writes it: every row 0.08 m either side, so every box 0.12 m.
    let mut text = String::from("# Steering calibration (hand-made for the test).\n");
    for (offset, radius) in [(-0.3, "-0.8"), (0.0, "inf"), (0.3, "0.8")] {
        text.push_str(&format!(
            "\n[[robot.calibration]]\noffset = {offset:.2}\nspeed = 0.12\nleft = 0.08\nright = 0.08\nradius = {radius}\n"
        ));
    }
    std::fs::write(&cal, text).unwrap();
    let cal_arg = cal.display().to_string();
    // The boxes are in the plan: a second of path following is enough to see them.
    let (r, s) = navigate_fig10a(
        "nav_cal_run",
        &["--timeout", "1", "--calibration", &cal_arg],
    );
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert_eq!(
        r.status.code(),
        Some(3),
        "{stdout}\n{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert_eq!(s["calibration"], cal_arg.as_str(), "{s}");
    for side in ["box_left_m", "box_right_m"] {
        for v in s[side].as_array().expect(side) {
            assert!((v.as_f64().unwrap() - 0.12).abs() < 1e-9, "{side}: {s}");
        }
    }
    assert!(
        stdout.contains(&format!(
            "box sides                          left 0.120–0.120 m, right 0.120–0.120 m \
             (calibration {cal_arg})"
        )),
        "{stdout}"
    );
    // Without it, the scenario's linear boxes (0.25 m wide, shifted up to 0.05 m by the turn).
    let (_, plain) = navigate_fig10a("nav_cal_plain", &["--timeout", "1"]);
    assert!(plain["calibration"].is_null(), "{plain}");
    let left = plain["box_left_m"].as_array().unwrap();
    assert!(
        left[0].as_f64().unwrap() >= 0.075 - 1e-9 && left[1].as_f64().unwrap() <= 0.175 + 1e-9,
        "{plain}"
    );
    assert_ne!(plain["box_left_m"], s["box_left_m"], "{plain}\n{s}");
    std::fs::remove_dir_all(&base).unwrap();
}
