//! Motion capture over OptiTrack NatNet (issue 10), with the real binaries over real UDP sockets
//! on loopback: `srs-sim --natnet` is the NatNet server (as Motive), `srs-mocap` its client.
//!
//! - fig10a navigated with the pose through NatNet (`deploy/pipelines/navigate-natnet.toml`) at
//!   4× real time, i.e. 480 frames/s of wall time: reaches the goal, no collision.
//! - The same run under a burst of malformed datagrams sent to the mocap service's socket:
//!   they are counted in its heartbeat, and cost nothing else.
//! - A multicast stream (`srs up`), and a server gone silent: the mocap role turns degraded in
//!   `srs ps`, and ready again when the server is back.
//!
//! Each test takes free ports (bind port 0) and hands them over in SRS_NATNET_* (navigate) or
//! the pipeline it writes, so tests run side by side.

use srs_e2e::*;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free UDP port")
        .port()
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .unwrap()
}

/// `srs ps --json` of a pipeline; `None` while its launcher does not answer (yet).
fn try_ps(prefix: &str) -> Option<serde_json::Value> {
    let out = run(&mut srs(prefix, &["ps", "--json"]), Duration::from_secs(30));
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).ok())
        .flatten()
}

fn role(ps: &serde_json::Value, name: &str) -> Option<serde_json::Value> {
    ps["roles"]
        .as_array()?
        .iter()
        .find(|r| r["role"] == name)
        .cloned()
}

/// `srs navigate deploy/scenarios/fig10a.toml --speed 4` through NatNet, its output in
/// `out/run.log`, with the server's command port and the client's port given.
fn navigate(out: &Path, command_port: u16, local_port: u16) -> Proc {
    std::fs::create_dir_all(out).unwrap();
    let log = std::fs::File::create(out.join("run.log")).unwrap();
    let err = log.try_clone().unwrap();
    Proc::spawn(
        "srs navigate",
        Command::new(bin("srs"))
            .current_dir(root())
            .args([
                "navigate",
                "deploy/scenarios/fig10a.toml",
                "--speed",
                "4",
                "--pipeline",
                "deploy/pipelines/navigate-natnet.toml",
                "--out",
            ])
            .arg(out)
            .env("SRS_NATNET_COMMAND_PORT", command_port.to_string())
            .env("SRS_NATNET_LOCAL_PORT", local_port.to_string())
            .env("RUST_LOG", "warn,srs_mocap=info")
            .stdout(Stdio::from(log))
            .stderr(Stdio::from(err)),
    )
}

