//! The recorder role: every srs service of a prefix, as it appears, into an MCAP file.
//!
//! Subscribers are plain ones (safe overflow: a slow recorder loses its own oldest samples, the
//! publishers never wait). They are polled every millisecond (`--wait poll`, since the loop adds
//! subscribers after it started and cannot attach their listeners); the subscriber buffer of 8
//! then covers up to 8 kHz per topic. Every gap seen is reported in the heartbeat (`errors`,
//! `last_error`) and written at the end in the `srs.recorder` metadata record. SIGINT/SIGTERM
//! finish the file (summary and all); after a SIGKILL the file keeps every closed chunk (closed
//! at least once a second).

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use iceoryx2::prelude::*;
use srs_msgs::{Topic, TopicName};
use srs_recorder::Recorder;
use srs_runtime::{
    CommonArgs, Flow, Shell, Tap, WaitMode, init_tracing, iox_config, open_node, open_tap,
};
use std::collections::{BTreeSet, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::os::unix::fs::OpenOptionsExt;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS recorder: every topic of a prefix to an MCAP file"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The MCAP file (created 0600; an existing regular file is replaced, a symlink refused).
    #[arg(long)]
    out: PathBuf,
    /// Record only these topics (comma separated names: telemetry,state,...); default all.
    #[arg(long, value_delimiter = ',')]
    topics: Vec<Topic>,
    /// Record only these snakes (comma separated); default all (the heartbeat always).
    #[arg(long, value_delimiter = ',')]
    snakes: Vec<u16>,
}

/// Opens the output: never through a symlink, created 0600.
fn open_out(path: &std::path::Path) -> Result<File> {
    std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .with_context(|| {
            format!(
                "opening {} for the recording (a symlink is refused)",
                path.display()
            )
        })
}

/// The srs services of the prefix that `args` selects.
fn discover(cfg: &Config, args: &Args) -> Result<BTreeSet<TopicName>> {
    let mut found = srs_runtime::discover(cfg)?;
    found.retain(|n| {
        (args.topics.is_empty() || args.topics.contains(&n.topic))
            && (args.snakes.is_empty() || n.topic.is_global() || args.snakes.contains(&n.snake))
    });
    Ok(found)
}

const DISCOVERY_PERIOD: Duration = Duration::from_millis(250);

fn main() -> Result<()> {
    let mut args = Args::parse();
    init_tracing(args.common.log_format);
    args.common.wait = WaitMode::Poll;
    args.common.poll_interval_us = args.common.poll_interval_us.min(1000);
    let file = open_out(&args.out)?;
    let mut rec = Recorder::new(BufWriter::new(file))
        .with_context(|| format!("starting the recording {}", args.out.display()))?;
    let shell = Shell::new("recorder", "mcap", &args.common)?;
    let cfg = iox_config(&args.common.prefix)?;
    let node = open_node(
        &args.common.prefix,
        &format!("recorder.mcap.{}.taps", args.common.snake),
    )?;
    let mut taps: HashMap<TopicName, (String, Box<dyn Tap>)> = HashMap::new();
    let mut next_discovery = Instant::now();
    let mut reported_lost = 0;
    let out = args.out.clone();
    shell.run(|ctx| {
        if ctx.now >= next_discovery {
            next_discovery = ctx.now + DISCOVERY_PERIOD;
            for name in discover(&cfg, &args)? {
                if taps.contains_key(&name) {
                    continue;
                }
                let service = name.service_name();
                match open_tap(&node, name) {
                    Ok(t) => {
                        tracing::info!(%service, "recording");
                        taps.insert(name, (service, t));
                    }
                    Err(e) => ctx.report_error(
                        &anyhow::Error::from(e).context(format!("subscribing to {service}")),
                    ),
                }
            }
        }
        for (service, t) in taps.values_mut() {
            let mut failed = None;
            t.drain(&mut |bytes, h| {
                if failed.is_none()
                    && let Err(e) =
                        rec.record(service, bytes, srs_runtime::now_ns(), h.stamp_ns, h.seq)
                {
                    failed = Some(e);
                }
            })?;
            if let Some(e) = failed {
                return Err(
                    anyhow::Error::from(e).context(format!("recording to {}", out.display()))
                );
            }
        }
        rec.tick(srs_runtime::now_ns())
            .with_context(|| format!("recording to {}", out.display()))?;
        let stats = rec.stats();
        let lost: u64 = stats.iter().map(|s| s.lost).sum();
        if lost > reported_lost {
            reported_lost = lost;
            let gaps: Vec<String> = stats
                .iter()
                .filter(|s| s.gaps > 0)
                .map(|s| format!("{} lost {} in {} gaps", s.service, s.lost, s.gaps))
                .collect();
            ctx.report_error(&anyhow!("recorder saw seq gaps: {}", gaps.join(", ")));
        }
        Ok(Flow::Continue)
    })?;
    let (stats, _) = rec
        .finish()
        .with_context(|| format!("finishing {}", args.out.display()))?;
    let total: u64 = stats.iter().map(|s| s.messages).sum();
    let lost: u64 = stats.iter().map(|s| s.lost).sum();
    tracing::info!(file = %args.out.display(), channels = stats.len(), messages = total, lost, "recording finished");
    Ok(())
}
