//! `srs-bridge bench`: N snakes' telemetry at a rate, measured at a local subscriber (one
//! iceoryx2 hop, event wake-up, as between two roles) and at a subscriber behind two bridges
//! (station A's bridge puts it on Zenoh, station B's publishes it in B's prefix), both woken by
//! events. Two real `srs-bridge` processes run under prefixes of their own; `--wrap-a` /
//! `--wrap-b` run them in network namespaces (`ip netns exec NS`) for a real link.

use anyhow::{Context, Result, anyhow, bail};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use srs_bridge::stats::{self, Row, Rx};
use srs_runtime::msgs::{Message, Telemetry, Topic};
use srs_runtime::{cleanup_prefix, now_ns, open_pubsub};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::relay::iox;

#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Snake counts to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,16,64")]
    snakes: Vec<u16>,
    /// Telemetry rate per snake, Hz.
    #[arg(long, default_value_t = 60.0)]
    rate: f64,
    /// Seconds measured per snake count (after every snake has crossed the bridge once).
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Where station B's bridge listens and A's connects.
    #[arg(long, default_value = "tcp/127.0.0.1:17447")]
    endpoint: String,
    /// Command that runs station A's bridge, e.g. "ip netns exec lab-a" (split at spaces).
    #[arg(long)]
    wrap_a: Option<String>,
    /// The same for station B.
    #[arg(long)]
    wrap_b: Option<String>,
    /// Also write the rows as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

struct Bridge {
    child: Child,
    log: PathBuf,
}

impl Bridge {
    fn start(wrap: &Option<String>, prefix: &str, config: &Path, log: PathBuf) -> Result<Self> {
        let exe = std::env::current_exe().context("locating srs-bridge")?;
        let mut words: Vec<String> = wrap
            .as_deref()
            .unwrap_or("")
            .split_whitespace()
            .map(str::to_owned)
            .collect();
        words.push(exe.display().to_string());
        let out =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let child = Command::new(&words[0])
            .args(&words[1..])
            .args(["--prefix", prefix, "--config"])
            .arg(config)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdin(Stdio::null())
            .stdout(out.try_clone()?)
            .stderr(out)
            .spawn()
            .with_context(|| format!("starting {}", words.join(" ")))?;
        Ok(Self { child, log })
    }

