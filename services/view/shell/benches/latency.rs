//! Publish → live-view client latency, at 1 and 16 snakes (not a timed test: it prints a table).
//!
//! Per snake, state and telemetry at 60 Hz, command at 30 Hz and mocap at 120 Hz (the sim's and
//! the ILC's rates), each stamped with CLOCK_MONOTONIC (`srs_runtime::now_ns`, the same clock
//! machine-wide) just before it is sent; one `srs-view` process; a WebSocket client here
//! subscribed to every one of those channels takes `now_ns() − header.stamp_ns` of each
//! messageData it receives. That is publish → client receive: an upper bound on publish →
//! WebSocket send (it adds the client's read and the loopback hop).
//!
//! `cargo bench -p srs-view-shell --bench latency` (release); `SRS_BENCH_SECS` sets the measured
//! seconds per row (default 10, after 1 s of warm-up), `SRS_BENCH_SNAKES` the rows (default
//! `1,16`).

use hdrhistogram::Histogram;
use srs_msgs::{GaitCommand, Message, MocapFrame, SnakeState, Telemetry};
use srs_runtime::now_ns;
use std::collections::{HashMap, HashSet};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tungstenite::Message as Ws;
use tungstenite::client::IntoClientRequest;

/// (topic, period) of what each snake publishes.
const STREAMS: [(&str, Duration); 4] = [
    ("state", Duration::from_micros(16_667)),
    ("telemetry", Duration::from_micros(16_667)),
    ("command", Duration::from_micros(33_333)),
    ("mocap", Duration::from_micros(8_333)),
];
/// Offset of `stamp_ns` in every payload (the header comes first: snake, padding, seq, stamp).
const STAMP_AT: usize = 16;

fn publish(prefix: String, snakes: u16, stop: Arc<AtomicBool>, sent: Arc<AtomicU64>) {
    let node = srs_runtime::open_node(&prefix, "bench.view.pub").expect("node");
    macro_rules! pubs {
        ($m:ty) => {{
            (0..snakes)
                .map(|s| {
                    let svc = srs_runtime::open_pubsub::<$m>(&node, s).expect("service");
                    let p = svc.publisher_builder().create().expect("publisher");
                    (svc, p)
                })
                .collect::<Vec<_>>()
        }};
    }
    let state = pubs!(SnakeState);
    let telemetry = pubs!(Telemetry);
    let command = pubs!(GaitCommand);
    let mocap = pubs!(MocapFrame);
    let markers: Vec<[f64; 2]> = (0..18).map(|i| [0.05 * i as f64, 0.5]).collect();
    let start = Instant::now();
    let mut due = [start; STREAMS.len()];
    let mut seq = [0u64; STREAMS.len()];
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        for (k, (_, period)) in STREAMS.iter().enumerate() {
            if now < due[k] {
                continue;
            }
            due[k] += *period;
            seq[k] += 1;
            let seq = seq[k];
            for s in 0..snakes as usize {
                let snake = s as u16;
                macro_rules! send {
                    ($pubs:expr, $msg:expr) => {{
                        let mut m = $msg;
                        m.header_mut().snake = snake;
                        m.header_mut().seq = seq;
                        m.header_mut().stamp_ns = now_ns();
                        $pubs[s].1.send_copy(m).expect("send");
                    }};
                }
                match k {
                    0 => {
                        let mut m = SnakeState::new(snake, 8).expect("state");
                        m.pose_valid = 1;
                        m.pose = srs_msgs::Pose::new(1.0 + 1e-3 * seq as f64, 1.0, 0.0);
                        send!(state, m)
                    }
                    1 => send!(telemetry, Telemetry::new(snake, 8).expect("telemetry")),
                    2 => send!(command, GaitCommand::new(snake, 8).expect("command")),
                    _ => send!(mocap, MocapFrame::new(snake, &markers).expect("mocap")),
                }
                sent.fetch_add(1, Ordering::Relaxed);
            }
        }
        let next = due.iter().min().copied().unwrap_or(now);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d.min(Duration::from_millis(2)));
        }
    }
}

struct Row {
    snakes: u16,
    sent: u64,
    received: u64,
    hist: Histogram<u64>,
}

