//! The charts of `latency.svg`: latency against snakes, against payload size, or the
//! percentile spectrum of each step.

use crate::plot::PALETTE;
use anyhow::{Result, anyhow};
use plotters::prelude::*;
use srs_harness::loadtest::goals::us;
use srs_harness::loadtest::{Report, Spec, StepResult, bytes};
use srs_loadgen::Percentiles;
use std::path::Path;

struct Line {
    name: String,
    points: Vec<(f64, f64)>,
    dashed: bool,
}

struct Chart {
    title: String,
    x_label: String,
    lines: Vec<Line>,
    hline: Option<f64>,
    /// x is a quantile drawn as 1/(1−q) ("nines").
    nines: bool,
}

impl Chart {
    /// Where the data is not: latency rises to the right in every chart here.
    fn legend_at(&self) -> SeriesLabelPosition {
        if self.nines {
            SeriesLabelPosition::LowerRight
        } else {
            SeriesLabelPosition::UpperLeft
        }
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
            .label(format!("budget {} µs", us(h)))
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
        .position(c.legend_at())
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

/// Latency percentiles against load: against snakes for a sweep, against payload size for a
/// payload series, else the percentile spectrum of each step.
fn charts(r: &Report) -> Vec<Chart> {
    let steps = &r.steps;
    let vary = |f: &dyn Fn(&Spec) -> u64| {
        let mut v: Vec<u64> = steps.iter().map(|s| f(&s.spec)).collect();
        v.sort_unstable();
        v.dedup();
        v.len() > 1
    };
    let by_snakes = r.settings.sweep || vary(&|s| u64::from(s.snakes));
    let by_payload = !by_snakes && vary(&|s| s.payload_bytes as u64);
    if !(by_snakes || by_payload) {
        return steps
            .iter()
            .filter_map(|s| {
                let p = s.pipeline.as_ref()?;
                let spec = |name: &str, pc: &Percentiles, dashed: bool| Line {
                    name: name.into(),
                    points: pc
                        .spectrum
                        .iter()
                        .filter(|[q, _]| *q > 0.0 && *q < 1.0)
                        .map(|[q, v]| (1.0 / (1.0 - q), *v))
                        .collect(),
                    dashed,
                };
                let mut lines = vec![spec("end to end", &p.end_to_end, false)];
                lines.extend(p.hops().into_iter().map(|(name, h)| spec(name, h, false)));
                if let Some(raw) = &s.raw {
                    lines.push(spec("raw iceoryx2 (from intended)", &raw.hop, true));
                    lines.push(spec(
                        "raw iceoryx2 (from published)",
                        &raw.hop_transport,
                        true,
                    ));
                }
                Some(Chart {
                    title: s.spec.label(),
                    x_label: "percentile".into(),
                    lines,
                    hline: None,
                    nines: true,
                })
            })
            .collect();
    }
    // One chart per combination of what does not vary.
    let mut groups: Vec<(String, Vec<&StepResult>)> = Vec::new();
    for s in steps {
        let key = if by_snakes {
            format!(
                "{} Hz, {}, {}, {} chain",
                s.spec.rate_hz,
                bytes(s.spec.payload_bytes),
                s.spec.wait.as_str(),
                s.spec.chain.as_str()
            )
        } else {
            format!(
                "{} snake(s) × {} Hz, {}, {} chain",
                s.spec.snakes,
                s.spec.rate_hz,
                s.spec.wait.as_str(),
                s.spec.chain.as_str()
            )
        };
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push(s),
            None => groups.push((key, vec![s])),
        }
    }
    groups
        .into_iter()
        .map(|(key, mut v)| {
            let x = |s: &StepResult| {
                if by_snakes {
                    f64::from(s.spec.snakes)
                } else {
                    s.spec.payload_bytes as f64
                }
            };
            v.sort_by(|a, b| x(a).total_cmp(&x(b)));
            // A sweep's retries measure one count several times: the median of them is drawn.
            let series = |name: &str, dashed: bool, f: &dyn Fn(&StepResult) -> Option<f64>| {
                let mut points: Vec<(f64, f64)> = Vec::new();
                let mut k = 0;
                while k < v.len() {
                    let at = x(v[k]);
                    let mut ys: Vec<f64> = v[k..]
                        .iter()
                        .take_while(|s| x(s) == at)
                        .filter_map(|s| f(s))
                        .collect();
                    k += v[k..].iter().take_while(|s| x(s) == at).count();
                    ys.sort_by(f64::total_cmp);
                    if let Some(&m) = ys.get(ys.len() / 2) {
                        points.push((at, m));
                    }
                }
                Line {
                    name: name.into(),
                    points,
                    dashed,
                }
            };
            let mut lines = vec![
                series("end to end p50", false, &|s| {
                    Some(s.pipeline.as_ref()?.end_to_end.p50_us)
                }),
                series("end to end p99", false, &|s| {
                    Some(s.pipeline.as_ref()?.end_to_end.p99_us)
                }),
            ];
            if by_payload {
                // The transport alone: what zero copy keeps flat, against what a copy costs.
                lines.extend([
                    series("source → relay p50, from published", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop_published()?.p50_us)
                    }),
                    series("source → relay p99, from published", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop_published()?.p99_us)
                    }),
                    series("raw iceoryx2 p50, from published", true, &|s| {
                        Some(s.raw.as_ref()?.hop_transport.p50_us)
                    }),
                    series("raw iceoryx2 p99, from published", true, &|s| {
                        Some(s.raw.as_ref()?.hop_transport.p99_us)
                    }),
                    series("one memcpy of the payload (≥ 1 µs)", true, &|s| {
                        Some(s.memcpy_us).filter(|&v| v >= 1.0)
                    }),
                ]);
            } else {
                lines.extend([
                    series("end to end p99.9", false, &|s| {
                        Some(s.pipeline.as_ref()?.end_to_end.p999_us)
                    }),
                    series("first hop p99 (→ relay or → state)", false, &|s| {
                        Some(s.pipeline.as_ref()?.first_hop()?.p99_us)
                    }),
                    series("raw iceoryx2 p50", true, &|s| {
                        Some(s.raw.as_ref()?.hop.p50_us)
                    }),
                    series("raw iceoryx2 p99", true, &|s| {
                        Some(s.raw.as_ref()?.hop.p99_us)
                    }),
                ]);
            }
            Chart {
                title: key,
                x_label: if by_snakes {
                    "snakes".into()
                } else {
                    "payload, bytes".into()
                },
                lines,
                hline: by_snakes.then_some(r.settings.budget_p99_ms * 1000.0),
                nines: false,
            }
        })
        .collect()
}

