//! `srs loadtest`: load test of the pipeline (issue 9). The engine is
//! [`srs_harness::loadtest`]: the flags become its request, it runs, and here its report is
//! printed (`print.rs`), plotted into `latency.svg` (`srs_plots::latency`) and written to `report.json`,
//! and its verdicts become the exit code.

mod print;

use crate::outcome::Outcome;
use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use print::{print_report, say, step_line};
use srs_harness::loadtest::{Chain, Host, Plan, Request, StepResult, verdict};
use srs_loadgen::payload;
use srs_runtime::{LogFormat, WaitMode};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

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
    pub chain: Vec<ChainArg>,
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

/// What answers the link's telemetry with commands (the engine's [`Chain`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ChainArg {
    /// `srs-loadgen echo`: one relay for every snake, a command per sample, no work.
    Echo,
    /// The real roles per snake: `srs-sensing` (telemetry → state) and `srs-pid`.
    Station,
}

impl From<ChainArg> for Chain {
    fn from(c: ChainArg) -> Self {
        match c {
            ChainArg::Echo => Chain::Echo,
            ChainArg::Station => Chain::Station,
        }
    }
}

/// The engine's request from the flags, with the defaults that are files of this checkout.
fn request(a: &LoadArgs) -> Result<Request> {
    let exe = std::env::current_exe().context("locating the srs executable")?;
    Ok(Request {
        snakes: a.snakes,
        rates: a.rate.clone(),
        duration_s: a.duration,
        payloads: a.payload.clone(),
        payload_series: a.payload_series,
        waits: a.wait.clone(),
        poll_interval_us: a.poll_interval_us,
        sweep: a.sweep,
        max_snakes: a.max_snakes,
        budget_p99_ms: a.budget_p99_ms,
        refine: a.refine,
        retries: a.retries,
        raw_baseline: !a.no_raw,
        aligned: a.aligned,
        chains: a.chain.iter().map(|&c| c.into()).collect(),
        pipeline: a
            .pipeline
            .clone()
            .unwrap_or_else(|| crate::repo_file("deploy/pipelines/loadtest.toml")),
        station_pipeline: a
            .station_pipeline
            .clone()
            .unwrap_or_else(|| crate::repo_file("deploy/pipelines/loadtest-station.toml")),
        out: a
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out/loadtest")),
        prefix: a
            .prefix
            .clone()
            .unwrap_or_else(|| format!("lt_{}_", std::process::id())),
        bin_dir: exe.parent().map(PathBuf::from).unwrap_or_default(),
    })
}

/// A flag raised by SIGINT/SIGTERM. iceoryx2 installs its handlers for every non-fatal signal
/// on its first signal check and would replace one registered earlier, so that check comes
/// first (a WaitSet with nothing attached: no shared memory) and ours is chained behind it.
pub(crate) fn interrupt_flag() -> Result<Arc<AtomicBool>> {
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

/// The engine's caller: the progress bar, the files, the supervisor's `srs ps`.
struct Cli(ProgressBar);

impl Host for Cli {
    fn progress(&self, message: &str) {
        self.0.set_message(message.to_owned());
    }
    fn phase_done(&self) {
        self.0.inc(1);
    }
    fn more_phases(&self, n: u64) {
        self.0.inc_length(n);
    }
    fn step_done(&self, step: &StepResult) {
        say(&self.0, &step_line(step));
    }
    fn retrying(&self, attempt: u32, of: u32) {
        say(&self.0, &format!("  broke; attempt {attempt} of {of}"));
    }
    fn write(&self, path: &Path, text: &str) -> Result<()> {
        crate::outfile::write(path, text)
    }
    fn ps(&self, prefix: &str) -> Option<String> {
        let (service, ps) = (srs_msgs::CONTROL_SERVICE, srs_msgs::ControlOp::Ps);
        srs_harness::control::call(prefix, service, ps, "", "").ok()
    }
}

fn progress_bar(phases: u64) -> ProgressBar {
    let bar = ProgressBar::new(phases);
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{pos}/{len} phases, {elapsed}] {wide_msg}")
            .expect("static template"),
    );
    bar.enable_steady_tick(Duration::from_millis(200));
    bar
}

