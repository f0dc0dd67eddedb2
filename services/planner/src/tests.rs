use std::time::Duration;

use srs_scenario::{Obstacle, Scenario, fig7_field};

use crate::study;
use crate::*;

const DEPLOY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/scenarios");

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!("{DEPLOY}/{name}.toml")).unwrap()
}

fn problem(name: &str) -> Problem {
    Problem::from_scenario(&scenario(name)).unwrap()
}

fn planners() -> Vec<Box<dyn Planner>> {
    PLANNER_NAMES
        .iter()
        .map(|n| planner_by_name(n).unwrap())
        .collect()
}

#[test]
fn experiment_scenarios_plan_and_verify() {
    for name in ["fig9", "fig10a", "fig10b"] {
        let p = problem(name);
        for planner in planners() {
            match planner.plan(&p) {
                Ok(plan) => {
                    plan.verify(&p)
                        .unwrap_or_else(|e| panic!("{name} {}: {e}", planner.name()));
                    assert_eq!(plan.planner, planner.name());
                    assert!(plan.length >= p.dubins_lower_bound() - p.position_tolerance - 1e-9);
                    assert_eq!(plan.times.len(), plan.poses.len());
                    assert_eq!(plan.segments.iter().filter(|s| s.join).count(), 1);
                }
                // The greedy paper planner is not complete (its newest nodes can miss each other).
                Err(e) if planner.name() == "paper" => {
                    assert!(
                        matches!(e, PlanError::Timeout { .. } | PlanError::NoPath { .. }),
                        "{e}"
                    );
                }
                Err(e) => panic!("{name} {}: {e}", planner.name()),
            }
        }
    }
}

#[test]
fn astar_is_near_the_dubins_bound_on_fig9() {
    let p = problem("fig9");
    let plan = AStarPlanner::default().plan(&p).unwrap();
    let ratio = plan.length / p.dubins_lower_bound();
    assert!(ratio < 1.15, "{ratio}");
}

#[test]
fn fig7_sample_is_solved_by_astar() {
    let s = scenario("fig7");
    let (base, _, diameter) = study::from_scenario(&s).unwrap();
    let Some(srs_scenario::Obstacles::Grid(grid)) = &s.obstacles else {
        unreachable!()
    };
    let astar = AStarPlanner::default();
    let bound = base.dubins_lower_bound();
    for k in [1, 4, 9, 13, 17, 18] {
        for trial in 0..3 {
            let field = fig7_field(grid, 7, k, trial).unwrap();
            let p = base.with_obstacles(&field.obstacles(diameter)).unwrap();
            let plan = astar
                .plan(&p)
                .unwrap_or_else(|e| panic!("k {k} trial {trial}: {e}"));
            plan.verify(&p).unwrap();
            assert!(plan.length / bound < 1.2, "k {k}: {}", plan.length / bound);
        }
    }
}

#[test]
fn plans_are_deterministic() {
    for name in ["fig9", "fig10b"] {
        let p = problem(name);
        for planner in planners() {
            match (planner.plan(&p), planner.plan(&p)) {
                (Ok(a), Ok(b)) => assert_eq!(a, b),
                (Err(a), Err(b)) => assert_eq!(a.reason(), b.reason()),
                (a, b) => panic!("{name}: {a:?} vs {b:?}"),
            }
        }
    }
}

#[test]
fn plan_headings_are_wrapped() {
    let mut p = problem("fig10b");
    p.start.theta += 4.0 * std::f64::consts::PI;
    let plan = AStarPlanner::default().plan(&p).unwrap();
    assert!(
        plan.poses
            .iter()
            .all(|q| q.theta > -std::f64::consts::PI && q.theta <= std::f64::consts::PI)
    );
    assert!(plan.poses[0].theta.abs() < 1e-9);
}

