//! What `srs plan` says about a plan, as text or JSON: pure functions of the plan and its
//! problem.

use serde_json::json;
use srs_planner::{Plan, Problem};
use std::fmt::Write as _;
use std::path::Path;

/// What the summary reports about a plan, beyond the plan itself.
pub struct PlanSummary {
    pub plan_ms: f64,
    pub position_error: f64,
    pub heading_error: f64,
    pub lower_bound: f64,
}

fn ratio(length: f64, lower_bound: f64) -> Option<f64> {
    (lower_bound > 0.0).then(|| length / lower_bound)
}

/// The text summary of `srs plan`.
pub fn summary(name: &str, problem: &Problem, plan: &Plan, s: &PlanSummary, out: &Path) -> String {
    let joins = plan.segments.iter().filter(|g| g.join).count();
    let mut t = String::new();
    let _ = writeln!(t, "scenario    {name}");
    let _ = writeln!(t, "planner     {}", plan.planner);
    let _ = writeln!(
        t,
        "nodes       {} ({} primitives + {joins} joining segment)",
        plan.poses.len(),
        plan.segments.len() - joins
    );
    let _ = writeln!(
        t,
        "length      {:.3} m, {:.1} s at {} m/s",
        plan.length,
        plan.times.last().copied().unwrap_or(0.0),
        problem.robot.speed
    );
    let _ = writeln!(t, "plan time   {:.3} ms", s.plan_ms);
    let _ = writeln!(t, "expansions  {}", plan.expansions);
    let _ = writeln!(
        t,
        "end error   {:.4} m (tolerance {}), {:.2} deg (tolerance {:.2})",
        s.position_error,
        problem.position_tolerance,
        s.heading_error.to_degrees(),
        problem.heading_tolerance.to_degrees()
    );
    let _ = writeln!(
        t,
        "dubins      {:.3} m lower bound; length ratio {}",
        s.lower_bound,
        ratio(plan.length, s.lower_bound).map_or("-".into(), |r| format!("{r:.3}"))
    );
    let _ = writeln!(t, "svg         {}", out.display());
    t
}

/// The JSON of `srs plan --json`: the summary and every node.
pub fn to_json(name: &str, plan: &Plan, s: &PlanSummary, out: &Path) -> serde_json::Value {
    // Node i carries the segment from it to node i+1 (none on the last), as in the path message.
    let nodes: Vec<_> = plan
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut n = json!({"x_m": p.x, "y_m": p.y, "theta_rad": p.theta, "t_s": plan.times[i]});
            if let Some(g) = plan.segments.get(i) {
                n["segment"] = json!({"alpha_rad": g.alpha, "duration_s": g.duration,
                    "length_m": g.length, "w_left_m": g.w_left, "w_right_m": g.w_right,
                    "join": g.join});
            }
            n
        })
        .collect();
    json!({
        "scenario": name,
        "planner": plan.planner,
        "ok": true,
        "n_nodes": plan.poses.len(),
        "length_m": plan.length,
        "plan_time_ms": s.plan_ms,
        "expansions": plan.expansions,
        "end_error": {"position_m": s.position_error, "heading_rad": s.heading_error},
        "dubins_lower_bound_m": s.lower_bound,
        "length_ratio": ratio(plan.length, s.lower_bound),
        "svg": out.display().to_string(),
        "nodes": nodes,
    })
}
