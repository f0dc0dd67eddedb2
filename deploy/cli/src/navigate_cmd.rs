//! `srs navigate SCENARIO`: the closed loop of paper §5.3 in the simulator, as real processes.
//!
//! The run and its score are `srs_harness::navigate`; this command parses, shows the progress,
//! prints the summary and writes the planned path with its boxes, the body outline over time,
//! the bending angles and the summary.

use crate::outcome::{Outcome, positive};
use anyhow::{Context, Result, bail};
use clap::Args;
use srs_harness::navigate::{
    self, Asked, Ending, Observer, Producers, RunSpec, Summary, files, report,
};
use srs_harness::recording;
use srs_msgs::{MocapFrame, Path, Steering};
use srs_scenario::Scenario;
use srs_supervisor::{Pipeline, Supervision};
use std::fmt::Write as _;
use std::path::{Path as FsPath, PathBuf};

#[derive(Debug, Clone, Args)]
pub struct NavArgs {
    /// Scenario with arena, start, goal, robot and obstacles (e.g. deploy/scenarios/fig10a.toml).
    pub scenario: PathBuf,
    /// Output directory (default out/navigate-<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Sim seconds per wall second (1 = real time).
    #[arg(long, default_value_t = 1.0, value_parser = positive, allow_negative_numbers = true)]
    pub speed: f64,
    /// Limit the change of the steering offset, per second (the paper's overshoot remedy).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub phi_rate_limit: Option<f64>,
    /// Pipeline file (default deploy/pipelines/navigate.toml of this checkout).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Run the tracker role as this implementation of the pipeline (e.g. `python`, its
    /// `[role.alternatives.python]`).
    #[arg(long)]
    pub tracker: Option<String>,
    /// Give up this many sim seconds after the plan arrived (default: 3 × the planned time + 30 s).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub timeout: Option<f64>,
    /// Box sides from a table written by `srs calibrate` (×1.5, the paper's safety factor).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Record nothing (by default every topic goes to <out>/run.mcap; see `srs info`).
    #[arg(long)]
    pub no_record: bool,
    /// Replaces the pipeline's `[supervision]` (`srs chaos` sets the limits its plan needs).
    #[arg(skip)]
    pub supervision: Option<Supervision>,
}

/// The exit code and reason when the run did not do what was asked.
pub fn outcome_of(s: &Summary) -> Option<Outcome> {
    let reason = s.failure.clone()?;
    Some(match s.outcome {
        "timed_out" => Outcome::timed_out(reason),
        "interrupted" => Outcome::interrupted(reason),
        _ => Outcome::missed(reason),
    })
}

pub fn run(a: &NavArgs) -> Result<()> {
    let summary = run_with(a, &mut ())?;
    match outcome_of(&summary) {
        Some(o) => Err(o.into()),
        None => Ok(()),
    }
}

/// The scenario of a run, with its box sides from `--calibration` when given.
pub fn scenario(a: &NavArgs) -> Result<Scenario> {
    srs_harness::navigate::calibration::load_scenario(&a.scenario, a.calibration.as_deref())
}

/// The output directory of a run.
pub fn out_dir(a: &NavArgs) -> Result<PathBuf> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    Ok(a.out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("out/navigate-{}", sc.name))))
}

/// The pipeline of a run, with `srs chaos`'s supervision when it sets one.
/// The pipeline to run and who produces the topics the run watches, by the file's graph.
pub fn pipeline(a: &NavArgs) -> Result<(Pipeline, Producers)> {
    let path = pipeline_file(a);
    let mut pipeline = Pipeline::load(&path)?;
    if let Some(s) = &a.supervision {
        pipeline.supervision = s.clone();
    }
    if let Some(t) = &a.tracker {
        navigate::choose_implementation(&mut pipeline, "tracker", t)
            .with_context(|| format!("--tracker {t}"))?;
    }
    let producers = Producers::of_pipeline(&pipeline)
        .with_context(|| format!("pipeline {}", path.display()))?;
    Ok((pipeline, producers))
}

fn pipeline_file(a: &NavArgs) -> PathBuf {
    a.pipeline
        .clone()
        .unwrap_or_else(|| crate::repo_file("deploy/pipelines/navigate.toml"))
}

/// What the terminal shows while the run goes: the banner, the plan, a progress bar.
struct Progress<'a> {
    scenario: &'a str,
    speed: f64,
    out: &'a FsPath,
    bar: Option<indicatif::ProgressBar>,
}

