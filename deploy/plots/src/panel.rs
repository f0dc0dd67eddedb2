//! SVG figures for the commands that reproduce the paper's plots: panels of lines and points,
//! optionally with equal axes (paths in the plane), marker lines and circles (obstacles).

use anyhow::{Result, anyhow};
use plotters::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
}

#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// RGB; `None` takes the next palette colour.
    pub color: Option<(u8, u8, u8)>,
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            style: Style::Line,
            color: None,
        }
    }
    /// The same colour for every series of one kind (boxes, outlines).
    pub fn with_color(mut self, rgb: (u8, u8, u8)) -> Self {
        self.color = Some(rgb);
        self
    }
    pub fn dashed(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            style: Style::Dashed,
            ..Self::line(name, points)
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    /// Vertical marker lines at these x.
    pub vlines: Vec<f64>,
    /// Filled circles (x, y, r), e.g. obstacles.
    pub circles: Vec<(f64, f64, f64)>,
    /// Same scale on both axes (paths in the plane).
    pub equal_aspect: bool,
    /// Fixed ranges instead of the data's.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
}

/// Line colours, in order (matplotlib's tab10).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(0, 0, 0),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
];

fn bounds(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut take = |x: f64, y: f64| {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    };
    for s in &panel.series {
        for &(x, y) in &s.points {
            take(x, y);
        }
    }
    for &(x, y, r) in &panel.circles {
        take(x - r, y - r);
        take(x + r, y + r);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        let d = ((b - a) * 0.05).max(1e-6);
        (a - d, b + d)
    };
    (pad(x0, x1), pad(y0, y1))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let ((mut x0, mut x1), (mut y0, mut y1)) = bounds(panel);
    if let Some(r) = panel.x_range {
        (x0, x1) = r;
    }
    if let Some(r) = panel.y_range {
        (y0, y1) = r;
    }
    if panel.equal_aspect {
        let (w, h) = area.dim_in_pixel();
        let (pw, ph) = (
            w.saturating_sub(90).max(1) as f64,
            h.saturating_sub(80).max(1) as f64,
        );
        let scale = ((x1 - x0) / pw).max((y1 - y0) / ph);
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        (x0, x1) = (cx - scale * pw / 2.0, cx + scale * pw / 2.0);
        (y0, y1) = (cy - scale * ph / 2.0, cy + scale * ph / 2.0);
    }
    let err = |e: &dyn std::fmt::Display| anyhow!("drawing {:?}: {e}", panel.title);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;
    for &(x, y, r) in &panel.circles {
        let pts: Vec<(f64, f64)> = (0..=48)
            .map(|k| {
                let a = k as f64 / 48.0 * std::f64::consts::TAU;
                (x + r * a.cos(), y + r * a.sin())
            })
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                pts,
                RGBColor(120, 120, 120).mix(0.6).filled(),
            )))
            .map_err(|e| err(&e))?;
    }
    for &v in &panel.vlines {
        chart
            .draw_series(LineSeries::new(
                vec![(v, y0), (v, y1)],
                RGBColor(227, 119, 194).stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
    }
    for (k, s) in panel.series.iter().enumerate() {
        let color = s
            .color
            .map_or(PALETTE[k % PALETTE.len()], |(r, g, b)| RGBColor(r, g, b));
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let anno = match s.style {
            Style::Line => chart.draw_series(LineSeries::new(pts, color.stroke_width(2))),
            Style::Dashed => {
                chart.draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(2)))
            }
        }
        .map_err(|e| err(&e))?;
        if !s.name.is_empty() {
            anno.label(&s.name).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        }
    }
    if panel.series.iter().any(|s| !s.name.is_empty()) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

/// The "bending angles" panel: one line per module, `angles(i)` the (t, angle) of module i.
pub fn angles_panel(modules: usize, angles: impl Fn(usize) -> Vec<(f64, f64)>) -> Panel {
    Panel {
        title: "bending angles".into(),
        x_label: "t (s)".into(),
        y_label: "angle (rad)".into(),
        series: (0..modules)
            .map(|i| Series::line(format!("module {}", i + 1), angles(i)))
            .collect(),
        ..Default::default()
    }
}

/// The SVG of `panels` in a grid of `rows` × `cols`.
pub fn svg(size: (u32, u32), rows: usize, cols: usize, panels: &[Panel]) -> Result<String> {
    // A closure, not `draw_panel` itself: `svg_grid` needs it for every backend lifetime.
    #[allow(clippy::redundant_closure)]
    svg_grid(size, rows, cols, panels, |a, p| draw_panel(a, p))
}

/// An SVG of `items` drawn by `draw`, one per cell of a `rows` × `cols` grid, drawn in memory.
pub fn svg_grid<T>(
    size: (u32, u32),
    rows: usize,
    cols: usize,
    items: &[T],
    draw: impl for<'a> Fn(&DrawingArea<SVGBackend<'a>, plotters::coord::Shift>, &T) -> Result<()>,
) -> Result<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let areas = root.split_evenly((rows.max(1), cols.max(1)));
        for (area, item) in areas.iter().zip(items) {
            draw(area, item)?;
        }
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_two_panel_svg() {
        let panels = [
            Panel {
                title: "path".into(),
                x_label: "x (m)".into(),
                series: vec![Series::line("a", vec![(0.0, 0.0), (1.0, 0.5)])],
                circles: vec![(0.5, 0.5, 0.1)],
                equal_aspect: true,
                ..Default::default()
            },
            Panel {
                title: "angles".into(),
                y_label: "angle (rad)".into(),
                series: vec![Series::dashed(
                    "b",
                    vec![(0.0, 1.0), (2.0, f64::NAN), (3.0, 0.0)],
                )],
                vlines: vec![1.5],
                ..Default::default()
            },
        ];
        let text = svg((800, 400), 1, 2, &panels).unwrap();
        assert!(text.starts_with("<svg"));
        for label in [
            "path",
            "angles",
            "x (m)",
            "angle (rad)",
            ">\na\n<",
            ">\nb\n<",
        ] {
            assert!(text.contains(label), "{label}");
        }
    }
}