#[test]
fn plan_serialises_to_json() {
    let p = problem("fig10a");
    let plan = AStarPlanner::default().plan(&p).unwrap();
    let v: serde_json::Value = serde_json::to_value(&plan).unwrap();
    assert_eq!(v["planner"], "astar");
    assert_eq!(v["poses"].as_array().unwrap().len(), plan.poses.len());
    assert!(v["segments"][0]["w_left"].is_number());
}

#[test]
fn segments_carry_their_box_sides() {
    let p = problem("fig9");
    let plan = AStarPlanner::default().plan(&p).unwrap();
    for s in &plan.segments {
        let want = p.robot.box_sides(s.alpha);
        assert!((s.w_left - want.0).abs() < 1e-12 && (s.w_right - want.1).abs() < 1e-12);
        if !s.join {
            assert!((s.duration - p.robot.step).abs() < 1e-12);
        }
    }
}

fn with_obstacles(name: &str, obs: &[Obstacle]) -> Problem {
    problem(name).with_obstacles(obs).unwrap()
}

#[test]
fn start_and_goal_in_collision_are_refused() {
    let p = with_obstacles(
        "fig9",
        &[Obstacle {
            center: [0.65, 0.6],
            diameter: 0.2,
        }],
    );
    for planner in planners() {
        assert_eq!(planner.plan(&p).unwrap_err(), PlanError::StartInCollision);
    }
    let p = with_obstacles(
        "fig9",
        &[Obstacle {
            center: [4.3, 3.25],
            diameter: 0.2,
        }],
    );
    for planner in planners() {
        let e = planner.plan(&p).unwrap_err();
        assert_eq!(e, PlanError::GoalInCollision);
        assert_eq!(e.reason(), "goal_in_collision");
    }
    // The body at the start pokes through the wall.
    let mut p = problem("fig9");
    p.start = Pose::new(0.05, 1.0, std::f64::consts::FRAC_PI_2);
    assert_eq!(
        AStarPlanner::default().plan(&p).unwrap_err(),
        PlanError::StartInCollision
    );
}

#[test]
fn enclosed_goal_fails_cleanly() {
    // A ring of obstacles around the fig9 goal.
    let ring: Vec<Obstacle> = (0..16)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / 16.0;
            Obstacle {
                center: [4.3 + 0.45 * a.cos(), 3.2 + 0.45 * a.sin()],
                diameter: 0.2,
            }
        })
        .collect();
    let p = with_obstacles("fig9", &ring);
    let e = AStarPlanner::new(AStarConfig {
        max_expansions: 3000,
        ..Default::default()
    })
    .plan(&p)
    .unwrap_err();
    assert!(
        matches!(e, PlanError::NoPath { .. } | PlanError::Timeout { .. }),
        "{e}"
    );
    let e = PaperPlanner::new(PaperConfig {
        max_expansions: 3000,
        ..Default::default()
    })
    .plan(&p)
    .unwrap_err();
    assert!(
        matches!(e, PlanError::NoPath { .. } | PlanError::Timeout { .. }),
        "{e}"
    );
}

#[test]
fn exhausted_search_is_no_path() {
    // A wall of overlapping circles cuts the arena in two: the lattice on the start side is
    // finite, so the search ends with NoPath (a coarse lattice keeps the test fast).
    let mut p = problem("fig7");
    p.world.arena = srs_scenario::Arena {
        min: [-0.5, -0.5],
        max: [2.5, 1.5],
    };
    p.world.circles = (0..11)
        .map(|i| [1.0, -0.5 + 0.2 * f64::from(i), 0.12])
        .collect();
    let coarse = AStarPlanner::new(AStarConfig {
        xy_cell: 1.0,
        heading_cell: 2.0,
        ..Default::default()
    });
    let e = coarse.plan(&p).unwrap_err();
    assert!(matches!(e, PlanError::NoPath { .. }), "{e}");
}

#[test]
fn wall_clock_limit_times_out() {
    let mut p = problem("fig9");
    p.time_limit = Some(Duration::ZERO);
    let e = AStarPlanner::default().plan(&p).unwrap_err();
    assert_eq!(e.reason(), "timeout");
}

