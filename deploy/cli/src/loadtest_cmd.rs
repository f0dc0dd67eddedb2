//! `srs loadtest`: load test of the pipeline (issue 9).
//!
//! Each step runs, one after the other on the same machine:
//!
//! 1. the baseline: `srs-loadgen raw-sub` and `raw-pub`, plain iceoryx2 between two processes,
//!    with the same streams, rate, payload size, wait mode and QoS, no runtime in between;
//! 2. the pipeline, through the launcher in a private prefix: `srs-loadgen source` as the link
//!    for N snakes, and as the controller chain either `srs-loadgen echo`, a relay that answers
//!    each sample at once (`--chain echo`, `deploy/pipelines/loadtest.toml`), or the real station
//!    (`--chain station`): `srs-sensing` and `srs-pid` for every snake, generated from
//!    `deploy/pipelines/loadtest-station.toml` into the step's directory.
//!
//! Telemetry goes out open loop and carries its intended send time in `origin_ns`; every latency
//! is measured from it (no coordinated omission). Per hop, echo chain: source → relay (from the
//! intended time, and from the publish stamp), relay → sink (command stamp → back at the link);
//! station chain, through a passive tap on the states at the link: link → sensing (telemetry
//! published → state published), sensing → controller (state published → command published),
//! controller → link. End to end: intended time → the first command of that origin back at the
//! link (the PID's ticks repeat the origin of its last state; they are counted, not timed).
//! Senders report what they sent and receivers their sequence accounting per topic, so
//! sent = received + lost can be checked. CPU time and peak RSS per process come from /proc
//! (pids from the heartbeats, or the children spawned here).
//!
//! `--sweep` doubles the snakes until the budget breaks (p99 end to end over the limit, or any
//! loss), then bisects. Prints tables; writes `report.json` (with provenance) and `latency.svg`.

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;
use serde::Serialize;
use srs_loadgen::Percentiles;
use srs_loadgen::payload::{self, CLASSES, TELEMETRY_BYTES};
use srs_loadgen::report::{
    EchoReport, RawPubReport, RawSubReport, Received, Sent, SourceReport, Usage,
};
use srs_msgs::Heartbeat;
use srs_runtime::{CommonArgs, LogFormat, Sub, WaitMode, cleanup_prefix, iox_config, now_ns};
use srs_supervisor::{Launcher, LauncherOptions, Pipeline, StopHandle};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Args)]
pub struct LoadArgs {
    /// Snakes served by the link (the first step of a sweep).
    #[arg(long, default_value_t = 1)]
    pub snakes: u16,
    /// Telemetry rate per snake, Hz; a comma-separated list runs each (default 60; with
    /// --sweep 60,1000).
    #[arg(long, value_delimiter = ',')]
    pub rate: Vec<f64>,
    /// Seconds of load per step (for the baseline and for the pipeline each).
    #[arg(long, default_value_t = 5.0)]
    pub duration: f64,
    /// Telemetry payload: `telemetry` (the real message, 224 B) or a load-sample class: 64, 256,
    /// 1K, 4K, 16K, 64K, 256K, 1M; a comma-separated list runs each.
    #[arg(long, value_delimiter = ',', value_parser = size)]
    pub payload: Vec<usize>,
    /// Every class from 64 B to 1 MiB (the zero-copy series).
    #[arg(long, conflicts_with = "payload")]
    pub payload_series: bool,
    /// How every process waits for messages; `poll,event` runs both.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "event")]
    pub wait: Vec<WaitMode>,
    /// Sleep between polling passes in `--wait poll`, µs (0 spins a core per process).
    #[arg(long, default_value_t = 200)]
    pub poll_interval_us: u64,
    /// Raise the snakes until the budget breaks; report the largest count that held per rate.
    #[arg(long)]
    pub sweep: bool,
    /// Most snakes a sweep tries.
    #[arg(long, default_value_t = 1024)]
    pub max_snakes: u16,
    /// The sweep's budget: p99 end to end at most this many ms (and no loss).
    #[arg(long, default_value_t = 5.0)]
    pub budget_p99_ms: f64,
    /// Bisection steps of a sweep between the last count that held and the first that broke.
    #[arg(long, default_value_t = 2)]
    pub refine: u32,
    /// A sweep step that broke is run this many more times; the count breaks only if every
    /// attempt does (one stall of a shared machine overflows an 8-deep buffer at 1 kHz).
    #[arg(long, default_value_t = 2)]
    pub retries: u32,
    /// Skip the raw iceoryx2 baseline.
    #[arg(long)]
    pub no_raw: bool,
    /// Every snake's sample at the same instant instead of spread over the period.
    #[arg(long)]
    pub aligned: bool,
    /// Output directory (default out/loadtest).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// What answers the link: `echo` (a relay standing in for the controller chain) or
    /// `station` (the real sensing and PID controller, two processes per snake; the real
    /// Telemetry payload only); `echo,station` runs both.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "echo")]
    pub chain: Vec<Chain>,
    /// Pipeline file of the echo chain (default deploy/pipelines/loadtest.toml of this checkout).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Template of the station chain, repeated per snake (default
    /// deploy/pipelines/loadtest-station.toml of this checkout).
    #[arg(long)]
    pub station_pipeline: Option<PathBuf>,
    /// iceoryx2 prefix under which every run gets its own (default lt_<pid>_).
    #[arg(long)]
    pub prefix: Option<String>,
}

fn size(s: &str) -> Result<usize, String> {
    payload::parse_size(s)
        .and_then(payload::check)
        .map_err(|e| e.to_string())
}

/// What answers the link's telemetry with commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Chain {
    /// `srs-loadgen echo`: one relay for every snake, a command per sample, no work.
    Echo,
    /// The real roles per snake: `srs-sensing` (telemetry → state) and `srs-pid`.
    Station,
}

impl Chain {
    pub fn as_str(self) -> &'static str {
        match self {
            Chain::Echo => "echo",
            Chain::Station => "station",
        }
    }
}

/// One configuration to measure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spec {
    pub snakes: u16,
    pub rate_hz: f64,
    pub payload_bytes: usize,
    #[serde(serialize_with = "wait_str")]
    pub wait: WaitMode,
    pub chain: Chain,
}

fn wait_str<S: serde::Serializer>(w: &WaitMode, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(w.as_str())
}

impl Spec {
    fn label(&self) -> String {
        format!(
            "{} snake{} × {} Hz, {}, {}, {} chain",
            self.snakes,
            if self.snakes == 1 { "" } else { "s" },
            self.rate_hz,
            bytes(self.payload_bytes),
            self.wait.as_str(),
            self.chain.as_str()
        )
    }
    fn dir_name(&self, k: usize) -> String {
        format!(
            "{k:02}-n{}-{}hz-{}b-{}-{}",
            self.snakes,
            self.rate_hz,
            self.payload_bytes,
            self.wait.as_str(),
            self.chain.as_str()
        )
    }
}

fn bytes(b: usize) -> String {
    match b {
        _ if b == TELEMETRY_BYTES => format!("{b} B (Telemetry)"),
        _ if b >= 1 << 20 && b.is_multiple_of(1 << 20) => format!("{} MiB", b >> 20),
        _ if b >= 1 << 10 && b.is_multiple_of(1 << 10) => format!("{} KiB", b >> 10),
        _ => format!("{b} B"),
    }
}

// ---------------------------------------------------------------------------------------------
// /proc sampling

/// One look at a process (or thread) in /proc.
#[derive(Debug, Clone, Copy, Serialize)]
struct ProcSample {
    t_ns: u64,
    cpu_s: f64,
    hwm_kib: u64,
    rss_kib: u64,
}

/// utime + stime (clock ticks) of a /proc/<pid>/stat line; the command name may hold spaces and
/// parentheses, so the fields are counted from the last `)`.
fn parse_stat(text: &str) -> Option<(u64, u64)> {
    let rest = &text[text.rfind(')')? + 1..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // Field 3 (state) is f[0]; utime and stime are fields 14 and 15.
    Some((f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?))
}

/// A `Key:   123 kB` line of /proc/<pid>/status, in KiB.
fn status_kib(status: &str, key: &str) -> Option<u64> {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

fn clock_ticks() -> f64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 { t as f64 } else { 100.0 }
}

/// What is watched: a process, or one thread of this process (the embedded supervisor).
#[derive(Debug, Clone, Copy)]
enum Target {
    Pid(u32),
    OwnThread(i32),
}

struct Watched {
    name: String,
    pid: u32,
    target: Target,
    samples: Vec<ProcSample>,
}

#[derive(Default)]
struct Watch {
    procs: Vec<Watched>,
    ticks: f64,
}

/// CPU and memory of one process over a run.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessReport {
    pub name: String,
    pub pid: u32,
    /// CPU time (user + system) at the last look, s since the process started.
    pub cpu_s: f64,
    /// CPU time within the load window over the window's wall time, % of one core.
    pub cpu_pct: Option<f64>,
    /// Peak resident set (VmHWM) of the process, KiB; for a thread, of `srs` as a whole.
    pub peak_rss_kib: u64,
    pub samples: usize,
    /// getrusage at the process's own end, when it reported one.
    pub self_reported: Option<Usage>,
}

impl Watch {
    fn new() -> Self {
        Self {
            procs: Vec::new(),
            ticks: clock_ticks(),
        }
    }

    fn add(&mut self, name: &str, target: Target) {
        let pid = match target {
            Target::Pid(p) => p,
            Target::OwnThread(_) => std::process::id(),
        };
        if !self.procs.iter().any(|w| w.name == name && w.pid == pid) {
            self.procs.push(Watched {
                name: name.to_owned(),
                pid,
                target,
                samples: Vec::new(),
            });
        }
    }

    fn sample(&mut self) {
        for w in &mut self.procs {
            let (stat, status) = match w.target {
                Target::Pid(p) => (format!("/proc/{p}/stat"), format!("/proc/{p}/status")),
                Target::OwnThread(tid) => (
                    format!("/proc/self/task/{tid}/stat"),
                    "/proc/self/status".into(),
                ),
            };
            let t_ns = now_ns();
            let (Ok(stat), Ok(status)) = (
                std::fs::read_to_string(stat),
                std::fs::read_to_string(status),
            ) else {
                continue;
            };
            let (Some((u, s)), Some(hwm)) = (parse_stat(&stat), status_kib(&status, "VmHWM"))
            else {
                // A zombie has no memory map left: nothing more to learn.
                continue;
            };
            w.samples.push(ProcSample {
                t_ns,
                cpu_s: (u + s) as f64 / self.ticks,
                hwm_kib: hwm,
                rss_kib: status_kib(&status, "VmRSS").unwrap_or(0),
            });
        }
    }

    fn reports(&self, window: (u64, u64)) -> Vec<ProcessReport> {
        self.procs
            .iter()
            .map(|w| ProcessReport {
                name: w.name.clone(),
                pid: w.pid,
                cpu_s: w.samples.last().map_or(0.0, |s| s.cpu_s),
                cpu_pct: cpu_pct(&w.samples, window),
                peak_rss_kib: w.samples.iter().map(|s| s.hwm_kib).max().unwrap_or(0),
                samples: w.samples.len(),
                self_reported: None,
            })
            .collect()
    }
}

/// CPU share within `[start, end]` from the first and last samples inside it.
fn cpu_pct(samples: &[ProcSample], (start, end): (u64, u64)) -> Option<f64> {
    let inside: Vec<&ProcSample> = samples
        .iter()
        .filter(|s| s.t_ns >= start && s.t_ns <= end)
        .collect();
    let (a, b) = (inside.first()?, inside.last()?);
    let dt = (b.t_ns - a.t_ns) as f64 * 1e-9;
    (dt > 0.2).then(|| (b.cpu_s - a.cpu_s) / dt * 100.0)
}

// ---------------------------------------------------------------------------------------------
// accounting

/// Sent and received messages of one topic, matched.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicAccount {
    pub topic: String,
    pub sent: u64,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub publishers: u64,
    pub corrupt: u64,
    /// sent − distinct received − never received: 0 when every message is accounted for.
    pub unaccounted: i64,
}

/// Matches what senders sent with what receivers counted, by topic.
fn account(sent: &[Sent], received: &[Received]) -> Vec<TopicAccount> {
    let mut topics: Vec<&str> = sent
        .iter()
        .map(|s| s.topic.as_str())
        .chain(received.iter().map(|r| r.topic.as_str()))
        .collect();
    topics.sort_unstable();
    topics.dedup();
    topics
        .into_iter()
        .map(|t| {
            let s = sent.iter().filter(|s| s.topic == t).map(|s| s.sent).sum();
            let r = received
                .iter()
                .find(|r| r.topic == t)
                .cloned()
                .unwrap_or_default();
            // An out-of-order sample was first counted lost (the gap before it), then received.
            let distinct = r.received.saturating_sub(r.duplicated);
            let never = r.lost.saturating_sub(r.out_of_order);
            TopicAccount {
                topic: t.to_owned(),
                sent: s,
                received: r.received,
                lost: r.lost,
                duplicated: r.duplicated,
                out_of_order: r.out_of_order,
                publishers: r.publishers,
                corrupt: r.corrupt,
                unaccounted: s as i64 - distinct as i64 - never as i64,
            }
        })
        .collect()
}

/// Totals over topics.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Totals {
    pub topics: usize,
    pub sent: u64,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub corrupt: u64,
    pub unaccounted: i64,
}

fn totals(a: &[TopicAccount]) -> Totals {
    a.iter().fold(
        Totals {
            topics: a.len(),
            ..Totals::default()
        },
        |mut t, x| {
            t.sent += x.sent;
            t.received += x.received;
            t.lost += x.lost;
            t.duplicated += x.duplicated;
            t.out_of_order += x.out_of_order;
            t.corrupt += x.corrupt;
            t.unaccounted += x.unaccounted;
            t
        },
    )
}

