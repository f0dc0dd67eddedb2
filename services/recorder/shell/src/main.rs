//! The recorder role: every srs service of a prefix, as it appears, into an MCAP file.
//!
//! Subscribers are plain ones (safe overflow: a slow recorder loses its own oldest samples, the
//! publishers never wait). They are polled every millisecond (`--wait poll`, since the loop adds
//! subscribers after it started and cannot attach their listeners); the tap buffer of 32
//! (`Sub::open_tap`) then covers up to 32 kHz per topic, or a publisher's catch-up burst of 32.
//! Every gap seen is reported in the heartbeat (`errors`, `last_error`) and written at the end in
//! the `srs.recorder` metadata record. SIGINT/SIGTERM finish the file (summary and all); after a
//! SIGKILL the file keeps every closed chunk (closed at least once a second). The file opens with
//! the `srs.provenance` metadata record (`--meta` pairs and what the recorder knows itself:
//! version, git revision, host, start time). A write that fails (a full disk) ends the recorder
//! with an error naming the file, which keeps its last good chunk: nothing more is written to it.
//! Unless `--no-scene`, the live view's scene channels are written beside the raw ones (srs-view's
//! `SceneRecording`), so a recording looks like the live view.

mod out;

use anyhow::{Context, Result, anyhow};
use clap::Parser;
use srs_msgs::{Topic, TopicName};
use srs_recorder::Recorder;
use srs_runtime::{
    CommonArgs, Flow, Shell, Tap, WaitMode, init_tracing, iox_config, open_node, open_tap,
    spawn_discovery,
};
use std::collections::BTreeMap;
use std::collections::HashMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    version,
    about = "SRS recorder: every topic of a prefix to an MCAP file"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The MCAP file (created 0600, a symlink refused; an existing one: see --if-exists).
    #[arg(long)]
    out: PathBuf,
    /// When --out exists and is not empty: replace it, refuse, or write <stem>.1.mcap (.2, …)
    /// beside it (what a pipeline's recorder role does, so a restart never truncates).
    #[arg(long, value_enum, default_value = "replace")]
    if_exists: out::IfExists,
    /// A provenance pair for the srs.provenance record (repeated): pipeline=…, scenario=….
    #[arg(long = "meta", value_name = "KEY=VALUE", value_parser = srs_recorder::provenance::parse_meta)]
    meta: Vec<(String, String)>,
    /// Record only these topics (comma separated names: telemetry,state,...); default all.
    #[arg(long, value_delimiter = ',')]
    topics: Vec<Topic>,
    /// Record only these snakes (comma separated); default all (the heartbeat always).
    #[arg(long, value_delimiter = ',')]
    snakes: Vec<u16>,
    /// Leave out the live view's scene channels (srs/<snake>/scene, srs/health, srs/log).
    #[arg(long)]
    no_scene: bool,
}

/// The `srs.provenance` record: the `--meta` pairs and what the recorder knows itself.
fn provenance(args: &Args, file: &Path) -> Result<BTreeMap<String, String>> {
    use srs_recorder::provenance::{MAX_ENTRIES, clean_value};
    if args.meta.len() > MAX_ENTRIES {
        anyhow::bail!("{} --meta pairs, at most {MAX_ENTRIES}", args.meta.len());
    }
    let mut m: BTreeMap<String, String> = args.meta.iter().cloned().collect();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    m.insert("srs_version".into(), env!("CARGO_PKG_VERSION").into());
    m.insert("git_revision".into(), env!("SRS_GIT_REVISION").into());
    m.insert("host".into(), clean_value(&host_name()));
    m.insert("start_time".into(), srs_runtime::utc(now / 1_000_000_000));
    m.insert("start_unix_ns".into(), now.to_string());
    m.insert("file".into(), clean_value(&file.display().to_string()));
    if file != args.out {
        m.insert(
            "continues".into(),
            clean_value(&args.out.display().to_string()),
        );
    }
    Ok(m)
}

fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most `buf.len()` bytes into our buffer.
    if unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) } != 0 {
        return "unknown".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// How often the services are listed again.
const DISCOVERY_PERIOD: Duration = Duration::from_millis(250);

fn main() -> Result<()> {
    let mut args = Args::parse();
    init_tracing(args.common.log_format);
    args.common.wait = WaitMode::Poll;
    args.common.poll_interval_us = args.common.poll_interval_us.min(1000);
    // A file size limit (RLIMIT_FSIZE) makes the write fail with EFBIG instead of killing us.
    // SAFETY: setting a signal's disposition to ignore, before any other thread exists.
    unsafe { libc::signal(libc::SIGXFSZ, libc::SIG_IGN) };
    let (file, path) = out::open_out(&args.out, args.if_exists)?;
    let meta = provenance(&args, &path)?;
    let started = Recorder::new(BufWriter::new(file)).and_then(|mut r| {
        r.metadata(srs_recorder::provenance::PROVENANCE_METADATA, meta)?;
        r.flush()?;
        Ok(r)
    });
    let mut rec = match started {
        Ok(r) => r,
        Err(e) => {
            // Not even the header fitted (a full disk): no empty file is left behind.
            if std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file() && m.len() == 0) {
                let _ = std::fs::remove_file(&path);
            }
            return Err(e).with_context(|| format!("starting the recording {}", path.display()));
        }
    };
    tracing::info!(file = %path.display(), "recording");
    let shell = Shell::new("recorder", "mcap", &args.common)?;
    let cfg = iox_config(&args.common.prefix)?;
    let node = open_node(
        &args.common.prefix,
        &format!("recorder.mcap.{}.taps", args.common.snake),
    )?;
    let mut taps: HashMap<TopicName, (String, Box<dyn Tap>)> = HashMap::new();
    let discovered = spawn_discovery(cfg, DISCOVERY_PERIOD).context("starting discovery")?;
    let mut reported_lost = 0;
    let mut next_report = Instant::now();
    let out = path.clone();
    // Set when a write failed: the file is given up as it is (no summary after a bad write).
    let mut write_failed = false;
    let mut scene = (!args.no_scene).then(srs_view::SceneRecording::new);
    let ran = shell.run(|ctx| {
        while let Ok(found) = discovered.try_recv() {
            let found = match found {
                Ok(f) => f,
                Err(e) => {
                    ctx.report_error(&anyhow!("listing the services: {e}"));
                    continue;
                }
            };
            for name in found {
                let wanted = (args.topics.is_empty() || args.topics.contains(&name.topic))
                    && (args.snakes.is_empty()
                        || name.topic.is_global()
                        || args.snakes.contains(&name.snake));
                if !wanted || taps.contains_key(&name) {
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
        let mut drained = 0u64;
        for (name, (service, t)) in taps.iter_mut() {
            let mut failed = None;
            t.drain(&mut |bytes, h| {
                drained += 1;
                let now = srs_runtime::now_ns();
                if failed.is_none()
                    && let Err(e) = rec.record(service, bytes, now, h.stamp_ns, h.seq)
                {
                    failed = Some(e);
                }
                if let Some(s) = scene.as_mut() {
                    s.sample(*name, bytes, now);
                }
            })?;
            if let Some(e) = failed {
                write_failed = true;
                return Err(
                    anyhow::Error::from(e).context(format!("recording to {}", out.display()))
                );
            }
        }
        // While samples come, the next pass follows at once (a publisher catching up after a
        // stall sends a burst that would overflow the subscriber buffer in one poll interval);
        // idle, the loop sleeps the poll interval.
        if drained > 0 {
            ctx.wake_at(ctx.now);
        }
        if let Some(s) = scene.as_mut()
            && let Err(e) = s.write(&mut rec, srs_runtime::now_ns())
        {
            write_failed = true;
            return Err(anyhow::Error::from(e).context(format!(
                "recording to {} (the scene channels)",
                out.display()
            )));
        }
        if let Err(e) = rec.tick(srs_runtime::now_ns()) {
            write_failed = true;
            return Err(anyhow::Error::from(e).context(format!("recording to {}", out.display())));
        }
        // Looked at once a second: a recorder that falls behind says so without flooding the
        // log (and without copying every channel's counters on every pass).
        if ctx.now >= next_report {
            next_report = ctx.now + Duration::from_secs(1);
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
        }
        Ok(Flow::Continue)
    });
    if write_failed {
        // Whatever the buffer still holds is dropped unwritten.
        let (_file, _unwritten) = rec.abandon().into_parts();
        tracing::error!(file = %path.display(), "the recording stopped after its last good chunk");
        return ran;
    }
    let finished = rec
        .finish()
        .with_context(|| format!("finishing {}", path.display()));
    ran?;
    let (stats, _) = finished?;
    let total: u64 = stats.iter().map(|s| s.messages).sum();
    let lost: u64 = stats.iter().map(|s| s.lost).sum();
    tracing::info!(file = %path.display(), channels = stats.len(), messages = total, lost, "recording finished");
    Ok(())
}
