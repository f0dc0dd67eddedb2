//! `srs-sim --natnet` against OptiTrack's own NatNet SDK Python sample client (PyPI `natnetsdk`
//! 4.1.1, its `NatNetClient` class, driven by `tests/support/natnet_sdk_client.py` in the
//! station's venv), issue 19: NatNet 3.0, 3.1, 4.0 and 4.1, unicast and multicast.
//!
//! One unicast sim (its own bitstream 3.1) serves four sample clients at once, each asking for
//! 4.1 in NAT_CONNECT as the sample does and reaching its version with the sample's
//! `set_nat_net_version` (`Bitstream,X.Y`); four multicast sims, one per version, each serve one.
//! Every client must decode the model definitions and frames completely (every byte), with the
//! markers of each frame equal to the ones the project's own decoder reads from the same server
//! at the same frame number, labeled markers flagged 0x0A and rigid bodies tracked.
//!
//! The matrix (version × transport → frames decoded, markers ok) goes to stderr:
//! `cargo test -p srs-e2e --test natnet_sdk -- --nocapture`.

use serde_json::Value;
use socket2::{Domain, Protocol, Socket, Type};
use srs_e2e::*;
use srs_mocap::codec::{self, DataSet, Inbound, ModelDef, ParsePolicy, Version};
use std::collections::{HashMap, HashSet};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const VERSIONS: [&str; 4] = ["3.0", "3.1", "4.0", "4.1"];
const GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 99);
/// Frames each sample client decodes (the script keeps them all as samples).
const FRAMES: usize = 40;

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free UDP port")
        .port()
}