    fn check(&mut self) -> Result<()> {
        if let Some(s) = self.child.try_wait()? {
            let log = std::fs::read_to_string(&self.log).unwrap_or_default();
            bail!("a bridge exited ({s}):\n{log}");
        }
        Ok(())
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        // SAFETY: signalling our own child by pid; it has not been reaped yet.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A thread that receives every snake's telemetry in `prefix`, woken by events.
fn receiver(
    prefix: String,
    snakes: u16,
    stop: Arc<AtomicBool>,
    seen: Arc<Mutex<Vec<bool>>>,
) -> std::thread::JoinHandle<Result<Vec<Rx>>> {
    std::thread::spawn(move || {
        let node = iox::node(&prefix, "bench.rx")?;
        let mut subs: Vec<Subscriber<ipc::Service, Telemetry, ()>> = Vec::new();
        let mut listeners: Vec<Listener<ipc::Service>> = Vec::new();
        let mut services = Vec::new();
        for k in 0..snakes {
            let s = open_pubsub::<Telemetry>(&node, k)?;
            subs.push(
                s.subscriber_builder()
                    .create()
                    .map_err(|e| anyhow!("subscriber: {e:?}"))?,
            );
            listeners.push(
                iox::event(&node, Topic::Telemetry, k)?
                    .listener_builder()
                    .create()
                    .map_err(|e| anyhow!("listener: {e:?}"))?,
            );
            services.push(s);
        }
        let waitset = WaitSetBuilder::new()
            .create::<ipc::Service>()
            .map_err(|e| anyhow!("WaitSet: {e:?}"))?;
        let guards = listeners
            .iter()
            .map(|l| {
                waitset
                    .attach_notification(l)
                    .map_err(|e| anyhow!("attach: {e:?}"))
            })
            .collect::<Result<Vec<_>>>()?;
        let index: std::collections::HashMap<_, _> = guards
            .iter()
            .enumerate()
            .map(|(k, g)| (WaitSetAttachmentId::from_guard(g), k))
            .collect();
        let mut rx: Vec<Rx> = Vec::new();
        let mut failure = None;
        while !stop.load(Ordering::Relaxed) {
            waitset
                .wait_and_process_once_with_timeout(
                    |id| {
                        if let Some(&k) = index.get(&id) {
                            let _ = listeners[k].try_wait(|_| {});
                            loop {
                                match subs[k].receive() {
                                    Ok(Some(s)) => {
                                        let now = now_ns();
                                        let h = s.payload().header();
                                        rx.push((h.snake, h.seq, now.saturating_sub(h.origin_ns)));
                                        if let Ok(mut v) = seen.lock()
                                            && let Some(b) = v.get_mut(h.snake as usize)
                                        {
                                            *b = true;
                                        }
                                    }
                                    Ok(None) => break,
                                    Err(e) => {
                                        failure = Some(anyhow!("receive: {e:?}"));
                                        return CallbackProgression::Stop;
                                    }
                                }
                            }
                        }
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(50),
                )
                .map_err(|e| anyhow!("waiting: {e:?}"))?;
            if let Some(e) = failure.take() {
                return Err(e);
            }
        }
        Ok(rx)
    })
}

/// Publishes every snake's telemetry at `rate` on an open-loop schedule; `seq` is the tick
/// being sent (header seq = tick, origin = intended send time).
fn publisher(
    prefix: String,
    snakes: u16,
    rate: f64,
    stop: Arc<AtomicBool>,
    seq: Arc<AtomicU64>,
) -> std::thread::JoinHandle<Result<()>> {
    std::thread::spawn(move || {
        let node = iox::node(&prefix, "bench.tx")?;
        let mut pubs = Vec::new();
        let mut notifiers = Vec::new();
        let mut services = Vec::new();
        for k in 0..snakes {
            let s = open_pubsub::<Telemetry>(&node, k)?;
            pubs.push(
                s.publisher_builder()
                    .create()
                    .map_err(|e| anyhow!("publisher: {e:?}"))?,
            );
            notifiers.push(
                iox::event(&node, Topic::Telemetry, k)?
                    .notifier_builder()
                    .create()
                    .map_err(|e| anyhow!("notifier: {e:?}"))?,
            );
            services.push(s);
        }
        let period = Duration::from_secs_f64(1.0 / rate);
        let start = Instant::now() + Duration::from_millis(100);
        let start_ns = now_ns() + 100_000_000;
        let mut tick: u64 = 0;
        while !stop.load(Ordering::Relaxed) {
            let due = start + period.mul_f64(tick as f64);
            // Sleep to just before the send time, then spin: a timer's slack would be charged
            // to both paths alike and hide the difference.
            loop {
                let now = Instant::now();
                if now >= due {
                    break;
                }
                let left = due - now;
                if left > Duration::from_micros(300) {
                    std::thread::sleep(left - Duration::from_micros(200));
                } else {
                    std::hint::spin_loop();
                }
            }
            let intended = start_ns + (period.as_nanos() as u64) * tick;
            tick += 1;
            seq.store(tick, Ordering::Relaxed);
            for k in 0..snakes as usize {
                let mut t = Telemetry::zeroed();
                t.header.snake = k as u16;
                t.header.seq = tick;
                t.header.stamp_ns = now_ns();
                t.header.origin_ns = intended;
                t.n_modules = 4;
                pubs[k].send_copy(t).map_err(|e| anyhow!("send: {e:?}"))?;
                notifiers[k]
                    .notify()
                    .map_err(|e| anyhow!("notify: {e:?}"))?;
            }
        }
        Ok(())
    })
}

fn measure(a: &BenchArgs, snakes: u16, dir: &Path) -> Result<Row> {
    let pid = std::process::id();
    let pa = format!("bench_a_{pid}_{snakes}_");
    let pb = format!("bench_b_{pid}_{snakes}_");
    let last = snakes - 1;
    let cfg_a = dir.join(format!("a-{snakes}.toml"));
    let cfg_b = dir.join(format!("b-{snakes}.toml"));
    std::fs::write(
        &cfg_a,
        format!(
            "station = \"bench-a\"\nconnect = [\"{}\"]\nreconnect_ms = 500\n[[out]]\ntopics = [\"telemetry\"]\nsnakes = [\"0-{last}\"]\n",
            a.endpoint
        ),
    )?;
    std::fs::write(
        &cfg_b,
        format!(
            "station = \"bench-b\"\nlisten = [\"{}\"]\n[[in]]\nfrom = \"bench-a\"\ntopics = [\"telemetry\"]\nsnakes = [\"0-{last}\"]\n",
            a.endpoint
        ),
    )?;
    let stop_rx = Arc::new(AtomicBool::new(false));
    let stop_tx = Arc::new(AtomicBool::new(false));
    let seen_local = Arc::new(Mutex::new(vec![false; snakes as usize]));
    let seen_bridged = Arc::new(Mutex::new(vec![false; snakes as usize]));
    let result = (|| -> Result<Row> {
        let mut b = Bridge::start(&a.wrap_b, &pb, &cfg_b, dir.join(format!("b-{snakes}.log")))?;
        let mut ba = Bridge::start(&a.wrap_a, &pa, &cfg_a, dir.join(format!("a-{snakes}.log")))?;
        let local = receiver(
            pa.clone(),
            snakes,
            Arc::clone(&stop_rx),
            Arc::clone(&seen_local),
        );
        let bridged = receiver(
            pb.clone(),
            snakes,
            Arc::clone(&stop_rx),
            Arc::clone(&seen_bridged),
        );
        let seq = Arc::new(AtomicU64::new(0));
        let tx = publisher(
            pa.clone(),
            snakes,
            a.rate,
            Arc::clone(&stop_tx),
            Arc::clone(&seq),
        );
        // Warm-up: until every snake has crossed the bridge (connection, declarations).
        let end = Instant::now() + Duration::from_secs(30);
        loop {
            b.check()?;
            ba.check()?;
            if seen_bridged
                .lock()
                .map(|v| v.iter().all(|&x| x))
                .unwrap_or(false)
            {
                break;
            }
            if Instant::now() > end {
                bail!(
                    "not every snake crossed the bridge within 30 s (logs in {})",
                    dir.display()
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(500));
        let first = seq.load(Ordering::Relaxed) + 1;
        std::thread::sleep(Duration::from_secs_f64(a.duration));
        let window_end = seq.load(Ordering::Relaxed);
        // Let the last samples of the window arrive before stopping.
        std::thread::sleep(Duration::from_millis(500));
        stop_tx.store(true, Ordering::Relaxed);
        let tx_result = tx.join().map_err(|_| anyhow!("publisher panicked"))?;
        std::thread::sleep(Duration::from_millis(300));
        stop_rx.store(true, Ordering::Relaxed);
        let local = local.join().map_err(|_| anyhow!("receiver panicked"))??;
        let bridged = bridged.join().map_err(|_| anyhow!("receiver panicked"))??;
        tx_result?;
        b.check()?;
        ba.check()?;
        // Where loss happened, by the bridges' own counters.
        let node = iox::node(&pb, "bench.status")?;
        let st_b = bridge_status(&node, "bench-b").unwrap_or_default();
        let node_a = iox::node(&pa, "bench.status")?;
        let st_a = bridge_status(&node_a, "bench-a").unwrap_or_default();
        eprintln!(
            "  bridge a: {} put, {} not put; bridge b: {} published, {} seq gaps seen, {} duplicates",
            sum(&st_a, "samples"),
            sum(&st_a, "failed"),
            sum(&st_b, "samples"),
            sum(&st_b, "lost"),
            sum(&st_b, "duplicates")
        );
        let window = (first, window_end);
        let (ls, ll) = stats::evaluate(&local, window, snakes);
        let (bs, bl) = stats::evaluate(&bridged, window, snakes);
        Ok(Row {
            snakes,
            rate_hz: a.rate,
            local: ls,
            local_loss: ll,
            bridged: bs,
            bridged_loss: bl,
        })
    })();
    stop_tx.store(true, Ordering::Relaxed);
    stop_rx.store(true, Ordering::Relaxed);
    // The bridges were dropped (stopped) at the end of the closure.
    cleanup_prefix(&pa);
    cleanup_prefix(&pb);
    result
}

/// A bridge's `srs ps` answer, from its status service.
fn bridge_status(node: &Node<ipc::Service>, station: &str) -> Option<serde_json::Value> {
    use srs_runtime::msgs::{ControlOp, ControlRequest, ControlResponse, FixedStr};
    let name = ServiceName::new(&srs_bridge::status::service_name(station)).ok()?;
    let service = node
        .service_builder(&name)
        .request_response::<ControlRequest, ControlResponse>()
        .open()
        .ok()?;
    let client = service.client_builder().create().ok()?;
    let req = ControlRequest::new(ControlOp::Ps, FixedStr::empty(), FixedStr::empty());
    let pending = client.send_copy(req).ok()?;
    let end = Instant::now() + Duration::from_secs(3);
    while Instant::now() < end {
        if let Ok(Some(r)) = pending.receive() {
            return serde_json::from_str(r.payload().text.as_str()).ok();
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

/// A counter summed over a status's routes.
fn sum(status: &serde_json::Value, field: &str) -> u64 {
    status["routes"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|r| r[field].as_u64())
        .sum()
}

pub fn run(a: &BenchArgs) -> Result<()> {
    if !(a.rate.is_finite() && a.rate > 0.0 && a.rate <= 10_000.0) {
        bail!("--rate {}: must be in (0, 10000] Hz", a.rate);
    }
    if !(a.duration.is_finite() && a.duration > 0.0 && a.duration <= 3600.0) {
        bail!("--duration {}: must be in (0, 3600] s", a.duration);
    }
    if a.snakes.is_empty() || a.snakes.contains(&0) {
        bail!("--snakes {:?}: give snake counts of at least 1", a.snakes);
    }
    let dir = std::env::temp_dir().join(format!("srs-bridge-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut rows = Vec::new();
    for &n in &a.snakes {
        eprintln!(
            "measuring {n} snake(s) at {} Hz for {} s …",
            a.rate, a.duration
        );
        rows.push(measure(a, n, &dir).with_context(|| format!("{n} snakes"))?);
    }
    println!(
        "srs-bridge bench: telemetry ({} B) at {} Hz per snake, latency from the intended send time",
        core::mem::size_of::<Telemetry>(),
        a.rate
    );
    println!(
        "local: one iceoryx2 hop in the prefix; bridged: A's bridge → Zenoh {} → B's bridge → B's prefix",
        a.endpoint
    );
    print!("{}", stats::table(&rows));
    if let Some(p) = &a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|r| {
                serde_json::json!({"snakes": r.snakes, "rate_hz": r.rate_hz,
                    "local": {"p50_us": r.local.p50_us, "p99_us": r.local.p99_us, "max_us": r.local.max_us,
                              "expected": r.local_loss.expected, "received": r.local_loss.received, "duplicates": r.local_loss.duplicates},
                    "bridged": {"p50_us": r.bridged.p50_us, "p99_us": r.bridged.p99_us, "max_us": r.bridged.max_us,
                              "expected": r.bridged_loss.expected, "received": r.bridged_loss.received, "duplicates": r.bridged_loss.duplicates}})
            })
            .collect();
        std::fs::write(p, serde_json::to_string_pretty(&v)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
