//! The pictures of `srs navigate`: the plan with its boxes and the snake over time, and the
//! bending angles.

use crate::{Panel, Series, angles_panel, svg};
use anyhow::{Result, bail};
use srs_msgs::{MocapFrame, Path, SnakeState};
use srs_planner::geometry::Footprint;
use srs_scenario::Scenario;

/// `navigate.svg` (arena, obstacles, boxes, plan, body outlines every 2 s, centroid track) and
/// `angles.svg`: each file name with its SVG, or why it could not be drawn. `boxes` are the
/// planned boxes, `reached` whether the run reached the goal.
pub fn pictures(
    sc: &Scenario,
    path: &Path,
    boxes: &[Footprint],
    reached: bool,
    states: &[SnakeState],
    mocap: &[&MocapFrame],
) -> Result<[(&'static str, Result<String>); 2]> {
    // The picture: arena, obstacles, boxes, plan, body outlines every 2 s, centroid track.
    let Some(arena) = sc.arena.as_ref() else {
        bail!("scenario without an arena");
    };
    let mut series = vec![
        Series::line(
            "",
            vec![
                (arena.min[0], arena.min[1]),
                (arena.max[0], arena.min[1]),
                (arena.max[0], arena.max[1]),
                (arena.min[0], arena.max[1]),
                (arena.min[0], arena.min[1]),
            ],
        )
        .with_color((0, 0, 0)),
    ];
    for (k, b) in boxes.iter().enumerate() {
        let mut o: Vec<(f64, f64)> = b.outline(12).iter().map(|p| (p[0], p[1])).collect();
        if let Some(f) = o.first().copied() {
            o.push(f);
        }
        series.push(
            Series::dashed(if k == 0 { "bounding boxes" } else { "" }, o)
                .with_color((255, 150, 40)),
        );
    }
    series.push(
        Series::line(
            "planned path",
            path.nodes().iter().map(|n| (n.pose.x, n.pose.y)).collect(),
        )
        .with_color((214, 39, 40)),
    );
    let mut next_outline = f64::NEG_INFINITY;
    let mut first = true;
    for m in mocap {
        let t = secs(m.header.stamp_ns);
        if t >= next_outline {
            next_outline = t + 2.0;
            series.push(
                Series::line(
                    if first { "body every 2 s" } else { "" },
                    m.markers().iter().map(|p| (p[0], p[1])).collect(),
                )
                .with_color((31, 119, 180)),
            );
            first = false;
        }
    }
    let track: Vec<(f64, f64)> = mocap
        .iter()
        .map(|m| {
            let mk = m.markers();
            let n = mk.len().max(1) as f64;
            (
                mk.iter().map(|p| p[0]).sum::<f64>() / n,
                mk.iter().map(|p| p[1]).sum::<f64>() / n,
            )
        })
        .collect();
    series.push(Series::line("centroid", track).with_color((44, 160, 44)));
    let circles = sc
        .obstacle_list()
        .iter()
        .map(|o| (o.center[0], o.center[1], o.radius()))
        .collect();
    let plan_panel = Panel {
        title: format!(
            "{}: plan, boxes and the snake (reached: {})",
            sc.name,
            if reached { "yes" } else { "no" }
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series,
        circles,
        equal_aspect: true,
        ..Default::default()
    };
    let angle_panel = angles_panel(4, |i| {
        states
            .iter()
            .map(|s| (secs(s.header.stamp_ns), s.angle[i]))
            .collect()
    });
    Ok([
        ("navigate.svg", svg((1000, 800), 1, 1, &[plan_panel])),
        ("angles.svg", svg((1200, 400), 1, 1, &[angle_panel])),
    ])
}

/// Header stamps are ns; the pictures' time axis is s.
fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_msgs::{PathNode, Pose};

    fn fig10a() -> Scenario {
        Scenario::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/fig10a.toml"
        )))
        .unwrap()
    }

    #[test]
    fn draws_the_plan_the_body_and_the_angles() {
        let nodes: Vec<PathNode> = (0..=2)
            .map(|i| PathNode {
                pose: Pose::new(0.5 + i as f64, 0.6, 0.0),
                t: 5.0 * i as f64,
                alpha: 0.0,
                w_left: 0.1,
                w_right: 0.1,
            })
            .collect();
        let path = Path::new(0, 1, &nodes).unwrap();
        let frames: Vec<MocapFrame> = (0..5)
            .map(|k| {
                let x = 0.5 + 0.2 * k as f64;
                let mut m = MocapFrame::new(0, &[[x, 0.6], [x + 0.1, 0.6]]).unwrap();
                m.header.stamp_ns = k * 1_000_000_000;
                m
            })
            .collect();
        let mocap: Vec<&MocapFrame> = frames.iter().collect();
        let states: Vec<SnakeState> = (0..5)
            .map(|k| {
                let mut s = SnakeState::new(0, 4).unwrap();
                s.header.stamp_ns = k * 1_000_000_000;
                s
            })
            .collect();
        let sc = fig10a();
        let [(plan_name, plan), (angles_name, angles)] =
            pictures(&sc, &path, &[], true, &states, &mocap).unwrap();
        assert_eq!((plan_name, angles_name), ("navigate.svg", "angles.svg"));
        let plan = plan.unwrap();
        for label in [
            &format!("{}: plan, boxes and the snake (reached: yes)", sc.name)[..],
            "x (m)",
            "y (m)",
            "\nplanned path\n",
            "\nbody every 2 s\n",
            "\ncentroid\n",
        ] {
            assert!(plan.contains(label), "{label}");
        }
        let angles = angles.unwrap();
        for label in ["bending angles", "t (s)", "\nmodule 1\n", "\nmodule 4\n"] {
            assert!(angles.contains(label), "{label}");
        }
    }
}
