//! `latency.svg`: the load test's charts (computed by `srs_harness::loadtest::charts`) drawn,
//! in a grid.

use crate::panel::PALETTE;
use anyhow::{Result, anyhow};
use plotters::prelude::*;

/// One series of a chart.
#[derive(Debug, Clone)]
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub dashed: bool,
}

/// One chart of `latency.svg`: log-log, latency in µs against `x_label`.
#[derive(Debug, Clone)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub lines: Vec<Line>,
    /// A horizontal marker line (the latency budget), µs, and its legend.
    pub hline: Option<f64>,
    pub hline_label: String,
    /// x is a quantile drawn as 1/(1−q) ("nines").
    pub nines: bool,
}

/// Where the data is not: latency rises to the right in every chart here.
fn legend_at(c: &Chart) -> SeriesLabelPosition {
    if c.nines {
        SeriesLabelPosition::LowerRight
    } else {
        SeriesLabelPosition::UpperLeft
    }
}

fn draw<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, c: &Chart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {:?}: {e}", c.title);
    let pts = || {
        c.lines
            .iter()
            .flat_map(|l| l.points.iter().copied())
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && x.is_finite() && y.is_finite())
    };
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in pts() {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
    }
    if let Some(h) = c.hline {
        y1 = y1.max(h * 1.5);
    }
    let (x0, x1) = (x0 / 1.2, x1 * 1.2);
    // Headroom above the data for the legend, which sits top left.
    let (y0, y1) = (y0 / 1.5, y1 * if c.nines { 1.5 } else { 12.0 });
    let mut chart = ChartBuilder::on(area)
        .caption(&c.title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(60)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(|e| err(&e))?;
    let nines = c.nines;
    let xfmt = move |v: &f64| {
        if nines {
            let q = 100.0 * (1.0 - 1.0 / v);
            format!(
                "p{}",
                format!("{q:.3}")
                    .trim_end_matches('0')
                    .trim_end_matches('.')
            )
        } else if *v >= 1e6 {
            // The mesh puts ticks at powers of ten: SI labels, not KiB.
            format!("{}M", v / 1e6)
        } else if *v >= 1e3 {
            format!("{}k", v / 1e3)
        } else {
            format!("{v:.0}")
        }
    };
    chart
        .configure_mesh()
        .x_desc(&c.x_label)
        .y_desc("latency, µs")
        .x_label_formatter(&xfmt)
        .y_label_formatter(&|v| format!("{v}"))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;
    if let Some(h) = c.hline {
        chart
            .draw_series(LineSeries::new(
                vec![(x0, h), (x1, h)],
                RGBColor(227, 119, 194).stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(&c.hline_label)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(227, 119, 194)));
    }
    for (k, l) in c.lines.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let p: Vec<(f64, f64)> = l
            .points
            .iter()
            .copied()
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .collect();
        let anno = if l.dashed {
            chart.draw_series(DashedLineSeries::new(
                p.clone(),
                6,
                4,
                color.stroke_width(2),
            ))
        } else {
            chart.draw_series(LineSeries::new(p.clone(), color.stroke_width(2)))
        }
        .map_err(|e| err(&e))?;
        anno.label(&l.name).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
        });
        chart
            .draw_series(p.iter().map(|&pt| Circle::new(pt, 3, color.filled())))
            .map_err(|e| err(&e))?;
    }
    chart
        .configure_series_labels()
        .position(legend_at(c))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

/// `latency.svg`: `charts` in a grid of two columns (one for a single chart).
pub fn svg(charts: &[Chart]) -> Result<String> {
    let n = charts.len().max(1);
    let cols = if n == 1 { 1 } else { 2 };
    let rows = n.div_ceil(cols);
    let size = (700 * cols as u32, 450 * rows as u32);
    // A closure, not `draw` itself: `svg_grid` needs it for every backend lifetime.
    #[allow(clippy::redundant_closure)]
    crate::svg_grid(size, rows, cols, charts, |a, c| draw(a, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(name: &str, dashed: bool) -> Line {
        Line {
            name: name.into(),
            points: vec![(1.0, 20.0), (2.0, 30.0), (4.0, 80.0)],
            dashed,
        }
    }

    #[test]
    fn draws_a_sweep_with_its_budget_and_a_spectrum() {
        let charts = [
            Chart {
                title: "end to end".into(),
                x_label: "snakes".into(),
                lines: vec![line("p50", false), line("p99 raw", true)],
                hline: Some(5_000.0),
                hline_label: "budget 5000 µs".into(),
                nines: false,
            },
            Chart {
                title: "spectrum".into(),
                x_label: "quantile".into(),
                lines: vec![line("step 1", false)],
                hline: None,
                hline_label: String::new(),
                nines: true,
            },
        ];
        let text = svg(&charts).unwrap();
        assert!(text.starts_with("<svg"));
        for label in [
            "end to end",
            "spectrum",
            "snakes",
            "quantile",
            "latency, µs",
            "\np50\n",
            "\np99 raw\n",
            "\nstep 1\n",
            "budget 5000 µs",
            "p50",
        ] {
            assert!(text.contains(label), "{label}");
        }
        assert!(svg(&[]).unwrap().starts_with("<svg"));
    }
}
