//! `srs-loadgen source`: stands in for the link, sending telemetry on an open-loop schedule and
//! timing the gait commands that come back. `srs-loadgen echo`: stands in for the controller
//! chain, answering each telemetry sample with a command that carries its origin stamp.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use serde::Serialize;
use srs_loadgen::{Percentiles, Schedule, histogram, record};
use srs_runtime::msgs::{GaitCommand, Message, Telemetry};
use srs_runtime::{CommonArgs, Flow, Shell, SubStats, init_tracing, now_ns};
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    #[command(subcommand)]
    mode: Mode,
}

#[derive(Subcommand)]
enum Mode {
    /// Publish telemetry at a constant rate and time the commands that answer it.
    Source {
        /// Telemetry rate, Hz.
        #[arg(long, default_value_t = 60.0)]
        rate: f64,
        /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
        #[arg(long)]
        duration: Option<f64>,
        /// Modules reported in each sample.
        #[arg(long, default_value_t = 4)]
        modules: usize,
        /// Write a JSON report here on exit.
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// Answer every telemetry sample with a gait command carrying its origin stamp.
    Echo {
        /// Write a JSON report here on exit.
        #[arg(long)]
        report: Option<PathBuf>,
    },
}

#[derive(Serialize)]
struct StatsJson {
    received: u64,
    lost: u64,
    duplicated: u64,
    out_of_order: u64,
}

impl From<SubStats> for StatsJson {
    fn from(s: SubStats) -> Self {
        Self {
            received: s.received,
            lost: s.lost,
            duplicated: s.duplicated,
            out_of_order: s.out_of_order,
        }
    }
}

#[derive(Serialize)]
struct SourceReport {
    rate_hz: f64,
    wait: &'static str,
    sent: u64,
    commands: StatsJson,
    /// Telemetry intended send time → command received here (two hops and the relay).
    end_to_end: Percentiles,
    /// Command stamp → received here (one hop).
    command_hop: Percentiles,
}

#[derive(Serialize)]
struct EchoReport {
    wait: &'static str,
    telemetry: StatsJson,
    sent: u64,
    /// Telemetry stamp → received here (one hop).
    telemetry_hop: Percentiles,
}

fn write_report<T: Serialize>(path: &Option<PathBuf>, report: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(report)?;
    match path {
        Some(p) => {
            std::fs::write(p, text).with_context(|| format!("writing report {}", p.display()))
        }
        None => {
            println!("{text}");
            Ok(())
        }
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    match args.mode {
        Mode::Source {
            rate,
            duration,
            modules,
            report,
        } => source(&args.common, rate, duration, modules, &report),
        Mode::Echo { report } => echo(&args.common, &report),
    }
}

fn source(
    common: &CommonArgs,
    rate: f64,
    duration: Option<f64>,
    modules: usize,
    report: &Option<PathBuf>,
) -> Result<()> {
    let mut shell = Shell::new("link", "loadgen", common)?;
    let mut telemetry = shell.publisher::<Telemetry>()?;
    let mut commands = shell.subscriber::<GaitCommand>()?;
    let template = Telemetry::new(common.snake, modules)?;
    let mut schedule = Schedule::new(now_ns(), rate).map_err(anyhow::Error::msg)?;
    let stop_at = duration.map(|d| Instant::now() + Duration::from_secs_f64(d.max(0.0)));
    let (mut e2e, mut hop) = (histogram(), histogram());
    let wait = common.wait.as_str();
    shell.run(|ctx| {
        let now = now_ns();
        for due in schedule.due(now) {
            let mut t = template;
            t.header.origin_ns = due;
            t.robot_time_ns = due;
            t.link_up = 1;
            telemetry.send(t)?;
        }
        while let Some(c) = commands.recv()? {
            let now = now_ns();
            record(&mut e2e, c.header().origin_ns, now);
            record(&mut hop, c.header().stamp_ns, now);
        }
        let next = schedule.next_due();
        ctx.wake_at(ctx.now + Duration::from_nanos(next.saturating_sub(now)));
        if stop_at.is_some_and(|s| ctx.now >= s) {
            // Let the last answers arrive before counting them.
            std::thread::sleep(Duration::from_millis(50));
            while let Some(c) = commands.recv()? {
                let now = now_ns();
                record(&mut e2e, c.header().origin_ns, now);
                record(&mut hop, c.header().stamp_ns, now);
            }
            return Ok(Flow::Stop);
        }
        Ok(Flow::Continue)
    })?;
    write_report(
        report,
        &SourceReport {
            rate_hz: rate,
            wait,
            sent: telemetry.seq(),
            commands: commands.stats().into(),
            end_to_end: Percentiles::of(&e2e),
            command_hop: Percentiles::of(&hop),
        },
    )
}

fn echo(common: &CommonArgs, report: &Option<PathBuf>) -> Result<()> {
    let mut shell = Shell::new("controller", "echo", common)?;
    let mut telemetry = shell.subscriber::<Telemetry>()?;
    let mut commands = shell.publisher::<GaitCommand>()?;
    let mut hop = histogram();
    let wait = common.wait.as_str();
    shell.run(|_ctx| {
        while let Some(t) = telemetry.recv()? {
            record(&mut hop, t.header.stamp_ns, now_ns());
            let mut c = GaitCommand::new(t.header.snake, t.n_modules as usize)?;
            c.header.origin_ns = t.header.origin_ns;
            commands.send(c)?;
        }
        Ok(Flow::Continue)
    })?;
    write_report(
        report,
        &EchoReport {
            wait,
            telemetry: telemetry.stats().into(),
            sent: commands.seq(),
            telemetry_hop: Percentiles::of(&hop),
        },
    )
}
