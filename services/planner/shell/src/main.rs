//! `srs-planner`: the planner role. Plan request in, path out (same request id); a request that
//! cannot be planned is answered with a `Failed` path and the reason, never with silence.

use std::time::Duration;

use anyhow::{Result, anyhow};
use clap::Parser;
use srs_msgs::{Path, PathStatus, PlanRequest, PlannerKind};
use srs_planner::msgs::serve;
use srs_runtime::{CommonArgs, Flow, Shell, init_tracing};

#[derive(Parser)]
#[command(
    version,
    about = "SRS planner: bidirectional search over the Eq. 6 primitives (astar or paper, per request)"
)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Wall-clock budget per request, s: used when a request's time_limit is 0, and the cap for
    /// every request (planning runs inline, so this bounds how long the loop is busy).
    #[arg(long, default_value_t = 2.0)]
    time_limit: f64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    init_tracing(args.common.log_format);
    if !(args.time_limit.is_finite() && args.time_limit > 0.0 && args.time_limit <= 3600.0) {
        return Err(anyhow!(
            "--time-limit {}: must be in (0, 3600] s",
            args.time_limit
        ));
    }
    let limit = Duration::from_secs_f64(args.time_limit);
    let mut shell = Shell::new("planner", "astar-paper", &args.common)?;
    let mut requests = shell.subscriber::<PlanRequest>()?;
    let mut paths = shell.publisher::<Path>()?;
    let common = args.common.clone();
    shell.run(|ctx| {
        while let Some(req) = requests.recv()? {
            let path = serve(&req, limit);
            let planner = PlannerKind::from_u8(path.planner).map_or("unknown", |k| k.as_str());
            if path.status() == PathStatus::Ok {
                tracing::info!(
                    request_id = req.request_id,
                    planner,
                    nodes = path.n_nodes,
                    length_m = path.length,
                    plan_ms = path.plan_time * 1e3,
                    "planned"
                );
            } else {
                let reason = path.reason.as_str();
                // A malformed request is the requester's bug: count it in the heartbeat. A valid
                // request without a path (blocked, timed out) is an answer, not an error.
                if reason.starts_with("invalid:") {
                    ctx.report_error(&anyhow!("request {}: {reason}", req.request_id));
                } else {
                    tracing::warn!(request_id = req.request_id, planner, reason, "no path");
                }
            }
            paths.send_at(path, common.stamp_for(req.header.stamp_ns))?;
        }
        Ok(Flow::Continue)
    })
}
