//! The charts of `latency.svg` as data (pure): latency against snakes for a sweep, against
//! payload size for a payload series, else the percentile spectrum of each step. The caller
//! draws them.

use super::report::{Report, Spec, StepResult, bytes};
use srs_loadgen::Percentiles;

pub use srs_plots::latency::{Chart, Line};

/// Latency percentiles against load: against snakes for a sweep, against payload size for a
/// payload series, else the percentile spectrum of each step.
pub fn charts(r: &Report) -> Vec<Chart> {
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
                    hline_label: String::new(),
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
            let budget = r.settings.budget_p99_ms * 1000.0;
            Chart {
                title: key,
                x_label: if by_snakes {
                    "snakes".into()
                } else {
                    "payload, bytes".into()
                },
                lines,
                hline: by_snakes.then_some(budget),
                hline_label: format!("budget {} µs", super::goals::us(budget)),
                nines: false,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::fixtures::report;

    #[test]
    fn charts_follow_what_varies() {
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
    }

    #[test]
    fn every_figure_is_drawn() {
        let series = report(&[(1, 64), (1, 4096), (1, 1 << 20)], false);
        let sweep = report(&[(1, 224), (2, 224), (2, 224), (2, 224), (4, 224)], true);
        let single = report(&[(1, 224)], false);
        for (name, r) in [("series", &series), ("sweep", &sweep), ("single", &single)] {
            let text = srs_plots::latency::svg(&charts(r)).unwrap();
            assert!(
                text.starts_with("<svg") && text.contains("end to end"),
                "{name}"
            );
        }
        let text = srs_plots::latency::svg(&charts(&sweep)).unwrap();
        assert!(text.contains("budget 5000 µs"));
    }
}
