//! Full fig7 study (paper Fig. 7-8: counts 1..18 x 100 seeded fields) for both planners.
//! Run: `cargo bench -p srs-planner --bench fig7` (optionally `-- --scenario PATH --planner NAME`).

use std::time::Instant;

use srs_planner::study;
use srs_planner::{AStarConfig, AStarPlanner, Planner, PlannerKind, kind_by_name, planner};
use srs_scenario::Scenario;

fn main() {
    let mut scenario_path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/scenarios/fig7.toml"
    )
    .to_string();
    let mut names: Vec<String> = vec![
        PlannerKind::Astar.as_str().into(),
        PlannerKind::Paper.as_str().into(),
    ];
    let mut cfg = AStarConfig::default();
    let mut svg_out: Option<String> = None;
    let mut args = std::env::args().skip(1);
    let num = |v: Option<String>, d: f64| v.and_then(|s| s.parse().ok()).unwrap_or(d);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--scenario" => scenario_path = args.next().unwrap_or(scenario_path),
            "--planner" => names = args.next().map(|n| vec![n]).unwrap_or(names),
            "--svg" => svg_out = args.next(),
            // astar tuning, for exploring the defaults
            "--weight" => cfg.weight = num(args.next(), cfg.weight),
            "--slack" => cfg.slack = num(args.next(), cfg.slack),
            "--xy-cell" => cfg.xy_cell = num(args.next(), cfg.xy_cell),
            "--heading-cell" => cfg.heading_cell = num(args.next(), cfg.heading_cell),
            "--turn-penalty" => cfg.turn_penalty = num(args.next(), cfg.turn_penalty),
            "--join-penalty" => cfg.join_penalty = num(args.next(), cfg.join_penalty),
            _ => {} // cargo bench passes --bench
        }
    }
    let scenario = match Scenario::load(&scenario_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{scenario_path}: {e}");
            std::process::exit(2);
        }
    };
    let (base, fields, diameter) = match study::from_scenario(&scenario) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    println!("fig7 study: {} fields from {scenario_path}", fields.len());
    let mut reports = Vec::new();
    for name in names {
        let planner: Box<dyn Planner> = match kind_by_name(&name) {
            // the one planner the flags above tune
            Some(PlannerKind::Astar) => Box::new(AStarPlanner::new(cfg)),
            Some(kind) => planner(kind),
            None => {
                eprintln!("unknown planner {name}");
                std::process::exit(2);
            }
        };
        let t0 = Instant::now();
        let report = match study::run(&base, &fields, diameter, planner.as_ref(), |_, _| {}) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        println!("\n{}", report.table());
        let mut fails: Vec<(&str, usize)> = Vec::new();
        for t in &report.trials {
            if let Some(f) = t.failure {
                match fails.iter_mut().find(|(n, _)| *n == f) {
                    Some((_, c)) => *c += 1,
                    None => fails.push((f, 1)),
                }
            }
        }
        let exp: Vec<f64> = report.trials.iter().map(|t| t.expansions as f64).collect();
        println!(
            "{}: {} plans in {:.2} s; median expansions {:.0}; failures {:?}",
            planner.name(),
            report.trials.len(),
            t0.elapsed().as_secs_f64(),
            study::quantile(&exp, 0.5),
            fails
        );
        reports.push(report);
    }
    if let Some(path) = svg_out {
        match srs_planner::svg::study_svg(&reports).map(|s| std::fs::write(&path, s)) {
            Ok(Ok(())) => println!("wrote {path}"),
            Ok(Err(e)) => eprintln!("{path}: {e}"),
            Err(e) => eprintln!("{e}"),
        }
    }
}
