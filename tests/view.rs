//! The live view: `srs-view` on a prefix where this test publishes known state and world
//! messages; two WebSocket clients, one offering only `foxglove.sdk.v1` (the current Foxglove
//! app) and one only the legacy `foxglove.websocket.v1` (Lichtblick), each get their own
//! subprotocol back, serverInfo and the advertised channels, subscribe to `srs/0/state`, and decode
//! a message with the advertised ros2msg schema TEXT (parsed here, fields laid out with CDR
//! alignment) to the published values. The scene channel is advertised as `foxglove.SceneUpdate`.
//! A client offering an unknown subprotocol, or a malformed request, gets 400; one sending a
//! message over 64 KiB is closed; a 33rd connection gets 503; the view serves on after all that.

use serde_json::Value;
use srs_e2e::*;
use srs_msgs::{Circle, Message, SnakeState, World, WorldSpec};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tungstenite::Message as Ws;
use tungstenite::client::IntoClientRequest;

const ANGLES: [f64; 8] = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7, -0.8];

/// Publishes a world and, at 50 Hz, a state with known values on snake 0 until `stop`.
fn publish(prefix: String, stop: Arc<AtomicBool>) {
    let node = srs_runtime::open_node(&prefix, "test.view.pub").unwrap();
    let state_svc = srs_runtime::open_pubsub::<SnakeState>(&node, 0).unwrap();
    let world_svc = srs_runtime::open_pubsub::<World>(&node, 0).unwrap();
    let state_pub = state_svc.publisher_builder().create().unwrap();
    let world_pub = world_svc.publisher_builder().create().unwrap();
    let mut w = World::zeroed();
    let obstacle = Circle {
        x: 1.0,
        y: 1.0,
        r: 0.2,
    };
    w.world = WorldSpec::new([0.0, 0.0], [3.0, 2.0], &[obstacle]).unwrap();
    let mut seq = 0u64;
    while !stop.load(Ordering::Relaxed) {
        seq += 1;
        let mut s = SnakeState::new(0, 8).unwrap();
        s.header.seq = seq;
        s.header.stamp_ns = srs_runtime::now_ns();
        s.pose = srs_msgs::Pose::new(1.5, 0.75, 0.3);
        s.pose_valid = 1;
        s.period = 42;
        s.angle = ANGLES;
        state_pub.send_copy(s).unwrap();
        w.header.seq = seq;
        world_pub.send_copy(w).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A ros2msg primitive: its size, and how to read one as f64.
fn prim(name: &str) -> Option<usize> {
    Some(match name {
        "uint8" | "int8" | "bool" | "char" | "byte" => 1,
        "uint16" | "int16" => 2,
        "uint32" | "int32" | "float32" => 4,
        "uint64" | "int64" | "float64" => 8,
        _ => return None,
    })
}

/// Parses a ros2msg schema text (main message, then `MSG: pkg/Name` sections) into the leaves of
/// the main message: dotted path → (offset in the CDR body, primitive type, count).
fn layout(text: &str) -> HashMap<String, (usize, String, usize)> {
    let mut defs: HashMap<String, Vec<(String, String, usize)>> = HashMap::new();
    let mut current = String::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("===") {
            continue;
        }
        if let Some(name) = line.strip_prefix("MSG: ") {
            current = name.rsplit('/').next().unwrap().to_owned();
            continue;
        }
        let (ty, field) = line.split_once(' ').expect(line);
        let (ty, n) = match ty.split_once('[') {
            Some((t, n)) => (t, n.trim_end_matches(']').parse::<usize>().unwrap()),
            None => (ty, 1),
        };
        let ty = ty.rsplit('/').next().unwrap().to_owned();
        defs.entry(current.clone())
            .or_default()
            .push((ty, field.trim().to_owned(), n));
    }
    fn walk(
        defs: &HashMap<String, Vec<(String, String, usize)>>,
        def: &str,
        prefix: &str,
        off: &mut usize,
        out: &mut HashMap<String, (usize, String, usize)>,
    ) {
        for (ty, name, n) in &defs[def] {
            let path = if prefix.is_empty() {
                name.clone()
            } else {
                format!("{prefix}.{name}")
            };
            match prim(ty) {
                Some(size) => {
                    *off = off.next_multiple_of(size);
                    out.insert(path, (*off, ty.clone(), *n));
                    *off += size * n;
                }
                None => {
                    for i in 0..*n {
                        let p = if *n == 1 {
                            path.clone()
                        } else {
                            format!("{path}[{i}]")
                        };
                        walk(defs, ty, &p, off, out);
                    }
                }
            }
        }
    }
    let mut out = HashMap::new();
    walk(&defs, "", "", &mut 0, &mut out);
    out
}

fn read_f64(body: &[u8], l: &HashMap<String, (usize, String, usize)>, path: &str, i: usize) -> f64 {
    let (off, ty, n) = &l[path];
    assert!(i < *n, "{path}[{i}]");
    let size = prim(ty).unwrap();
    let at = off + i * size;
    let b = &body[at..at + size];
    match ty.as_str() {
        "float64" => f64::from_le_bytes(b.try_into().unwrap()),
        "float32" => f32::from_le_bytes(b.try_into().unwrap()) as f64,
        "uint8" => b[0] as f64,
        "uint16" => u16::from_le_bytes(b.try_into().unwrap()) as f64,
        "uint32" => u32::from_le_bytes(b.try_into().unwrap()) as f64,
        "uint64" => u64::from_le_bytes(b.try_into().unwrap()) as f64,
        t => panic!("type {t}"),
    }
}

type Client = tungstenite::WebSocket<TcpStream>;

/// A WebSocket client offering only `protocol`, and the server's answer.
fn connect(port: u16, protocol: &str) -> (Client, tungstenite::handshake::client::Response) {
    let stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let mut req = format!("ws://127.0.0.1:{port}/")
        .into_client_request()
        .unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", protocol.parse().unwrap());
    tungstenite::client(req, stream).unwrap_or_else(|e| panic!("{protocol}: handshake failed: {e}"))
}

/// Connects offering only `protocol`; checks the handshake, serverInfo, the advertisements, then
/// decodes one state message with its advertised schema.
fn client(port: u16, protocol: &str) {
    let (mut ws, resp) = connect(port, protocol);
    assert_eq!(
        resp.headers()["sec-websocket-protocol"],
        protocol,
        "the negotiated subprotocol"
    );
    let mut info = None;
    let mut channels: HashMap<String, Value> = HashMap::new();
    let end = Instant::now() + Duration::from_secs(20);
    while !(info.is_some()
        && channels.contains_key("srs/0/state")
        && channels.contains_key("srs/0/scene"))
    {
        assert!(
            Instant::now() < end,
            "{protocol}: no advertisement of srs/0/state and srs/0/scene: {channels:?}"
        );
        if let Ws::Text(t) = ws.read().unwrap() {
            let v: Value = serde_json::from_str(&t).unwrap();
            match v["op"].as_str() {
                Some("serverInfo") => info = Some(v),
                Some("advertise") => {
                    for c in v["channels"].as_array().unwrap() {
                        channels.insert(c["topic"].as_str().unwrap().to_owned(), c.clone());
                    }
                }
                _ => {}
            }
        }
    }
    let info = info.unwrap();
    assert_eq!(info["name"], "srs-view");
    let caps = info["capabilities"].as_array().unwrap();
    for denied in [
        "clientPublish",
        "services",
        "parameters",
        "parametersSubscribe",
    ] {
        assert!(
            !caps.iter().any(|c| c == denied),
            "{protocol}: {denied} in {caps:?}"
        );
    }
    let scene = &channels["srs/0/scene"];
    assert_eq!(scene["schemaName"], "foxglove.SceneUpdate");
    assert_eq!(scene["encoding"], "protobuf");
    let state = &channels["srs/0/state"];
    assert_eq!(state["encoding"], "cdr");
    assert_eq!(state["schemaEncoding"], "ros2msg");
    assert_eq!(state["schemaName"], "srs_msgs/msg/SnakeState");
    let id = state["id"].as_u64().unwrap();
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": id}]});
    ws.send(Ws::Text(sub.to_string().into())).unwrap();
    let l = layout(state["schema"].as_str().unwrap());
    loop {
        assert!(Instant::now() < end, "{protocol}: no message data");
        let Ws::Binary(b) = ws.read().unwrap() else {
            continue;
        };
        assert!(b.len() > 13);
        if b[0] != 0x01 {
            continue;
        }
        assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
        let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        assert!(log_time > 0);
        let payload = &b[13..];
        assert_eq!(&payload[..4], &[0, 1, 0, 0], "the CDR little-endian header");
        let body = &payload[4..];
        assert_eq!(body.len(), size_of::<SnakeState>());
        assert!(read_f64(body, &l, "header.seq", 0) >= 1.0);
        assert_eq!(read_f64(body, &l, "header.snake", 0), 0.0);
        assert_eq!(read_f64(body, &l, "pose.x", 0), 1.5);
        assert_eq!(read_f64(body, &l, "pose.y", 0), 0.75);
        assert_eq!(read_f64(body, &l, "pose.theta", 0), 0.3);
        assert_eq!(read_f64(body, &l, "period", 0), 42.0);
        assert_eq!(read_f64(body, &l, "n_modules", 0), 8.0);
        assert_eq!(read_f64(body, &l, "pose_valid", 0), 1.0);
        for (i, a) in ANGLES.iter().enumerate() {
            assert_eq!(read_f64(body, &l, "angle", i), *a, "angle[{i}]");
        }
        break;
    }
    let _ = ws.close(None);
}

/// Sends `request` raw and returns the status line of the answer.
fn raw_status(port: u16, request: &[u8]) -> String {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out);
    String::from_utf8_lossy(&out)
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned()
}

