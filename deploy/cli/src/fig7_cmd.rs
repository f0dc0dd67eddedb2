//! `srs study fig7`: the planner study of paper Fig. 7-8. Per obstacle count, 100 seeded random
//! fields of the scenario's grid (or the fields of a JSON file); success rate, median and p95 plan
//! time, median path length over the obstacle-free Dubins bound. Writes CSV + SVG (Fig. 8 style).

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use srs_planner::PlannerKind;
use srs_planner::study;
use srs_scenario::{Obstacles, Scenario, fields_from_json};
use srs_studies::fig7_report::{failures, side_by_side, summary_csv};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Which {
    Astar,
    Paper,
    Both,
}

#[derive(Debug, Clone, Args)]
pub struct CmdArgs {
    #[arg(long, value_enum, default_value_t = Which::Both)]
    pub planner: Which,
    /// Obstacle fields as JSON: {"instances":[{"count":k,"centers":[[x,y],...]},...]} (default:
    /// the scenario's seeded fields, counts x trials_per_count).
    #[arg(long)]
    pub fields: Option<PathBuf>,
    /// Study scenario: arena, start, goal, robot, [obstacles] grid (diameter) and [study].
    #[arg(long, default_value = "deploy/scenarios/fig7.toml")]
    pub scenario: PathBuf,
    /// Output directory for the CSV files and the SVG.
    #[arg(long, default_value = "out/fig7")]
    pub out: PathBuf,
}

pub fn run(a: &CmdArgs) -> Result<()> {
    let scenario = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let (base, mut fields, diameter) = study::from_scenario(&scenario)
        .with_context(|| format!("scenario {} is not a study", a.scenario.display()))?;
    if let Some(path) = &a.fields {
        let text = srs_msgs::files::read_input(path, "fields")?;
        fields =
            fields_from_json(&text).with_context(|| format!("fields file {}", path.display()))?;
        if fields.is_empty() {
            bail!("fields file {}: instances is empty", path.display());
        }
    }
    let kinds: &[PlannerKind] = match a.planner {
        Which::Astar => &[PlannerKind::Astar],
        Which::Paper => &[PlannerKind::Paper],
        Which::Both => &[PlannerKind::Astar, PlannerKind::Paper],
    };
    let grid = match &scenario.obstacles {
        Some(Obstacles::Grid(g)) => g.slots().len(),
        _ => 0,
    };
    println!(
        "fig7 study: scenario {}, {} fields ({}), obstacle diameter {diameter} m, grid of {grid} slots, time limit {}",
        scenario.name,
        fields.len(),
        a.fields
            .as_ref()
            .map_or("seeded".to_string(), |p| format!("from {}", p.display())),
        base.time_limit
            .map_or("none".to_string(), |t| format!("{} s", t.as_secs_f64()))
    );

    let total = (fields.len() * kinds.len()) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:>6} [{bar:40}] {pos}/{len} plans ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut reports = Vec::new();
    let mut wall = Vec::new();
    for &kind in kinds {
        let name = kind.as_str();
        let planner = srs_planner::planner(kind);
        bar.set_message(name);
        let t0 = Instant::now();
        let report = study::run(&base, &fields, diameter, planner.as_ref(), |_, _| {
            bar.inc(1)
        })
        .with_context(|| format!("running the study with {name}"))?;
        wall.push(t0.elapsed().as_secs_f64());
        reports.push(report);
    }
    bar.finish_and_clear();

    for (r, w) in reports.iter().zip(&wall) {
        println!("\n{}", r.table());
        println!(
            "{}: {} plans in {w:.2} s; failures: {}",
            r.planner,
            r.trials.len(),
            failures(r)
        );
    }
    if reports.len() > 1 {
        println!("\n{}", side_by_side(&reports));
    }

    crate::outfile::create_dir(&a.out)?;
    let mut written = Vec::new();
    for r in &reports {
        let p = a.out.join(format!("fig7-{}-trials.csv", r.planner));
        crate::outfile::write(&p, r.csv())?;
        written.push(p);
    }
    let p = a.out.join("fig7-summary.csv");
    crate::outfile::write(&p, summary_csv(&reports))?;
    written.push(p);
    let p = a.out.join("fig7.svg");
    let svg = srs_planner::svg::study_svg(&reports)?;
    crate::outfile::write(&p, svg)?;
    written.push(p);
    for p in written {
        println!("wrote {}", p.display());
    }
    Ok(())
}
