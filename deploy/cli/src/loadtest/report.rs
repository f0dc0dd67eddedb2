//! What `report.json` holds: the results of every step and sweep, the provenance of the run,
//! its settings and the goals.

use super::account::{Budget, Origins, Ratios, TopicAccount, Totals};
use super::procs::ProcessReport;
use super::{Chain, Spec, loadavg, wait_str};
use serde::Serialize;
use srs_loadgen::Percentiles;
use srs_runtime::WaitMode;
use std::path::Path;
use std::process::{Command, Stdio};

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
    pub(super) fn first_hop(&self) -> Option<&Percentiles> {
        self.source_to_relay
            .as_ref()
            .or(self.intended_to_state.as_ref())
    }

    /// The first hop from the link's publish time: to the relay, or to the state published.
    pub(super) fn first_hop_published(&self) -> Option<&Percentiles> {
        self.source_to_relay_transport
            .as_ref()
            .or(self.link_to_sensing.as_ref())
    }

    /// The hops in order, named for the chain that ran.
    pub(super) fn hops(&self) -> Vec<(&'static str, &Percentiles)> {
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
    pub(super) fn chain_cpu_pct(&self) -> Option<f64> {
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

pub(super) fn provenance(repo: &Path) -> Provenance {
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