/// One `srs-sim --natnet` in a pipeline of its own.
struct Sim {
    _launcher: Proc,
    dir: PathBuf,
    log: PathBuf,
    command_port: u16,
    data_port: u16,
    multicast: bool,
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn start_sim(tag: &str, version: &str, multicast: bool) -> Sim {
    let prefix = unique_prefix(tag);
    let dir = fresh_dir(&prefix);
    let (command_port, data_port) = (free_udp_port(), free_udp_port());
    let (cp, dp) = (command_port.to_string(), data_port.to_string());
    let mut link = RoleBuilder::new("link", "srs-sim")
        .implementation("sim")
        .args(&["--scenario", &deploy_file("scenarios/ilc-straight.toml")])
        .args(&["--natnet", "127.0.0.1", "--natnet-command-port", &cp])
        .args(&["--natnet-data-port", &dp, "--natnet-version", version]);
    if multicast {
        link = link.args(&["--natnet-multicast", &GROUP.to_string()]);
    }
    let pipeline = PipelineBuilder::new(tag)
        .external(&["command"])
        .role(link.publishes(&["telemetry"]).subscribes(&["command"]))
        .write(&dir);
    let log = dir.join("pipeline.log");
    let launcher = launch_logged(&pipeline, &prefix, &[], &log);
    Sim {
        _launcher: launcher,
        dir,
        log,
        command_port,
        data_port,
        multicast,
    }
}

/// A frame's marker sets: (name, positions).
type MarkerSets = Vec<(String, Vec<[f32; 3]>)>;

/// What the project's own decoder read from one server.
#[derive(Default)]
struct Seen {
    version: Option<Version>,
    model: Option<ModelDef>,
    /// Marker sets per frame number.
    frames: HashMap<i32, MarkerSets>,
    /// Where multicast frames came from.
    multicast_sources: HashSet<SocketAddr>,
}

/// The project's NatNet decoder as a second client of `sim`, until `stop`: NAT_CONNECT (no
/// version asked, so the server's announcement is the stream's), the model, keep-alives, and
/// every frame (multicast: from the group, as the mocap role receives it).
fn reference(sim: &Sim, stop: Arc<AtomicBool>) -> (Arc<Mutex<Seen>>, std::thread::JoinHandle<()>) {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let server = SocketAddr::from(([127, 0, 0, 1], sim.command_port));
    let command = UdpSocket::bind("127.0.0.1:0").unwrap();
    command.set_nonblocking(true).unwrap();
    let data = sim.multicast.then(|| {
        let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP)).unwrap();
        s.set_reuse_address(true).unwrap();
        s.bind(&SocketAddr::V4(SocketAddrV4::new(GROUP, sim.data_port)).into())
            .unwrap();
        s.join_multicast_v4(&GROUP, &Ipv4Addr::LOCALHOST).unwrap();
        s.set_nonblocking(true).unwrap();
        UdpSocket::from(s)
    });
    let out = seen.clone();
    let handle = std::thread::spawn(move || {
        let mut buf = vec![0u8; 65_536];
        let mut last_ask = Instant::now() - Duration::from_secs(1);
        while !stop.load(Ordering::Relaxed) {
            let (version, has_model) = {
                let s = out.lock().unwrap();
                (s.version, s.model.is_some())
            };
            if last_ask.elapsed() > Duration::from_millis(300) {
                let ask = match version {
                    None => codec::connect_request(None),
                    Some(_) if !has_model => codec::modeldef_request(),
                    Some(_) => codec::keepalive(),
                };
                // Refused while the sim is not up yet: asked again.
                let _ = command.send_to(&ask, server);
                last_ask = Instant::now();
            }
            for (k, sock) in std::iter::once(&command).chain(data.as_ref()).enumerate() {
                while let Ok((n, from)) = sock.recv_from(&mut buf) {
                    let mut s = out.lock().unwrap();
                    if k == 1 {
                        s.multicast_sources.insert(from);
                    }
                    match codec::decode(&buf[..n], s.version, ParsePolicy::Strict) {
                        Ok(Inbound::ServerInfo(i)) => s.version = Some(i.protocol_version),
                        Ok(Inbound::ModelDef(m)) => s.model = Some(m),
                        Ok(Inbound::Frame(f)) => {
                            let sets = f
                                .marker_sets
                                .iter()
                                .map(|m| (m.name.clone(), m.markers.clone()))
                                .collect();
                            s.frames.insert(f.frame_number, sets);
                        }
                        Ok(_) => {}
                        // Multicast frames before SERVERINFO have no version yet.
                        Err(codec::DecodeError::NoVersion { .. }) => {}
                        Err(e) => panic!("the project's decoder refused the sim's datagram: {e}"),
                    }
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    });
    (seen, handle)
}

fn f32s(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// The model the sample decoded, as the project's decoder read it from the same server.
fn expected_model(m: &ModelDef, v: Version) -> Value {
    let mut sets = Vec::new();
    let mut bodies = Vec::new();
    for d in &m.datasets {
        match d {
            DataSet::MarkerSet(s) => sets.push(serde_json::json!([s.name, s.marker_names])),
            DataSet::RigidBody(b) => {
                let mut names = codec::rigid_body_markers(b, v).unwrap().names;
                if names.is_empty() {
                    // Before 4.0 there are no marker names: the sample leaves "" for each.
                    names = vec![String::new(); 2];
                }
                bodies.push(serde_json::json!([b.name, b.id, names]));
            }
            _ => {}
        }
    }
    serde_json::json!({ "marker_sets": sets, "rigid_bodies": bodies })
}

/// Checks one sample client's result; returns (frames decoded, frames whose markers matched).
fn check(c: &Value, seen: &Seen, server_version: &str) -> (u64, usize) {
    let want = c["want"].as_str().unwrap();
    let (wmaj, wmin) = want.split_once('.').unwrap();
    let want_v = Version::new(wmaj.parse().unwrap(), wmin.parse().unwrap(), 0, 0);
    let unicast = c["mode"] == "unicast";
    let ctx = format!("{} {want}: {}", c["mode"], {
        let mut short = c.clone();
        short["samples"] = Value::Null;
        short
    });
    // What the server announced to this client is what it streams to it: the 4.1 the sample
    // asks for in unicast, the shared stream's version in multicast.
    let announced = if unicast { "4.1" } else { server_version };
    assert_eq!(
        c["announced"].as_array().unwrap()[..2],
        [
            announced[..1].parse::<u64>().unwrap(),
            announced[2..].parse::<u64>().unwrap()
        ]
        .map(Value::from),
        "{ctx}"
    );
    let switched = unicast && want != "4.1";
    assert_eq!(
        c["bitstream_reply"],
        if switched {
            Value::from(0)
        } else {
            Value::Null
        },
        "{ctx}"
    );
    assert_eq!(
        c["decodes_as"],
        serde_json::json!([want_v.major, want_v.minor]),
        "{ctx}"
    );
    assert_eq!(c["errors"], serde_json::json!([]), "{ctx}");
    assert_eq!(c["frames_bad"], 0, "{ctx}");
    assert_eq!(c["note"], "", "{ctx}");
    let model = &c["model"];
    assert_eq!(model["exact"], true, "{ctx}");
    assert_eq!(model["decoded_as"], c["decodes_as"], "{ctx}");
    let reference = seen.model.as_ref().expect("the reference has the model");
    // The reference decodes the server's own version; names do not depend on it, but rigid
    // body marker names exist from 4.0 on only.
    let mut want_model = expected_model(reference, seen.version.unwrap());
    if want_v.major < 4 {
        for b in want_model["rigid_bodies"].as_array_mut().unwrap() {
            b[2] = serde_json::json!(["", ""]);
        }
    } else if seen.version.unwrap().major < 4 {
        for b in want_model["rigid_bodies"].as_array_mut().unwrap() {
            b[2] = serde_json::json!(["head", "tail"]);
        }
    }
    assert_eq!(model["marker_sets"], want_model["marker_sets"], "{ctx}");
    assert_eq!(model["rigid_bodies"], want_model["rigid_bodies"], "{ctx}");
    let snake0: Vec<&str> = ["m1_head", "m1_tail", "m2_head", "m2_tail"]
        .into_iter()
        .chain(["m3_head", "m3_tail", "m4_head", "m4_tail"])
        .collect();
    assert_eq!(
        model["marker_sets"][0],
        serde_json::json!(["snake0", snake0]),
        "{ctx}"
    );
    let body_ids: Vec<i64> = model["rigid_bodies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b[1].as_i64().unwrap())
        .collect();

    let samples = c["samples"].as_array().unwrap();
    assert!(samples.len() >= FRAMES.min(20), "{ctx}");
    let mut matched = 0;
    for s in samples {
        assert_eq!(s["decoded_as"], c["decodes_as"], "{ctx}");
        let sets: Vec<(String, Vec<Vec<f32>>)> = s["marker_sets"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| {
                let pts = m[1].as_array().unwrap().iter().map(f32s).collect();
                (m[0].as_str().unwrap().to_owned(), pts)
            })
            .collect();
        assert_eq!(sets[0].0, "snake0", "{ctx}");
        assert_eq!(sets[0].1.len(), 8, "{ctx}");
        // The same markers as the project's decoder read at this frame number.
        let n = s["frame"].as_i64().unwrap() as i32;
        if let Some(r) = seen.frames.get(&n) {
            let r: Vec<(String, Vec<Vec<f32>>)> = r
                .iter()
                .map(|(name, p)| (name.clone(), p.iter().map(|q| q.to_vec()).collect()))
                .collect();
            assert_eq!(sets, r, "frame {n}: {ctx}");
            matched += 1;
        }
        // Labeled markers: each module's head then tail, as the marker set, flagged 0x0A.
        let labeled = s["labeled"].as_array().unwrap();
        assert_eq!(labeled.len(), 8, "{ctx}");
        for (i, m) in labeled.iter().enumerate() {
            let id = m[0].as_i64().unwrap();
            assert_eq!(id >> 16, body_ids[i / 2], "{ctx}");
            assert_eq!(id & 0xFFFF, (i % 2 + 1) as i64, "{ctx}");
            assert_eq!(m[1], 0x0A, "labeled marker flags: {ctx}");
            let pos: Vec<f32> = f32s(&Value::from(m.as_array().unwrap()[2..].to_vec()));
            assert_eq!(pos, sets[0].1[i], "{ctx}");
        }
        let bodies = s["rigid_bodies"].as_array().unwrap();
        assert_eq!(bodies.len(), 4, "{ctx}");
        for (b, id) in bodies.iter().zip(&body_ids) {
            assert_eq!(
                (b[0].as_i64().unwrap(), &b[1]),
                (*id, &Value::Bool(true)),
                "{ctx}"
            );
        }
    }
    assert!(
        matched * 2 >= samples.len(),
        "only {matched} of {} frames were also seen by the reference: {ctx}",
        samples.len()
    );
    (c["frames_ok"].as_u64().unwrap(), matched)
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("support/natnet_sdk_client.py")
}

#[test]
fn natnet_sdk_sample_client_decodes_every_version_unicast_and_multicast() {
    let python = venv_python();
    let _ = bin("srs-sim");
    // The unicast server's own bitstream is 3.1: a client that asks for 4.1 must be told 4.1.
    let unicast = start_sim("natnet_sdk_uc", "3.1", false);
    let multicast: Vec<Sim> = VERSIONS
        .iter()
        .map(|v| start_sim(&format!("natnet_sdk_mc{}", v.replace('.', "")), v, true))
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let sims: Vec<(&Sim, &str)> = std::iter::once((&unicast, "3.1"))
        .chain(multicast.iter().zip(VERSIONS))
        .collect();
    let refs: Vec<_> = sims
        .iter()
        .map(|(s, _)| reference(s, stop.clone()))
        .collect();
    // Multicast goes out from the data port, as Motive sends it.
    for (sim, (seen, _)) in multicast.iter().zip(&refs[1..]) {
        let from = wait_for(Duration::from_secs(60), || {
            let s = seen.lock().unwrap();
            (!s.multicast_sources.is_empty()).then(|| s.multicast_sources.clone())
        });
        let want = SocketAddr::from(([127, 0, 0, 1], sim.data_port));
        assert_eq!(from, Some(HashSet::from([want])), "multicast sender");
    }
    // Every server streams (to the reference) before the sample clients start.
    for ((sim, _), (seen, _)) in sims.iter().zip(&refs) {
        let up = wait_for(Duration::from_secs(60), || {
            let s = seen.lock().unwrap();
            (s.model.is_some() && !s.frames.is_empty()).then_some(())
        });
        assert!(
            up.is_some(),
            "the sim on command port {} never streamed:\n{}",
            sim.command_port,
            std::fs::read_to_string(&sim.log).unwrap_or_default()
        );
    }
    let mut jobs: Vec<String> = VERSIONS
        .iter()
        .map(|v| format!("unicast:{v}:127.0.0.1:{}", unicast.command_port))
        .collect();
    jobs.extend(multicast.iter().zip(VERSIONS).map(|(s, v)| {
        format!(
            "multicast:{v}:127.0.0.1:{}:{GROUP}:{}",
            s.command_port, s.data_port
        )
    }));
    // The script bounds every wait itself (connect, model, frames), so it always ends.
    let out = Command::new(&python)
        .arg(script())
        .args(["--frames", &FRAMES.to_string()])
        .args(&jobs)
        .output()
        .expect("running the NatNet SDK sample client");
    stop.store(true, Ordering::Relaxed);
    let seen: Vec<Seen> = refs
        .into_iter()
        .map(|(seen, h)| {
            h.join().expect("reference decoder");
            Arc::try_unwrap(seen).ok().unwrap().into_inner().unwrap()
        })
        .collect();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let result: Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{e}: {}\n{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert_eq!(result["sdk"], "natnetsdk 4.1.1");
    let clients = result["clients"].as_array().unwrap();
    assert_eq!(clients.len(), 8);
    let mut rows = Vec::new();
    for (i, c) in clients.iter().enumerate() {
        // Jobs 0..4 are the unicast sim's clients, 4..8 one multicast sim each.
        let (s, server_version) = if i < 4 {
            (&seen[0], "3.1")
        } else {
            (&seen[i - 3], VERSIONS[i - 4])
        };
        let (frames, matched) = check(c, s, server_version);
        rows.push(format!(
            "| {} | {:<9} | {:>2} frames decoded, every byte; {matched:>2} compared with the project's decoder: markers equal | {} |",
            c["want"].as_str().unwrap(),
            c["mode"].as_str().unwrap(),
            frames,
            c["frames_before_switch"]
        ));
    }
    eprintln!(
        "NatNet SDK sample client (natnetsdk 4.1.1) against srs-sim --natnet\n\
         | version | transport | result | frames before its version was settled: SERVERINFO, Bitstream reply (not counted) |\n\
         |---|---|---|---|\n{}",
        rows.join("\n")
    );
}
