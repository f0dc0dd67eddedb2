//! The load-test engine behind `srs loadtest` (issue 9): a [`Request`] is checked into a
//! [`Plan`], which runs and returns a [`Report`] (what `report.json` holds); the caller prints,
//! plots and writes it.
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
//! loss), then bisects. The goals are a table of thresholds ([`goals::ISSUE_9`]) evaluated into
//! verdicts by a pure function ([`goals::evaluate`]).
//!
//! The files, one job each:
//!
//! - `mod.rs`: what is asked ([`Request`]) and what the engine asks of its caller ([`Host`]);
//! - `plan.rs`: the request checked, its configurations;
//! - `run.rs`: the configurations in turn, plain or swept, into the report;
//! - `search.rs`: the sweep's search (pure);
//! - `step.rs`, `raw.rs`, `pipeline.rs`: one step, its baseline's processes, its pipeline
//!   through the embedded launcher;
//! - `procs.rs`: CPU time and peak RSS per process from /proc;
//! - `account.rs`: sent against received per topic, the origins (pure);
//! - `verdict.rs`: the ratios to the baseline, the budget, the run's miss (pure);
//! - `goals.rs`: the goals as data and their evaluation (pure);
//! - `station.rs`: the station chain's pipeline, generated from its template per snake;
//! - `charts.rs`: the charts of `latency.svg` as data (pure);
//! - `tables.rs`: the rows of the printed tables, grouped by kind (pure);
//! - `report.rs`: every type of `report.json`; `provenance.rs`: where the run was made;
//! - `fixtures.rs` (tests, feature `fixtures`): results to test with.

mod account;
pub mod charts;
#[cfg(any(test, feature = "fixtures"))]
pub mod fixtures;
pub mod goals;
mod pipeline;
mod plan;
mod procs;
mod provenance;
mod raw;
pub mod report;
mod run;
mod search;
mod station;
mod step;
pub mod tables;
pub mod verdict;

pub use plan::{Plan, combinations};
pub use report::{Chain, Report, Spec, StepResult, SweepResult, bytes};
pub use search::Search;

use anyhow::Result;
use srs_runtime::WaitMode;
use std::path::{Path, PathBuf};

/// What to measure, as asked (the command line's flags, defaults resolved by the caller where
/// they are files of the checkout).
#[derive(Debug, Clone)]
pub struct Request {
    /// Snakes served by the link (the first count of a sweep).
    pub snakes: u16,
    /// Telemetry rates per snake, Hz; empty: 60, or 60 and 1000 for a sweep.
    pub rates: Vec<f64>,
    /// Seconds of load per phase.
    pub duration_s: f64,
    /// Payload sizes; empty: the real Telemetry message.
    pub payloads: Vec<usize>,
    /// Every class from 64 B to 1 MiB instead of `payloads`.
    pub payload_series: bool,
    pub waits: Vec<WaitMode>,
    pub poll_interval_us: u64,
    pub sweep: bool,
    pub max_snakes: u16,
    pub budget_p99_ms: f64,
    pub refine: u32,
    pub retries: u32,
    /// Run the raw iceoryx2 baseline before each pipeline.
    pub raw_baseline: bool,
    pub aligned: bool,
    pub chains: Vec<Chain>,
    /// The echo chain's pipeline file.
    pub pipeline: PathBuf,
    /// The station chain's template (read only when that chain runs).
    pub station_pipeline: PathBuf,
    /// Output directory.
    pub out: PathBuf,
    /// The iceoryx2 prefix under which every run gets its own.
    pub prefix: String,
    /// Where `srs-loadgen` and the role binaries are (the directory of `srs`).
    pub bin_dir: PathBuf,
}

/// What the engine asks of its caller while it runs: progress, files written whole, and the
/// supervisor's view of its roles.
pub trait Host {
    /// The phase running now (a line that replaces the last).
    fn progress(&self, message: &str);
    /// A phase (baseline or pipeline) is over.
    fn phase_done(&self);
    /// `n` more phases than planned (a sweep's next count or retry).
    fn more_phases(&self, n: u64);
    /// A step is over, with its result and verdict.
    fn step_done(&self, step: &StepResult);
    /// A sweep step broke and runs again: attempt `attempt` (from 1) of `of`.
    fn retrying(&self, attempt: u32, of: u32);
    /// Writes a file of the run whole (a station step's generated pipeline).
    fn write(&self, path: &Path, text: &str) -> Result<()>;
    /// What the supervisor of `prefix` answers to `srs ps` (JSON), if it answers.
    fn ps(&self, prefix: &str) -> Option<String>;
}