/// Sends `request` and reads the answer's head; returns its status line and the open stream.
fn upgrade_head(port: u16, request: &[u8]) -> (String, TcpStream) {
    let mut s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    s.write_all(request).unwrap();
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") && head.len() < 16 * 1024 {
        match s.read(&mut b) {
            Ok(1) => head.push(b[0]),
            _ => break,
        }
    }
    let status = String::from_utf8_lossy(&head)
        .lines()
        .next()
        .unwrap_or_default()
        .to_owned();
    (status, s)
}

#[test]
fn foxglove_and_lichtblick_clients_decode_live_topics() {
    let guard = PrefixGuard::new("view");
    let prefix = guard.prefix.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let publisher = {
        let (p, s) = (prefix.clone(), Arc::clone(&stop));
        std::thread::spawn(move || publish(p, s))
    };
    let mut view = Proc::spawn(
        "srs-view",
        Command::new(bin("srs-view"))
            .args(["--prefix", &prefix, "--port", "0"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    );
    let mut line = String::new();
    BufReader::new(view.child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let port: u16 = line
        .trim()
        .strip_prefix("listening on ws://127.0.0.1:")
        .unwrap_or_else(|| panic!("first line {line:?}"))
        .parse()
        .unwrap();

    let sdk = std::thread::spawn(move || client(port, "foxglove.sdk.v1"));
    let legacy = std::thread::spawn(move || client(port, "foxglove.websocket.v1"));
    let sdk = sdk.join();
    let legacy = legacy.join();

    let upgrade = |protocol: &str| {
        format!(
            "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Protocol: {protocol}\r\n\r\n"
        )
    };
    let unknown = raw_status(port, upgrade("foxglove.websocket.v2").as_bytes());
    let garbage = raw_status(port, b"\x00\xff\r\n\r\n");
    let huge = raw_status(port, &vec![b'A'; 20_000]);

    // A client that sends a message over 64 KiB is closed (the view is read-only).
    let big_closed = {
        let (mut ws, _) = connect(port, "foxglove.sdk.v1");
        let _ = ws.send(Ws::Text("x".repeat(100_000).into()));
        let end = Instant::now() + Duration::from_secs(10);
        loop {
            match ws.read() {
                Ok(_) if Instant::now() < end => continue,
                Ok(_) => break false,
                Err(_) => break true,
            }
        }
    };
    // 32 connections at most: viewers that finished their handshake are counted for sure, so
    // opening them one by one must end in a 503 after at most 32 (31 if the connection closed
    // above is still winding down on its thread).
    let mut held = Vec::new();
    let busy = loop {
        let (status, stream) = upgrade_head(port, upgrade("foxglove.sdk.v1").as_bytes());
        if status != "HTTP/1.1 101 Switching Protocols" || held.len() > 40 {
            break status;
        }
        held.push(stream);
    };
    let accepted = held.len();
    drop(held);
    std::thread::sleep(Duration::from_millis(300));
    // and the view still serves
    let again = std::thread::spawn(move || client(port, "foxglove.websocket.v1")).join();

    let status = view.interrupt_and_wait(Duration::from_secs(10));
    stop.store(true, Ordering::Relaxed);
    publisher.join().unwrap();
    // Every node of the prefix is gone (the view stopped, the publisher's thread ended): remove
    // the management segment this process's iceoryx2 made, as a supervisor does when it stops.
    srs_runtime::cleanup_prefix(&prefix);
    sdk.expect("the foxglove.sdk.v1 client");
    legacy.expect("the foxglove.websocket.v1 client");
    assert_eq!(unknown, "HTTP/1.1 400 Bad Request");
    assert_eq!(garbage, "HTTP/1.1 400 Bad Request");
    assert_eq!(huge, "HTTP/1.1 400 Bad Request");
    assert!(
        big_closed,
        "a 100 kB client message did not close the connection"
    );
    assert_eq!(
        busy, "HTTP/1.1 503 Service Unavailable",
        "after {accepted} viewers"
    );
    assert!(
        (31..=32).contains(&accepted),
        "{accepted} viewers before the 503"
    );
    again.expect("a client after the attacks");
    assert!(status.is_some_and(|s| s.success()), "srs-view: {status:?}");
}
