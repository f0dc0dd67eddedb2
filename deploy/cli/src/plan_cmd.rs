//! `srs plan SCENARIO`: plan one scenario with either planner, print a summary (or JSON with every
//! node) and draw the plan: arena, obstacles, path, every bounding box, start and goal arrows.

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use serde_json::json;
use srs_planner::{Plan, PlannerKind, Problem, svg::plan_svg, wrap_angle};
use srs_scenario::Obstacles;
use srs_studies::plan_report::{self, PlanSummary};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The two planners of docs/algorithms.md#bidirectional-search.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PlannerName {
    Astar,
    Paper,
}

impl PlannerName {
    pub fn kind(self) -> PlannerKind {
        match self {
            PlannerName::Astar => PlannerKind::Astar,
            PlannerName::Paper => PlannerKind::Paper,
        }
    }
}

#[derive(Debug, Clone, Args)]
pub struct CmdArgs {
    /// Scenario file with arena, start, goal, robot and an [[obstacle]] list.
    pub scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = PlannerName::Astar)]
    pub planner: PlannerName,
    /// Print one JSON object (summary and every node) instead of the text summary.
    #[arg(long)]
    pub json: bool,
    /// SVG to write (default: out/plan-<scenario name>.svg).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Box sides from a table written by `srs calibrate` (×1.5, the paper's safety factor).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
}

pub fn run(a: &CmdArgs) -> Result<()> {
    let scenario =
        srs_harness::navigate::calibration::load_scenario(&a.scenario, a.calibration.as_deref())?;
    let problem = Problem::from_scenario(&scenario)
        .with_context(|| format!("scenario {} cannot be planned", a.scenario.display()))?;
    if matches!(scenario.obstacles, Some(Obstacles::Grid(_))) {
        eprintln!(
            "note: {} lists its obstacles as a study grid; planning without them (the study is `srs study fig7`)",
            a.scenario.display()
        );
    }
    let name = a.planner.kind().as_str();
    let planner = srs_planner::planner(a.planner.kind());
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("out/plan-{}.svg", scenario.name)));

    let t0 = Instant::now();
    let result = planner.plan(&problem);
    let plan_ms = t0.elapsed().as_secs_f64() * 1e3;

    // The request is drawn even without a plan: it shows what blocked the search.
    write_svg(&out, &problem, result.as_ref().ok())?;
    let plan = match result {
        Ok(p) => p,
        Err(e) => {
            if a.json {
                let v = json!({"scenario": scenario.name, "planner": name, "ok": false,
                               "reason": e.reason(), "message": e.to_string(),
                               "plan_time_ms": plan_ms, "svg": out.display().to_string()});
                emit(&format!("{v}\n"))?;
            }
            bail!(
                "{name} found no plan for {} ({}): {e}; the request is drawn in {}",
                scenario.name,
                e.reason(),
                out.display()
            );
        }
    };
    // An independent check of what the planner returned: a bad plan is a bug, say so loudly.
    plan.verify(&problem)
        .map_err(|e| anyhow::anyhow!("{name} returned a plan that fails verification: {e}"))?;

    let end = plan.end();
    let s = PlanSummary {
        plan_ms,
        position_error: end.distance(&problem.goal),
        heading_error: wrap_angle(end.theta - problem.goal.theta),
        lower_bound: problem.dubins_lower_bound(),
    };
    if a.json {
        emit(&format!(
            "{}\n",
            plan_report::to_json(&scenario.name, &plan, &s, &out)
        ))
    } else {
        emit(&plan_report::summary(
            &scenario.name,
            &problem,
            &plan,
            &s,
            &out,
        ))
    }
}

/// Writes to stdout; a reader that went away (`| head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e).context("writing to stdout"),
        _ => Ok(()),
    }
}

fn write_svg(out: &Path, problem: &Problem, plan: Option<&Plan>) -> Result<()> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::outfile::create_dir(dir)?;
    }
    let svg = plan_svg(problem, plan, 900)?;
    crate::outfile::write(out, svg)
}