/// Waits for the run to end; its exit status must be success. Returns the summary.
fn finish(p: &mut Proc, out: &Path) -> serde_json::Value {
    let log = out.join("run.log");
    let end = Instant::now() + Duration::from_secs(300);
    let status = loop {
        if let Some(s) = p.child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < end,
            "srs navigate did not finish in 300 s:\n{}",
            std::fs::read_to_string(&log).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "srs navigate failed:\n{text}");
    assert!(!text.contains("role restart"), "a role restarted:\n{text}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["reached"], true, "{s}\n{text}");
    assert_eq!(s["collision_samples"], 0, "{s}");
    assert!(s["mocap_samples"].as_u64().unwrap() > 1000, "{s}");
    // Every MocapFrame came from the mocap role: the sim published none itself.
    let mocap = s["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["topic"] == "mocap")
        .unwrap();
    assert_eq!(mocap["publishers"], 1, "{s}");
    let connected = log_lines(&log, "mocap", "connected to the NatNet server");
    assert!(
        connected.len() == 1
            && connected[0].contains("stream_version=4.1.0.0")
            && connected[0].contains("transport=unicast"),
        "{connected:?}\n{text}"
    );
    s
}

/// The nav_<pid>_ prefix of a navigate run.
fn nav_prefix(p: &Proc) -> String {
    format!("nav_{}_", p.pid())
}

/// The last counters line of the mocap role, when the run's end reached the log.
fn counters(out: &Path) -> Option<String> {
    log_lines(&out.join("run.log"), "mocap", "natnet counters").pop()
}

#[test]
fn fig10a_through_natnet_reaches_the_goal() {
    let out = std::env::temp_dir().join(unique_prefix("natnet_nav"));
    let mut p = navigate(&out, free_udp_port(), free_udp_port());
    let prefix = nav_prefix(&p);
    let s = finish(&mut p, &out);
    println!(
        "fig10a through NatNet: reached {}, position error {:.3} m, heading error {:+.3} rad, \
         time to goal {:.1} s (planned {:.1} s), {} mocap samples, {:.1} % inside the boxes",
        s["reached"],
        s["final_position_error_m"].as_f64().unwrap(),
        s["final_heading_error_rad"].as_f64().unwrap(),
        s["time_to_goal_s"].as_f64().unwrap(),
        s["planned_time_s"].as_f64().unwrap(),
        s["mocap_samples"],
        s["body_inside_boxes"].as_f64().unwrap() * 100.0
    );
    if let Some(c) = counters(&out) {
        let n = |k| field(&c, k).unwrap_or_else(|| panic!("no {k} in {c}"));
        println!(
            "mocap: {} datagrams ({:.0}/s), {} frames, {} dropped, {} out of order, {} malformed",
            n("datagrams"),
            n("datagrams_per_s"),
            n("frames"),
            n("dropped"),
            n("out_of_order"),
            n("malformed")
        );
        assert_eq!(n("malformed"), 0.0, "{c}");
        // Loopback at 480 frames/s: a lost frame is rare; many would be a bug.
        assert!(n("dropped") * 100.0 <= n("frames"), "{c}");
        assert!(n("datagrams_per_s") > 200.0, "not at the stream rate: {c}");
    }
    let left = leftover_files(&prefix);
    assert!(left.is_empty(), "iceoryx2 files left behind: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Datagrams that are no NatNet message the client can use: too short, frames with random or
/// impossible bodies, a MODELDEF of noise. Deterministic (an LCG), so a failure repeats.
fn garbage(n: usize) -> Vec<Vec<u8>> {
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        x = x
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (x >> 33) as u32
    };
    (0..n)
        .map(|i| {
            let len = (next() % 400) as usize;
            let mut body: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            let id: u16 = match i % 4 {
                0 => return body.into_iter().take((i / 4) % 4).collect(),
                1 | 2 => 7,
                _ => 5,
            };
            if i % 8 == 2 {
                // A frame number, then a marker-set count no datagram can hold.
                body = [4242i32.to_le_bytes(), 0x7fff_0000i32.to_le_bytes()].concat();
            }
            let mut d = id.to_le_bytes().to_vec();
            d.extend_from_slice(&(body.len() as u16).to_le_bytes());
            d.extend_from_slice(&body);
            d
        })
        .collect()
}

#[test]
fn malformed_datagrams_cost_only_themselves() {
    let out = std::env::temp_dir().join(unique_prefix("natnet_garbage"));
    let local_port = free_udp_port();
    let mut p = navigate(&out, free_udp_port(), local_port);
    let prefix = nav_prefix(&p);
    let log = out.join("run.log");
    // Once the snake follows its path, the burst: 2000 datagrams in bursts of 100.
    let tracking = wait_for(Duration::from_secs(120), || {
        std::fs::read_to_string(&log)
            .unwrap_or_default()
            .contains("path: ")
            .then_some(())
    });
    assert!(
        tracking.is_some(),
        "no path within 120 s:\n{}",
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let junk = garbage(2000);
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    for chunk in junk.chunks(100) {
        for d in chunk {
            tx.send_to(d, ("127.0.0.1", local_port)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // The heartbeat says what it cost: every one counted as malformed.
    let report = wait_for(Duration::from_secs(20), || {
        let r = role(&try_ps(&prefix)?, "mocap")?;
        let e = r["last_error"].as_str()?.to_owned();
        (e.starts_with("2000 malformed") && r["errors"].as_u64()? > 0).then_some((r, e))
    });
    let (mocap, said) = report.unwrap_or_else(|| {
        panic!(
            "the mocap heartbeat never counted 2000 malformed datagrams: {:?}\n{}",
            try_ps(&prefix).and_then(|ps| role(&ps, "mocap")),
            std::fs::read_to_string(&log).unwrap_or_default()
        )
    });
    println!("mocap heartbeat after the burst: {said}");
    assert_eq!(mocap["restarts"], 0, "{mocap}");
    let s = finish(&mut p, &out);
    println!(
        "fig10a through NatNet under the burst: reached {}, position error {:.3} m",
        s["reached"],
        s["final_position_error_m"].as_f64().unwrap()
    );
    if let Some(c) = counters(&out) {
        let n = |k| field(&c, k).unwrap_or_else(|| panic!("no {k} in {c}"));
        println!(
            "mocap: {} datagrams, {} frames, {} dropped, {} malformed",
            n("datagrams"),
            n("frames"),
            n("dropped"),
            n("malformed")
        );
        assert_eq!(n("malformed"), 2000.0, "{c}");
        assert!(n("dropped") * 100.0 <= n("frames"), "{c}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn multicast_stream_and_a_silent_server_show_in_ps() {
    let prefix = unique_prefix("natnet_mc");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let (command_port, data_port) = (free_udp_port(), free_udp_port());
    let mocap_cfg = dir.join("mocap.toml");
    std::fs::write(
        &mocap_cfg,
        format!(
            r#"
[server]
address = "127.0.0.1"
command_port = {command_port}
transport = "auto"
local_address = "127.0.0.1"
[[snake]]
id = 0
source = "rigid_bodies"
bodies = ["snake0_m1", "snake0_m2", "snake0_m3", "snake0_m4"]
"#
        ),
    )
    .unwrap();
    let (command_port, data_port) = (command_port.to_string(), data_port.to_string());
    // The sim streams its markers over NatNet (no MocapFrame of its own); nothing commands it.
    let link = RoleBuilder::new("link", "srs-sim")
        .implementation("sim")
        .args(&["--scenario", &deploy_file("scenarios/ilc-straight.toml")])
        .args(&[
            "--natnet",
            "127.0.0.1",
            "--natnet-command-port",
            &command_port,
        ])
        .args(&["--natnet-data-port", &data_port])
        .args(&[
            "--natnet-multicast",
            "239.255.42.99",
            "--natnet-version",
            "3.1",
        ])
        .publishes(&["telemetry"])
        .subscribes(&["command"]);
    let mocap = RoleBuilder::new("mocap", "srs-mocap")
        .implementation("natnet")
        .config(&mocap_cfg.display().to_string())
        .depends_on(&["link"])
        .publishes(&["mocap"]);
    let pipeline = PipelineBuilder::new("natnet-multicast")
        .external(&["command"])
        .role(link)
        .role(mocap)
        .role(sensing_role().depends_on(&["mocap"]))
        .write(&dir);
    let log = dir.join("pipeline.log");
    let mut launcher = launch_logged(&pipeline, &prefix, &[], &log);
    let state = |want: &'static str| {
        wait_for(Duration::from_secs(20), || {
            role(&try_ps(&prefix)?, "mocap").filter(|r| r["state"] == want)
        })
        .unwrap_or_else(|| {
            panic!(
                "mocap never {want}: {:?}\n{}",
                try_ps(&prefix),
                std::fs::read_to_string(&log).unwrap_or_default()
            )
        })
    };
    state("ready");
    // Frames of all four modules' rigid-body markers, head to tail, from the 3.1 multicast.
    let m = last(&prefix, "mocap");
    let markers = m["markers_m"].as_array().unwrap();
    assert_eq!(markers.len(), 8, "{m}");
    let x = |i: usize| markers[i][0].as_f64().unwrap();
    assert!(x(0) > x(7), "head ahead of the tail along +x: {m}");
    let joined = log_lines(&log, "mocap", "connected to the NatNet server");
    assert!(
        joined.iter().any(|l| l.contains("stream_version=3.1.0.0")
            && l.contains(&format!("transport=multicast 239.255.42.99:{data_port}"))),
        "{joined:?}"
    );
    let st = last(&prefix, "state");
    assert_eq!(st["pose_valid"], true, "sensing has the pose: {st}");

    // The server falls silent: degraded in `srs ps`, with the reason.
    let stopped = run(
        &mut srs(&prefix, &["stop", "link"]),
        Duration::from_secs(30),
    );
    assert!(stopped.status.success());
    let r = state("degraded");
    let e = r["last_error"].as_str().unwrap();
    assert!(
        e.contains("no NatNet frame from 127.0.0.1") || e.contains("NAT_CONNECT"),
        "{r}"
    );
    let text =
        String::from_utf8_lossy(&run(&mut srs(&prefix, &["ps"]), Duration::from_secs(30)).stdout)
            .into_owned();
    assert!(
        text.lines()
            .any(|l| l.contains("mocap") && l.contains("degraded")),
        "{text}"
    );
    // Back: the client connects again by itself.
    let started = run(
        &mut srs(&prefix, &["start", "link"]),
        Duration::from_secs(30),
    );
    assert!(started.status.success());
    state("ready");
    // None came while the server was gone: any frame now is the new server's.
    assert!(
        try_last(&prefix, "mocap").is_some(),
        "no frames from the restarted server"
    );

    let status = launcher
        .interrupt_and_wait(Duration::from_secs(15))
        .expect("launcher did not stop");
    assert!(status.success());
    assert!(leftover_files(&prefix).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