#[test]
fn too_long_a_path_is_refused() {
    // 0.01 m per step over 3.7 m needs more than 256 nodes.
    let mut p = problem("fig10b");
    p.robot.speed = 0.012;
    p.robot.alpha_max = 0.015_707_963_267_948_967;
    p.world.circles.clear();
    let e = AStarPlanner::default().plan(&p).unwrap_err();
    assert!(matches!(e, PlanError::TooManyNodes { max: 256, .. }), "{e}");
}

#[test]
fn bad_requests_are_errors() {
    let base = problem("fig9");
    let many = vec![
        Obstacle {
            center: [1.0, 1.0],
            diameter: 0.01
        };
        65
    ];
    assert!(matches!(
        base.with_obstacles(&many),
        Err(PlanError::Invalid(_))
    ));
    let s = scenario("fig9");
    let pl = s.planning().unwrap();
    let r = Problem::new(
        *pl.arena,
        &[],
        Pose::new(f64::NAN, 0.0, 0.0),
        Pose::new(1.0, 1.0, 0.0),
        0.1,
        0.1,
        pl.robot.clone(),
        None,
    );
    assert!(matches!(r, Err(PlanError::Invalid(_))));
    assert!(Problem::from_scenario(&scenario("ilc-straight")).is_err());
    let bad = AStarPlanner::new(AStarConfig {
        weight: 0.5,
        ..Default::default()
    });
    assert!(matches!(bad.plan(&base), Err(PlanError::Invalid(_))));
    assert!(planner_by_name("rrt").is_none());
}

#[test]
fn study_sample_and_svgs() {
    let s = scenario("fig7");
    let (base, fields, diameter) = study::from_scenario(&s).unwrap();
    assert_eq!(fields.len(), 1800);
    // Two fields per count keep the test fast; the bench runs all of them.
    let sample: Vec<_> = fields
        .chunks(100)
        .flat_map(|c| c.iter().take(2).cloned())
        .collect();
    let mut calls = 0;
    let report = study::run(
        &base,
        &sample,
        diameter,
        &AStarPlanner::default(),
        |done, total| {
            calls += 1;
            assert!(done <= total);
        },
    )
    .unwrap();
    assert_eq!(calls, sample.len());
    assert_eq!(report.rows.len(), 18);
    assert!(report.rows.iter().all(|r| r.trials == 2));
    let all = report.overall();
    assert_eq!(all.success_rate, 1.0);
    assert!(all.median_length_ratio.unwrap() < 1.15);
    assert!(report.table().contains("all"));
    assert_eq!(report.csv().lines().count(), sample.len() + 1);
    assert!(report.trials.iter().any(|t| t.trial == 1));

    let paper = study::run(
        &base,
        &sample[..6],
        diameter,
        &PaperPlanner::default(),
        |_, _| {},
    )
    .unwrap();
    let svg = svg::study_svg(&[report, paper]).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("astar") && svg.contains("paper"));

    let p = problem("fig9");
    let plan = AStarPlanner::default().plan(&p).unwrap();
    let svg = svg::plan_svg(&p, Some(&plan), 800).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<polyline").count() > plan.segments.len());
    assert!(svg::plan_svg(&p, None, 800).unwrap().starts_with("<svg"));
}

