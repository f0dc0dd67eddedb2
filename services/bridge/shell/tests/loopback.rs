//! Two real `srs-bridge` processes in one prefix on the loopback interface, and this test as a
//! remote station speaking Zenoh directly:
//!
//! * what the remote sends comes in only when its envelope matches: another type version, a
//!   wrong size, no envelope, a sample under this station's own name are refused (counted, in
//!   the heartbeat, in `srs ps`); a repeated or older seq is dropped; the rest is published with
//!   the header as sent;
//! * what goes out carries the local bytes and an envelope naming station, type and publisher;
//! * a second bridge exporting the topic the first one imports skips every bridged sample (no
//!   loop), while it exports a local publisher's samples of another snake.

use iceoryx2::prelude::*;
use srs_bridge::envelope::{Envelope, Layout, bytes_of, from_bytes};
use srs_msgs::{
    ControlOp, ControlRequest, ControlResponse, FixedStr, Heartbeat, Message, PlanRequest,
    SnakeState, Topic,
};
use srs_runtime::{Sub, cleanup_prefix, iox_config, open_pubsub};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// A put station x saw: key, payload, attachment.
type Put = (String, Vec<u8>, Option<Vec<u8>>);

struct Bridge(Child);

impl Bridge {
    fn start(prefix: &str, config: &std::path::Path, log: &std::path::Path) -> Bridge {
        let out = std::fs::File::create(log).unwrap();
        Bridge(
            Command::new(env!("CARGO_BIN_EXE_srs-bridge"))
                .args(["--prefix", prefix, "--config"])
                .arg(config)
                .env("RUST_LOG", "info")
                .stdin(Stdio::null())
                .stdout(out.try_clone().unwrap())
                .stderr(out)
                .spawn()
                .unwrap(),
        )
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // SAFETY: signalling our own child, not yet reaped.
        unsafe { libc::kill(self.0.id() as i32, libc::SIGINT) };
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct CleanPrefix(String);
impl Drop for CleanPrefix {
    fn drop(&mut self) {
        cleanup_prefix(&self.0);
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn until<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn state(seq: u64, speed: f64) -> SnakeState {
    let mut s = SnakeState::new(0, 4).unwrap();
    s.header.seq = seq;
    s.header.stamp_ns = 1_000 + seq;
    s.header.origin_ns = 500 + seq;
    s.speed = speed;
    s
}

/// The bridge's answer to `srs ps`; `None` while its service does not exist yet.
fn try_status(node: &Node<ipc::Service>, station: &str) -> Option<serde_json::Value> {
    let name = ServiceName::new(&srs_bridge::status::service_name(station)).unwrap();
    let service = node
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .ok()?;
    let client = service.client_builder().create().unwrap();
    let pending = client
        .send_copy(ControlRequest::new(
            ControlOp::Ps,
            FixedStr::empty(),
            FixedStr::empty(),
        ))
        .unwrap();
    let r = until("the status answer", Duration::from_secs(5), || {
        pending.receive().unwrap().map(|r| *r.payload())
    });
    assert_eq!(r.ok, 1, "{}", r.text.as_str());
    Some(serde_json::from_str(r.text.as_str()).unwrap())
}

fn status(node: &Node<ipc::Service>, station: &str) -> serde_json::Value {
    try_status(node, station).expect("the bridge's status service")
}

fn route<'a>(st: &'a serde_json::Value, dir: &str, topic: &str) -> &'a serde_json::Value {
    st["routes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["dir"] == dir && r["topic"] == topic)
        .unwrap_or_else(|| panic!("no {dir} route for {topic}: {st}"))
}

#[test]
fn envelopes_are_checked_duplicates_dropped_and_nothing_loops() {
    let prefix = format!("bridge_loopback_{}_", std::process::id());
    let _clean = CleanPrefix(prefix.clone());
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let relay_port = free_port();
    let home = dir.join("home.toml");
    std::fs::write(
        &home,
        format!(
            "station = \"home\"\nlisten = [\"tcp/127.0.0.1:{port}\"]\nlease_ms = 2000\n\
             [[in]]\nfrom = \"*\"\ntopics = [\"state\"]\nsnakes = [0]\n\
             [[out]]\ntopics = [\"plan_request\"]\nsnakes = [0]\n"
        ),
    )
    .unwrap();
    let relay = dir.join("relay.toml");
    std::fs::write(
        &relay,
        format!(
            "station = \"relay\"\nlisten = [\"tcp/127.0.0.1:{relay_port}\"]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n\
             [[out]]\ntopics = [\"state\"]\nsnakes = [0, 1]\n"
        ),
    )
    .unwrap();

    let cfg = iox_config(&prefix).unwrap();
    let node = NodeBuilder::new()
        .name(&NodeName::new("bridge-loopback-test").unwrap())
        .config(&cfg)
        .create::<ipc::Service>()
        .unwrap();
    let mut states = Sub::<SnakeState>::open(&node, 0).unwrap();
    let mut heartbeats = Sub::<Heartbeat>::open(&node, 0).unwrap();
    let _home = Bridge::start(&prefix, &home, &dir.join("home.log"));
    let _relay = Bridge::start(&prefix, &relay, &dir.join("relay.log"));

    // This test is station "x".
    let mut zc = zenoh::Config::default();
    zc.insert_json5("mode", "\"peer\"").unwrap();
    // Peers do not forward for each other: station x talks to both bridges directly.
    zc.insert_json5(
        "connect/endpoints",
        &format!("[\"tcp/127.0.0.1:{port}\", \"tcp/127.0.0.1:{relay_port}\"]"),
    )
    .unwrap();
    zc.insert_json5("listen/endpoints", "[]").unwrap();
    zc.insert_json5("scouting/gossip/enabled", "false").unwrap();
    zc.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let z = zenoh::open(zc).wait().unwrap();
    let _token = z.liveliness().declare_token("srs/x").wait().unwrap();
    let got: Arc<Mutex<Vec<Put>>> = Arc::default();
    let g = Arc::clone(&got);
    let _sub = z
        .declare_subscriber("srs/**")
        .callback(move |s| {
            g.lock().unwrap().push((
                s.key_expr().as_str().to_owned(),
                s.payload().to_bytes().into_owned(),
                s.attachment().map(|a| a.to_bytes().into_owned()),
            ))
        })
        .wait()
        .unwrap();

    // Both bridges are up and hear station x.
    until(
        "home's bridge to hear station x",
        Duration::from_secs(30),
        || {
            try_status(&node, "home")?["stations"]
                .as_array()?
                .iter()
                .any(|s| s["station"] == "x" && s["alive"] == true)
                .then_some(())
        },
    );
    until("relay's bridge", Duration::from_secs(30), || {
        try_status(&node, "relay")
    });
    // Zenoh routes a put only once the subscriber's declaration has arrived.
    std::thread::sleep(Duration::from_millis(500));

    let l = Layout::of::<SnakeState>();
    let put = |key: &str, payload: Vec<u8>, attachment: Option<Vec<u8>>| {
        let b = z.put(key, payload);
        match attachment {
            Some(a) => b.attachment(a).wait().unwrap(),
            None => b.wait().unwrap(),
        }
    };
    let env =
        |layout: Layout<'_>, station: &str| Envelope::new(station, layout, 77).encode().unwrap();
    let v2 = Layout {
        type_name: "srs::SnakeState/v2",
        ..l
    };
    let good = |seq, speed| bytes_of(&state(seq, speed)).to_vec();
    put("srs/x/0/state", good(1, 0.0), Some(env(v2, "x"))); // another version: refused
    put(
        "srs/x/0/state",
        good(2, 0.0)[..100].to_vec(),
        Some(env(l, "x")),
    ); // wrong size: refused
    put("srs/x/0/state", good(3, 0.0), None); // no envelope: refused
    put("srs/home/0/state", good(4, 0.0), Some(env(l, "home"))); // our own name: dropped
    put("srs/x/0/state", good(5, 0.5), Some(env(l, "x")));
    put("srs/x/0/state", good(5, 0.5), Some(env(l, "x"))); // duplicate
    put("srs/x/0/state", good(4, 0.4), Some(env(l, "x"))); // older
    put("srs/x/0/state", good(7, 0.7), Some(env(l, "x")));

    let mut received = Vec::new();
    until(
        "the two good samples at home",
        Duration::from_secs(10),
        || {
            while let Some(s) = states.recv().unwrap() {
                received.push(s);
            }
            (received.len() >= 2).then_some(())
        },
    );
    std::thread::sleep(Duration::from_millis(300));
    while let Some(s) = states.recv().unwrap() {
        received.push(s);
    }
    let seqs: Vec<u64> = received.iter().map(|s| s.header.seq).collect();
    assert_eq!(seqs, [5, 7], "only the matching, new samples are published");
    assert_eq!(
        received[1],
        state(7, 0.7),
        "published as sent, header and all"
    );

    let st = status(&node, "home");
    let r = route(&st, "in", "state");
    assert_eq!(r["samples"], 2, "{st}");
    assert_eq!(r["refused"], 3, "{st}");
    assert_eq!(r["duplicates"], 1, "{st}");
    assert_eq!(r["stale"], 1, "{st}");
    assert_eq!(r["lost"], 1, "seq 6 never came: {st}");
    assert_eq!(st["own"], 1, "{st}");
    assert!(
        st["last_refusal"]
            .as_str()
            .unwrap()
            .contains("srs/x/0/state"),
        "{st}"
    );
    // The refusals reach the heartbeat, the type mismatch named with both versions.
    let hb = until(
        "home's heartbeat reporting the refusal",
        Duration::from_secs(5),
        || {
            let mut found = None;
            while let Some(h) = heartbeats.recv().unwrap() {
                if h.role.as_str() == "bridge" && h.errors >= 1 {
                    found = Some(h);
                }
            }
            found
        },
    );
    let text = hb.last_error.as_str();
    assert!(
        text.contains("srs::SnakeState/v2") && text.contains("srs::SnakeState/v1"),
        "{text}"
    );

    // The relay exports state 0 and 1: 0 was published by home's bridge and is skipped; a
    // local publisher's state 1 goes out.
    let s1 = open_pubsub::<SnakeState>(&node, 1).unwrap();
    let p1 = s1.publisher_builder().create().unwrap();
    let mut local = state(9, 0.9);
    local.header.snake = 1;
    until("state 1 from the relay", Duration::from_secs(10), || {
        p1.send_copy(local).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        got.lock()
            .unwrap()
            .iter()
            .any(|(k, _, _)| k == "srs/relay/1/state")
            .then_some(())
    });
    let relay_st = status(&node, "relay");
    let r = route(&relay_st, "out", "state");
    assert_eq!(
        r["skipped"], 2,
        "both bridged samples skipped by origin: {relay_st}"
    );
    assert!(
        !got.lock()
            .unwrap()
            .iter()
            .any(|(k, _, _)| k == "srs/relay/0/state"),
        "a bridged sample went out again"
    );

    // Out: a local plan request leaves as srs/home/0/plan_request with its envelope.
    let sp = open_pubsub::<PlanRequest>(&node, 0).unwrap();
    let pp = sp.publisher_builder().create().unwrap();
    let mut req = PlanRequest::zeroed();
    req.header.seq = 3;
    req.request_id = 42;
    pp.send_copy(req).unwrap();
    let (payload, attachment) = until("the plan request on Zenoh", Duration::from_secs(10), || {
        got.lock()
            .unwrap()
            .iter()
            .find(|(k, _, _)| k == "srs/home/0/plan_request")
            .map(|(_, p, a)| (p.clone(), a.clone()))
    });
    let e = Envelope::decode(attachment.as_deref().expect("an envelope")).unwrap();
    assert_eq!(e.station, "home");
    assert_eq!(e.layout, Layout::of::<PlanRequest>());
    assert_eq!(e.publisher, pp.id().value());
    let back: PlanRequest = from_bytes(&payload).unwrap();
    assert_eq!((back.request_id, back.header.seq), (42, 3));
    assert_eq!(back.header().snake, 0);
    assert_eq!(Topic::PlanRequest.qos().history, 1);

    // A late station asks for history: the last plan request is answered from the cache.
    let replies = z.get("srs/home/0/plan_request").wait().unwrap();
    let reply = replies
        .recv_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("a reply");
    let sample = reply.result().expect("a sample");
    let back: PlanRequest = from_bytes(&sample.payload().to_bytes()).unwrap();
    assert_eq!(back.request_id, 42);

    drop(z);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A client-mode bridge started before its router exists stays up (degraded, reporting why)
/// and bridges once the router comes: a network outage never makes the role exit, which would
/// count towards the supervisor's restart limit and its safe state.
#[test]
fn a_client_waits_for_its_router_and_then_bridges() {
    let prefix = format!("bridge_client_{}_", std::process::id());
    let _clean = CleanPrefix(prefix.clone());
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let port = free_port();
    let cfg_path = dir.join("cl.toml");
    std::fs::write(
        &cfg_path,
        format!(
            "station = \"cl\"\nmode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\nreconnect_ms = 300\n\
             [[out]]\ntopics = [\"state\"]\nsnakes = [0]\n"
        ),
    )
    .unwrap();
    let cfg = iox_config(&prefix).unwrap();
    let node = NodeBuilder::new()
        .name(&NodeName::new("bridge-client-test").unwrap())
        .config(&cfg)
        .create::<ipc::Service>()
        .unwrap();
    let mut bridge = Bridge::start(&prefix, &cfg_path, &dir.join("cl.log"));
    let st = until("the client's status", Duration::from_secs(30), || {
        try_status(&node, "cl")
    });
    assert_eq!(st["session"]["open"], false, "{st}");
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        bridge.0.try_wait().unwrap().is_none(),
        "the bridge exited without its router"
    );

    let mut zc = zenoh::Config::default();
    zc.insert_json5("mode", "\"router\"").unwrap();
    zc.insert_json5("listen/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]"))
        .unwrap();
    zc.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let router = zenoh::open(zc).wait().unwrap();
    let got: Arc<Mutex<Vec<Put>>> = Arc::default();
    let g = Arc::clone(&got);
    let _sub = router
        .declare_subscriber("srs/cl/0/state")
        .callback(move |s| {
            g.lock().unwrap().push((
                s.key_expr().as_str().to_owned(),
                s.payload().to_bytes().into_owned(),
                None,
            ))
        })
        .wait()
        .unwrap();
    let service = open_pubsub::<SnakeState>(&node, 0).unwrap();
    let p = service.publisher_builder().create().unwrap();
    let mut seq = 0;
    until("state through the router", Duration::from_secs(30), || {
        seq += 1;
        p.send_copy(state(seq, 0.1)).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        (!got.lock().unwrap().is_empty()).then_some(())
    });
    let st = status(&node, "cl");
    assert_eq!(st["session"]["open"], true, "{st}");
    assert_eq!(st["session"]["routers"], 1, "{st}");
    let first: SnakeState = from_bytes(&got.lock().unwrap()[0].1).unwrap();
    assert!(first.header.seq >= 1 && first.header.seq <= seq);
    drop(bridge);
    let _ = std::fs::remove_dir_all(&dir);
}