// ---------------------------------------------------------------------------------------------
// results

#[derive(Debug, Clone, Serialize)]
pub struct RawResult {
    /// Intended send time → received.
    pub hop: Percentiles,
    /// Published → received.
    pub hop_transport: Percentiles,
    pub send_lag: Percentiles,
    pub payload_type: String,
    pub topics: Vec<TopicAccount>,
    pub totals: Totals,
    pub processes: Vec<ProcessReport>,
    pub leftovers: Vec<String>,
}

/// Telemetry origins through the chain, over every snake.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Origins {
    /// Telemetry samples sent.
    pub sent: u64,
    /// Distinct origins seen in states at the link's tap (station chain).
    pub in_states: Option<u64>,
    /// Origins answered by a command: the first command of each, what `end_to_end` counts.
    pub answered: u64,
    /// sent − answered: lost on the way (counted on the topics), or passed over.
    pub unanswered: u64,
    /// Station chain: origins that reached a state but got no command of their own (in_states −
    /// answered). The PID drains every state that waits and commands once, for the newest: a
    /// state that queued behind another is superseded, not lost (the newest one's end to end
    /// holds the wait). A state lost in the PID's own buffer looks the same from outside.
    pub passed_over: Option<u64>,
    /// Commands that answered no new origin: `repeated` + `foreign`.
    pub tick_commands: u64,
    /// Commands repeating an origin already answered (a controller's command-rate tick).
    pub repeated: u64,
    /// Commands with no origin the link sent (ticks before the controller's first state).
    pub foreign: u64,
    /// Station chain: states or first commands the tap could not match by origin (not timed).
    pub unmatched: u64,
}

#[derive(Debug, Clone, Serialize)]
pub struct PipelineResult {
    pub chain: Chain,
    /// Echo chain: telemetry intended send time → received by the relay.
    pub source_to_relay: Option<Percentiles>,
    /// Echo chain: telemetry published → received by the relay.
    pub source_to_relay_transport: Option<Percentiles>,
    /// Station chain: telemetry intended send time → its state received at the link's tap.
    pub intended_to_state: Option<Percentiles>,
    /// Station chain: telemetry published → its state published (link → sensing).
    pub link_to_sensing: Option<Percentiles>,
    /// Station chain: state published → the first command of its origin published
    /// (sensing → controller).
    pub sensing_to_controller: Option<Percentiles>,
    /// Command published by the relay or controller → received by the link.
    pub relay_to_sink: Percentiles,
    /// Telemetry intended send time → its (first) command back at the link.
    pub end_to_end: Percentiles,
    /// Telemetry published → its (first) command back at the link.
    pub end_to_end_published: Percentiles,
    pub origins: Origins,
    /// The link's publish time − intended send time.
    pub send_lag: Percentiles,
    pub payload_type: String,
    pub topics: Vec<TopicAccount>,
    pub totals: Totals,
    pub processes: Vec<ProcessReport>,
    /// Launch until the link began to send, s.
    pub startup_s: f64,
    pub restarts: u32,
    pub leftovers: Vec<String>,
}

/// Pipeline ÷ raw at p50 and p99; `None` where raw is missing or zero.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Ratios {
    /// Source → relay, both from the intended send time.
    pub source_to_relay_p50: Option<f64>,
    pub source_to_relay_p99: Option<f64>,
    /// Source → relay, both from the publish stamp.
    pub source_to_relay_transport_p50: Option<f64>,
    pub source_to_relay_transport_p99: Option<f64>,
    /// Relay → sink (from the relay's publish stamp) ÷ raw from the publish stamp.
    pub relay_to_sink_p50: Option<f64>,
    pub relay_to_sink_p99: Option<f64>,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0 && a.is_finite()).then(|| a / b)
}

/// The echo chain's hops against the baseline's one; `None` for the station chain, whose hops
/// hold a role's work besides the transport (no like to compare with).
fn ratios(p: &PipelineResult, r: &RawResult) -> Option<Ratios> {
    let (sr, srt) = (
        p.source_to_relay.as_ref()?,
        p.source_to_relay_transport.as_ref()?,
    );
    Some(Ratios {
        source_to_relay_p50: ratio(sr.p50_us, r.hop.p50_us),
        source_to_relay_p99: ratio(sr.p99_us, r.hop.p99_us),
        source_to_relay_transport_p50: ratio(srt.p50_us, r.hop_transport.p50_us),
        source_to_relay_transport_p99: ratio(srt.p99_us, r.hop_transport.p99_us),
        relay_to_sink_p50: ratio(p.relay_to_sink.p50_us, r.hop_transport.p50_us),
        relay_to_sink_p99: ratio(p.relay_to_sink.p99_us, r.hop_transport.p99_us),
    })
}

/// Whether a step stayed within the sweep's budget.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Budget {
    pub p99_limit_us: f64,
    pub held: bool,
    /// Why not, when it did not.
    pub reason: Option<String>,
    /// The raw baseline of the same step broke it alone (loss, or one hop over the whole
    /// budget): the machine or iceoryx2 itself, not the runtime, was the limit then.
    pub baseline_broke: bool,
}

/// Whether the baseline alone broke the budget (see [`Budget::baseline_broke`]).
fn baseline_broke(raw: Option<&RawResult>, limit_us: f64) -> bool {
    raw.is_some_and(|r| r.totals.lost > 0 || r.totals.unaccounted != 0 || r.hop.p99_us > limit_us)
}

fn budget(p: Option<&PipelineResult>, error: Option<&str>, limit_us: f64) -> Budget {
    let reason = match (p, error) {
        (_, Some(e)) => Some(format!("the run failed: {e}")),
        (None, None) => Some("no pipeline result".into()),
        (Some(p), None) => {
            let t = &p.totals;
            if t.lost > 0 || t.unaccounted != 0 {
                Some(format!(
                    "loss: {} lost, {} unaccounted of {} sent",
                    t.lost, t.unaccounted, t.sent
                ))
            } else if p.end_to_end.count == 0 {
                Some("no command came back".into())
            } else if p.end_to_end.p99_us > limit_us {
                Some(format!(
                    "p99 end to end {:.0} µs > {limit_us:.0} µs",
                    p.end_to_end.p99_us
                ))
            } else {
                None
            }
        }
    };
    Budget {
        p99_limit_us: limit_us,
        held: reason.is_none(),
        reason,
        baseline_broke: false,
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct StepResult {
    #[serde(flatten)]
    pub spec: Spec,
    pub duration_s: f64,
    pub poll_interval_us: u64,
    pub spread: bool,
    /// 1-minute load average before the step (the machine is shared).
    pub loadavg_before: Option<f64>,
    pub raw: Option<RawResult>,
    pub raw_error: Option<String>,
    pub pipeline: Option<PipelineResult>,
    pub pipeline_error: Option<String>,
    pub ratio_to_raw: Option<Ratios>,
    pub budget: Budget,
    /// One memcpy of the payload in this process, µs (what a copying transport adds per copy).
    pub memcpy_us: f64,
    pub dir: String,
    /// 0 for the first run of a configuration, 1… for a sweep's retries of a broken one.
    pub attempt: u32,
}

#[derive(Debug, Clone, Serialize)]
pub struct SweepResult {
    pub chain: Chain,
    pub rate_hz: f64,
    pub payload_bytes: usize,
    #[serde(serialize_with = "wait_str")]
    pub wait: WaitMode,
    /// Most snakes that held the budget (`None`: not even the first count).
    pub largest_held: Option<u16>,
    /// Fewest snakes that broke it, and why (`None`: it held up to `max_snakes`).
    pub first_broken: Option<u16>,
    /// Most snakes this sweep could try (--max-snakes, or the station chain's bound).
    pub max_snakes: u16,
    pub broken_reason: Option<String>,
}

// ---------------------------------------------------------------------------------------------
// the sweep's search (pure)

/// Doubling from the first count until the budget breaks, then bisecting `refine` times.
#[derive(Debug, Clone)]
pub struct Search {
    next: Option<u16>,
    max: u16,
    refine_left: u32,
    pub held: Option<u16>,
    pub broken: Option<u16>,
}

impl Search {
    pub fn new(first: u16, max: u16, refine: u32) -> Self {
        Self {
            next: Some(first.clamp(1, max.max(1))),
            max: max.max(1),
            refine_left: refine,
            held: None,
            broken: None,
        }
    }

    /// The next count to try.
    pub fn next(&self) -> Option<u16> {
        self.next
    }

    /// Records the outcome of the count just tried and picks the next.
    pub fn record(&mut self, n: u16, held: bool) {
        if held {
            self.held = Some(self.held.map_or(n, |h| h.max(n)));
        } else {
            self.broken = Some(self.broken.map_or(n, |b| b.min(n)));
        }
        self.next = match (self.held, self.broken) {
            (Some(h), None) if h < self.max => Some(h.saturating_mul(2).min(self.max)),
            (Some(_), None) => None,
            (None, Some(_)) => None,
            (Some(h), Some(b)) => {
                let mid = h + (b - h) / 2;
                if self.refine_left == 0 || mid <= h {
                    None
                } else {
                    self.refine_left -= 1;
                    Some(mid)
                }
            }
            (None, None) => unreachable!("just recorded"),
        };
    }
}

// ---------------------------------------------------------------------------------------------
// running

struct Env {
    loadgen: PathBuf,
    exe_dir: PathBuf,
    pipeline: PathBuf,
    /// The station chain's template, when that chain runs.
    station: Option<Pipeline>,
    prefix: String,
    duration: f64,
    poll_interval_us: u64,
    aligned: bool,
    bar: ProgressBar,
    /// Ctrl-C or SIGTERM: stop the phase, keep what was measured, write the report.
    interrupted: Arc<AtomicBool>,
}

impl Env {
    fn common(&self, prefix: &str, wait: WaitMode) -> CommonArgs {
        CommonArgs {
            prefix: prefix.to_owned(),
            wait,
            poll_interval_us: self.poll_interval_us,
            log_format: LogFormat::Text,
            ..CommonArgs::default()
        }
    }
}

/// A flag raised by SIGINT/SIGTERM. iceoryx2 installs its handlers for every non-fatal signal
/// on its first signal check and would replace one registered earlier, so that check comes
/// first (a WaitSet with nothing attached: no shared memory) and ours is chained behind it.
fn interrupt_flag() -> Result<Arc<AtomicBool>> {
    use iceoryx2::prelude::*;
    let ws = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("creating a WaitSet: {e:?}"))?;
    let _ =
        ws.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, Duration::ZERO);
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [libc::SIGINT, libc::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&flag))
            .with_context(|| format!("installing a handler for signal {sig}"))?;
    }
    Ok(flag)
}

impl Env {
    fn check_interrupt(&self) -> Result<()> {
        if self.interrupted.load(Ordering::Relaxed) {
            bail!("interrupted");
        }
        Ok(())
    }
}

fn loadavg() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Files of `prefix` left in /dev/shm or under /tmp/iceoryx2.
fn leftovers(prefix: &str) -> Vec<String> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<String>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(p.display().to_string());
            } else if p.is_dir() {
                walk(&p, prefix, found);
            }
        }
    }
    let mut found = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut found);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut found);
    found
}

/// A child that dies with us (PR_SET_PDEATHSIG) and is killed and reaped when dropped.
struct Kid(Child);

