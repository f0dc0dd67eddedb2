//! The ILC process in the sim pipeline (sim at 4× real time on the sim clock): the learning runs
//! period by period and the snake then goes straight, where open loop it veers (Fig. 4).

use srs_e2e::*;
use std::time::Duration;

#[test]
fn ilc_process_learns_and_the_snake_goes_straight() {
    let prefix = unique_prefix("ilc");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let pipeline = write_ilc_pipeline(&dir, "ilc-e2e");
    let mut launcher = launch(&pipeline, &prefix, &["--clock", "source"]);
    // Ten learning periods (1 Hz gait) after the open loop and the observation.
    let cmd = wait_for(Duration::from_secs(60), || {
        let c = try_last(&prefix, "command")?;
        (c["iteration"].as_u64().unwrap_or(0) >= 10).then_some(c)
    })
    .expect("the ILC never reached 10 iterations");
    assert_eq!(cmd["enable"], true);
    let duties: Vec<f64> = cmd["duty_pos"]
        .as_array()
        .unwrap()
        .iter()
        .chain(cmd["duty_neg"].as_array().unwrap())
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        duties.iter().any(|d| *d < 0.99),
        "the ILC never moved a duty off 1: {duties:?}"
    );
    // Straight: heading change per metre over the next 4 s of sim time (open loop: about
    // 0.24 rad/m). Sim time, not wall time: a loaded machine runs the sim slower than 4×.
    let a = last(&prefix, "state");
    let stamp = |s: &serde_json::Value| s["header"]["stamp_ns"].as_u64().unwrap();
    let b = wait_for(Duration::from_secs(60), || {
        let b = try_last(&prefix, "state")?;
        (stamp(&b) >= stamp(&a) + 4_000_000_000).then_some(b)
    })
    .expect("the sim did not advance 4 s");
    let (pa, pb) = (&a["pose"], &b["pose"]);
    let dist = ((pb[0].as_f64().unwrap() - pa[0].as_f64().unwrap()).powi(2)
        + (pb[1].as_f64().unwrap() - pa[1].as_f64().unwrap()).powi(2))
    .sqrt();
    let mut turn = pb[2].as_f64().unwrap() - pa[2].as_f64().unwrap();
    turn = (turn + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    let secs = (stamp(&b) - stamp(&a)) as f64 * 1e-9;
    assert!(
        dist > 0.15,
        "moved only {dist} m in {secs:.1} s of sim time"
    );
    assert!(
        turn.abs() / dist < 0.1,
        "heading drift {} rad/m under ILC",
        turn.abs() / dist
    );
    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success());
    assert!(leftover_files(&prefix).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