#[test]
fn study_runs_on_json_fields() {
    let s = scenario("fig7");
    let (base, fields, diameter) = study::from_scenario(&s).unwrap();
    let picked: Vec<_> = fields.iter().step_by(450).cloned().collect();
    let text = srs_scenario::fields_to_json(&picked);
    let parsed = srs_scenario::fields_from_json(&text).unwrap();
    let report = study::run(
        &base,
        &parsed,
        diameter,
        &AStarPlanner::default(),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(report.trials.len(), 4);
    assert_eq!(report.overall().successes, 4);
    let again = study::run(
        &base,
        &picked,
        diameter,
        &AStarPlanner::default(),
        |_, _| {},
    )
    .unwrap();
    let lens = |r: &study::Report| r.trials.iter().map(|t| t.length).collect::<Vec<_>>();
    assert_eq!(lens(&report), lens(&again));
}

#[test]
fn quantiles() {
    assert_eq!(study::quantile(&[3.0, 1.0, 2.0], 0.5), 2.0);
    assert_eq!(study::quantile(&[1.0, 2.0, 3.0, 4.0], 0.95), 4.0);
    assert!(study::quantile(&[], 0.5).is_nan());
}

#[test]
fn calibrated_asymmetric_box_plans_verify() {
    // Paper Table 3 as a calibration table: asymmetric sides, so the backward tree must use the
    // sides of the forward segment it stands for; `verify` recomputes every box independently.
    let mut text = std::fs::read_to_string(format!("{DEPLOY}/fig9.toml")).unwrap();
    text = text
        .replace("speed = 0.12\n", "")
        .replace(
            "alpha_max = 0.15707963267948966            # 9 degrees per 1 s step\n",
            "",
        )
        .replace("box_width = 0.25\n", "")
        .replace("box_max_shift = 0.05\n", "");
    let rows = [
        (-0.3, 0.1471, 0.09, 0.055, -0.6727),
        (-0.2, 0.1489, 0.09, 0.06, -0.8445),
        (-0.1, 0.1696, 0.11, 0.08, -1.7707),
        (0.0, 0.1345, 0.1, 0.1, 4.467),
        (0.1, 0.1524, 0.08, 0.1, 1.8152),
        (0.2, 0.1082, 0.07, 0.1, 1.2532),
        (0.3, 0.1216, 0.06, 0.09, 0.7856),
    ];
    let mut table = String::new();
    for (o, v, l, r, rad) in rows {
        table.push_str(&format!(
            "[[robot.calibration]]\noffset = {o}\nspeed = {v}\nleft = {l}\nright = {r}\nradius = {rad}\n"
        ));
    }
    text = text.replacen("[[obstacle]]", &format!("{table}[[obstacle]]"), 1);
    let s = Scenario::from_toml_str(&text).unwrap();
    let robot = s.robot.as_ref().unwrap();
    assert!(matches!(robot.box_model, srs_scenario::BoxModel::Table(_)));
    assert!((robot.alpha_max.to_degrees() - 8.87).abs() < 0.01);
    let p = Problem::from_scenario(&s).unwrap();
    let plan = AStarPlanner::default().plan(&p).unwrap();
    plan.verify(&p).unwrap();
    assert!(
        plan.segments
            .iter()
            .any(|s| (s.w_left - s.w_right).abs() > 1e-3)
    );
}

mod random_requests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// Any request in the fig7 arena: a plan that verifies, or a typed error; never a panic.
        #[test]
        fn plans_verify_or_fail_cleanly(
            obs in prop::collection::vec((-0.5..2.5f64, -0.5..1.5f64, 0.02..0.4f64), 0..12),
            s in (-0.4..2.4f64, -0.4..1.4f64, -4.0..4.0f64),
            g in (-0.4..2.4f64, -0.4..1.4f64, -4.0..4.0f64),
        ) {
            let mut p = problem("fig7");
            p.start = Pose::new(s.0, s.1, s.2);
            p.goal = Pose::new(g.0, g.1, g.2);
            let obstacles: Vec<Obstacle> = obs
                .iter()
                .map(|&(x, y, d)| Obstacle { center: [x, y], diameter: d })
                .collect();
            let p = p.with_obstacles(&obstacles).unwrap();
            let astar = AStarPlanner::new(AStarConfig { max_expansions: 4000, ..Default::default() });
            let paper = PaperPlanner::new(PaperConfig { max_expansions: 2000, ..Default::default() });
            for planner in [&astar as &dyn Planner, &paper] {
                match planner.plan(&p) {
                    Ok(plan) => prop_assert!(plan.verify(&p).is_ok(), "{:?}", plan.verify(&p)),
                    Err(e) => prop_assert!(!e.reason().is_empty()),
                }
            }
        }
    }
}
