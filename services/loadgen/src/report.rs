//! The JSON reports the load generator's processes write when they stop, read back by
//! `srs loadtest` (and the `hop` bench). Senders report what they sent, receivers what they
//! received, per topic, so the two can be matched: sent = received + lost.

use crate::Percentiles;
use serde::{Deserialize, Serialize};

/// Messages one process published on one topic.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct Sent {
    pub topic: String,
    pub sent: u64,
}

/// Sequence accounting of one topic at one subscriber.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Received {
    pub topic: String,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    /// Distinct publishers heard from.
    pub publishers: u64,
    /// Samples whose tail did not repeat their origin stamp (torn or foreign).
    pub corrupt: u64,
}

/// CPU time and peak RSS a process measured of itself at the end (getrusage).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Usage {
    pub pid: u32,
    /// User + system, since the process started.
    pub cpu_s: f64,
    pub max_rss_kib: u64,
}

/// Settings every sender reports with its results.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Load {
    /// Streams (snakes, or raw services).
    pub streams: u64,
    pub rate_hz: f64,
    pub payload_bytes: usize,
    /// Type name of the payload on the wire.
    pub payload_type: String,
    pub wait: String,
    pub poll_interval_us: u64,
    /// Whether the streams' schedules are shifted against each other.
    pub spread: bool,
    /// CLOCK_MONOTONIC of the first and the last intended send time, ns.
    pub start_ns: u64,
    pub end_ns: u64,
}

/// `srs-loadgen source`: the link's side.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SourceReport {
    pub load: Load,
    pub sent: Vec<Sent>,
    /// Gait commands that came back.
    pub received: Vec<Received>,
    /// Publish time − intended send time of the telemetry (the sender's own lateness).
    pub send_lag: Percentiles,
    /// Intended send time of the telemetry → its command received here.
    pub end_to_end: Percentiles,
    /// Telemetry published → its command received here: the chain without the sender's own
    /// lateness (a real link publishes when a frame arrives, not on a timer).
    pub end_to_end_published: Percentiles,
    /// Command published by the relay → received here (relay → sink).
    pub hop: Percentiles,
    /// Seconds spent waiting for the relay's ports before sending.
    pub waited_for_peers_s: f64,
    pub usage: Usage,
    /// Per snake: what the commands that came back answered. `end_to_end` and `hop` count the
    /// first command of each origin only.
    #[serde(default)]
    pub answers: Vec<Answers>,
    /// The passive tap on the snake states (`source --tap-state`), when it ran.
    #[serde(default)]
    pub tap: Option<TapReport>,
}

/// The commands of one snake, by the telemetry origin they carry.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct Answers {
    /// The command topic.
    pub topic: String,
    /// Telemetry origins answered for the first time (what `end_to_end` counts).
    pub answered: u64,
    /// Commands repeating an origin already answered: a controller's command-rate tick between
    /// two samples (the PID's 30 Hz) carries the origin of its last input again.
    pub repeated: u64,
    /// Commands carrying no origin this source sent: ticks before the controller's first input.
    pub foreign: u64,
    /// Sequence numbers of the first and last command received (0 before any).
    pub seq: crate::SeqSpan,
}

/// One snake's states as the tap saw them.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq, Eq)]
pub struct TapStream {
    /// The state topic.
    pub topic: String,
    /// Distinct telemetry origins seen in the states: samples sensing turned into a state.
    pub origins: u64,
    /// States of an origin this source did not send, or not newer than the last one seen.
    pub other: u64,
    /// States whose telemetry had left the ring of recent publish times (not timed).
    pub unmatched_telemetry: u64,
    /// First-answer commands whose state had left the ring of recent states (not timed).
    pub unmatched_state: u64,
    /// Sequence numbers of the first and last state received (0 before any).
    pub seq: crate::SeqSpan,
}

/// A passive subscriber on srs/<snake>/state beside the link: the hops inside the chain.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TapReport {
    /// Sequence accounting of every state topic at the tap.
    pub received: Vec<Received>,
    pub streams: Vec<TapStream>,
    /// Intended send time of the telemetry → its state received at the tap.
    pub intended_to_state: Percentiles,
    /// Telemetry published (just after the link's send returned) → state published (its
    /// header stamp): the telemetry hop and sensing's work.
    pub telemetry_to_state: Percentiles,
    /// State published → the first command of its origin published: the state hop and the
    /// controller's work.
    pub state_to_command: Percentiles,
}

/// `srs-loadgen echo`: the relay in place of the controller chain.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EchoReport {
    pub wait: String,
    pub received: Vec<Received>,
    pub sent: Vec<Sent>,
    /// Intended send time of the telemetry → received here (source → relay).
    pub hop: Percentiles,
    /// Telemetry published → received here (the transport alone, without the sender's lag).
    pub hop_transport: Percentiles,
    pub usage: Usage,
}

/// `srs-loadgen raw-pub`: plain iceoryx2 publishers, no runtime.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RawPubReport {
    pub load: Load,
    pub sent: Vec<Sent>,
    pub send_lag: Percentiles,
    pub usage: Usage,
}

/// `srs-loadgen raw-sub`: plain iceoryx2 subscribers, no runtime.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RawSubReport {
    pub wait: String,
    pub received: Vec<Received>,
    /// Intended send time → received here.
    pub hop: Percentiles,
    /// Published → received here.
    pub hop_transport: Percentiles,
    pub usage: Usage,
}

/// Writes a report to `path`, or prints it on stdout without one.
pub fn write_or_print<T: Serialize>(
    path: Option<&std::path::Path>,
    report: &T,
) -> std::io::Result<()> {
    match path {
        Some(p) => write(p, report),
        None => {
            let text = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
            println!("{text}");
            Ok(())
        }
    }
}

/// Writes a report as pretty JSON, atomically (a reader never sees half a file).
pub fn write<T: Serialize>(path: &std::path::Path, report: &T) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(report).map_err(std::io::Error::other)?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}