fn print_plan(plan: &Plan) {
    println!(
        "srs loadtest: {} configuration(s){}, {} s each, {} chain, output in {}",
        plan.combos.len(),
        if plan.sweep { " swept over snakes" } else { "" },
        plan.duration_s,
        plan.chains
            .iter()
            .map(|c| c.as_str())
            .collect::<Vec<_>>()
            .join(" and "),
        plan.out.display()
    );
    if let Some(max) = plan.station_max
        && plan.sweep
        && plan.max_snakes > max
    {
        println!(
            "  the station chain's sweep stops at {max} snakes (the heartbeat service's publishers)"
        );
    }
}

pub fn run(a: &LoadArgs) -> Result<()> {
    if std::env::var_os("RUST_LOG").is_none() {
        // SAFETY: no other thread exists yet to read the environment concurrently.
        // The launcher's notes (a role that exited and is not restarted) are expected here.
        unsafe { std::env::set_var("RUST_LOG", "warn,srs_supervisor=error") };
    }
    srs_runtime::init_tracing(LogFormat::Text);
    let plan = Plan::new(&request(a)?)?;
    let out = plan.out.clone();
    let bar = progress_bar(plan.combos.len() as u64 * plan.phases_per_step());
    let interrupted = interrupt_flag()?;
    print_plan(&plan);
    let report = plan.run(&Cli(bar.clone()), &interrupted);
    bar.finish_and_clear();
    print_report(&report);
    let json = out.join("report.json");
    crate::outfile::write(&json, serde_json::to_string_pretty(&report)?)?;
    let svg = out.join("latency.svg");
    let charts = srs_harness::loadtest::charts::charts(&report);
    crate::outfile::write_svg(&svg, srs_plots::latency::svg(&charts))?;
    println!("\nwrote {} and {}", json.display(), svg.display());
    if report.interrupted {
        return Err(Outcome::interrupted(
            "interrupted; the report holds what was measured until then",
        )
        .into());
    }
    let failed = verdict::failed_steps(&report);
    if failed > 0 && !a.sweep {
        // A sweep expects its last steps to fail; a plain run must not.
        bail!(
            "{failed} step(s) failed; see the errors above and in {}",
            json.display()
        );
    }
    verdict::budget_missed(&report).map_or(Ok(()), |m| Err(Outcome::missed(m).into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_harness::loadtest::bytes;

    #[test]
    fn sizes_and_labels() {
        assert_eq!(size("1M"), Ok(1 << 20));
        assert!(size("100").unwrap_err().contains("100 bytes"));
        assert_eq!(bytes(224), "224 B (Telemetry)");
        assert_eq!(bytes(4096), "4 KiB");
    }

    #[test]
    fn the_flags_become_the_request() {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            a: LoadArgs,
        }
        let parse = |args: &[&str]| {
            let cli = <Cli as clap::Parser>::try_parse_from([&["srs"], args].concat()).unwrap();
            request(&cli.a).unwrap()
        };
        let r = parse(&[]);
        assert_eq!((r.snakes, r.duration_s, r.raw_baseline), (1, 5.0, true));
        assert_eq!(
            (r.chains, r.waits),
            (vec![Chain::Echo], vec![WaitMode::Event])
        );
        assert!(r.prefix.starts_with("lt_") && r.out == Path::new("out/loadtest"));
        assert!(r.pipeline.ends_with("deploy/pipelines/loadtest.toml"));
        let r = parse(&[
            "--no-raw",
            "--chain",
            "echo,station",
            "--rate",
            "60,1000",
            "--prefix",
            "x_",
        ]);
        assert_eq!(r.chains, [Chain::Echo, Chain::Station]);
        assert_eq!(
            (r.raw_baseline, r.rates, r.prefix),
            (false, vec![60.0, 1000.0], "x_".into())
        );
    }
}
