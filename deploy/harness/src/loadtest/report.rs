//! What `report.json` holds, every type of it in one place: the configuration of a step
//! ([`Spec`]), the results of every step and sweep with their accounting, processes, ratios and
//! budget, the provenance of the run, its settings and the goals.

use serde::Serialize;
use srs_loadgen::Percentiles;
use srs_loadgen::payload::TELEMETRY_BYTES;
use srs_loadgen::report::Usage;
use srs_runtime::WaitMode;

/// What answers the link's telemetry with commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
    /// `2 snakes × 60 Hz, 224 B (Telemetry), event, echo chain`.
    pub fn label(&self) -> String {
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
    /// The directory of step `k` under `runs/`.
    pub fn dir_name(&self, k: usize) -> String {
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

/// A payload size as read: `224 B (Telemetry)`, `4 KiB`, `1 MiB`.
pub fn bytes(b: usize) -> String {
    match b {
        _ if b == TELEMETRY_BYTES => format!("{b} B (Telemetry)"),
        _ if b >= 1 << 20 && b.is_multiple_of(1 << 20) => format!("{} MiB", b >> 20),
        _ if b >= 1 << 10 && b.is_multiple_of(1 << 10) => format!("{} KiB", b >> 10),
        _ => format!("{b} B"),
    }
}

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

impl PipelineResult {
    /// The first hop, from the intended send time: to the relay, or to the state at the tap.
    pub fn first_hop(&self) -> Option<&Percentiles> {
        self.source_to_relay
            .as_ref()
            .or(self.intended_to_state.as_ref())
    }

    /// The first hop from the link's publish time: to the relay, or to the state published.
    pub fn first_hop_published(&self) -> Option<&Percentiles> {
        self.source_to_relay_transport
            .as_ref()
            .or(self.link_to_sensing.as_ref())
    }

    /// The hops in order, named for the chain that ran.
    pub fn hops(&self) -> Vec<(&'static str, &Percentiles)> {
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
    pub fn chain_cpu_pct(&self) -> Option<f64> {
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
