//! Plan one scenario and write its SVG: `cargo run -p srs-planner --example draw -- SCENARIO OUT.svg
//! [astar|paper] [K TRIAL]` (K, TRIAL pick a fig7 study field).

use srs_planner::{Problem, planner_by_name, svg};
use srs_scenario::{Obstacles, Scenario, fig7_field};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(path), Some(out)) = (args.first(), args.get(1)) else {
        return Err("usage: draw SCENARIO OUT.svg [astar|paper] [K TRIAL]".into());
    };
    let name = args.get(2).map_or("astar", String::as_str);
    let s = Scenario::load(path)?;
    let mut problem = Problem::from_scenario(&s)?;
    if let (Some(Obstacles::Grid(g)), Some(k), Some(t)) = (&s.obstacles, args.get(3), args.get(4)) {
        let seed = s.study.map_or(0, |st| st.seed);
        let field = fig7_field(g, seed, k.parse()?, t.parse()?)?;
        problem = problem.with_obstacles(&field.obstacles(g.diameter))?;
    }
    let planner = planner_by_name(name).ok_or("unknown planner")?;
    let plan = planner.plan(&problem);
    // Size of the jump where the trees met: length and heading change across the join.
    let join = plan.as_ref().ok().and_then(|p| {
        let i = p.segments.iter().position(|s| s.join)?;
        let (a, b) = (p.poses[i], p.poses[i + 1]);
        Some((
            a.distance(&b),
            srs_planner::wrap_angle(b.theta - a.theta).abs(),
        ))
    });
    match &plan {
        Ok(p) => println!(
            "{}: {} nodes, {:.3} m ({:.3} x Dubins), {} expansions, join {:.3} m {:.1} deg",
            p.planner,
            p.poses.len(),
            p.length,
            p.length / problem.dubins_lower_bound(),
            p.expansions,
            join.map_or(0.0, |(d, _)| d),
            join.map_or(0.0, |(_, h)| h.to_degrees()),
        ),
        Err(e) => println!("{name}: {e}"),
    }
    std::fs::write(out, svg::plan_svg(&problem, plan.as_ref().ok(), 900)?)?;
    Ok(())
}
