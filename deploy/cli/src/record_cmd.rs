//! `srs record` (runs the `srs-recorder` binary beside `srs`) and `srs info FILE.mcap`.

use anyhow::{Context, Result};
use clap::Args;
use srs_msgs::{Topic, TopicName};
use srs_recorder::provenance::PROVENANCE_METADATA;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct RecordArgs {
    /// iceoryx2 prefix of the pipeline to record.
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
    /// Only these topics (comma separated: telemetry,state,...); default every topic.
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<Topic>,
    /// Only these snakes (comma separated); default every snake (the heartbeat always).
    #[arg(long, value_delimiter = ',')]
    pub snakes: Vec<u16>,
    /// The MCAP file to write (created 0600; a symlink is refused). Ctrl-C finishes it.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// An MCAP file written by `srs record` (a file cut short is read as far as it goes).
    pub file: PathBuf,
}

/// Replaces this process with `srs-recorder`, so Ctrl-C and SIGTERM reach the recorder itself.
pub fn record(a: &RecordArgs) -> Result<()> {
    let exe = std::env::current_exe().context("locating the srs executable")?;
    let bin = exe.with_file_name("srs-recorder");
    let mut cmd = std::process::Command::new(&bin);
    cmd.args(["--prefix", &a.prefix, "--out"]).arg(&a.out);
    let list = |v: Vec<String>| v.join(",");
    if !a.topics.is_empty() {
        cmd.arg("--topics")
            .arg(list(a.topics.iter().map(|t| t.as_str().into()).collect()));
    }
    if !a.snakes.is_empty() {
        cmd.arg("--snakes")
            .arg(list(a.snakes.iter().map(u16::to_string).collect()));
    }
    Err(cmd.exec()).with_context(|| format!("running {}", bin.display()))
}

/// `srs up --record FILE`: the recorder role added to `pipeline` (loaded from `path`); an
/// existing recording is never replaced.
pub fn add_to(pipeline: &mut srs_supervisor::Pipeline, path: &Path, file: &Path) -> Result<()> {
    use srs_harness::recording;
    if std::fs::symlink_metadata(file).is_ok_and(|m| !m.is_file() || m.len() > 0) {
        return Err(crate::outcome::Outcome::usage(format!(
            "srs up --record {}: it exists; a recording is never replaced (remove it or name \
             another)",
            file.display()
        ))
        .into());
    }
    let meta = recording::provenance(pipeline, path, None, "srs up");
    recording::add_recorder(pipeline, file, &meta)?;
    tracing::info!(file = %file.display(), "recording the pipeline");
    Ok(())
}

pub fn info(a: &InfoArgs) -> Result<()> {
    let bytes = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let info = srs_recorder::read::inspect(&bytes)
        .with_context(|| format!("{}: not a readable MCAP file", a.file.display()))?;
    let state = if info.complete {
        "complete"
    } else {
        "NOT finished"
    };
    println!(
        "file      {} ({} bytes, {state})",
        a.file.display(),
        bytes.len()
    );
    println!("duration  {:.3} s", info.duration_s());
    let mut snakes: Vec<u16> = info
        .channels
        .keys()
        .filter_map(|s| TopicName::parse(s, 0).ok())
        .filter(|n| !n.topic.is_global())
        .map(|n| n.snake)
        .collect();
    snakes.dedup();
    let snakes: Vec<String> = snakes.iter().map(u16::to_string).collect();
    println!("snakes    {}", snakes.join(", "));
    let meta = info.recorder();
    let from = if meta.is_some() {
        "recorder"
    } else {
        "file seqs"
    };
    println!(
        "{:<22} {:<22} {:>8} {:>9} {:>6} {:>6}  (gaps from the {from})",
        "TOPIC", "TYPE", "COUNT", "RATE_HZ", "GAPS", "LOST"
    );
    for (name, c) in &info.channels {
        let span = c.last_log_ns.saturating_sub(c.first_log_ns) as f64 * 1e-9;
        let rate = if span > 0.0 {
            (c.stats.messages.saturating_sub(1)) as f64 / span
        } else {
            0.0
        };
        let counter = |k: &str, own: u64| {
            meta.and_then(|m| m.get(&format!("{name}.{k}")).cloned())
                .unwrap_or_else(|| own.to_string())
        };
        println!(
            "{name:<22} {:<22} {:>8} {rate:>9.1} {:>6} {:>6}",
            c.type_name,
            c.stats.messages,
            counter("gaps", c.stats.gaps),
            counter("lost", c.stats.lost)
        );
    }
    // What the file says is shown with its control characters escaped.
    let shown = |s: &str| srs_recorder::provenance::clean_value(s);
    let provenance = info.metadata.get(PROVENANCE_METADATA);
    for (k, v) in provenance.into_iter().flatten() {
        println!("provenance {:<14} {}", shown(k), shown(v));
    }
    for (name, m) in &info.metadata {
        if meta.is_none_or(|r| r != m) && provenance.is_none_or(|p| p != m) {
            let kv: Vec<String> = m.iter().map(|(k, v)| format!("{k}={v}")).collect();
            println!("metadata  {}: {}", shown(name), shown(&kv.join(" ")));
        }
    }
    if provenance.is_none() {
        println!("provenance none: no {PROVENANCE_METADATA} record");
    }
    if meta.is_none() {
        println!("recorder  no srs.recorder record: the recording was not finished");
    }
    if let Some((at, why)) = &info.stopped {
        println!("stopped   at byte {at} of {}: {why}", bytes.len());
    }
    Ok(())
}
