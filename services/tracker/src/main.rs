//! `srs-tracker`: the tracker role. Path + snake state in, steering out.

use anyhow::{Context, Result};
use clap::Parser;
use srs_msgs::{Path, SnakeState, Steering};
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing};
use srs_tracker::{Tracker, TrackerConfig};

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
    let mut cfg = match &args.common.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("reading tracker config {}", p.display()))?;
            toml::from_str::<TrackerConfig>(&text)
                .with_context(|| format!("parsing tracker config {}", p.display()))?
        }
        None => TrackerConfig::default(),
    };
    if args.phi_rate_limit.is_some() {
        cfg.phi_rate_limit = args.phi_rate_limit;
    }
    let mut tracker = Tracker::new(cfg)?;
    let mut shell = Shell::new("tracker", "waypoint", &args.common)?;
    let mut paths = shell.subscriber::<Path>()?;
    let mut states = shell.subscriber::<SnakeState>()?;
    let mut steering = shell.publisher::<Steering>()?;
    let common = args.common.clone();
    shell.run(|ctx| {
        while let Some(p) = paths.recv()? {
            match tracker.set_path(&p, None) {
                Ok(true) => tracing::info!(
                    request_id = p.request_id,
                    nodes = p.n_nodes,
                    "tracking a new path"
                ),
                Ok(false) => {}
                Err(e) => ctx.report_error(&e.into()),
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
        Ok(Flow::Continue)
    })
}
