//! The simulator pipeline as real processes (sim + sensing + ILC): state at its rate with no gap,
//! the centroid advances while commands flow, and when they stop the robot's dead man vents the
//! valves and the snake comes to rest within 0.5 s.

use srs_e2e::*;
use std::process::Stdio;
use std::time::Duration;

fn ready(prefix: &str, roles: &[&str]) -> bool {
    let out = run(
        &mut srs(
            prefix,
            &["echo", "heartbeat", "--json", "-n", "16", "--timeout", "3"],
        ),
        Duration::from_secs(20),
    );
    let hbs = json_lines(&out);
    roles
        .iter()
        .all(|r| hbs.iter().any(|h| h["role"] == *r && h["state"] == "ready"))
}

fn state_pose(prefix: &str) -> (f64, f64) {
    let out = run(
        &mut srs(
            prefix,
            &["echo", "state", "--json", "-n", "1", "--timeout", "5"],
        ),
        Duration::from_secs(20),
    );
    let v = json_lines(&out).pop().expect("a state");
    assert_eq!(v["pose_valid"], true, "{v}");
    (
        v["pose"][0].as_f64().unwrap(),
        v["pose"][1].as_f64().unwrap(),
    )
}

fn centroid(frame: &serde_json::Value) -> (f64, f64) {
    let m = frame["markers_m"].as_array().unwrap();
    let n = m.len() as f64;
    let x = m.iter().map(|p| p[0].as_f64().unwrap()).sum::<f64>() / n;
    let y = m.iter().map(|p| p[1].as_f64().unwrap()).sum::<f64>() / n;
    (x, y)
}

#[test]
fn sim_pipeline_moves_and_the_dead_man_stops_it() {
    let prefix = unique_prefix("sim");
    let pipeline =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/pipelines/sim.toml");
    let mut launcher = launch(&pipeline, &prefix, &[]);
    assert!(
        wait_for(Duration::from_secs(30), || ready(
            &prefix,
            &["link", "sensing", "controller"]
        )
        .then_some(()))
        .is_some(),
        "the sim pipeline never became ready"
    );

    // Snake state at the telemetry rate, no gap in seq.
    let out = run(
        &mut srs(&prefix, &["hz", "state", "--duration", "2", "--json"]),
        Duration::from_secs(20),
    );
    let hz = json_lines(&out).pop().expect("hz summary");
    assert_eq!(hz["lost"], 0, "{hz}");
    let rate = hz["rate_hz"].as_f64().unwrap();
    assert!(
        (40.0..=80.0).contains(&rate),
        "state at {rate} Hz, telemetry is 60 Hz: {hz}"
    );

    // The centroid advances while the gait runs.
    let a = state_pose(&prefix);
    std::thread::sleep(Duration::from_secs(3));
    let b = state_pose(&prefix);
    let moved = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    assert!(
        moved > 0.1,
        "centroid moved {moved} m in 3 s with the gait on"
    );

    // Commands stop (the controller is stopped through the supervisor): the dead man vents and
    // the body comes to rest.
    let spawn_echo = |topic: &str, n: &str| {
        srs(
            &prefix,
            &["echo", topic, "--json", "-n", n, "--timeout", "6"],
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("srs echo")
    };
    let tel = spawn_echo("telemetry", "120");
    let mocap = spawn_echo("mocap", "240");
    std::thread::sleep(Duration::from_millis(300));
    let stop = run(
        &mut srs(&prefix, &["stop", "controller"]),
        Duration::from_secs(10),
    );
    assert!(
        stop.status.success(),
        "{}",
        String::from_utf8_lossy(&stop.stderr)
    );
    let tel = json_lines(&tel.wait_with_output().unwrap());
    let mocap = json_lines(&mocap.wait_with_output().unwrap());
    let start = run(
        &mut srs(&prefix, &["start", "controller"]),
        Duration::from_secs(10),
    );
    assert!(
        start.status.success(),
        "{}",
        String::from_utf8_lossy(&start.stderr)
    );
    let last_cmd = tel
        .iter()
        .map(|t| t["cmd_seq"].as_u64().unwrap())
        .max()
        .unwrap();
    let first_with_last = tel
        .iter()
        .find(|t| t["cmd_seq"].as_u64() == Some(last_cmd))
        .unwrap();
    let t_cmd = first_with_last["header"]["stamp_ns"].as_u64().unwrap();
    let t_robot_cmd = first_with_last["robot_time_ns"].as_u64().unwrap();
    // The first vent after the last command: on a loaded machine a late command can trip the
    // dead man earlier too, and that earlier vent says nothing about the stop.
    let vent = tel
        .iter()
        .find(|t| t["vented"] == true && t["robot_time_ns"].as_u64().unwrap() >= t_robot_cmd)
        .expect("the dead man never vented after the last command");
    let vent_after = (vent["robot_time_ns"].as_u64().unwrap() - t_robot_cmd) as f64 * 1e-9;
    // 250 ms after the last command, seen at the 60 Hz telemetry resolution.
    assert!(
        vent_after <= 0.25 + 2.0 / 60.0,
        "vented {vent_after} s after the last command"
    );
    let rest: Vec<(f64, f64)> = mocap
        .iter()
        .filter(|m| m["header"]["stamp_ns"].as_u64().unwrap() > t_cmd + 500_000_000)
        .map(centroid)
        .collect();
    assert!(
        rest.len() > 20,
        "only {} mocap frames after the stop",
        rest.len()
    );
    let (x0, y0) = rest[0];
    let spread = rest
        .iter()
        .map(|(x, y)| ((x - x0).powi(2) + (y - y0).powi(2)).sqrt())
        .fold(0.0, f64::max);
    assert!(
        spread < 0.002,
        "centroid still moving {spread} m, 0.5 s after the last command"
    );

    // Commands return: the gait resumes.
    assert!(
        wait_for(Duration::from_secs(10), || {
            let out = run(
                &mut srs(
                    &prefix,
                    &["echo", "telemetry", "--json", "-n", "1", "--timeout", "3"],
                ),
                Duration::from_secs(10),
            );
            json_lines(&out)
                .pop()
                .filter(|t| t["vented"] == false)
                .map(|_| ())
        })
        .is_some(),
        "the gait did not resume after the commands came back"
    );

    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success(), "launcher exit: {status}");
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
}