impl Observer for Progress<'_> {
    fn launched(&mut self, prefix: &str) {
        println!(
            "srs navigate: {} (prefix {prefix}, sim speed {}×), output in {}",
            self.scenario,
            self.speed,
            self.out.display()
        );
    }
    fn safe_state(&mut self) {
        eprintln!("the supervisor reached a safe state; stopping");
    }
    fn planning(&mut self, planner: &str) {
        eprintln!("all roles ready; planning with {planner}");
    }
    fn path(&mut self, p: &Path) {
        let planned = p.nodes().last().map_or(0.0, |n| n.t);
        eprintln!(
            "path: {} nodes, {:.2} m, {:.1} s planned, planned in {:.2} ms",
            p.n_nodes,
            p.length,
            planned,
            p.plan_time * 1e3
        );
        let b = indicatif::ProgressBar::new(u64::from(p.n_nodes.saturating_sub(1)));
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] waypoint {pos}/{len} {elapsed}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        self.bar = Some(b);
    }
    fn steering(&mut self, s: &Steering) {
        if let Some(b) = &self.bar {
            b.set_position(u64::from(s.waypoint));
            b.set_message(format!("phi {:+.2} xtrack {:.3} m", s.phi, s.cross_track));
        }
    }
    fn finished(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// One navigation run; `extra` watches it too (`srs chaos`'s fault injector).
pub fn run_with(a: &NavArgs, extra: &mut dyn Observer) -> Result<Summary> {
    let sc = scenario(a)?;
    let setup = sc
        .planning()
        .with_context(|| format!("scenario {} cannot be navigated", a.scenario.display()))?;
    let goal = *setup.goal;
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 50.0) {
        bail!("--speed {}: must be in (0, 50]", a.speed);
    }
    let out = out_dir(a)?;
    crate::outfile::create_dir(&out)?;
    let scenario_file = std::fs::canonicalize(&a.scenario)
        .with_context(|| format!("resolving {}", a.scenario.display()))?;
    let tracker_cfg = out.join("tracker.toml");
    let mut tcfg = String::new();
    if let Some(r) = a.phi_rate_limit {
        let _ = writeln!(tcfg, "phi_rate_limit = {r}");
    }
    crate::outfile::write(&tracker_cfg, tcfg)?;
    let tracker_config = std::fs::canonicalize(&tracker_cfg)
        .with_context(|| format!("resolving {}", tracker_cfg.display()))?;
    let (mut pipeline, producers) = pipeline(a)?;
    let recording = (!a.no_record).then(|| out.join(recording::RUN_FILE));
    if let Some(file) = &recording {
        recording::clear_run_files(file)?;
        let run = srs_runtime::this_command();
        let meta = recording::provenance(&pipeline, &pipeline_file(a), Some(&a.scenario), &run);
        recording::add_recorder(&mut pipeline, file, &meta)?;
    }
    let exe_dir = std::env::current_exe()?
        .parent()
        .map(PathBuf::from)
        .unwrap_or_default();
    let mut progress = Progress {
        scenario: &sc.name,
        speed: a.speed,
        out: &out,
        bar: None,
    };
    let spec = RunSpec {
        scenario: &sc,
        scenario_file,
        producers,
        pipeline,
        speed: a.speed,
        timeout: a.timeout,
        tracker_config,
        bin_dirs: vec![exe_dir],
    };
    let ran = navigate::run(spec, &mut (&mut progress, extra))?;
    if let Some(file) = &recording {
        print!("{}", recording::report(file));
    }
    if let Some(safe) = &ran.outcome.safe_state {
        println!("safe state: {} at {:.1} s", safe.message, safe.at_s);
    }
    let rec = ran.record?;
    if ran.outcome.restarts > 0 {
        println!(
            "note: {} role restart(s) during the run",
            ran.outcome.restarts
        );
    }
    let asked = Asked {
        phi_rate_limit: a.phi_rate_limit,
        calibration: a.calibration.as_ref().map(|c| c.display().to_string()),
    };
    let scored = navigate::score(&sc, &rec, &ran.outcome, &asked).map_err(|e| match e {
        Ending::Missed(r) => Outcome::missed(r).into(),
        Ending::TimedOut(r) => Outcome::timed_out(r).into(),
        Ending::Interrupted(r) => Outcome::interrupted(r).into(),
        Ending::Error(r) => anyhow::anyhow!(r),
    })?;
    // The summary first: a full disk below must not hide what the run did.
    print!("{}", report::summary_table(&scored.summary, &goal));
    let tracked: Vec<&MocapFrame> = scored.tracked.iter().map(|&i| &rec.mocap[i]).collect();
    // Every file is tried: one that does not fit (a quota, a full disk) does not cost the others.
    let mut failed: Vec<String> = Vec::new();
    let mut put = |name: &str, bytes: String| {
        if let Err(e) = crate::outfile::write(&out.join(name), bytes) {
            failed.push(format!("{e:#}"));
        }
    };
    let path = rec.path.as_ref().context("a scored run has a path")?;
    put(
        "summary.json",
        serde_json::to_string_pretty(&scored.summary)?,
    );
    put(
        "path.json",
        serde_json::to_string_pretty(&srs_msgs::Message::to_json(path))?,
    );
    put("outside.csv", files::outside_csv(&scored.outside));
    put("state.csv", files::state_csv(&rec.states));
    put("steering.csv", files::steering_csv(&rec.steering));
    put("body.csv", files::body_csv(tracked.iter().copied()));
    put("commands.csv", files::commands_csv(&rec.commands));
    let (boxes, reached) = (&scored.boxes, scored.summary.reached);
    let pictures = srs_plots::navigate::pictures(&sc, path, boxes, reached, &rec.states, &tracked)?;
    for (name, svg) in pictures {
        if let Err(e) = crate::outfile::write_svg(&out.join(name), svg) {
            failed.push(format!("{e:#}"));
        }
    }
    if !failed.is_empty() {
        bail!(
            "{} output file(s) not written: {}",
            failed.len(),
            failed.join("; ")
        );
    }
    println!("picture: {}", out.join("navigate.svg").display());
    Ok(scored.summary)
}