impl Kid {
    fn spawn(cmd: &mut Command, what: &str) -> Result<Self> {
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        cmd.stdin(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .map(Kid)
            .with_context(|| format!("starting {what}"))
    }
    fn pid(&self) -> u32 {
        self.0.id()
    }
}

impl Drop for Kid {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

fn signal(pid: u32, sig: i32) {
    // SAFETY: signalling a child of ours that has not been reaped.
    unsafe { libc::kill(pid as i32, sig) };
}

fn set_phase(env: &Env, spec: &Spec, phase: &str, since: Instant) {
    env.bar.set_message(format!(
        "{} — {phase} {:.1} s",
        spec.label(),
        since.elapsed().as_secs_f64()
    ));
}

/// The baseline: raw-sub, then raw-pub, until raw-pub has sent everything; then raw-sub stops.
/// Whatever happened, what the two left in the prefix is removed.
fn run_raw(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<RawResult> {
    // The children are reaped (killed first if need be) when this returns.
    let result = run_raw_processes(env, spec, dir, prefix);
    cleanup_prefix(prefix);
    result.map(|r| RawResult {
        leftovers: leftovers(prefix),
        ..r
    })
}

fn run_raw_processes(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<RawResult> {
    let common = env.common(prefix, spec.wait).to_args();
    let sub_report = dir.join("raw-sub.json");
    let pub_report = dir.join("raw-pub.json");
    let n = spec.snakes.to_string();
    let payload = spec.payload_bytes.to_string();
    let mut sub = Kid::spawn(
        Command::new(&env.loadgen)
            .args(&common)
            .args([
                "raw-sub",
                "--services",
                &n,
                "--payload",
                &payload,
                "--report",
            ])
            .arg(&sub_report),
        "srs-loadgen raw-sub",
    )?;
    let mut cmd = Command::new(&env.loadgen);
    cmd.args(&common).args([
        "raw-pub",
        "--services",
        &n,
        "--payload",
        &payload,
        "--rate",
        &spec.rate_hz.to_string(),
        "--duration",
        &env.duration.to_string(),
        "--report",
    ]);
    cmd.arg(&pub_report);
    if env.aligned {
        cmd.arg("--aligned");
    }
    let mut publ = Kid::spawn(&mut cmd, "srs-loadgen raw-pub")?;
    let mut watch = Watch::new();
    watch.add("raw-pub", Target::Pid(publ.pid()));
    watch.add("raw-sub", Target::Pid(sub.pid()));
    let started = Instant::now();
    let deadline = started + Duration::from_secs_f64(120.0 + 2.0 * env.duration);
    let pub_status = loop {
        env.check_interrupt()?;
        watch.sample();
        set_phase(env, spec, "raw iceoryx2", started);
        if let Some(s) = publ.0.try_wait()? {
            break s;
        }
        if let Some(s) = sub.0.try_wait()? {
            bail!("raw-sub exited early ({s})");
        }
        if Instant::now() > deadline {
            bail!("raw-pub did not finish within {:?}", deadline - started);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    if !pub_status.success() {
        bail!("raw-pub failed ({pub_status}); see its log above");
    }
    signal(sub.pid(), libc::SIGINT);
    let stop = Instant::now() + Duration::from_secs(10);
    let sub_status = loop {
        if let Some(s) = sub.0.try_wait()? {
            break s;
        }
        if Instant::now() > stop {
            bail!("raw-sub did not stop within 10 s of SIGINT");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if !sub_status.success() {
        bail!("raw-sub failed ({sub_status}); see its log above");
    }
    let p: RawPubReport = read_json(&pub_report)?;
    let s: RawSubReport = read_json(&sub_report)?;
    let topics = account(&p.sent, &s.received);
    let mut processes = watch.reports((p.load.start_ns, p.load.end_ns));
    for (proc_, usage) in processes.iter_mut().zip([p.usage, s.usage]) {
        proc_.self_reported = Some(usage);
    }
    Ok(RawResult {
        hop: s.hop,
        hop_transport: s.hop_transport,
        send_lag: p.send_lag,
        payload_type: p.load.payload_type,
        totals: totals(&topics),
        topics,
        processes,
        leftovers: Vec::new(),
    })
}

/// The role of the station template that serves every snake at once; every other role is the
/// chain of one snake, repeated per snake.
const SHARED_ROLE: &str = "link";

/// Most snakes the station chain can run from `template`: every process publishes on the one
/// heartbeat service, whose QoS bounds its publishers and nodes (the supervisor publishes too;
/// the load test's watcher is one more node).
fn station_max_snakes(template: &Pipeline) -> u16 {
    let q = srs_msgs::Topic::Heartbeat.qos();
    let shared = template
        .roles
        .iter()
        .filter(|r| r.name == SHARED_ROLE)
        .count();
    let per_snake = (template.roles.len() - shared).max(1);
    let by_publishers = q.max_publishers.saturating_sub(shared + 1) / per_snake;
    let by_nodes = q.max_nodes.saturating_sub(shared + 2) / per_snake;
    by_publishers.min(by_nodes).min(usize::from(u16::MAX)) as u16
}

/// Checks a station template: one shared link, a chain to repeat.
fn check_station_template(template: &Pipeline) -> Result<()> {
    if template.role(SHARED_ROLE).is_none() {
        bail!(
            "pipeline {:?}: the station template needs a role {SHARED_ROLE:?} (the load generator)",
            template.name
        );
    }
    if template.roles.len() < 2 {
        bail!(
            "pipeline {:?}: the station template has no chain to repeat per snake",
            template.name
        );
    }
    Ok(())
}

/// A string as a TOML basic string (JSON's escapes are TOML's).
fn toml_str(s: &str) -> String {
    serde_json::to_string(s).expect("a string serializes")
}

fn toml_list(v: &[String]) -> String {
    let items: Vec<String> = v.iter().map(|s| toml_str(s)).collect();
    format!("[{}]", items.join(", "))
}

/// The station pipeline for `snakes` snakes from its template, as TOML: the shared link as it
/// is, every other role once per snake k as `<name>-<k>` with `snake = k` and its dependencies
/// on other per-snake roles to their copies of snake k. Paths become absolute, since the file
/// is written elsewhere (the step's directory).
fn station_pipeline(template: &Pipeline, snakes: u16, exe_dir: &Path) -> Result<String> {
    check_station_template(template)?;
    let base = std::fs::canonicalize(&template.base_dir)
        .with_context(|| format!("locating {}", template.base_dir.display()))?;
    let base_str = base.display().to_string();
    let binary = |b: &str| -> String {
        let p = Path::new(b);
        if p.components().count() == 1 {
            // Found next to srs as the launcher would, else left to PATH.
            let next = exe_dir.join(p);
            if next.is_file() {
                next.display().to_string()
            } else {
                b.to_owned()
            }
        } else {
            base.join(p).display().to_string()
        }
    };
    let args = |a: &[String]| -> Vec<String> {
        a.iter()
            .map(|x| x.replace("{pipeline_dir}", &base_str))
            .collect()
    };
    let config = |c: &Option<PathBuf>| -> Result<Option<String>> {
        c.as_ref()
            .map(|c| {
                let p = base.join(c);
                std::fs::canonicalize(&p)
                    .map(|p| p.display().to_string())
                    .with_context(|| {
                        format!("config {} of pipeline {:?}", p.display(), template.name)
                    })
            })
            .transpose()
    };
    let restart = |r: srs_supervisor::RestartPolicy| format!("{r:?}").to_lowercase();
    let mut t = format!(
        "# Generated by `srs loadtest --chain station` from pipeline {:?} (in {}) for {snakes} \
         snake(s).\nname = {}\n",
        template.name,
        base_str.replace('\n', " "),
        toml_str(&format!("{}-{snakes}", template.name))
    );
    let mut role = |name: String,
                    snake: Option<u16>,
                    implementation: &str,
                    bin: String,
                    role_args: Vec<String>,
                    cfg: Option<String>,
                    deps: Vec<String>,
                    policy: String,
                    ready_timeout: f64| {
        t.push_str(&format!(
            "\n[[role]]\nname = {}\nimplementation = {}\nbinary = {}\nargs = {}\n",
            toml_str(&name),
            toml_str(implementation),
            toml_str(&bin),
            toml_list(&role_args)
        ));
        if let Some(k) = snake {
            t.push_str(&format!("snake = {k}\n"));
        }
        if let Some(c) = cfg {
            t.push_str(&format!("config = {}\n", toml_str(&c)));
        }
        t.push_str(&format!(
            "depends_on = {}\nrestart = {}\nready_timeout = {ready_timeout:?}\n",
            toml_list(&deps),
            toml_str(&policy)
        ));
    };
    let shared: Vec<&str> = template
        .roles
        .iter()
        .filter(|r| r.name == SHARED_ROLE)
        .map(|r| r.name.as_str())
        .collect();
    for r in template.roles.iter().filter(|r| r.name == SHARED_ROLE) {
        role(
            r.name.clone(),
            None,
            r.implementation(),
            binary(&r.binary),
            args(&r.args),
            config(&r.config)?,
            r.depends_on.clone(),
            restart(r.restart),
            r.ready_timeout,
        );
    }
    for k in 0..snakes {
        for r in template.roles.iter().filter(|r| r.name != SHARED_ROLE) {
            role(
                format!("{}-{k}", r.name),
                Some(k),
                r.implementation(),
                binary(&r.binary),
                args(&r.args),
                config(&r.config)?,
                r.depends_on
                    .iter()
                    .map(|d| {
                        if shared.contains(&d.as_str()) {
                            d.clone()
                        } else {
                            format!("{d}-{k}")
                        }
                    })
                    .collect(),
                restart(r.restart),
                r.ready_timeout,
            );
        }
    }
    let sup = &template.supervision;
    t.push_str(&format!(
        "\n[supervision]\nmax_restarts = {}\nwithin_s = {:?}\nheartbeat_timeout_s = {:?}\n",
        sup.max_restarts, sup.within_s, sup.heartbeat_timeout_s
    ));
    if let Some(safe) = &sup.safe_stop {
        let kept: Vec<String> = safe
            .iter()
            .filter(|r| shared.contains(&r.as_str()))
            .cloned()
            .collect();
        t.push_str(&format!("safe_stop = {}\n", toml_list(&kept)));
    }
    Ok(t)
}

/// The pipeline of a step: the echo chain's file, or the station chain generated for the step's
/// snakes and written into its directory.
fn step_pipeline(env: &Env, spec: &Spec, dir: &Path) -> Result<Pipeline> {
    match (spec.chain, &env.station) {
        (Chain::Echo, _) => Ok(Pipeline::load(&env.pipeline)?),
        (Chain::Station, None) => bail!("no station template loaded"),
        (Chain::Station, Some(template)) => {
            let text = station_pipeline(template, spec.snakes, &env.exe_dir)?;
            let path = dir.join("pipeline.toml");
            std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
            Pipeline::load(&path).with_context(|| format!("the generated {}", path.display()))
        }
    }
}

/// Sent and received of a station-chain step. Sensing and srs-pid report no counts, so: the
/// telemetry of a snake counts as received when its origin reached a state at the tap; a state
/// or command topic as sent from the first to the last sequence number the link saw.
fn station_accounts(src: &SourceReport) -> Result<(Vec<Sent>, Vec<Received>)> {
    let tap = src
        .tap
        .as_ref()
        .context("the link reported no state tap: run it with --tap-state")?;
    let mut sent = src.sent.clone();
    let mut received = Vec::new();
    for (t, st) in src.sent.iter().zip(&tap.streams) {
        received.push(Received {
            topic: t.topic.clone(),
            received: st.origins,
            lost: t.sent.saturating_sub(st.origins),
            publishers: 1,
            ..Received::default()
        });
        sent.push(Sent {
            topic: st.topic.clone(),
            sent: st.seq.count(),
        });
    }
    received.extend(tap.received.iter().cloned());
    sent.extend(src.answers.iter().map(|a| Sent {
        topic: a.topic.clone(),
        sent: a.seq.count(),
    }));
    received.extend(src.received.iter().cloned());
    Ok((sent, received))
}

fn origins(src: &SourceReport) -> Origins {
    let sent: u64 = src.sent.iter().map(|s| s.sent).sum();
    let answered: u64 = src.answers.iter().map(|a| a.answered).sum();
    let repeated: u64 = src.answers.iter().map(|a| a.repeated).sum();
    let foreign: u64 = src.answers.iter().map(|a| a.foreign).sum();
    let in_states: Option<u64> = src
        .tap
        .as_ref()
        .map(|t| t.streams.iter().map(|s| s.origins).sum());
    Origins {
        sent,
        in_states,
        passed_over: in_states.map(|n| n.saturating_sub(answered)),
        answered,
        unanswered: sent.saturating_sub(answered),
        tick_commands: repeated + foreign,
        repeated,
        foreign,
        unmatched: src.tap.as_ref().map_or(0, |t| {
            t.streams
                .iter()
                .map(|s| s.unmatched_telemetry + s.unmatched_state)
                .sum()
        }),
    }
}

/// The pipeline through the launcher, embedded: until the link has sent everything and
/// reported; then the launcher stops the chain and cleans the prefix up.
fn run_pipeline(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<PipelineResult> {
    let pipeline = step_pipeline(env, spec, dir)?;
    let dir_abs = std::fs::canonicalize(dir)?;
    let launcher = Launcher::new(
        pipeline,
        LauncherOptions {
            common: env.common(prefix, spec.wait),
            bin_dirs: vec![env.exe_dir.clone()],
            stop_timeout: Duration::from_secs(10),
            vars: vec![
                ("snakes".into(), spec.snakes.to_string()),
                ("rate".into(), spec.rate_hz.to_string()),
                ("duration".into(), env.duration.to_string()),
                ("payload".into(), spec.payload_bytes.to_string()),
                ("aligned".into(), env.aligned.to_string()),
                ("out".into(), dir_abs.display().to_string()),
            ],
            env: vec![(
                "RUST_LOG".into(),
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )],
        },
    )?;
    let source_report = dir.join("source.json");
    let echo_report = dir.join("echo.json");
    let stop = StopHandle::default();
    let launcher_stop = stop.clone();
    let tid = Arc::new(AtomicI32::new(0));
    let tid_w = Arc::clone(&tid);
    let started = Instant::now();
    let launch_ns = now_ns();
    let thread = std::thread::Builder::new()
        .name("supervisor".into())
        .spawn(move || {
            // SAFETY: gettid has no preconditions.
            tid_w.store(unsafe { libc::gettid() }, Ordering::Relaxed);
            launcher.run_until(&launcher_stop)
        })
        .context("starting the launcher thread")?;
    let launcher_done = || thread.is_finished();
    let watched = watch_pipeline(
        env,
        spec,
        prefix,
        &source_report,
        &tid,
        started,
        &launcher_done,
    );
    stop.stop();
    let joined = thread.join();
    // The launcher cleans up as it stops, but on Ctrl-C it may do so while the watcher's node
    // still exists; now nothing of this prefix is alive.
    cleanup_prefix(prefix);
    let restarts = joined
        .map_err(|_| anyhow!("the launcher thread panicked"))?
        .context("the launcher failed")?;
    let watch = watched?;
    let src: SourceReport = read_json(&source_report)?;
    let echo: Option<EchoReport> = match spec.chain {
        Chain::Echo => Some(
            read_json(&echo_report)
                .context("the relay wrote no report (did it crash? see its log above)")?,
        ),
        Chain::Station => None,
    };
    let (sent, received) = match &echo {
        Some(echo) => (
            src.sent.iter().chain(&echo.sent).cloned().collect(),
            src.received.iter().chain(&echo.received).cloned().collect(),
        ),
        None => station_accounts(&src)?,
    };
    let topics = account(&sent, &received);
    let mut processes = watch.reports((src.load.start_ns, src.load.end_ns));
    for p in &mut processes {
        p.self_reported = match p.name.as_str() {
            "link (source)" => Some(src.usage),
            "controller (echo)" => echo.as_ref().map(|e| e.usage),
            _ => None,
        };
    }
    let startup_s = src.load.start_ns.saturating_sub(launch_ns) as f64 * 1e-9;
    let tap = src.tap.as_ref();
    Ok(PipelineResult {
        chain: spec.chain,
        source_to_relay: echo.as_ref().map(|e| e.hop.clone()),
        source_to_relay_transport: echo.as_ref().map(|e| e.hop_transport.clone()),
        intended_to_state: tap.map(|t| t.intended_to_state.clone()),
        link_to_sensing: tap.map(|t| t.telemetry_to_state.clone()),
        sensing_to_controller: tap.map(|t| t.state_to_command.clone()),
        origins: origins(&src),
        relay_to_sink: src.hop,
        end_to_end: src.end_to_end,
        end_to_end_published: src.end_to_end_published,
        send_lag: src.send_lag,
        payload_type: src.load.payload_type,
        totals: totals(&topics),
        topics,
        processes,
        startup_s,
        restarts,
        leftovers: leftovers(prefix),
    })
}

/// What a heartbeat's process is called in the tables: the echo chain's two by their role, the
/// station's per-snake roles with their snake ("sensing 3", "controller (pid) 3").
fn process_name(hb: &Heartbeat) -> Option<String> {
    let snake = hb.header.snake;
    Some(match (hb.role.as_str(), hb.implementation.as_str()) {
        ("link", _) => "link (source)".into(),
        ("supervisor", _) => return None,
        ("controller", "echo") => "controller (echo)".into(),
        ("sensing", _) => format!("sensing {snake}"),
        (role, implementation) => format!("{role} ({implementation}) {snake}"),
    })
}

/// Follows the pipeline by its heartbeats (pids) and /proc until the link has reported and
/// exited. The node here is dropped before returning, so the launcher can remove the prefix.
fn watch_pipeline(
    env: &Env,
    spec: &Spec,
    prefix: &str,
    source_report: &Path,
    tid: &AtomicI32,
    started: Instant,
    launcher_done: &dyn Fn() -> bool,
) -> Result<Watch> {
    use iceoryx2::prelude::*;
    let node = NodeBuilder::new()
        .name(&NodeName::new("loadtest").map_err(|e| anyhow!("{e:?}"))?)
        .config(&iox_config(prefix)?)
        .create::<ipc::Service>()
        .map_err(|e| anyhow!("{e:?}"))
        .context("creating the load test's node")?;
    // The heartbeat service is one for every snake (the header says which).
    let mut heartbeats = Sub::<Heartbeat>::open(&node, 0)?;
    let mut watch = Watch::new();
    let deadline = started + Duration::from_secs_f64(180.0 + 2.0 * env.duration);
    let mut link_pid: Option<u32> = None;
    let mut next_ps = Instant::now() + Duration::from_secs(1);
    loop {
        let t = tid.load(Ordering::Relaxed);
        if t != 0 {
            watch.add("supervisor (thread of srs)", Target::OwnThread(t));
        }
        while let Some(hb) = heartbeats.recv()? {
            if hb.role.as_str() == "link" {
                link_pid = Some(hb.pid);
            }
            if let Some(name) = process_name(&hb) {
                watch.add(&name, Target::Pid(hb.pid));
            }
        }
        watch.sample();
        set_phase(env, spec, "pipeline", started);
        env.check_interrupt()?;
        if let Some(pid) = link_pid
            && std::fs::metadata(format!("/proc/{pid}")).is_err()
        {
            if source_report.is_file() {
                return Ok(watch);
            }
            bail!("the link (pid {pid}) exited without a report; see its log above");
        }
        if launcher_done() {
            bail!("the launcher stopped before the link reported (see the log above)");
        }
        if Instant::now() >= next_ps {
            // A role that died before its first heartbeat is known only to the supervisor.
            next_ps = Instant::now() + Duration::from_secs(1);
            if let Some(role) = exited_role(prefix)
                && !source_report.is_file()
            {
                bail!("role {role} exited before the link reported; see its log above");
            }
        }
        if Instant::now() > deadline {
            bail!(
                "the link did not finish within {:.0} s",
                (deadline - started).as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A role the supervisor of `prefix` reports as exited or given up (`srs ps`), if any.
fn exited_role(prefix: &str) -> Option<String> {
    let live = crate::live::LiveArgs {
        prefix: prefix.to_owned(),
        snake: 0,
    };
    let text = crate::control_cmd::call(&live, srs_msgs::ControlOp::Ps, "", "").ok()?;
    let ps: serde_json::Value = serde_json::from_str(&text).ok()?;
    ps["roles"].as_array()?.iter().find_map(|r| {
        matches!(r["state"].as_str(), Some("exited" | "failed"))
            .then(|| r["role"].as_str().unwrap_or("?").to_owned())
    })
}

/// One memcpy of `n` bytes here, µs (median of a few rounds).
fn memcpy_us(n: usize) -> f64 {
    let src = vec![0x5au8; n];
    let mut dst = vec![0u8; n];
    let reps = ((64usize << 20) / n.max(1)).clamp(1, 10_000);
    let mut rounds: Vec<f64> = (0..9)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                dst.copy_from_slice(std::hint::black_box(&src));
                std::hint::black_box(&mut dst);
            }
            t.elapsed().as_secs_f64() * 1e6 / reps as f64
        })
        .collect();
    rounds.sort_by(f64::total_cmp);
    rounds[rounds.len() / 2]
}

fn run_step(env: &Env, spec: Spec, k: usize, out: &Path, limit_us: f64, raw: bool) -> StepResult {
    let dir = out.join("runs").join(spec.dir_name(k));
    let loadavg_before = loadavg();
    let mut result = StepResult {
        spec,
        duration_s: env.duration,
        poll_interval_us: env.poll_interval_us,
        spread: !env.aligned,
        loadavg_before,
        raw: None,
        raw_error: None,
        pipeline: None,
        pipeline_error: None,
        ratio_to_raw: None,
        budget: budget(None, None, limit_us),
        memcpy_us: memcpy_us(spec.payload_bytes),
        dir: dir.display().to_string(),
        attempt: 0,
    };
    if let Err(e) = std::fs::create_dir_all(&dir) {
        result.pipeline_error = Some(format!("creating {}: {e}", dir.display()));
        result.budget = budget(None, result.pipeline_error.as_deref(), limit_us);
        return result;
    }
    if raw {
        match run_raw(env, &spec, &dir, &format!("{}{k}r_", env.prefix)) {
            Ok(r) => result.raw = Some(r),
            Err(e) => result.raw_error = Some(format!("{e:#}")),
        }
        env.bar.inc(1);
    }
    let pipeline = match env.check_interrupt() {
        Ok(()) => run_pipeline(env, &spec, &dir, &format!("{}{k}p_", env.prefix)),
        Err(e) => Err(e),
    };
    match pipeline {
        Ok(p) => result.pipeline = Some(p),
        Err(e) => result.pipeline_error = Some(format!("{e:#}")),
    }
    env.bar.inc(1);
    if let (Some(p), Some(r)) = (&result.pipeline, &result.raw) {
        result.ratio_to_raw = ratios(p, r);
    }
    result.budget = budget(
        result.pipeline.as_ref(),
        result.pipeline_error.as_deref(),
        limit_us,
    );
    result.budget.baseline_broke = baseline_broke(result.raw.as_ref(), limit_us);
    result
}

// ---------------------------------------------------------------------------------------------
// provenance

#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    pub git_revision: Option<String>,
    pub git_dirty: Option<bool>,
    pub build_profile: &'static str,
    pub srs_version: &'static str,
    pub cpu_model: Option<String>,
    pub cpus: usize,
    pub kernel: Option<String>,
    pub started_unix_s: u64,
    pub command: String,
    pub loadavg_start: Option<f64>,
    pub loadavg_end: Option<f64>,
}

fn git(repo: &Path, args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .arg("-C")
        .arg(repo)
        .args(args)
        .stderr(Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_owned())
}

fn kernel() -> Option<String> {
    // SAFETY: uname fills the struct we own.
    let mut u: libc::utsname = unsafe { core::mem::zeroed() };
    if unsafe { libc::uname(&mut u) } != 0 {
        return None;
    }
    let s = |f: &[libc::c_char]| {
        let b: Vec<u8> = f
            .iter()
            .take_while(|&&c| c != 0)
            .map(|&c| c as u8)
            .collect();
        String::from_utf8_lossy(&b).into_owned()
    };
    Some(format!(
        "{} {} {} {}",
        s(&u.sysname),
        s(&u.release),
        s(&u.version),
        s(&u.machine)
    ))
}

fn provenance(repo: &Path) -> Provenance {
    Provenance {
        git_revision: git(repo, &["rev-parse", "HEAD"]),
        git_dirty: git(repo, &["status", "--porcelain", "--untracked-files=no"])
            .map(|s| !s.is_empty()),
        build_profile: if cfg!(debug_assertions) {
            "debug"
        } else {
            "release"
        },
        srs_version: env!("CARGO_PKG_VERSION"),
        cpu_model: std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| {
            t.lines()
                .find_map(|l| l.strip_prefix("model name")?.split_once(':'))
                .map(|(_, v)| v.trim().to_owned())
        }),
        cpus: std::thread::available_parallelism().map_or(1, |n| n.get()),
        kernel: kernel(),
        started_unix_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        loadavg_start: loadavg(),
        loadavg_end: None,
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Settings {
    pub duration_s: f64,
    pub poll_interval_us: u64,
    pub spread: bool,
    pub sweep: bool,
    pub max_snakes: u16,
    pub budget_p99_ms: f64,
    pub refine: u32,
    pub retries: u32,
    pub raw_baseline: bool,
    pub chains: Vec<Chain>,
    pub pipeline_file: String,
    /// The station chain's template (when that chain ran); each step's generated pipeline is
    /// `pipeline.toml` in its directory.
    pub station_pipeline_file: Option<String>,
    pub prefix: String,
}

/// A goal of issue 9, as measured here (reported, never asserted).
#[derive(Debug, Clone, Serialize)]
pub struct Goal {
    pub goal: String,
    pub measured: String,
    pub met: Option<bool>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub provenance: Provenance,
    pub settings: Settings,
    pub steps: Vec<StepResult>,
    pub sweeps: Vec<SweepResult>,
    pub goals: Vec<Goal>,
    /// Stopped by Ctrl-C/SIGTERM: the last step is partial and the sweeps are missing.
    pub interrupted: bool,
}

// ---------------------------------------------------------------------------------------------
// the command

pub fn run(a: &LoadArgs) -> Result<()> {
    if std::env::var_os("RUST_LOG").is_none() {
        // SAFETY: no other thread exists yet to read the environment concurrently.
        // The launcher's notes (a role that exited and is not restarted) are expected here.
        unsafe { std::env::set_var("RUST_LOG", "warn,srs_supervisor=error") };
    }
    srs_runtime::init_tracing(LogFormat::Text);
    if !(a.duration.is_finite() && a.duration >= 0.2 && a.duration <= 3600.0) {
        bail!("--duration {}: must be in [0.2, 3600] s", a.duration);
    }
    if a.snakes == 0 {
        bail!("--snakes must be at least 1");
    }
    if !(a.budget_p99_ms.is_finite() && a.budget_p99_ms > 0.0) {
        bail!("--budget-p99-ms {}: must be positive", a.budget_p99_ms);
    }
    let rates: Vec<f64> = match (&a.rate[..], a.sweep) {
        ([], true) => vec![60.0, 1000.0],
        ([], false) => vec![60.0],
        (r, _) => r.to_vec(),
    };
    if let Some(r) = rates
        .iter()
        .find(|r| !(r.is_finite() && **r > 0.0 && **r <= 100_000.0))
    {
        bail!("--rate {r}: must be in (0, 100000] Hz");
    }
    let payloads: Vec<usize> = if a.payload_series {
        CLASSES.to_vec()
    } else if a.payload.is_empty() {
        vec![TELEMETRY_BYTES]
    } else {
        a.payload.clone()
    };
    let mut waits = a.wait.clone();
    waits.dedup();
    let mut chains = a.chain.clone();
    chains.dedup();
    let station_path = chains.contains(&Chain::Station).then(|| {
        a.station_pipeline
            .clone()
            .unwrap_or_else(|| crate::repo_file("deploy/pipelines/loadtest-station.toml"))
    });
    let station = match &station_path {
        Some(p) => {
            if let Some(&other) = payloads.iter().find(|&&b| b != TELEMETRY_BYTES) {
                bail!(
                    "--chain station runs the real sensing, which reads only the real Telemetry \
                     message: --payload {} is for the echo chain (use --payload telemetry)",
                    bytes(other)
                );
            }
            let t = Pipeline::load(p).with_context(|| format!("pipeline {}", p.display()))?;
            check_station_template(&t)?;
            Some(t)
        }
        None => None,
    };
    let station_max = station.as_ref().map(station_max_snakes);
    if let Some(max) = station_max
        && a.snakes > max
    {
        bail!(
            "--chain station runs at most {max} snakes: every process publishes a heartbeat, and \
             the heartbeat service admits {} publishers",
            srs_msgs::Topic::Heartbeat.qos().max_publishers
        );
    }
    let exe = std::env::current_exe().context("locating the srs executable")?;
    let exe_dir = exe.parent().map(PathBuf::from).unwrap_or_default();
    let loadgen = exe_dir.join("srs-loadgen");
    if !loadgen.is_file() {
        bail!(
            "{} not found: build it with `cargo build --workspace` (same profile as srs)",
            loadgen.display()
        );
    }
    let pipeline = a
        .pipeline
        .clone()
        .unwrap_or_else(|| crate::repo_file("deploy/pipelines/loadtest.toml"));
    Pipeline::load(&pipeline).with_context(|| format!("pipeline {}", pipeline.display()))?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/loadtest"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let prefix = a
        .prefix
        .clone()
        .unwrap_or_else(|| format!("lt_{}_", std::process::id()));
    iox_config(&prefix)?;
    let repo = pipeline
        .canonicalize()
        .ok()
        .and_then(|p| Some(p.parent()?.parent()?.parent()?.to_owned()))
        .unwrap_or_else(|| PathBuf::from("."));
    let mut prov = provenance(&repo);
    let limit_us = a.budget_p99_ms * 1000.0;
    let mut combos: Vec<(Chain, WaitMode, f64, usize)> = Vec::new();
    for &c in &chains {
        for &w in &waits {
            for &r in &rates {
                combos.extend(payloads.iter().map(|&p| (c, w, r, p)));
            }
        }
    }
    let phases_per_step = if a.no_raw { 1 } else { 2 };
    let bar = ProgressBar::new((combos.len() * phases_per_step) as u64);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{pos}/{len} phases, {elapsed}] {wide_msg}")
            .expect("static template"),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    let env = Env {
        loadgen,
        exe_dir,
        pipeline: pipeline.clone(),
        station,
        prefix: prefix.clone(),
        duration: a.duration,
        poll_interval_us: a.poll_interval_us,
        aligned: a.aligned,
        bar: bar.clone(),
        interrupted: interrupt_flag()?,
    };
    println!(
        "srs loadtest: {} configuration(s){}, {} s each, {} chain, output in {}",
        combos.len(),
        if a.sweep { " swept over snakes" } else { "" },
        a.duration,
        chains
            .iter()
            .map(|c| c.as_str())
            .collect::<Vec<_>>()
            .join(" and "),
        out.display()
    );
    if let Some(max) = station_max
        && a.sweep
        && a.max_snakes > max
    {
        println!(
            "  the station chain's sweep stops at {max} snakes (the heartbeat service's publishers)"
        );
    }
    let mut steps = Vec::new();
    let mut sweeps = Vec::new();
    let stop = || env.interrupted.load(Ordering::Relaxed);
    'all: for (chain, wait, rate, payload) in combos {
        let spec = |snakes| Spec {
            snakes,
            rate_hz: rate,
            payload_bytes: payload,
            wait,
            chain,
        };
        if a.sweep {
            let max = match (chain, station_max) {
                (Chain::Station, Some(m)) => a.max_snakes.min(m),
                _ => a.max_snakes,
            };
            let mut search = Search::new(a.snakes, max, a.refine);
            // Why each count that broke did.
            let mut reasons: Vec<(u16, Option<String>)> = Vec::new();
            while let Some(n) = search.next() {
                let mut attempt = 0;
                let held = loop {
                    let mut r = run_step(&env, spec(n), steps.len(), &out, limit_us, !a.no_raw);
                    r.attempt = attempt;
                    say(&bar, &step_line(&r));
                    let held = r.budget.held;
                    let why = r.budget.reason.clone();
                    steps.push(r);
                    if stop() {
                        break 'all;
                    }
                    if held || attempt >= a.retries {
                        if !held {
                            reasons.push((n, why));
                        }
                        break held;
                    }
                    attempt += 1;
                    bar.inc_length(phases_per_step as u64);
                    say(
                        &bar,
                        &format!("  broke; attempt {} of {}", attempt + 1, a.retries + 1),
                    );
                };
                search.record(n, held);
                if search.next().is_some() {
                    bar.inc_length(phases_per_step as u64);
                }
            }
            sweeps.push(SweepResult {
                chain,
                max_snakes: max,
                rate_hz: rate,
                payload_bytes: payload,
                wait,
                largest_held: search.held,
                first_broken: search.broken,
                broken_reason: reasons
                    .into_iter()
                    .find(|(n, _)| Some(*n) == search.broken)
                    .and_then(|(_, r)| r),
            });
        } else {
            let r = run_step(&env, spec(a.snakes), steps.len(), &out, limit_us, !a.no_raw);
            say(&bar, &step_line(&r));
            steps.push(r);
            if stop() {
                break 'all;
            }
        }
    }
    let interrupted = stop();
    bar.finish_and_clear();
    prov.loadavg_end = loadavg();
    for s in &steps {
        print_step(s);
    }
    if steps.len() > 1 {
        print_summary(&steps);
    }
    for s in &sweeps {
        println!(
            "sweep {} chain, {} Hz, {}, {}: largest N that held: {}; first that broke: {}",
            s.chain.as_str(),
            s.rate_hz,
            bytes(s.payload_bytes),
            s.wait.as_str(),
            s.largest_held.map_or("none".into(), |n| n.to_string()),
            match (&s.first_broken, &s.broken_reason) {
                (Some(n), Some(r)) => format!("{n} ({r})"),
                (Some(n), None) => n.to_string(),
                (None, _) => format!("none up to {}", s.max_snakes),
            }
        );
    }
    let goals = goals(&steps, &sweeps);
    println!("\ngoals (measured, not asserted):");
    for g in &goals {
        let met = match g.met {
            Some(true) => "met",
            Some(false) => "NOT met",
            None => "not measured",
        };
        println!("  {:<72} {:<13} {}", g.goal, met, g.measured);
    }
    let report = Report {
        provenance: prov,
        settings: Settings {
            duration_s: a.duration,
            poll_interval_us: a.poll_interval_us,
            spread: !a.aligned,
            sweep: a.sweep,
            max_snakes: a.max_snakes,
            budget_p99_ms: a.budget_p99_ms,
            refine: a.refine,
            retries: a.retries,
            raw_baseline: !a.no_raw,
            chains,
            pipeline_file: pipeline.display().to_string(),
            station_pipeline_file: station_path.map(|p| p.display().to_string()),
            prefix,
        },
        steps,
        sweeps,
        goals,
        interrupted,
    };
    let json = out.join("report.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", json.display()))?;
    let svg = out.join("latency.svg");
    plot(&svg, &report)?;
    println!("\nwrote {} and {}", json.display(), svg.display());
    if interrupted {
        bail!("interrupted; the report holds what was measured until then");
    }
    let failed = report
        .steps
        .iter()
        .filter(|s| s.pipeline_error.is_some() || s.raw_error.is_some())
        .count();
    if failed > 0 && !a.sweep {
        // A sweep expects its last steps to fail; a plain run must not.
        bail!(
            "{failed} step(s) failed; see the errors above and in {}",
            json.display()
        );
    }
    Ok(())
}

fn us(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A line above the progress bar, or on stdout when there is no bar (not a terminal), where
/// indicatif would drop it.
fn say(bar: &ProgressBar, line: &str) {
    if bar.is_hidden() {
        println!("{line}");
    } else {
        bar.println(line);
    }
}

fn step_line(s: &StepResult) -> String {
    let p = s.pipeline.as_ref();
    let e2e = p.map_or("-".into(), |p| {
        format!(
            "p50 {} p99 {} µs",
            us(p.end_to_end.p50_us),
            us(p.end_to_end.p99_us)
        )
    });
    let loss = p.map_or(String::new(), |p| {
        format!(
            ", lost {} unaccounted {}{}",
            p.totals.lost,
            p.totals.unaccounted,
            match p.origins.passed_over {
                Some(n) if n > 0 => format!(", {n} passed over by the controller"),
                _ => String::new(),
            }
        )
    });
    let verdict = if s.budget.held {
        "held".to_owned()
    } else {
        format!("BROKE: {}", s.budget.reason.as_deref().unwrap_or("?"))
    };
    let verdict = if s.budget.baseline_broke {
        format!("{verdict} (the raw iceoryx2 baseline broke it as well)")
    } else {
        verdict
    };
    let retry = if s.attempt > 0 {
        format!(" (attempt {})", s.attempt + 1)
    } else {
        String::new()
    };
    format!(
        "{}{retry}: end to end {e2e}{loss} → {verdict}",
        s.spec.label()
    )
}

const ROW: usize = 42;

fn pct_row(name: &str, p: &Percentiles) -> String {
    format!(
        "  {:<ROW$} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        name,
        p.count,
        us(p.p50_us),
        us(p.p90_us),
        us(p.p99_us),
        us(p.p999_us),
        us(p.max_us)
    )
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

impl PipelineResult {
    /// The first hop, from the intended send time: to the relay, or to the state at the tap.
    fn first_hop(&self) -> Option<&Percentiles> {
        self.source_to_relay
            .as_ref()
            .or(self.intended_to_state.as_ref())
    }

    /// The first hop from the link's publish time: to the relay, or to the state published.
    fn first_hop_published(&self) -> Option<&Percentiles> {
        self.source_to_relay_transport
            .as_ref()
            .or(self.link_to_sensing.as_ref())
    }

    /// The hops in order, named for the chain that ran.
    fn hops(&self) -> Vec<(&'static str, &Percentiles)> {
        let named = [
            ("source → relay (from intended)", &self.source_to_relay),
            (
                "source → relay (from published)",
                &self.source_to_relay_transport,
            ),
            (
                "intended → state (at the link's tap)",
                &self.intended_to_state,
            ),
            ("link → sensing (state published)", &self.link_to_sensing),
            (
                "sensing → controller (command published)",
                &self.sensing_to_controller,
            ),
        ];
        let mut v: Vec<(&'static str, &Percentiles)> = named
            .into_iter()
            .filter_map(|(name, p)| Some((name, p.as_ref()?)))
            .collect();
        v.push((
            match self.chain {
                Chain::Echo => "relay → sink (from published)",
                Chain::Station => "controller → link",
            },
            &self.relay_to_sink,
        ));
        v
    }

    /// CPU of the controller chain (every process but the link and the supervisor), % of a core.
    fn chain_cpu_pct(&self) -> Option<f64> {
        let v: Vec<f64> = self
            .processes
            .iter()
            .filter(|p| {
                !matches!(
                    p.name.as_str(),
                    "link (source)" | "supervisor (thread of srs)"
                )
            })
            .filter_map(|p| p.cpu_pct)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum())
    }
}

/// `sensing 12` → `sensing`: the kind of a per-snake process.
fn process_kind(name: &str) -> &str {
    match name.rsplit_once(' ') {
        Some((kind, n)) if n.parse::<u16>().is_ok() => kind,
        _ => name,
    }
}

/// The processes of a step for the table: each one, or with many snakes one row per kind
/// (CPU summed, the largest peak RSS).
fn process_rows(procs: &[&ProcessReport]) -> Vec<(String, String, Option<f64>, f64, u64)> {
    const EACH_UP_TO: usize = 12;
    if procs.len() <= EACH_UP_TO {
        return procs
            .iter()
            .map(|p| {
                (
                    p.name.clone(),
                    p.pid.to_string(),
                    p.cpu_pct,
                    p.cpu_s,
                    p.peak_rss_kib,
                )
            })
            .collect();
    }
    let mut kinds: Vec<(&str, Vec<&ProcessReport>)> = Vec::new();
    for p in procs {
        let k = process_kind(&p.name);
        match kinds.iter_mut().find(|(n, _)| *n == k) {
            Some((_, v)) => v.push(p),
            None => kinds.push((k, vec![p])),
        }
    }
    kinds
        .into_iter()
        .map(|(k, v)| {
            let cpu: Vec<f64> = v.iter().filter_map(|p| p.cpu_pct).collect();
            (
                if v.len() == 1 {
                    v[0].name.clone()
                } else {
                    format!("{k} ×{} (sum)", v.len())
                },
                if v.len() == 1 {
                    v[0].pid.to_string()
                } else {
                    "-".into()
                },
                (!cpu.is_empty()).then(|| cpu.iter().sum()),
                v.iter().map(|p| p.cpu_s).sum(),
                v.iter().map(|p| p.peak_rss_kib).max().unwrap_or(0),
            )
        })
        .collect()
}

fn print_step(s: &StepResult) {
    println!(
        "\n== {} — {} s, poll interval {} µs, {} phases, load average before {}",
        s.spec.label(),
        s.duration_s,
        s.poll_interval_us,
        if s.spread { "spread" } else { "aligned" },
        opt(s.loadavg_before, 2)
    );
    match s.spec.chain {
        Chain::Echo => {
            println!("  chain: echo (srs-loadgen echo stands in for sensing + controller)")
        }
        Chain::Station => println!(
            "  chain: station (srs-sensing + srs-pid per snake; hops timed by the link's tap on the states)"
        ),
    }
    println!(
        "  {:<ROW$} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (µs)", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    if let Some(r) = &s.raw {
        println!("{}", pct_row("raw iceoryx2: intended → sub", &r.hop));
        println!(
            "{}",
            pct_row("raw iceoryx2: published → sub", &r.hop_transport)
        );
        println!("{}", pct_row("raw-pub send lag", &r.send_lag));
    }
    if let Some(e) = &s.raw_error {
        println!("  raw baseline failed: {e}");
    }
    if let Some(p) = &s.pipeline {
        for (name, h) in p.hops() {
            println!("{}", pct_row(name, h));
        }
        println!(
            "{}",
            pct_row("end to end (intended → command)", &p.end_to_end)
        );
        println!(
            "{}",
            pct_row("end to end (published → command)", &p.end_to_end_published)
        );
        println!(
            "{}",
            pct_row("link send lag (published − intended)", &p.send_lag)
        );
        let o = &p.origins;
        println!(
            "  origins: {} sent{}, {} answered (timed end to end: the first command of each), {} never answered{}",
            o.sent,
            o.in_states
                .map_or(String::new(), |n| format!(", {n} reached a state")),
            o.answered,
            o.unanswered,
            o.passed_over.map_or(String::new(), |n| format!(
                " ({n} passed over: drained with a newer state, which was commanded)"
            ))
        );
        println!(
            "  tick commands (not timed): {} — {} repeating an answered origin, {} before the first state{}",
            o.tick_commands,
            o.repeated,
            o.foreign,
            if o.unmatched > 0 {
                format!("; {} not matched by the tap (left its ring)", o.unmatched)
            } else {
                String::new()
            }
        );
    }
    if let Some(e) = &s.pipeline_error {
        println!("  pipeline failed: {e}");
    }
    if let Some(r) = &s.ratio_to_raw {
        println!(
            "  ratio to raw p50/p99: source → relay {}/{} (from intended), {}/{} (from published); relay → sink {}/{}",
            opt(r.source_to_relay_p50, 2),
            opt(r.source_to_relay_p99, 2),
            opt(r.source_to_relay_transport_p50, 2),
            opt(r.source_to_relay_transport_p99, 2),
            opt(r.relay_to_sink_p50, 2),
            opt(r.relay_to_sink_p99, 2)
        );
    }
    println!("  one memcpy of the payload here: {} µs", us(s.memcpy_us));
    let accounts = s
        .raw
        .iter()
        .map(|r| ("raw", &r.topics))
        .chain(s.pipeline.iter().map(|p| {
            (
                if p.chain == Chain::Station {
                    "station"
                } else {
                    "pipeline"
                },
                &p.topics,
            )
        }));
    println!(
        "  {:<26} {:>7} {:>10} {:>10} {:>7} {:>5} {:>5} {:>7} {:>11}",
        "topics", "streams", "sent", "received", "lost", "dup", "ooo", "corrupt", "unaccounted"
    );
    for (what, topics) in accounts {
        // Grouped by topic kind: srs/<snake>/telemetry for every snake is one row.
        let mut kinds: Vec<(String, Vec<&TopicAccount>)> = Vec::new();
        for t in topics.iter() {
            let kind = match (what, topic_kind(&t.topic)) {
                ("station", "telemetry") => "station telemetry → state".to_owned(),
                (w, k) => format!("{w} {k}"),
            };
            match kinds.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, v)) => v.push(t),
                None => kinds.push((kind, vec![t])),
            }
        }
        for (kind, v) in kinds {
            let owned: Vec<TopicAccount> = v.into_iter().cloned().collect();
            let t = totals(&owned);
            println!(
                "  {:<26} {:>7} {:>10} {:>10} {:>7} {:>5} {:>5} {:>7} {:>11}",
                kind,
                t.topics,
                t.sent,
                t.received,
                t.lost,
                t.duplicated,
                t.out_of_order,
                t.corrupt,
                t.unaccounted
            );
        }
    }
    if s.pipeline
        .as_ref()
        .is_some_and(|p| p.chain == Chain::Station)
    {
        println!(
            "  (station: telemetry is received once its origin reached a state at the tap; state and command \
             are sent from the first to the last seq the link saw: sensing and srs-pid report no counts)"
        );
    }
    let procs: Vec<&ProcessReport> = s
        .raw
        .iter()
        .flat_map(|r| &r.processes)
        .chain(s.pipeline.iter().flat_map(|p| &p.processes))
        .collect();
    println!(
        "  {:<28} {:>8} {:>12} {:>14} {:>14}",
        "process", "pid", "CPU % (load)", "CPU s (total)", "peak RSS MiB"
    );
    for (name, pid, cpu_pct, cpu_s, rss) in process_rows(&procs) {
        println!(
            "  {:<28} {:>8} {:>12} {:>14.2} {:>14.1}",
            name,
            pid,
            opt(cpu_pct, 1),
            cpu_s,
            rss as f64 / 1024.0
        );
    }
    let left: Vec<&String> = s
        .raw
        .iter()
        .flat_map(|r| &r.leftovers)
        .chain(s.pipeline.iter().flat_map(|p| &p.leftovers))
        .collect();
    if !left.is_empty() {
        println!("  left in shared memory: {left:?}");
    }
    println!(
        "  budget (p99 end to end ≤ {} µs, no loss): {}",
        us(s.budget.p99_limit_us),
        if s.budget.held {
            "held".into()
        } else {
            format!("broke — {}", s.budget.reason.as_deref().unwrap_or("?"))
        }
    );
    if s.budget.baseline_broke {
        println!(
            "  the raw iceoryx2 baseline broke the budget alone here: the machine or the transport was the limit"
        );
    }
}

/// `srs/12/telemetry` → `telemetry`; `loadgen/raw/3` → `iceoryx2`.
fn topic_kind(t: &str) -> &str {
    if t.starts_with("loadgen/raw/") {
        "iceoryx2"
    } else {
        t.rsplit('/').next().unwrap_or(t)
    }
}

const LABEL: usize = 60;

fn print_summary(steps: &[StepResult]) {
    println!(
        "\n{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7} {:>6}",
        "summary (µs; hop1 = source → relay or → state)",
        "raw p50",
        "raw p99",
        "hop1 p50",
        "hop1 p99",
        "e2e p50",
        "e2e p99",
        "e2e p99.9",
        "×raw50",
        "×raw99",
        "lost"
    );
    for s in steps {
        let (r50, r99) = s.raw.as_ref().map_or(("-".into(), "-".into()), |r| {
            (us(r.hop.p50_us), us(r.hop.p99_us))
        });
        let p = s.pipeline.as_ref();
        let f = |g: &dyn Fn(&PipelineResult) -> Option<f64>| p.and_then(g).map_or("-".into(), us);
        println!(
            "{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7} {:>6}",
            s.spec.label(),
            r50,
            r99,
            f(&|p| Some(p.first_hop()?.p50_us)),
            f(&|p| Some(p.first_hop()?.p99_us)),
            f(&|p| Some(p.end_to_end.p50_us)),
            f(&|p| Some(p.end_to_end.p99_us)),
            f(&|p| Some(p.end_to_end.p999_us)),
            opt(s.ratio_to_raw.and_then(|r| r.source_to_relay_p50), 2),
            opt(s.ratio_to_raw.and_then(|r| r.source_to_relay_p99), 2),
            p.map_or("-".into(), |p| p.totals.lost.to_string()),
        );
    }
    println!(
        "\n{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>8} {:>6} {:>6}",
        "from published (µs): →relay/→state, relay/controller→link",
        "raw p50",
        "raw p99",
        "hop1 p50",
        "hop1 p99",
        "→link50",
        "→link99",
        "×raw50",
        "×raw99",
        "memcpy",
        "link%",
        "chain%"
    );
    for s in steps {
        let (r50, r99) = s.raw.as_ref().map_or(("-".into(), "-".into()), |r| {
            (us(r.hop_transport.p50_us), us(r.hop_transport.p99_us))
        });
        let p = s.pipeline.as_ref();
        let f = |g: &dyn Fn(&PipelineResult) -> Option<f64>| p.and_then(g).map_or("-".into(), us);
        let link = opt(
            p.and_then(|p| {
                p.processes
                    .iter()
                    .find(|x| x.name == "link (source)")?
                    .cpu_pct
            }),
            0,
        );
        println!(
            "{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>8} {:>6} {:>6}",
            s.spec.label(),
            r50,
            r99,
            f(&|p| Some(p.first_hop_published()?.p50_us)),
            f(&|p| Some(p.first_hop_published()?.p99_us)),
            f(&|p| Some(p.relay_to_sink.p50_us)),
            f(&|p| Some(p.relay_to_sink.p99_us)),
            opt(
                s.ratio_to_raw.and_then(|r| r.source_to_relay_transport_p50),
                2
            ),
            opt(
                s.ratio_to_raw.and_then(|r| r.source_to_relay_transport_p99),
                2
            ),
            us(s.memcpy_us),
            link,
            opt(p.and_then(PipelineResult::chain_cpu_pct), 0),
        );
    }
}

fn goals(steps: &[StepResult], sweeps: &[SweepResult]) -> Vec<Goal> {
    let mut goals = Vec::new();
    let worst = |v: &mut dyn Iterator<Item = Option<f64>>| {
        v.flatten()
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    for w in [WaitMode::Poll, WaitMode::Event] {
        // Overhead per hop means something within the budget; an overloaded step is the sweep's.
        // Only the echo chain's hops are the transport alone (a station hop holds a role's work).
        let held: Vec<Ratios> = steps
            .iter()
            .filter(|s| s.spec.wait == w && s.spec.chain == Chain::Echo && s.budget.held)
            .filter_map(|s| s.ratio_to_raw)
            .collect();
        let intended = worst(
            &mut held
                .iter()
                .flat_map(|r| [r.source_to_relay_p50, r.source_to_relay_p99]),
        );
        let published = worst(&mut held.iter().flat_map(|r| {
            [
                r.source_to_relay_transport_p50,
                r.source_to_relay_transport_p99,
                r.relay_to_sink_p50,
                r.relay_to_sink_p99,
            ]
        }));
        goals.push(Goal {
            goal: format!(
                "per hop ≤ 2× raw iceoryx2 (echo chain, {}, p50 and p99)",
                w.as_str()
            ),
            measured: match (intended, published) {
                (Some(i), Some(p)) => format!(
                    "worst over {} step(s) within budget: {i:.2} from intended, {p:.2} from published",
                    held.len()
                ),
                _ => "no echo-chain step with a baseline within budget".into(),
            },
            met: intended.map(|v| v <= 2.0),
        });
    }
    let one_k = |chain: Chain| -> Vec<&StepResult> {
        steps
            .iter()
            .filter(|s| {
                s.spec.snakes == 1
                    && s.spec.rate_hz == 1000.0
                    && s.spec.payload_bytes == TELEMETRY_BYTES
                    && s.spec.chain == chain
            })
            .collect()
    };
    // The real chain when it ran; else the stand-in, said so.
    let (chain, one_k) = match one_k(Chain::Station) {
        v if v.is_empty() => (Chain::Echo, one_k(Chain::Echo)),
        v => (Chain::Station, v),
    };
    for s in one_k {
        let p99 = s.pipeline.as_ref().map(|p| p.end_to_end.p99_us);
        // Also without the load generator's own timer lateness, which a real link, publishing
        // when a frame arrives, does not have.
        let from_published = s.pipeline.as_ref().map_or(String::new(), |p| {
            format!(
                "; from the publish {} µs",
                us(p.end_to_end_published.p99_us)
            )
        });
        goals.push(Goal {
            goal: format!(
                "telemetry → command p99 ≤ 250 µs, 1 kHz, 1 snake ({} chain, {})",
                chain.as_str(),
                s.spec.wait.as_str(),
            ),
            measured: match (p99, chain) {
                (None, _) => "failed".into(),
                (Some(v), Chain::Station) => {
                    format!("p99 {} µs (sensing + PID){from_published}", us(v))
                }
                (Some(v), Chain::Echo) => format!(
                    "p99 {} µs{from_published} with the echo stand-in, not the real chain (--chain station)",
                    us(v)
                ),
            },
            met: p99.map(|v| v <= 250.0),
        });
    }
    for sw in sweeps.iter().filter(|s| s.rate_hz == 60.0) {
        goals.push(Goal {
            goal: format!(
                "≥ 256 snakes at 60 Hz, no loss ({} chain, {})",
                sw.chain.as_str(),
                sw.wait.as_str()
            ),
            measured: format!(
                "largest N that held: {}{}",
                sw.largest_held.map_or("none".into(), |n| n.to_string()),
                if sw.max_snakes < 256 {
                    format!(" (at most {} tried)", sw.max_snakes)
                } else {
                    String::new()
                }
            ),
            met: Some(sw.largest_held.is_some_and(|n| n >= 256)),
        });
    }
    goals
}

// ---------------------------------------------------------------------------------------------
// the figure

struct Line {
    name: String,
    points: Vec<(f64, f64)>,
    dashed: bool,
}

struct Chart {
    title: String,
    x_label: String,
    lines: Vec<Line>,
    hline: Option<f64>,
    /// x is a quantile drawn as 1/(1−q) ("nines").
    nines: bool,
}

impl Chart {
    /// Where the data is not: latency rises to the right in every chart here.
    fn legend_at(&self) -> SeriesLabelPosition {
        if self.nines {
            SeriesLabelPosition::LowerRight
        } else {
            SeriesLabelPosition::UpperLeft
        }
    }
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(0, 0, 0),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {:?}: {e}", c.title);
    let pts = || {
        c.lines
            .iter()
            .flat_map(|l| l.points.iter().copied())
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
    };
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts() {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
    }
    if let Some(h) = c.hline {
        y1 = y1.max(h * 1.5);
    }
    let (x0, x1) = (x0 / 1.2, x1 * 1.2);
    // Headroom above the data for the legend, which sits top left.
    let (y0, y1) = (y0 / 1.5, y1 * if c.nines { 1.5 } else { 12.0 });
    let mut chart = ChartBuilder::on(area)
        .caption(&c.title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(|e| err(&e))?;
    let nines = c.nines;
    let xfmt = move |v: &f64| {
        if nines {
            let q = 100.0 * (1.0 - 1.0 / v);
            format!(
                "p{}",
                format!("{q:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
            )
        } else if *v >= 1e6 {
            // The mesh puts ticks at powers of ten: SI labels, not KiB.
            format!("{}M", v / 1e6)
        } else if *v >= 1e3 {
            format!("{}k", v / 1e3)
        } else {
            format!("{v:.0}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(&c.x_label)
        .y_desc("latency, µs")
        .x_label_formatter(&xfmt)
        .y_label_formatter(&|v| format!("{v}"))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;
    if let Some(h) = c.hline {
        chart
            .draw_series(LineSeries::new(
                vec![(x0, h), (x1, h)],
                RGBColor(227, 119, 194).stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(format!("budget {} µs", us(h)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(227, 119, 194)));
    }
    for (k, l) in c.lines.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        let p: Vec<(f64, f64)> = l
            .points
            .iter()
            .copied()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .collect();
        let anno = if l.dashed {
            chart.draw_series(DashedLineSeries::new(
                p.clone(),
                6,
                4,
                color.stroke_width(2),
            ))
        } else {
            chart.draw_series(LineSeries::new(p.clone(), color.stroke_width(2)))
        }
        .map_err(|e| err(&e))?;
        anno.label(&l.name).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
        });
        chart
            .draw_series(p.iter().map(|&pt| Circle::new(pt, 3, color.filled())))
            .map_err(|e| err(&e))?;
    }
    chart
        .configure_series_labels()
        .position(c.legend_at())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

/// Latency percentiles against load: against snakes for a sweep, against payload size for a
/// payload series, else the percentile spectrum of each step.
fn charts(r: &Report) -> Vec<Chart> {
    let steps = &r.steps;
    let vary = |f: &dyn Fn(&Spec) -> u64| {
        let mut v: Vec<u64> = steps.iter().map(|s| f(&s.spec)).collect();
        v.sort_unstable();
        v.dedup();
        v.len() > 1
    };
    let by_snakes = r.settings.sweep || vary(&|s| u64::from(s.snakes));
    let by_payload = !by_snakes && vary(&|s| s.payload_bytes as u64);
    if !(by_snakes || by_payload) {
        return steps
            .iter()
            .filter_map(|s| {
                let p = s.pipeline.as_ref()?;
                let spec = |name: &str, pc: &Percentiles, dashed: bool| Line {
                    name: name.into(),
                    points: pc
                        .spectrum
                        .iter()
                        .filter(|[q, _]| *q > 0.0 && *q < 1.0)
                        .map(|[q, v]| (1.0 / (1.0 - q), *v))
                        .collect(),
                    dashed,
                };
                let mut lines = vec![spec("end to end", &p.end_to_end, false)];
                lines.extend(p.hops().into_iter().map(|(name, h)| spec(name, h, false)));
                if let Some(raw) = &s.raw {
                    lines.push(spec("raw iceoryx2 (from intended)", &raw.hop, true));
                    lines.push(spec(
                        "raw iceoryx2 (from published)",
                        &raw.hop_transport,
                        true,
                    ));
                }
                Some(Chart {
                    title: s.spec.label(),
                    x_label: "percentile".into(),
                    lines,
                    hline: None,
                    nines: true,
                })
            })
            .collect();
    }
    // One chart per combination of what does not vary.
    let mut groups: Vec<(String, Vec<&StepResult>)> = Vec::new();
    for s in steps {
        let key = if by_snakes {
            format!(
                "{} Hz, {}, {}, {} chain",
                s.spec.rate_hz,
                bytes(s.spec.payload_bytes),
                s.spec.wait.as_str(),
                s.spec.chain.as_str()
            )
        } else {
            format!(
                "{} snake(s) × {} Hz, {}, {} chain",
                s.spec.snakes,
                s.spec.rate_hz,
                s.spec.wait.as_str(),
                s.spec.chain.as_str()
            )
        };
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(s),
            None => groups.push((key, vec![s])),
        }
    }
    groups
        .into_iter()
        .map(|(key, mut v)| {
            let x = |s: &StepResult| {
                if by_snakes {
                    f64::from(s.spec.snakes)
                } else {
                    s.spec.payload_bytes as f64
                }
            };
            v.sort_by(|a, b| x(a).total_cmp(&x(b)));
            // A sweep's retries measure one count several times: the median of them is drawn.
            let series = |name: &str, dashed: bool, f: &dyn Fn(&StepResult) -> Option<f64>| {
                let mut points: Vec<(f64, f64)> = Vec::new();
                let mut k = 0;
                while k < v.len() {
                    let at = x(v[k]);
                    let mut ys: Vec<f64> = v[k..]
                        .iter()
                        .take_while(|s| x(s) == at)
                        .filter_map(|s| f(s))
                        .collect();
                    k += v[k..].iter().take_while(|s| x(s) == at).count();
                    ys.sort_by(f64::total_cmp);
                    if let Some(&m) = ys.get(ys.len() / 2) {
                        points.push((at, m));
                    }
                }
                Line {
                    name: name.into(),
                    points,
                    dashed,
                }
            };
            let mut lines = vec![
                series("end to end p50", false, &|s| {
                    Some(s.pipeline.as_ref()?.end_to_end.p50_us)
                }),
                series("end to end p99", false, &|s| {
                    Some(s.pipeline.as_ref()?.end_to_end.p99_us)
                }),
            ];
            if by_payload {
                // The transport alone: what zero copy keeps flat, against what a copy costs.
                lines.extend([
                    series("source → relay p50, from published", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop_published()?.p50_us)
                    }),
                    series("source → relay p99, from published", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop_published()?.p99_us)
                    }),
                    series("raw iceoryx2 p50, from published", true, &|s| {
                        Some(s.raw.as_ref()?.hop_transport.p50_us)
                    }),
                    series("raw iceoryx2 p99, from published", true, &|s| {
                        Some(s.raw.as_ref()?.hop_transport.p99_us)
                    }),
                    series("one memcpy of the payload (≥ 1 µs)", true, &|s| {
                        Some(s.memcpy_us).filter(|&v| v >= 1.0)
                    }),
                ]);
            } else {
                lines.extend([
                    series("end to end p99.9", false, &|s| {
                        Some(s.pipeline.as_ref()?.end_to_end.p999_us)
                    }),
                    series("first hop p99 (→ relay or → state)", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop()?.p99_us)
                    }),
                    series("raw iceoryx2 p50", true, &|s| {
                        Some(s.raw.as_ref()?.hop.p50_us)
                    }),
                    series("raw iceoryx2 p99", true, &|s| {
                        Some(s.raw.as_ref()?.hop.p99_us)
                    }),
                ]);
            }
            Chart {
                title: key,
                x_label: if by_snakes {
                    "snakes".into()
                } else {
                    "payload, bytes".into()
                },
                lines,
                hline: by_snakes.then_some(r.settings.budget_p99_ms * 1000.0),
                nines: false,
            }
        })
        .collect()
}

fn plot(path: &Path, r: &Report) -> Result<()> {
    let charts = charts(r);
    let n = charts.len().max(1);
    let cols = if n == 1 { 1 } else { 2 };
    let rows = n.div_ceil(cols);
    let root = SVGBackend::new(path, (700 * cols as u32, 450 * rows as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let areas = root.split_evenly((rows, cols));
    for (area, c) in areas.iter().zip(&charts) {
        draw(area, c)?;
    }
    root.present()
        .map_err(|e| anyhow!("{e}"))
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stat_fields_count_from_the_last_parenthesis() {
        let line = "4242 (srs (load) gen) S 1 4242 4242 0 -1 4194560 100 0 0 0 250 75 0 0 20 0 3 0 \
                    900 1000000 300";
        assert_eq!(parse_stat(line), Some((250, 75)));
        assert_eq!(parse_stat("garbage"), None);
        let status = "Name:\tsrs\nVmPeak:\t  9000 kB\nVmHWM:\t   4321 kB\nVmRSS:\t  1234 kB\n";
        assert_eq!(status_kib(status, "VmHWM"), Some(4321));
        assert_eq!(status_kib(status, "VmRSS"), Some(1234));
        assert_eq!(status_kib(status, "VmSwap"), None);
    }

    #[test]
    fn this_process_is_sampled() {
        let mut w = Watch::new();
        w.add("me", Target::Pid(std::process::id()));
        w.add("me", Target::Pid(std::process::id()));
        w.sample();
        let spin = Instant::now();
        while spin.elapsed() < Duration::from_millis(300) {
            std::hint::black_box(0u64);
        }
        w.sample();
        assert_eq!(w.procs.len(), 1);
        let r = &w.reports((0, u64::MAX))[0];
        assert_eq!(r.samples, 2);
        assert!(r.peak_rss_kib > 0);
        let pct = r.cpu_pct.expect("two samples 300 ms apart");
        assert!(pct > 20.0, "a busy loop shows CPU: {pct}");
    }

    #[test]
    fn accounting_matches_senders_and_receivers() {
        let sent = vec![
            Sent {
                topic: "srs/0/telemetry".into(),
                sent: 10,
            },
            Sent {
                topic: "srs/1/telemetry".into(),
                sent: 5,
            },
        ];
        let received = vec![
            Received {
                topic: "srs/0/telemetry".into(),
                received: 9,
                lost: 1,
                publishers: 1,
                ..Received::default()
            },
            // Samples 1, 3, 2, 2, 4: a step back and a repeat, nothing missing in the end.
            Received {
                topic: "srs/1/telemetry".into(),
                received: 5,
                lost: 1,
                duplicated: 1,
                out_of_order: 1,
                publishers: 1,
                ..Received::default()
            },
            Received {
                topic: "srs/2/command".into(),
                received: 3,
                ..Received::default()
            },
        ];
        let a = account(&sent, &received);
        assert_eq!(a.len(), 3);
        assert_eq!(a[0].unaccounted, 0);
        assert_eq!(
            a[1].unaccounted, 1,
            "4 distinct of 5 sent, none counted lost"
        );
        assert_eq!((a[2].sent, a[2].unaccounted), (0, -3));
        let t = totals(&a);
        assert_eq!((t.topics, t.sent, t.received, t.lost), (3, 15, 17, 2));
        // A topic nobody received: everything it sent is unaccounted.
        let a = account(&sent[..1], &[]);
        assert_eq!(a[0].unaccounted, 10);
    }

    #[test]
    fn search_doubles_then_bisects() {
        let mut s = Search::new(1, 1024, 2);
        let limit = 300; // holds up to 300 snakes
        let mut tried = Vec::new();
        while let Some(n) = s.next() {
            tried.push(n);
            s.record(n, n <= limit);
        }
        assert_eq!(tried, [1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 384, 320]);
        assert_eq!((s.held, s.broken), (Some(256), Some(320)));
        let mut s = Search::new(4, 16, 3);
        while let Some(n) = s.next() {
            s.record(n, true);
        }
        assert_eq!((s.held, s.broken), (Some(16), None));
        let mut s = Search::new(1, 8, 3);
        s.record(1, false);
        assert_eq!((s.next(), s.held), (None, None));
    }

    fn pct(p50: f64, p99: f64) -> Percentiles {
        Percentiles {
            count: 100,
            mean_us: p50,
            p50_us: p50,
            p90_us: p99,
            p99_us: p99,
            p999_us: p99,
            max_us: p99,
            spectrum: vec![[0.5, p50], [0.99, p99]],
        }
    }

    fn pipeline(e2e_p99: f64, lost: u64) -> PipelineResult {
        let topics = vec![TopicAccount {
            topic: "srs/0/telemetry".into(),
            sent: 100,
            received: 100 - lost,
            lost,
            duplicated: 0,
            out_of_order: 0,
            publishers: 1,
            corrupt: 0,
            unaccounted: 0,
        }];
        PipelineResult {
            chain: Chain::Echo,
            source_to_relay: Some(pct(20.0, 60.0)),
            source_to_relay_transport: Some(pct(10.0, 30.0)),
            intended_to_state: None,
            link_to_sensing: None,
            sensing_to_controller: None,
            relay_to_sink: pct(12.0, 40.0),
            end_to_end: pct(40.0, e2e_p99),
            end_to_end_published: pct(30.0, e2e_p99),
            origins: Origins {
                sent: 100,
                answered: 100,
                ..Origins::default()
            },
            send_lag: pct(5.0, 10.0),
            payload_type: "t".into(),
            totals: totals(&topics),
            topics,
            processes: Vec::new(),
            startup_s: 0.0,
            restarts: 0,
            leftovers: Vec::new(),
        }
    }

    #[test]
    fn budget_breaks_on_latency_loss_or_failure() {
        assert!(budget(Some(&pipeline(4_000.0, 0)), None, 5_000.0).held);
        let b = budget(Some(&pipeline(6_000.0, 0)), None, 5_000.0);
        assert!(!b.held && b.reason.unwrap().contains("p99"));
        let b = budget(Some(&pipeline(100.0, 1)), None, 5_000.0);
        assert!(!b.held && b.reason.unwrap().contains("loss"));
        assert!(!budget(None, Some("boom"), 5_000.0).held);
        let mut raw = raw_result();
        assert!(!baseline_broke(Some(&raw), 5_000.0));
        raw.hop.p99_us = 6_000.0;
        assert!(baseline_broke(Some(&raw), 5_000.0));
        raw.hop.p99_us = 10.0;
        raw.totals.lost = 1;
        assert!(baseline_broke(Some(&raw), 5_000.0));
        assert!(!baseline_broke(None, 5_000.0));
    }

    fn raw_result() -> RawResult {
        RawResult {
            hop: pct(10.0, 30.0),
            hop_transport: pct(5.0, 20.0),
            send_lag: pct(1.0, 2.0),
            payload_type: "r".into(),
            topics: Vec::new(),
            totals: Totals::default(),
            processes: Vec::new(),
            leftovers: Vec::new(),
        }
    }

    #[test]
    fn ratios_compare_like_with_like() {
        let raw = raw_result();
        let r = ratios(&pipeline(100.0, 0), &raw).unwrap();
        assert_eq!(r.source_to_relay_p50, Some(2.0));
        assert_eq!(r.source_to_relay_p99, Some(2.0));
        assert_eq!(r.source_to_relay_transport_p50, Some(2.0));
        assert_eq!(r.relay_to_sink_p99, Some(2.0));
        assert_eq!(ratio(1.0, 0.0), None);
        // The station chain's hops hold a role's work: nothing to compare with.
        let station = PipelineResult {
            chain: Chain::Station,
            source_to_relay: None,
            source_to_relay_transport: None,
            intended_to_state: Some(pct(30.0, 90.0)),
            ..pipeline(100.0, 0)
        };
        assert!(ratios(&station, &raw).is_none());
        assert_eq!(station.first_hop().map(|p| p.p99_us), Some(90.0));
    }

    fn report(specs: &[(u16, usize)], sweep: bool) -> Report {
        let steps = specs
            .iter()
            .enumerate()
            .map(|(k, &(snakes, payload_bytes))| StepResult {
                spec: Spec {
                    snakes,
                    rate_hz: 60.0,
                    payload_bytes,
                    wait: WaitMode::Event,
                    chain: Chain::Echo,
                },
                duration_s: 1.0,
                poll_interval_us: 200,
                spread: true,
                loadavg_before: None,
                raw: Some(raw_result()),
                raw_error: None,
                pipeline: Some(pipeline(100.0 * (k + 1) as f64, 0)),
                pipeline_error: None,
                ratio_to_raw: None,
                budget: budget(None, None, 5_000.0),
                memcpy_us: payload_bytes as f64 / 20_000.0,
                dir: String::new(),
                attempt: 0,
            })
            .collect();
        Report {
            provenance: provenance(Path::new(".")),
            settings: Settings {
                duration_s: 1.0,
                poll_interval_us: 200,
                spread: true,
                sweep,
                max_snakes: 1024,
                budget_p99_ms: 5.0,
                refine: 0,
                retries: 0,
                raw_baseline: true,
                chains: vec![Chain::Echo],
                pipeline_file: String::new(),
                station_pipeline_file: None,
                prefix: String::new(),
            },
            steps,
            sweeps: Vec::new(),
            goals: Vec::new(),
            interrupted: false,
        }
    }

    #[test]
    fn figures_follow_what_varies() {
        let series = report(&[(1, 64), (1, 4096), (1, 1 << 20)], false);
        let c = charts(&series);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].x_label, "payload, bytes");
        assert!(c[0].lines.iter().any(|l| l.name.starts_with("one memcpy")));
        // Three attempts at 2 snakes (e2e p99 200, 300, 400 µs): one point, their median.
        let sweep = report(&[(1, 224), (2, 224), (2, 224), (2, 224), (4, 224)], true);
        let c = charts(&sweep);
        assert_eq!((c.len(), c[0].x_label.as_str()), (1, "snakes"));
        assert_eq!(c[0].hline, Some(5_000.0));
        assert_eq!(c[0].lines[0].points.len(), 3);
        assert_eq!(c[0].lines[1].name, "end to end p99");
        assert_eq!(c[0].lines[1].points[1], (2.0, 300.0));
        let single = report(&[(1, 224)], false);
        let c = charts(&single);
        assert!(c[0].nines && c[0].lines.iter().all(|l| !l.points.is_empty()));
        let dir = std::env::temp_dir().join(format!("srs-loadtest-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, r) in [("series", &series), ("sweep", &sweep), ("single", &single)] {
            let p = dir.join(format!("{name}.svg"));
            plot(&p, r).unwrap();
            let text = std::fs::read_to_string(&p).unwrap();
            assert!(
                text.contains("<svg") && text.contains("end to end"),
                "{name}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn sizes_and_labels() {
        assert_eq!(size("1M"), Ok(1 << 20));
        assert!(size("100").unwrap_err().contains("100 bytes"));
        assert_eq!(bytes(224), "224 B (Telemetry)");
        assert_eq!(bytes(4096), "4 KiB");
        assert_eq!(topic_kind("srs/12/telemetry"), "telemetry");
        assert_eq!(topic_kind("loadgen/raw/3"), "iceoryx2");
    }

    const TEMPLATE: &str = r#"
name = "lt"
[[role]]
name = "link"
binary = "srs-loadgen"
args = ["source", "--snakes", "{snakes}", "--report", "{out}/source.json", "{pipeline_dir}/x"]
restart = "temporary"
ready_timeout = 120
[[role]]
name = "sensing"
binary = "srs-sensing"
config = "sensing.toml"
depends_on = ["link"]
restart = "temporary"
[[role]]
name = "controller"
implementation = "pid"
binary = "bin/srs-pid"
args = ["--flag"]
config = "pid.toml"
depends_on = ["link", "sensing"]
[role.alternatives.ilc]
binary = "srs-ilc"
[supervision]
heartbeat_timeout_s = 10
safe_stop = ["controller"]
"#;

    fn template_in(dir: &Path) -> Pipeline {
        std::fs::create_dir_all(dir).unwrap();
        for f in ["sensing.toml", "pid.toml"] {
            std::fs::write(dir.join(f), "").unwrap();
        }
        let mut t = Pipeline::parse(TEMPLATE).unwrap();
        t.base_dir = dir.to_owned();
        t
    }

    #[test]
    fn station_pipeline_repeats_the_chain_per_snake() {
        let dir = std::env::temp_dir().join(format!("srs-lt-station-{}", std::process::id()));
        let t = template_in(&dir);
        let base = std::fs::canonicalize(&dir).unwrap();
        let exe_dir = Path::new("/nowhere");
        let text = station_pipeline(&t, 3, exe_dir).unwrap();
        let p = Pipeline::parse(&text).unwrap();
        let names: Vec<&str> = p.roles.iter().map(|r| r.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "link",
                "sensing-0",
                "controller-0",
                "sensing-1",
                "controller-1",
                "sensing-2",
                "controller-2"
            ]
        );
        let link = &p.roles[0];
        assert_eq!(link.binary, "srs-loadgen", "left to the launcher's lookup");
        assert_eq!(link.ready_timeout, 120.0);
        assert!(
            link.args.contains(&"{snakes}".to_owned()),
            "vars stay for the launcher"
        );
        assert!(
            link.args.contains(&format!("{}/x", base.display())),
            "{{pipeline_dir}} is the template's: {:?}",
            link.args
        );
        let c2 = &p.roles[6];
        assert_eq!(
            (c2.binary.as_str(), c2.implementation(), c2.snake),
            (
                base.join("bin/srs-pid").display().to_string().as_str(),
                "pid",
                Some(2)
            )
        );
        assert_eq!(c2.args, ["--flag"]);
        assert_eq!(c2.config.as_deref(), Some(base.join("pid.toml").as_path()));
        assert_eq!(c2.depends_on, ["link", "sensing-2"]);
        assert_eq!(c2.ready_timeout, 10.0);
        assert_eq!(
            p.roles[0].snake, None,
            "the link serves the pipeline's snakes"
        );
        assert_eq!(c2.restart, srs_supervisor::RestartPolicy::Permanent);
        assert!(c2.alternatives.is_empty());
        assert_eq!(p.roles[1].binary, "srs-sensing", "not next to srs: PATH");
        assert_eq!(p.roles[1].restart, srs_supervisor::RestartPolicy::Temporary);
        assert_eq!(p.supervision.heartbeat_timeout_s, 10.0);
        assert_eq!(p.supervision.safe_stop, Some(vec![]));
        // A config that is not there is named.
        std::fs::remove_file(dir.join("pid.toml")).unwrap();
        let e = format!("{:#}", station_pipeline(&t, 1, exe_dir).unwrap_err());
        assert!(e.contains("pid.toml"), "{e}");
        let mut no_link = Pipeline::parse(TEMPLATE).unwrap();
        no_link.roles.remove(0);
        for r in &mut no_link.roles {
            r.depends_on.clear();
        }
        assert!(check_station_template(&no_link).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_heartbeat_service_bounds_the_station_chain() {
        let t = Pipeline::parse(TEMPLATE).unwrap();
        let q = srs_msgs::Topic::Heartbeat.qos();
        let n = usize::from(station_max_snakes(&t));
        // The link, the supervisor and two per snake publish heartbeats.
        assert!(2 * n + 2 <= q.max_publishers && 2 * n + 3 <= q.max_nodes);
        assert!(2 * (n + 1) + 2 > q.max_publishers || 2 * (n + 1) + 3 > q.max_nodes);
    }

    fn heartbeat(role: &str, implementation: &str, snake: u16) -> Heartbeat {
        use srs_msgs::{FixedStr, Message};
        let mut hb = Heartbeat::zeroed();
        hb.role = FixedStr::new_marked(role);
        hb.implementation = FixedStr::new_marked(implementation);
        hb.header.snake = snake;
        hb
    }

    #[test]
    fn processes_are_named_by_role_and_snake() {
        let name = |r, i, k| process_name(&heartbeat(r, i, k));
        assert_eq!(name("link", "loadgen", 0).unwrap(), "link (source)");
        assert_eq!(name("controller", "echo", 0).unwrap(), "controller (echo)");
        assert_eq!(name("sensing", "sensing", 3).unwrap(), "sensing 3");
        assert_eq!(name("controller", "pid", 3).unwrap(), "controller (pid) 3");
        assert_eq!(name("supervisor", "launcher", 0), None);
        assert_eq!(process_kind("controller (pid) 12"), "controller (pid)");
        assert_eq!(process_kind("link (source)"), "link (source)");
        let procs: Vec<ProcessReport> = (0..14)
            .map(|k| ProcessReport {
                name: if k == 0 {
                    "link (source)".into()
                } else {
                    format!("sensing {k}")
                },
                pid: k,
                cpu_s: 1.0,
                cpu_pct: Some(2.0),
                peak_rss_kib: 1000 + u64::from(k),
                samples: 1,
                self_reported: None,
            })
            .collect();
        let refs: Vec<&ProcessReport> = procs.iter().collect();
        let rows = process_rows(&refs);
        assert_eq!(rows.len(), 2, "many: one row per kind");
        assert_eq!(rows[1].0, "sensing ×13 (sum)");
        assert_eq!((rows[1].2, rows[1].3, rows[1].4), (Some(26.0), 13.0, 1013));
        assert_eq!(process_rows(&refs[..5]).len(), 5, "few: each");
    }

    fn source_report() -> SourceReport {
        use srs_loadgen::SeqSpan;
        use srs_loadgen::report::{Answers, Load, TapReport, TapStream};
        let usage = Usage {
            pid: 1,
            cpu_s: 0.0,
            max_rss_kib: 1,
        };
        SourceReport {
            load: Load {
                streams: 2,
                rate_hz: 60.0,
                payload_bytes: 224,
                payload_type: "t".into(),
                wait: "event".into(),
                poll_interval_us: 200,
                spread: true,
                start_ns: 0,
                end_ns: 1,
            },
            sent: (0..2)
                .map(|k| Sent {
                    topic: format!("srs/{k}/telemetry"),
                    sent: 100,
                })
                .collect(),
            received: (0..2)
                .map(|k| Received {
                    topic: format!("srs/{k}/command"),
                    received: 103 - k,
                    lost: k,
                    publishers: 1,
                    ..Received::default()
                })
                .collect(),
            send_lag: pct(1.0, 2.0),
            end_to_end: pct(1.0, 2.0),
            end_to_end_published: pct(1.0, 2.0),
            hop: pct(1.0, 2.0),
            waited_for_peers_s: 0.0,
            usage,
            // Snake 1: one command lost, one origin passed over by the controller.
            answers: (0..2)
                .map(|k| Answers {
                    topic: format!("srs/{k}/command"),
                    answered: 100 - k,
                    repeated: 1,
                    foreign: 2,
                    seq: SeqSpan {
                        first: 1,
                        last: 103,
                    },
                })
                .collect(),
            tap: Some(TapReport {
                received: (0..2)
                    .map(|k| Received {
                        topic: format!("srs/{k}/state"),
                        received: 100 - k,
                        lost: k,
                        publishers: 1,
                        ..Received::default()
                    })
                    .collect(),
                streams: (0..2)
                    .map(|k| TapStream {
                        topic: format!("srs/{k}/state"),
                        origins: 100 - k,
                        unmatched_state: k,
                        seq: SeqSpan {
                            first: 1,
                            last: 100,
                        },
                        ..TapStream::default()
                    })
                    .collect(),
                intended_to_state: pct(1.0, 2.0),
                telemetry_to_state: pct(1.0, 2.0),
                state_to_command: pct(1.0, 2.0),
            }),
        }
    }

    #[test]
    fn station_accounting_follows_the_origins() {
        let src = source_report();
        let (sent, received) = station_accounts(&src).unwrap();
        let a = account(&sent, &received);
        let row = |t: &str| a.iter().find(|x| x.topic == t).unwrap().clone();
        let tel = row("srs/1/telemetry");
        assert_eq!(
            (tel.sent, tel.received, tel.lost, tel.unaccounted),
            (100, 99, 1, 0)
        );
        let st = row("srs/1/state");
        assert_eq!(
            (st.sent, st.received, st.lost, st.unaccounted),
            (100, 99, 1, 0)
        );
        let cmd = row("srs/1/command");
        assert_eq!(
            (cmd.sent, cmd.received, cmd.lost, cmd.unaccounted),
            (103, 102, 1, 0)
        );
        assert_eq!(a.len(), 6);
        let o = origins(&src);
        assert_eq!(
            (o.sent, o.in_states, o.answered, o.unanswered, o.passed_over),
            (200, Some(199), 199, 1, Some(0))
        );
        assert_eq!(
            (o.tick_commands, o.repeated, o.foreign, o.unmatched),
            (6, 2, 4, 1)
        );
        let mut no_tap = src;
        no_tap.tap = None;
        assert!(station_accounts(&no_tap).is_err());
    }

    #[test]
    fn a_sample_passed_over_is_no_loss() {
        let mut p = pipeline(100.0, 0);
        p.origins.unanswered = 2;
        p.origins.passed_over = Some(2);
        assert!(budget(Some(&p), None, 5_000.0).held);
        assert!(
            step_line(&StepResult {
                pipeline: Some(p),
                ..report(&[(1, 224)], false).steps.remove(0)
            })
            .contains("2 passed over")
        );
    }

    #[test]
    fn memcpy_costs_grow_with_size() {
        let small = memcpy_us(64);
        let big = memcpy_us(1 << 20);
        assert!(small > 0.0 && big > small, "{small} µs vs {big} µs");
    }
}
