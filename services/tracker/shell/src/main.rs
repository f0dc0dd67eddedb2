//! `srs-tracker`: the tracker role. Path + snake state in, steering out.
//!
//! Warm restart (docs/run-state.md#checkpoints): the tracker saves its path and waypoint in its
//! checkpoint whenever the waypoint changes; a restarted tracker takes them up before its first
//! step, so it steers on from that waypoint at once, without waiting for the planner to send the
//! path again (steering has no history, and a topic's history dies with its publisher). A
//! checkpoint of another format, snake or config, or with a path or waypoint the tracker cannot
//! have been following, is refused (logged at warn with the file and the reason) and the tracker
//! waits for the planner's path; a planner's path of the same request that is not the checkpoint's
//! path replaces it.

use anyhow::{Context, Result};
use clap::Parser;
use srs_msgs::{Path, SnakeState, Steering};
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing};
use srs_tracker::{ConfigId, Progress, ResumeContext, Tracker, TrackerConfig};

#[derive(Parser)]
#[command(
    version,
    about = "SRS tracker: follows the planned path by the steering offset (Eq. 7)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Limit the change of the steering offset, per second (the paper's overshoot remedy).
    #[arg(long)]
    phi_rate_limit: Option<f64>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    let (mut cfg, name, mut text) = match &args.common.config {
        Some(p) => {
            let text = srs_msgs::files::read_input(p, "tracker config")?;
            let cfg = toml::from_str::<TrackerConfig>(&text)
                .with_context(|| format!("parsing tracker config {}", p.display()))?;
            (cfg, p.display().to_string(), text)
        }
        None => (TrackerConfig::default(), String::new(), String::new()),
    };
    if let Some(r) = args.phi_rate_limit {
        cfg.phi_rate_limit = Some(r);
        text.push_str(&format!("\n# --phi-rate-limit {r:?}"));
    }
    // The config's identity (the file and the flag) is the run's in the checkpoints.
    let run = ResumeContext {
        snake: args.common.snake,
        config: ConfigId::of_file(&name, text.as_bytes()),
    };
    let mut tracker = Tracker::new(cfg)?;
    let checkpoint =
        srs_runtime::Checkpoint::new(&args.common.prefix, "tracker", args.common.snake);
    resume(&mut tracker, &checkpoint, &run);
    let mut shell = Shell::new("tracker", "waypoint", &args.common)?;
    let mut paths = shell.subscriber::<Path>()?;
    let mut states = shell.subscriber::<SnakeState>()?;
    let mut steering = shell.publisher::<Steering>()?;
    let common = args.common.clone();
    let mut saved: Option<Progress> = tracker.progress();
    // The planner re-sends its current answer; a refused one is reported once.
    let mut refused: Option<(u64, u8)> = None;
    shell.run(|ctx| {
        while let Some(p) = paths.recv()? {
            if refused == Some((p.request_id, p.status)) {
                continue;
            }
            if p.request_id == tracker.request_id()
                && p.status() == srs_msgs::PathStatus::Ok
                && tracker.progress().is_some()
                && !tracker.follows(&p)
            {
                tracing::warn!(
                    request_id = p.request_id,
                    "the planner's path of the request is not the one being tracked (the \
                     checkpoint's); tracking the planner's from its start"
                );
            }
            match tracker.set_path(&p, None) {
                Ok(true) => tracing::info!(
                    request_id = p.request_id,
                    nodes = p.n_nodes,
                    "tracking a new path"
                ),
                Ok(false) => {}
                Err(e) => {
                    refused = Some((p.request_id, p.status));
                    ctx.report_error(&e.into());
                }
            }
        }
        while let Some(s) = states.recv()? {
            if s.pose_valid == 0 {
                continue;
            }
            match tracker.update(s.pose, s.header.stamp_ns as f64 * 1e-9) {
                Ok(o) => {
                    let mut m = Steering::default();
                    m.header.origin_ns = s.header.origin_ns;
                    m.phi = o.phi;
                    m.cross_track = if o.cross_track.is_finite() {
                        o.cross_track
                    } else {
                        0.0
                    };
                    m.request_id = tracker.request_id();
                    m.waypoint = o.waypoint as u16;
                    m.n_waypoints = tracker.waypoints() as u16;
                    m.status = o.status as u8;
                    steering.send_at(m, common.stamp_for(s.header.stamp_ns))?;
                }
                Err(e) => ctx.report_error(&e.into()),
            }
        }
        // Saved only when the waypoint or the path changes.
        let progress = tracker.progress();
        if progress != saved
            && let Some(cp) = tracker.checkpoint(&run)
        {
            if let Err(e) = checkpoint.save(&cp) {
                ctx.report_error(&e.context("a restart will wait for the planner's path"));
            }
            saved = progress;
        }
        Ok(Flow::Continue)
    })
}

/// Takes up the path and waypoint a predecessor saved in this run, if any and if valid.
fn resume(tracker: &mut Tracker, checkpoint: &srs_runtime::Checkpoint, ctx: &ResumeContext) {
    let found = match checkpoint.load::<serde_json::Value>() {
        Ok(Some(v)) => srs_tracker::decode_checkpoint(v, ctx)
            .and_then(|cp| tracker.resume(&cp, ctx))
            .map_err(anyhow::Error::new),
        Ok(None) => return,
        Err(e) => Err(e),
    };
    match (found, tracker.progress()) {
        (Ok(()), Some(p)) => tracing::info!(
            request_id = p.request_id,
            nodes = p.n_waypoints,
            "resumed tracking at waypoint {}",
            p.waypoint
        ),
        (Ok(()), None) => {}
        (Err(e), _) => tracing::warn!(file = %checkpoint.path().display(),
            reason = %format!("{e:#}"), "refused the checkpoint; waiting for the planner's path"),
    }
}
