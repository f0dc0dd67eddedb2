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
//!
//! The files, one job each:
//!
//! - `mod.rs`: the arguments, what a step is ([`Spec`]), the sweep's search and the runs: the
//!   baseline's processes, the pipeline through the embedded launcher, the steps and `run`;
//! - `procs.rs`: CPU time and peak RSS per process from /proc;
//! - `account.rs`: sent against received per topic, the origins, the ratios to the baseline and
//!   the budget;
//! - `station.rs`: the station chain's pipeline, generated from its template per snake;
//! - `report.rs`: what `report.json` holds (results, provenance, settings, goals);
//! - `print.rs`: the tables, the summary and the goals printed;
//! - `plot.rs`: the charts of `latency.svg`.

mod account;
#[cfg(test)]
mod fixtures;
mod plot;
mod print;
mod procs;
mod report;
mod station;

use account::{account, baseline_broke, budget, origins, ratios, station_accounts, totals};
use plot::plot;
use print::{goals, print_step, print_summary, say, step_line};
use procs::{Target, Watch, process_name};
use report::{PipelineResult, RawResult, Report, Settings, StepResult, SweepResult, provenance};
use station::{check_station_template, station_max_snakes, station_pipeline};

use crate::outcome::Outcome;
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use srs_loadgen::payload::{self, CLASSES, TELEMETRY_BYTES};
use srs_loadgen::report::{EchoReport, RawPubReport, RawSubReport, SourceReport};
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
    #[arg(long, value_delimiter = ',', value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub rate: Vec<f64>,
    /// Seconds of load per step (for the baseline and for the pipeline each).
    #[arg(long, default_value_t = 5.0, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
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
    #[arg(long, default_value_t = 5.0, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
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
    #[arg(long, value_parser = srs_runtime::parse_prefix)]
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

/// The pipeline of a step: the echo chain's file, or the station chain generated for the step's
/// snakes and written into its directory.
fn step_pipeline(env: &Env, spec: &Spec, dir: &Path) -> Result<Pipeline> {
    match (spec.chain, &env.station) {
        (Chain::Echo, _) => Ok(Pipeline::load(&env.pipeline)?),
        (Chain::Station, None) => bail!("no station template loaded"),
        (Chain::Station, Some(template)) => {
            let text = station_pipeline(template, spec.snakes, &env.exe_dir)?;
            let path = dir.join("pipeline.toml");
            crate::outfile::write(&path, text)?;
            Pipeline::load(&path).with_context(|| format!("the generated {}", path.display()))
        }
    }
}

/// The pipeline through the launcher, embedded: until the link has sent everything and
/// reported; then the launcher stops the chain and cleans the prefix up.
fn run_pipeline(env: &Env, spec: &Spec, dir: &Path, prefix: &str) -> Result<PipelineResult> {
    let pipeline = step_pipeline(env, spec, dir)?;
    let dir_abs =
        std::fs::canonicalize(dir).with_context(|| format!("resolving {}", dir.display()))?;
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
        .context("the launcher failed")?
        .restarts;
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
    crate::outfile::create_dir(&out)?;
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
    crate::outfile::write(&json, serde_json::to_string_pretty(&report)?)?;
    let svg = out.join("latency.svg");
    plot(&svg, &report)?;
    println!("\nwrote {} and {}", json.display(), svg.display());
    if interrupted {
        return Err(Outcome::interrupted(
            "interrupted; the report holds what was measured until then",
        )
        .into());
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
    budget_outcome(&report, a.sweep).map_or(Ok(()), |o| Err(o.into()))
}

/// A plain run misses when a step broke the budget; a sweep, when not even its first count held.
fn budget_outcome(report: &Report, sweep: bool) -> Option<Outcome> {
    let limit = report.settings.budget_p99_ms;
    if sweep {
        let none: Vec<String> = report
            .sweeps
            .iter()
            .filter(|s| s.largest_held.is_none())
            .map(|s| format!("{} chain at {} Hz", s.chain.as_str(), s.rate_hz))
            .collect();
        return (!none.is_empty()).then(|| {
            Outcome::missed(format!(
                "no snake count held the budget (p99 ≤ {limit} ms, no loss): {}",
                none.join(", ")
            ))
        });
    }
    let broke: Vec<String> = report
        .steps
        .iter()
        .filter(|s| !s.budget.held)
        .map(|s| {
            format!(
                "{} snake(s) at {} Hz: {}",
                s.spec.snakes,
                s.spec.rate_hz,
                s.budget.reason.as_deref().unwrap_or("broke")
            )
        })
        .collect();
    (!broke.is_empty()).then(|| {
        Outcome::missed(format!(
            "the budget (p99 ≤ {limit} ms, no loss) broke: {}",
            broke.join("; ")
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn the_exit_code_follows_the_budget() {
        use crate::outcome::Code;
        let mut r = fixtures::report(&[(1, 64), (2, 64)], false);
        for s in &mut r.steps {
            s.budget = budget(s.pipeline.as_ref(), None, 5_000.0);
        }
        assert_eq!(budget_outcome(&r, false), None);
        r.steps[1].budget = budget(Some(&fixtures::pipeline(6_000.0, 0)), None, 5_000.0);
        let o = budget_outcome(&r, false).expect("a broken budget misses");
        assert_eq!(o.code, Code::Missed);
        assert_eq!(
            o.reason,
            "the budget (p99 ≤ 5 ms, no loss) broke: 2 snake(s) at 60 Hz: p99 end to end 6000 µs \
             > 5000 µs"
        );
        // A sweep expects its last counts to break: only no count held at all misses.
        let sweep = |held| SweepResult {
            chain: Chain::Echo,
            max_snakes: 8,
            rate_hz: 1000.0,
            payload_bytes: 64,
            wait: WaitMode::Event,
            largest_held: held,
            first_broken: Some(8),
            broken_reason: None,
        };
        r.sweeps = vec![sweep(Some(4))];
        assert_eq!(budget_outcome(&r, true), None);
        r.sweeps.push(sweep(None));
        assert_eq!(
            budget_outcome(&r, true).map(|o| o.reason),
            Some(
                "no snake count held the budget (p99 ≤ 5 ms, no loss): echo chain at 1000 Hz"
                    .into()
            )
        );
    }

    #[test]
    fn memcpy_costs_grow_with_size() {
        let small = memcpy_us(64);
        let big = memcpy_us(1 << 20);
        assert!(small > 0.0 && big > small, "{small} µs vs {big} µs");
    }
}
