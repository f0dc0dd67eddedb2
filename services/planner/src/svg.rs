//! SVG drawings (plotters): one plan (arena, obstacles, every bounding box, the centroid path,
//! start and goal arrows) and the study in the style of paper Fig. 8 (success rate and plan time
//! against the number of obstacles). Both return the SVG text; the caller writes the file.

use plotters::prelude::*;
use thiserror::Error;

use crate::geometry::{Footprint, Pose, step_pose};
use crate::plan::{Plan, Problem};
use crate::study::Report;

#[derive(Debug, Error)]
#[error("svg: {0}")]
pub struct SvgError(String);

fn err<E: std::fmt::Display>(e: E) -> SvgError {
    SvgError(e.to_string())
}

const PALETTE: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Draw a request and, if given, its plan. `width` is the image width in pixels.
pub fn plan_svg(problem: &Problem, plan: Option<&Plan>, width: u32) -> Result<String, SvgError> {
    let a = problem.world.arena;
    let (w, h) = (a.max[0] - a.min[0], a.max[1] - a.min[1]);
    let width = width.clamp(200, 4000);
    let plot_w = f64::from(width) - 70.0;
    let height = ((plot_w * h / w) + 70.0).clamp(150.0, 4000.0) as u32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let title = match plan {
            Some(p) => format!(
                "{}: {} nodes, {:.2} m, {} expansions",
                p.planner,
                p.poses.len(),
                p.length,
                p.expansions
            ),
            None => "no plan".to_string(),
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d(a.min[0]..a.max[0], a.min[1]..a.max[1])
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .light_line_style(WHITE)
            .draw()
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(a.min[0], a.min[1]), (a.max[0], a.max[1])],
                BLACK.stroke_width(2),
            )))
            .map_err(err)?;
        // Obstacles at true scale (a plotters Circle has a pixel radius).
        chart
            .draw_series(problem.world.circles.iter().map(|c| {
                let pts: Vec<(f64, f64)> = (0..64)
                    .map(|i| {
                        let t = std::f64::consts::TAU * f64::from(i) / 64.0;
                        (c[0] + c[2] * t.cos(), c[1] + c[2] * t.sin())
                    })
                    .collect();
                Polygon::new(pts, RGBColor(120, 120, 120).filled())
            }))
            .map_err(err)?;
        if let Some(p) = plan {
            let boxes: Vec<Footprint> = p.footprints();
            chart
                .draw_series(boxes.iter().map(|f| {
                    let pts: Vec<(f64, f64)> =
                        f.outline(12).into_iter().map(|q| (q[0], q[1])).collect();
                    PathElement::new(pts, RGBColor(230, 120, 20).stroke_width(1))
                }))
                .map_err(err)?;
            let mut line = Vec::new();
            for (i, s) in p.segments.iter().enumerate() {
                let a0 = p.poses[i];
                if s.join {
                    line.push((a0.x, a0.y));
                    continue;
                }
                for k in 0..8 {
                    let t = f64::from(k) / 8.0;
                    let q = step_pose(a0, s.alpha * t, s.length * t);
                    line.push((q.x, q.y));
                }
            }
            let e = p.end();
            line.push((e.x, e.y));
            chart
                .draw_series(LineSeries::new(line, PALETTE[0].stroke_width(2)))
                .map_err(err)?;
            chart
                .draw_series(
                    p.poses
                        .iter()
                        .map(|q| Circle::new((q.x, q.y), 2, PALETTE[0].filled())),
                )
                .map_err(err)?;
        }
        let arrow_len = 0.08 * w.max(h);
        for (pose, color) in [(problem.start, PALETTE[2]), (problem.goal, PALETTE[1])] {
            chart
                .draw_series(
                    arrow(pose, arrow_len)
                        .into_iter()
                        .map(|seg| PathElement::new(seg, color.stroke_width(3))),
                )
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(out)
}

fn arrow(p: Pose, len: f64) -> Vec<Vec<(f64, f64)>> {
    let (s, c) = p.theta.sin_cos();
    let tip = (p.x + len * c, p.y + len * s);
    let head = |da: f64| {
        let (s2, c2) = (p.theta + std::f64::consts::PI + da).sin_cos();
        (tip.0 + 0.35 * len * c2, tip.1 + 0.35 * len * s2)
    };
    vec![vec![(p.x, p.y), tip], vec![head(0.45), tip, head(-0.45)]]
}

/// Paper Fig. 8: success rate (left) and median plan time (right) against the obstacle count, one
/// line per report.
pub fn study_svg(reports: &[Report]) -> Result<String, SvgError> {
    let kmax = reports
        .iter()
        .flat_map(|r| r.rows.iter().map(|row| row.count))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    // Log time axis: the planners differ by an order of magnitude or more.
    let times = || {
        reports
            .iter()
            .flat_map(|r| r.rows.iter().map(|row| row.median_ms))
            .filter(|v| v.is_finite() && *v > 0.0)
    };
    let tmax = times().fold(1e-3, f64::max) * 2.0;
    let tmin = times().fold(f64::INFINITY, f64::min).min(tmax / 4.0) / 2.0;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (1000, 420)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (left, right) = root.split_horizontally(500);
        let mut c1 = ChartBuilder::on(&left)
            .caption("success rate", ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..kmax + 1.0, 0.0..105.0)
            .map_err(err)?;
        c1.configure_mesh()
            .x_desc("number of obstacles")
            .y_desc("success [%]")
            .draw()
            .map_err(err)?;
        let mut c2 = ChartBuilder::on(&right)
            .caption("median plan time (log scale)", ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..kmax + 1.0, (tmin..tmax).log_scale())
            .map_err(err)?;
        c2.configure_mesh()
            .x_desc("number of obstacles")
            .y_desc("time [ms]")
            .draw()
            .map_err(err)?;
        for (i, r) in reports.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let succ: Vec<(f64, f64)> = r
                .rows
                .iter()
                .map(|row| (row.count as f64, 100.0 * row.success_rate))
                .collect();
            c1.draw_series(LineSeries::new(succ.clone(), color.stroke_width(2)))
                .map_err(err)?
                .label(r.planner)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            c1.draw_series(succ.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(err)?;
            let time: Vec<(f64, f64)> = r
                .rows
                .iter()
                .filter(|row| row.median_ms.is_finite() && row.median_ms > 0.0)
                .map(|row| (row.count as f64, row.median_ms))
                .collect();
            c2.draw_series(LineSeries::new(time.clone(), color.stroke_width(2)))
                .map_err(err)?
                .label(r.planner)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
            c2.draw_series(time.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                .map_err(err)?;
        }
        c1.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerLeft)
            .draw()
            .map_err(err)?;
        c2.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperMiddle)
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(out)
}
