//! `srs replay FILE.mcap`: republish a recording into a prefix, optionally through live roles
//! (`--replace`), and diff their outputs with the recorded ones (`--diff`).

use crate::outcome::Outcome;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use srs_harness::replay::{Options, Replaced, check, replay};
use srs_msgs::Topic;
use srs_recorder::diff::{DEFAULT_IGNORE, table};
use srs_recorder::replay::Filter;
use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// An MCAP file written by `srs record` (a file cut short replays as far as it goes).
    pub file: PathBuf,
    /// iceoryx2 prefix to publish into: refused where a live producer of a topic replay
    /// publishes runs (the replaced roles' own, when they all run there already, are used).
    #[arg(long, default_value = "srs_", env = "SRS_PREFIX", value_parser = srs_runtime::parse_prefix)]
    pub prefix: String,
    /// Times real time (log time); 0: as fast as the replaced roles take them, in lockstep
    /// (without --replace: back to back).
    #[arg(long, default_value_t = 1.0, value_parser = non_negative)]
    pub speed: f64,
    /// Seconds from the file's first log time to start at.
    #[arg(long, value_parser = non_negative)]
    pub start: Option<f64>,
    /// Seconds from the file's first log time to stop at.
    #[arg(long, value_parser = non_negative)]
    pub end: Option<f64>,
    /// Only these topics (comma separated); default every topic but the heartbeat.
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<Topic>,
    /// Only these snakes (comma separated); default every snake.
    #[arg(long, value_delimiter = ',')]
    pub snakes: Vec<u16>,
    /// Replay again from the start when done, seq numbering on upward, until Ctrl-C.
    #[arg(long = "loop")]
    pub looped: bool,
    /// Hold back these roles' recorded outputs and run the roles live (needs --pipeline).
    #[arg(long, value_delimiter = ',', requires = "pipeline")]
    pub replace: Vec<String>,
    /// The pipeline file the replaced roles come from.
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// The snake bare topic names of the pipeline mean.
    #[arg(long, default_value_t = 0)]
    pub snake: u16,
    /// Compare the replaced roles' live outputs with the recorded ones (exit 1 if they differ).
    #[arg(long)]
    pub diff: bool,
    /// Fields the diff leaves out (comma separated leaf paths).
    #[arg(long, value_delimiter = ',', default_values_t = DEFAULT_IGNORE.iter().map(|s| s.to_string()))]
    pub diff_ignore: Vec<String>,
    /// Directory for replay-diff.json (with --diff).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Longest wait for a replaced role's output in lockstep, s.
    #[arg(long, default_value_t = 2.0, value_parser = crate::outcome::positive)]
    pub stall: f64,
}

fn non_negative(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        Ok(_) => Err("must be 0 or a positive, finite number".into()),
        Err(e) => Err(format!("not a number ({e})")),
    }
}

/// Reads the recording: a regular file, not through a symlink.
fn read_file(path: &Path) -> Result<Vec<u8>> {
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW)
        .open(path)
        .with_context(|| format!("opening {} (a symlink is refused)", path.display()))?;
    let meta = f.metadata()?;
    if !meta.is_file() {
        anyhow::bail!("{} is not a regular file", path.display());
    }
    let mut buf = Vec::with_capacity(meta.len() as usize);
    f.read_to_end(&mut buf)
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(buf)
}

pub fn run(a: &ReplayArgs) -> Result<()> {
    let bytes = read_file(&a.file)?;
    let rec = srs_recorder::replay::open(&bytes)
        .with_context(|| format!("{}: not an MCAP file", a.file.display()))?;
    let file = a.file.display();
    for p in &rec.problems {
        eprintln!("srs replay: {file}: skipped: {p}");
    }
    if !rec.derived.is_empty() {
        eprintln!(
            "srs replay: {file}: left out {} channels drawn from the others (scene, health, log): {}",
            rec.derived.len(),
            rec.derived.join(", ")
        );
    }
    if let Some((at, why)) = &rec.stopped {
        eprintln!(
            "srs replay: {file}: readable up to byte {at} of {}: {why}; replaying what comes before",
            bytes.len()
        );
    }
    let exe_dir = std::env::current_exe()
        .context("locating the srs executable")?
        .parent()
        .map(PathBuf::from)
        .unwrap_or_default();
    let replace = match (&a.pipeline, a.replace.is_empty()) {
        (Some(p), false) => Some(Replaced::load(p, &a.replace, a.snake)?),
        _ => None,
    };
    let o = Options {
        prefix: a.prefix.clone(),
        speed: a.speed,
        filter: Filter {
            start_s: a.start,
            end_s: a.end,
            topics: a.topics.clone(),
            snakes: a.snakes.clone(),
        },
        looped: a.looped,
        replace,
        diff_ignore: a.diff_ignore.clone(),
        bin_dirs: vec![exe_dir],
        stall: Duration::from_secs_f64(a.stall),
        ready_timeout: Duration::from_secs(30),
    };
    check(&o, a.diff).map_err(|e| Outcome::usage(format!("srs replay: {e}")))?;
    let stop = crate::loadtest::interrupt_flag()?;
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("replay {pos}/{len} samples {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let total = o.filter.select(&rec).len() as u64;
    let report = replay(&rec, &o, &stop, &mut |done, _| {
        bar.set_length(total.max(done));
        bar.set_position(done);
    });
    bar.finish_and_clear();
    // Its node and ports are gone: the prefix's management segment too, if nobody else is left.
    srs_runtime::cleanup_prefix(&a.prefix);
    let report = report?;
    eprintln!(
        "srs replay: {} samples sent in {} pass(es), {} held back, {:.2} s",
        report.sent, report.passes, report.held, report.seconds
    );
    if report.adopted {
        eprintln!(
            "srs replay: the replaced roles already ran in the prefix: replayed through them"
        );
    }
    for s in &report.stalls {
        eprintln!("srs replay: stall {s}");
    }
    if a.diff {
        print!("{}", table(&report.diffs));
        if let Some(dir) = &a.out {
            crate::outfile::create_dir(dir)?;
            let path = dir.join("replay-diff.json");
            let json = serde_json::json!({
                "file": a.file.display().to_string(),
                "replace": a.replace,
                "speed": a.speed,
                "ignored": a.diff_ignore,
                "stalls": report.stalls,
                "topics": report.diffs,
            });
            crate::outfile::write_private(&path, serde_json::to_vec_pretty(&json)?)?;
        }
    }
    if report.interrupted || stop.load(Ordering::Relaxed) {
        return Err(Outcome::interrupted(format!(
            "replay interrupted after {} samples",
            report.sent
        ))
        .into());
    }
    if a.diff {
        let differ: Vec<&str> = report
            .diffs
            .iter()
            .filter(|d| !d.is_zero())
            .map(|d| d.service.as_str())
            .collect();
        if !differ.is_empty() {
            return Err(Outcome::missed(format!(
                "replay --diff: the live outputs differ from the recorded ones on {}",
                differ.join(", ")
            ))
            .into());
        }
    }
    Ok(())
}
