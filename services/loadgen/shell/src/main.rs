//! `srs-loadgen source`: stands in for the link, sending telemetry for one or many snakes on an
//! open-loop schedule and timing the gait commands that come back. `srs-loadgen echo`: stands in
//! for the controller chain, answering each telemetry sample with a command that carries its
//! origin stamp. `srs-loadgen raw-pub` / `raw-sub`: the same load over plain iceoryx2, the
//! baseline of `srs loadtest`.

mod raw;
mod roles;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use srs_loadgen::payload;
use srs_loadgen::with_payload;
use srs_runtime::{CommonArgs, init_tracing};
use std::path::PathBuf;

#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    mode: Mode,
}

fn size(s: &str) -> Result<usize, String> {
    payload::parse_size(s).map_err(|e| e.to_string())
}

#[derive(Subcommand)]
enum Mode {
    /// Publish telemetry at a constant rate and time the commands that answer it.
    Source {
        /// Telemetry rate per snake, Hz.
        #[arg(long, default_value_t = 60.0)]
        rate: f64,
        /// Send for this many seconds, wait for the last answers, report and exit (default:
        /// run until SIGINT/SIGTERM).
        #[arg(long)]
        duration: Option<f64>,
        /// Modules reported in each sample.
        #[arg(long, default_value_t = 4)]
        modules: usize,
        /// Snakes served: `--snake`, `--snake`+1, …
        #[arg(long, default_value_t = 1)]
        snakes: u16,
        /// Bytes on the telemetry topic: `telemetry` (the real message) or a load-sample class
        /// (64, 256, 1K, 4K, 16K, 64K, 256K, 1M).
        #[arg(long, default_value = "telemetry", value_parser = size)]
        payload: usize,
        /// Send every snake's sample at the same instant instead of spreading them over the period.
        #[arg(long, num_args = 0..=1, default_value_t = false, default_missing_value = "true")]
        aligned: bool,
        /// Hold the schedule until every telemetry topic has a subscriber and every command
        /// topic a publisher.
        #[arg(long)]
        wait_for_peers: bool,
        /// Give up waiting for peers after this many seconds.
        #[arg(long, default_value_t = 60.0)]
        peer_timeout: f64,
        /// Also subscribe to every snake's state (srs/<k>/state), publishing nothing, and time
        /// the hops inside the controller chain: link → sensing → controller → link.
        #[arg(long)]
        tap_state: bool,
        /// Telemetry of a snake following its gait (gait clock and bending angles move), for a
        /// real sensing and controller; `--payload telemetry` only.
        #[arg(long)]
        gait: bool,
        /// Write a JSON report here on exit (default: stdout).
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Answer every telemetry sample with a gait command carrying its origin stamp.
    Echo {
        #[arg(long, default_value_t = 1)]
        snakes: u16,
        /// What the source sends (see `source --payload`).
        #[arg(long, default_value = "telemetry", value_parser = size)]
        payload: usize,
        /// Write a JSON report here on exit (default: stdout).
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Baseline: plain iceoryx2 publishers at a constant rate (no runtime in between).
    RawPub {
        #[arg(long, default_value_t = 1)]
        services: u64,
        #[arg(long, default_value_t = 60.0)]
        rate: f64,
        #[arg(long, default_value_t = 5.0)]
        duration: f64,
        /// Bytes of user data per sample (stamps included), ≥ 32.
        #[arg(long, default_value = "telemetry", value_parser = size)]
        payload: usize,
        #[arg(long)]
        aligned: bool,
        #[arg(long, default_value_t = 60.0)]
        peer_timeout: f64,
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Baseline: plain iceoryx2 subscribers, until SIGINT/SIGTERM.
    RawSub {
        #[arg(long, default_value_t = 1)]
        services: u64,
        #[arg(long, default_value = "telemetry", value_parser = size)]
        payload: usize,
        #[arg(long)]
        report: Option<PathBuf>,
    },
}

/// Writes a process's report to `path` (stdout without one).
pub(crate) fn write_report<T: serde::Serialize>(path: &Option<PathBuf>, r: &T) -> Result<()> {
    srs_loadgen::report::write_or_print(path.as_deref(), r)
        .with_context(|| format!("writing the report to {path:?}"))
}

/// Runs `f` on a thread whose stack holds a few copies of the payload: the runtime's ports take
/// and return messages by value, and a 1 MiB sample would not fit the main thread's 8 MiB twice.
fn with_stack(payload: usize, f: impl FnOnce() -> Result<()> + Send + 'static) -> Result<()> {
    std::thread::Builder::new()
        .name("loadgen".into())
        .stack_size(16 * 1024 * 1024 + 8 * payload)
        .spawn(f)
        .context("starting the load generator thread")?
        .join()
        .map_err(|_| anyhow::anyhow!("the load generator thread panicked"))?
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    let common = args.common;
    match args.mode {
        Mode::Source {
            rate,
            duration,
            modules,
            snakes,
            payload,
            aligned,
            wait_for_peers,
            peer_timeout,
            tap_state,
            gait,
            report,
        } => {
            let o = roles::SourceOpts {
                rate,
                duration,
                modules,
                snakes,
                spread: !aligned,
                wait_for_peers,
                peer_timeout,
                report,
                tap_state,
                gait,
            };
            with_stack(payload, move || {
                with_payload!(payload, run_source(&common, &o))
            })
        }
        Mode::Echo {
            snakes,
            payload,
            report,
        } => {
            let o = roles::EchoOpts { snakes, report };
            with_stack(payload, move || {
                with_payload!(payload, run_echo(&common, &o))
            })
        }
        Mode::RawPub {
            services,
            rate,
            duration,
            payload,
            aligned,
            peer_timeout,
            report,
        } => raw::raw_pub(
            &common,
            &raw::RawPubOpts {
                services,
                rate,
                duration,
                payload,
                spread: !aligned,
                peer_timeout,
                report,
            },
        ),
        Mode::RawSub {
            services,
            payload,
            report,
        } => raw::raw_sub(
            &common,
            &raw::RawSubOpts {
                services,
                payload,
                report,
            },
        ),
    }
}

fn run_source<M: payload::LoadPayload>(common: &CommonArgs, o: &roles::SourceOpts) -> Result<()> {
    roles::source::<M>(common, o)
}

fn run_echo<M: payload::LoadPayload>(common: &CommonArgs, o: &roles::EchoOpts) -> Result<()> {
    roles::echo::<M>(common, o)
}
