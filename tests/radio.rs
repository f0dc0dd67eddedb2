//! The radio path without hardware, as shipped: `srs up deploy/pipelines/radio-fil.toml` runs the
//! robot's own master and module firmware on the simulated physics (firmware in the loop, its
//! UART a pseudo-terminal paced at 115200 baud), and the real `srs-radio` talks XBee frames to
//! it, with sensing and the ILC above. The snake moves and the ILC converges as on the direct
//! simulator; a burst of line noise costs frames, not the link; pulling the cable vents the
//! valves within 260 ms; plugging it back in resumes the gait.

use srs_e2e::*;
use std::path::Path;
use std::time::{Duration, Instant};

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Polls the log until a `role` line with `message` beyond the first `skip` appears.
fn wait_log(log: &Path, role: &str, message: &str, skip: usize, secs: u64) -> String {
    wait_for(Duration::from_secs(secs), || {
        log_lines(log, role, message).into_iter().nth(skip)
    })
    .unwrap_or_else(|| {
        panic!(
            "no `{message}` from {role} in {secs} s; log:\n{}",
            std::fs::read_to_string(log).unwrap_or_default()
        )
    })
}

#[test]
fn radio_and_firmware_in_the_loop_drive_the_snake() {
    let prefix = unique_prefix("radio");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("pipeline.log");
    let pipeline = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/pipelines/radio-fil.toml")
        .canonicalize()
        .unwrap();
    let uart = std::path::PathBuf::from(format!("/tmp/{prefix}robot-uart"));
    let mut launcher = launch_logged(&pipeline, &prefix, &[], &log);

    // The ILC learns over the radio: ten periods of the 1 Hz gait after its start-up.
    let cmd = wait_for(Duration::from_secs(90), || {
        let c = try_last(&prefix, "command")?;
        (c["iteration"].as_u64().unwrap_or(0) >= 10).then_some(c)
    })
    .expect("the ILC never reached 10 iterations over the radio path");
    assert!(uart.exists(), "the robot's UART link {uart:?} is missing");
    let duties: Vec<f64> = ["duty_pos", "duty_neg"]
        .iter()
        .flat_map(|k| cmd[k].as_array().unwrap().iter().map(f))
        .collect();
    assert!(
        duties.iter().any(|d| *d < 0.99),
        "the ILC never moved a duty off 1: {duties:?}"
    );
    // Converged: the measured amplitudes (telemetry from the firmware's modules, through the
    // radio and sensing) are near the ILC's targets.
    let state = last(&prefix, "state");
    let mut worst: f64 = 0.0;
    for (amp, want) in [
        ("amp_pos_rad", "desired_pos_rad"),
        ("amp_neg_rad", "desired_neg_rad"),
    ] {
        for (a, d) in state[amp]
            .as_array()
            .unwrap()
            .iter()
            .zip(cmd[want].as_array().unwrap())
        {
            worst = worst.max((f(a) - f(d)).abs() / f(d));
        }
    }
    eprintln!(
        "worst amplitude error after 10 ILC periods over the radio: {:.1}%",
        worst * 100.0
    );
    assert!(
        worst < 0.10,
        "amplitude error {worst} after 10 periods: {state}"
    );
    // Straight, as on the direct simulator (open loop it veers about 0.24 rad/m).
    let a = last(&prefix, "state");
    std::thread::sleep(Duration::from_secs(8));
    let b = last(&prefix, "state");
    let (pa, pb) = (&a["pose"], &b["pose"]);
    let dist = ((f(&pb[0]) - f(&pa[0])).powi(2) + (f(&pb[1]) - f(&pa[1])).powi(2)).sqrt();
    let turn = (f(&pb[2]) - f(&pa[2]) + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
        - std::f64::consts::PI;
    eprintln!(
        "8 s over the radio: {dist:.3} m, heading drift {:.3} rad/m",
        turn.abs() / dist
    );
    assert!(dist > 0.25, "moved only {dist} m in 8 s");
    assert!(
        turn.abs() / dist < 0.1,
        "heading drift {} rad/m",
        turn.abs() / dist
    );
    let tel = last(&prefix, "telemetry");
    assert_eq!(tel["link_up"], true, "{tel}");
    assert_eq!(tel["vented"], false, "{tel}");
    assert!(f(&tel["rtt_ns"]) > 0.0, "round trip measured: {tel}");

    // A burst of line noise both ways: frames are lost and counted, the link and gait are not.
    let trips_before = log_lines(&log, "robot", "every chamber vented").len();
    let radio_before = log_lines(&log, "link", "link counters").len();
    let seq_before = f(&last(&prefix, "telemetry")["header"]["seq"]);
    run(
        &mut srs(&prefix, &["fil", "noise"]),
        Duration::from_secs(10),
    );
    let robot = wait_log(&log, "robot", "robot framing after the noise burst", 0, 10);
    let robot_dropped: f64 = ["bad_checksum", "truncated", "bad_escape"]
        .iter()
        .filter_map(|k| field(&robot, k))
        .sum();
    let radio = wait_log(&log, "link", "link counters", radio_before, 10);
    let radio_dropped: f64 = [
        "bad_checksum",
        "truncated",
        "bad_escape",
        "oversize",
        "malformed",
    ]
    .iter()
    .filter_map(|k| field(&radio, k))
    .sum();
    eprintln!("noise burst: robot {robot}\nnoise burst: radio {radio}");
    assert!(
        robot_dropped + field(&robot, "garbage_bytes").unwrap_or(0.0) > 0.0,
        "{robot}"
    );
    assert!(
        radio_dropped + field(&radio, "garbage_bytes").unwrap_or(0.0) > 0.0,
        "{radio}"
    );
    let tel = last(&prefix, "telemetry");
    assert_eq!(tel["link_up"], true, "the link survived the burst: {tel}");
    assert!(
        f(&tel["header"]["seq"]) > seq_before + 30.0,
        "telemetry kept coming: {tel}"
    );
    assert_eq!(
        log_lines(&log, "robot", "every chamber vented").len(),
        trips_before,
        "the noise burst tripped the dead man"
    );

    // Pull the cable: the firmware's dead man vents every chamber within 260 ms.
    run(&mut srs(&prefix, &["fil", "cut"]), Duration::from_secs(10));
    let vent = wait_log(&log, "robot", "after_cut_ms=", 0, 5);
    let after_cut = field(&vent, "after_cut_ms").unwrap();
    let after_cmd = field(&vent, "after_last_command_ms").unwrap();
    eprintln!(
        "dead man: vented {after_cut:.0} ms after the cut, {after_cmd:.0} ms after the last command"
    );
    assert!(after_cut <= 260.0, "{vent}");
    assert!((250.0..=260.0).contains(&after_cmd), "{vent}");
    let down = wait_for(Duration::from_secs(5), || {
        try_last(&prefix, "telemetry").filter(|t| t["link_up"] == false)
    });
    assert!(down.is_some(), "the radio never reported the link down");

    // Plug it back in: the radio reopens the port and the gait resumes.
    let driven_before = log_lines(&log, "robot", "valves driven").len();
    run(&mut srs(&prefix, &["fil", "cut"]), Duration::from_secs(10));
    let t0 = Instant::now();
    wait_log(&log, "robot", "valves driven", driven_before, 15);
    let up = wait_for(Duration::from_secs(5), || {
        try_last(&prefix, "telemetry").filter(|t| t["link_up"] == true && t["vented"] == false)
    });
    assert!(up.is_some(), "telemetry did not come back after the replug");
    eprintln!(
        "replug: gait running again {:.1} s after the plug",
        t0.elapsed().as_secs_f64()
    );

    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success());
    assert!(leftover_files(&prefix).is_empty());
    assert!(!uart.exists(), "the robot left its UART link behind");
    let _ = std::fs::remove_dir_all(&dir);
}
