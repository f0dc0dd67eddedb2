//! `srs echo` and `srs hz`: the messages of one topic, decoded or timed.

use super::{LiveArgs, cli_node};
use anyhow::{Result, bail};
use iceoryx2::prelude::*;
use serde_json::Value;
use srs_runtime::msgs::*;
use srs_runtime::{Sub, now_ns};
use std::time::{Duration, Instant};

/// Flattens a JSON value into `key=value` pairs for the text form of `srs echo`.
fn to_text(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                to_text(x, &key, out);
            }
        }
        Value::Array(a) if a.iter().any(|x| x.is_object()) => {
            for (i, x) in a.iter().enumerate() {
                to_text(x, &format!("{prefix}[{i}]"), out);
            }
        }
        Value::Array(a) => {
            let items: Vec<String> = a.iter().map(fmt_scalar).collect();
            out.push(format!("{prefix}=[{}]", items.join(",")));
        }
        x => out.push(format!("{prefix}={}", fmt_scalar(x))),
    }
}

fn fmt_scalar(v: &Value) -> String {
    match v {
        Value::Number(n) if n.is_f64() => {
            let f = n.as_f64().unwrap_or(f64::NAN);
            format!("{f:.4}")
        }
        Value::Array(a) => format!(
            "[{}]",
            a.iter().map(fmt_scalar).collect::<Vec<_>>().join(",")
        ),
        x => x.to_string(),
    }
}

fn stop_requested(node: &Node<ipc::Service>, every: Duration) -> bool {
    node.wait(every).is_err()
}

pub fn echo(
    live: &LiveArgs,
    topic: &str,
    json: bool,
    count: Option<u64>,
    timeout: Option<f64>,
) -> Result<()> {
    let t = TopicName::parse(topic, live.snake)?;
    let (_cfg, node) = cli_node(&live.prefix)?;
    with_type!(t.topic, M => echo_typed::<M>(&node, t, json, count, timeout))
}

fn echo_typed<M: Message>(
    node: &Node<ipc::Service>,
    t: TopicName,
    json: bool,
    count: Option<u64>,
    timeout: Option<f64>,
) -> Result<()> {
    let mut sub = Sub::<M>::open(node, t.snake)?;
    let deadline = timeout.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut printed = 0u64;
    let mut hinted = false;
    let started = Instant::now();
    loop {
        while let Some(m) = sub.recv()? {
            let v = m.to_json();
            if json {
                println!("{v}");
            } else {
                let mut parts = Vec::new();
                to_text(&v, "", &mut parts);
                println!("{}", parts.join(" "));
            }
            printed += 1;
            if count.is_some_and(|c| printed >= c) {
                return Ok(());
            }
        }
        if !hinted && printed == 0 && started.elapsed() > Duration::from_secs(2) {
            eprintln!(
                "no messages on {} yet; waiting (is anything publishing it? see `srs topics`)",
                t.service_name()
            );
            hinted = true;
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            if printed == 0 {
                bail!("no message on {} within the timeout", t.service_name());
            }
            return Ok(());
        }
        if stop_requested(node, Duration::from_millis(2)) {
            return Ok(());
        }
    }
}

pub fn hz(live: &LiveArgs, topic: &str, duration: Option<f64>, json: bool) -> Result<()> {
    let t = TopicName::parse(topic, live.snake)?;
    let (_cfg, node) = cli_node(&live.prefix)?;
    with_type!(t.topic, M => hz_typed::<M>(&node, t, duration, json))
}

#[derive(Default)]
struct Rate {
    arrivals: Vec<u64>,
}

impl Rate {
    fn summary(&self, stats: srs_runtime::SubStats, name: &str) -> Value {
        let n = self.arrivals.len();
        let gaps: Vec<f64> = self
            .arrivals
            .windows(2)
            .map(|w| (w[1] - w[0]) as f64 * 1e-9)
            .collect();
        let (rate, mean, sd, min, max) = if gaps.is_empty() {
            (0.0, 0.0, 0.0, 0.0, 0.0)
        } else {
            let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
            let var = gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / gaps.len() as f64;
            let min = gaps.iter().cloned().fold(f64::INFINITY, f64::min);
            let max = gaps.iter().cloned().fold(0.0, f64::max);
            (
                if mean > 0.0 { 1.0 / mean } else { 0.0 },
                mean,
                var.sqrt(),
                min,
                max,
            )
        };
        serde_json::json!({"topic": name, "messages": n, "rate_hz": rate, "mean_interval_ms": mean * 1e3,
            "jitter_ms": sd * 1e3, "min_interval_ms": min * 1e3, "max_interval_ms": max * 1e3,
            "received": stats.received, "lost": stats.lost, "duplicated": stats.duplicated,
            "out_of_order": stats.out_of_order})
    }
}

fn hz_typed<M: Message>(
    node: &Node<ipc::Service>,
    t: TopicName,
    duration: Option<f64>,
    json: bool,
) -> Result<()> {
    let mut sub = Sub::<M>::open(node, t.snake)?;
    let name = t.service_name();
    let started = Instant::now();
    let end = duration.map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let mut window = Rate::default();
    let mut total = Rate::default();
    let mut next_print = started + Duration::from_secs(1);
    loop {
        while sub.recv()?.is_some() {
            let now = now_ns();
            window.arrivals.push(now);
            total.arrivals.push(now);
        }
        let now = Instant::now();
        if now >= next_print && !json {
            let s = window.summary(sub.stats(), &name);
            println!(
                "{name}: {:.2} Hz  jitter {:.3} ms  interval min {:.3} / max {:.3} ms  lost {} (total)",
                s["rate_hz"].as_f64().unwrap_or(0.0),
                s["jitter_ms"].as_f64().unwrap_or(0.0),
                s["min_interval_ms"].as_f64().unwrap_or(0.0),
                s["max_interval_ms"].as_f64().unwrap_or(0.0),
                s["lost"]
            );
            window = Rate::default();
            next_print = now + Duration::from_secs(1);
        }
        if end.is_some_and(|e| now >= e) || stop_requested(node, Duration::from_micros(500)) {
            break;
        }
    }
    let s = total.summary(sub.stats(), &name);
    if json {
        println!("{s}");
    } else {
        println!(
            "summary {name}: {} messages, {:.2} Hz, jitter {:.3} ms, lost {}, duplicated {}, out of order {}",
            s["messages"],
            s["rate_hz"].as_f64().unwrap_or(0.0),
            s["jitter_ms"].as_f64().unwrap_or(0.0),
            s["lost"],
            s["duplicated"],
            s["out_of_order"]
        );
    }
    Ok(())
}