pub(super) fn plot(path: &Path, r: &Report) -> Result<()> {
    let charts = charts(r);
    let n = charts.len().max(1);
    let cols = if n == 1 { 1 } else { 2 };
    let rows = n.div_ceil(cols);
    let size = (700 * cols as u32, 450 * rows as u32);
    // A closure, not `draw` itself: `svg_grid` needs it for every backend lifetime.
    #[allow(clippy::redundant_closure)]
    crate::plot::svg_grid(path, size, rows, cols, &charts, |a, c| draw(a, c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_harness::loadtest::fixtures::report;

    #[test]
    fn figures_follow_what_varies() {
        let series = report(&[(1, 64), (1, 4096), (1, 1 << 20)], false);
        let c = charts(&series);
        assert_eq!(c.len(), 1);
        assert_eq!(c[0].x_label, "payload, bytes");
        assert!(c[0].lines.iter().any(|l| l.name.starts_with("one memcpy")));
        // Three attempts at 2 snakes (e2e p99 200, 300, 400 µs): one point, their median.
        let sweep = report(&[(1, 224), (2, 224), (2, 224), (2, 224), (4, 224)], true);
        let c = charts(&sweep);
        assert_eq!((c.len(), c[0].x_label.as_str()), (1, "snakes"));
        assert_eq!(c[0].hline, Some(5_000.0));
        assert_eq!(c[0].lines[0].points.len(), 3);
        assert_eq!(c[0].lines[1].name, "end to end p99");
        assert_eq!(c[0].lines[1].points[1], (2.0, 300.0));
        let single = report(&[(1, 224)], false);
        let c = charts(&single);
        assert!(c[0].nines && c[0].lines.iter().all(|l| !l.points.is_empty()));
        let dir = std::env::temp_dir().join(format!("srs-loadtest-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, r) in [("series", &series), ("sweep", &sweep), ("single", &single)] {
            let p = dir.join(format!("{name}.svg"));
            plot(&p, r).unwrap();
            let text = std::fs::read_to_string(&p).unwrap();
            assert!(
                text.contains("<svg") && text.contains("end to end"),
                "{name}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
