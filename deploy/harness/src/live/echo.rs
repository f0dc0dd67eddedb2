//! The messages of one topic, decoded (`echo`) or timed (`hz`).

use super::cli_node;
use anyhow::{Result, bail};
use iceoryx2::prelude::*;
use serde_json::Value;
use srs_runtime::msgs::*;
use srs_runtime::{Sub, now_ns};
use std::time::{Duration, Instant};

/// The text form of a message for `srs echo`: its JSON flattened into `key=value` pairs, floats
/// with four decimals, separated by spaces.
pub fn to_text(v: &Value) -> String {
    let mut parts = Vec::new();
    flatten(v, "", &mut parts);
    parts.join(" ")
}

fn flatten(v: &Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(x, &key, out);
            }
        }
        Value::Array(a) if a.iter().any(|x| x.is_object()) => {
            for (i, x) in a.iter().enumerate() {
                flatten(x, &format!("{prefix}[{i}]"), out);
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

/// What [`echo`] saw: a message (as JSON), or that none came in the first 2 s.
pub enum Seen<'a> {
    Message(&'a Value),
    /// Nothing yet on this service; said once.
    Quiet(&'a str),
}

/// Calls `on` with each message of `topic` (snake `snake` when the name has none) in `prefix`,
/// until `count` messages, `timeout` seconds (an error if none came) or Ctrl-C.
pub fn echo(
    prefix: &str,
    topic: &str,
    snake: u16,
    count: Option<u64>,
    timeout: Option<f64>,
    on: &mut dyn FnMut(Seen),
) -> Result<()> {
    let t = TopicName::parse(topic, snake)?;
    let (_cfg, node) = cli_node(prefix)?;
    srs_runtime::msgs::with_payload!(t.topic, M => echo_typed::<M>(&node, t, count, timeout, on))
}

fn echo_typed<M: Message>(
    node: &Node<ipc::Service>,
    t: TopicName,
    count: Option<u64>,
    timeout: Option<f64>,
    on: &mut dyn FnMut(Seen),
) -> Result<()> {
    let mut sub = Sub::<M>::open(node, t.snake)?;
    let deadline = timeout.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    let mut printed = 0u64;
    let mut hinted = false;
    let started = Instant::now();
    loop {
        while let Some(m) = sub.recv()? {
            on(Seen::Message(&m.to_json()));
            printed += 1;
            if count.is_some_and(|c| printed >= c) {
                return Ok(());
            }
        }
        if !hinted && printed == 0 && started.elapsed() > Duration::from_secs(2) {
            on(Seen::Quiet(&t.service_name()));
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

/// Times the messages of `topic` in `prefix` for `duration` seconds (or until Ctrl-C): calls
/// `each_second` (if any) with the last second's [`Rate::summary`], returns the whole run's.
pub fn hz(
    prefix: &str,
    topic: &str,
    snake: u16,
    duration: Option<f64>,
    mut each_second: Option<&mut dyn FnMut(&Value)>,
) -> Result<Value> {
    let t = TopicName::parse(topic, snake)?;
    let (_cfg, node) = cli_node(prefix)?;
    srs_runtime::msgs::with_payload!(t.topic, M => hz_typed::<M>(&node, t, duration, &mut each_second))
}

/// Arrival times (ns) of messages, and their rate and interval statistics.
#[derive(Debug, Default, Clone)]
pub struct Rate {
    pub arrivals: Vec<u64>,
}

impl Rate {
    /// The JSON `srs hz --json` prints: count, rate, mean interval, jitter (sd), min and max
    /// interval, and the subscriber's sequence accounting.
    pub fn summary(&self, stats: srs_runtime::SubStats, name: &str) -> Value {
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
    each_second: &mut Option<&mut dyn FnMut(&Value)>,
) -> Result<Value> {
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
        if now >= next_print
            && let Some(f) = each_second
        {
            f(&window.summary(sub.stats(), &name));
            window = Rate::default();
            next_print = now + Duration::from_secs(1);
        }
        if end.is_some_and(|e| now >= e) || stop_requested(node, Duration::from_micros(500)) {
            break;
        }
    }
    Ok(total.summary(sub.stats(), &name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_flattens_objects_and_arrays_with_four_decimals() {
        let v = serde_json::json!({
            "header": {"seq": 3, "stamp_ns": 7},
            "angle": [0.5, -1.25],
            "markers": [{"x": 1.0}, {"x": 2.5}],
            "name": "a",
            "nested": [[1, 2], [3]],
        });
        assert_eq!(
            to_text(&v),
            "angle=[0.5000,-1.2500] header.seq=3 header.stamp_ns=7 markers[0].x=1.0000 \
             markers[1].x=2.5000 name=\"a\" nested=[[1,2],[3]]"
        );
    }

    fn stats() -> srs_runtime::SubStats {
        srs_runtime::SubStats {
            received: 4,
            lost: 1,
            ..Default::default()
        }
    }

    #[test]
    fn rate_of_arrivals_10_10_20_ms_apart() {
        let r = Rate {
            arrivals: vec![0, 10_000_000, 20_000_000, 40_000_000],
        };
        let s = r.summary(stats(), "srs_0_state");
        let f = |k: &str| s[k].as_f64().unwrap();
        assert_eq!(s["topic"], "srs_0_state");
        assert_eq!(s["messages"], 4);
        assert!((f("mean_interval_ms") - 40.0 / 3.0).abs() < 1e-9);
        assert!((f("rate_hz") - 75.0).abs() < 1e-9);
        assert!((f("min_interval_ms") - 10.0).abs() < 1e-9);
        assert!((f("max_interval_ms") - 20.0).abs() < 1e-9);
        let sd =
            ((2.0 * (10.0f64 - 40.0 / 3.0).powi(2) + (20.0f64 - 40.0 / 3.0).powi(2)) / 3.0).sqrt();
        assert!((f("jitter_ms") - sd).abs() < 1e-9);
        assert_eq!(
            (s["received"].as_u64(), s["lost"].as_u64()),
            (Some(4), Some(1))
        );
    }

    #[test]
    fn fewer_than_two_arrivals_have_no_rate() {
        for arrivals in [vec![], vec![5]] {
            let n = arrivals.len();
            let s = Rate { arrivals }.summary(stats(), "t");
            assert_eq!(s["messages"], n);
            assert_eq!(s["rate_hz"].as_f64(), Some(0.0));
            assert_eq!(s["jitter_ms"].as_f64(), Some(0.0));
        }
    }
}