fn run(snakes: u16, secs: u64) -> Row {
    let prefix = format!("bench_view_{}_{snakes}_", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let sent = Arc::new(AtomicU64::new(0));
    let publisher = {
        let (p, st, se) = (prefix.clone(), Arc::clone(&stop), Arc::clone(&sent));
        std::thread::spawn(move || publish(p, snakes, st, se))
    };
    let mut view = Command::new(env!("CARGO_BIN_EXE_srs-view"))
        .args(["--prefix", &prefix, "--port", "0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting srs-view");
    let mut line = String::new();
    BufReader::new(view.stdout.take().expect("stdout"))
        .read_line(&mut line)
        .expect("the listening line");
    let url = line
        .trim()
        .strip_prefix("listening on ")
        .unwrap_or_else(|| panic!("{line:?}"))
        .to_owned();
    let addr = url.trim_start_matches("ws://").to_owned();
    let stream = TcpStream::connect(&addr).expect("connecting");
    stream.set_nodelay(true).expect("nodelay");
    stream
        .set_read_timeout(Some(Duration::from_millis(200)))
        .expect("timeout");
    let mut req = url.as_str().into_client_request().expect("request");
    req.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.sdk.v1".parse().expect("header"),
    );
    let (mut ws, _) = tungstenite::client(req, stream).expect("handshake");

    let wanted: HashSet<String> = (0..snakes)
        .flat_map(|s| STREAMS.iter().map(move |(t, _)| format!("srs/{s}/{t}")))
        .collect();
    let mut subscribed: HashMap<u64, String> = HashMap::new();
    let mut hist = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3).expect("histogram");
    let mut received = 0u64;
    let started = Instant::now();
    let mut measuring_from: Option<(Instant, u64)> = None;
    loop {
        let now = Instant::now();
        if measuring_from.is_none() && subscribed.len() == wanted.len() {
            // one second of warm-up once every channel is subscribed
            measuring_from = Some((now + Duration::from_secs(1), 0));
        }
        if let Some((from, sent0)) = measuring_from.as_mut()
            && now >= *from
            && *sent0 == 0
        {
            *sent0 = sent.load(Ordering::Relaxed).max(1);
        }
        if let Some((from, _)) = measuring_from
            && now >= from + Duration::from_secs(secs)
        {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(secs + 60),
            "only {} of {} channels advertised",
            subscribed.len(),
            wanted.len()
        );
        let msg = match ws.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(e) => panic!("reading: {e}"),
        };
        match msg {
            Ws::Binary(b) if b.len() > 13 + 4 + STAMP_AT + 8 && b[0] == 0x01 => {
                let t = now_ns();
                let body = &b[13 + 4..];
                let stamp = u64::from_le_bytes(body[STAMP_AT..STAMP_AT + 8].try_into().expect("8"));
                if measuring_from.is_some_and(|(from, s0)| Instant::now() >= from && s0 > 0) {
                    received += 1;
                    let us = t.saturating_sub(stamp) / 1000;
                    hist.saturating_record(us.max(1));
                }
            }
            Ws::Text(t) => {
                let v: serde_json::Value = serde_json::from_str(&t).expect("JSON");
                if v["op"] == "advertise" {
                    let mut subs = Vec::new();
                    for c in v["channels"].as_array().into_iter().flatten() {
                        let topic = c["topic"].as_str().unwrap_or_default();
                        if wanted.contains(topic) {
                            let id = c["id"].as_u64().expect("id");
                            subs.push(serde_json::json!({"id": id, "channelId": id}));
                            subscribed.insert(id, topic.to_owned());
                        }
                    }
                    if !subs.is_empty() {
                        let m = serde_json::json!({"op": "subscribe", "subscriptions": subs});
                        ws.send(Ws::Text(m.to_string().into())).expect("subscribe");
                    }
                }
            }
            _ => {}
        }
    }
    let sent_total = sent.load(Ordering::Relaxed) - measuring_from.map_or(0, |(_, s)| s);
    let _ = ws.close(None);
    // SAFETY: a signal to the child this bench started.
    unsafe { libc::kill(view.id() as i32, libc::SIGINT) };
    let _ = view.wait();
    stop.store(true, Ordering::Relaxed);
    publisher.join().expect("publisher");
    srs_runtime::cleanup_prefix(&prefix);
    Row {
        snakes,
        sent: sent_total,
        received,
        hist,
    }
}

fn main() {
    let secs: u64 = std::env::var("SRS_BENCH_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let rows: Vec<u16> = std::env::var("SRS_BENCH_SNAKES")
        .unwrap_or_else(|_| "1,16".into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    let profile = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    println!(
        "srs-view latency, publish -> WebSocket client receive (an upper bound on publish -> send); {secs} s per row, {profile} build"
    );
    println!(
        "{:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "snakes", "msgs/s", "sent", "received", "p50_us", "p99_us", "p99.9_us", "max_us"
    );
    for n in rows {
        let r = run(n, secs);
        println!(
            "{:>6} {:>9.0} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            r.snakes,
            r.received as f64 / secs as f64,
            r.sent,
            r.received,
            r.hist.value_at_quantile(0.5),
            r.hist.value_at_quantile(0.99),
            r.hist.value_at_quantile(0.999),
            r.hist.max()
        );
    }
}
