//! The planner study of paper Fig. 7-8: per obstacle count, many seeded random fields; success
//! rate, plan time (median, p95) and path length relative to the obstacle-free Dubins bound.

use std::time::Instant;

use srs_scenario::{FieldInstance, Obstacles, Scenario, fig7_fields};

use crate::plan::{PlanError, Planner, Problem};

/// The outcome of one plan of the study.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Trial {
    pub count: usize,
    /// Index of the field within its count.
    pub trial: usize,
    /// Wall-clock plan time, ms.
    pub time_ms: f64,
    /// Path length if a plan came out, m.
    pub length: Option<f64>,
    pub expansions: usize,
    /// [`PlanError::reason`] of a failure.
    pub failure: Option<&'static str>,
}

/// Aggregate over the trials of one obstacle count.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    pub count: usize,
    pub trials: usize,
    pub successes: usize,
    pub success_rate: f64,
    /// Over all trials of the count, successful or not (as Fig. 8 right), ms.
    pub median_ms: f64,
    pub p95_ms: f64,
    /// Median over successful plans of length / Dubins lower bound.
    pub median_length_ratio: Option<f64>,
}

/// The study's result for one planner.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    pub planner: &'static str,
    /// Obstacle-free Dubins distance start -> goal, m.
    pub lower_bound: f64,
    pub rows: Vec<Row>,
    pub trials: Vec<Trial>,
}

impl Report {
    /// The aggregate over every trial (count = 0 marks "all").
    pub fn overall(&self) -> Row {
        aggregate(0, &self.trials, self.lower_bound)
    }

    /// One CSV line per trial, with a header.
    pub fn csv(&self) -> String {
        let mut s = String::from("planner,count,trial,time_ms,length_m,expansions,failure\n");
        for t in &self.trials {
            s.push_str(&format!(
                "{},{},{},{:.4},{},{},{}\n",
                self.planner,
                t.count,
                t.trial,
                t.time_ms,
                t.length.map_or(String::new(), |l| format!("{l:.4}")),
                t.expansions,
                t.failure.unwrap_or("")
            ));
        }
        s
    }

    /// A fixed-width text table, one line per count plus the total.
    pub fn table(&self) -> String {
        let mut s = format!(
            "planner {} (Dubins lower bound {:.3} m)\n{:>5} {:>6} {:>8} {:>10} {:>10} {:>10}\n",
            self.planner,
            self.lower_bound,
            "k",
            "trials",
            "success",
            "median ms",
            "p95 ms",
            "len/dubins"
        );
        let line = |r: &Row, label: String| {
            format!(
                "{:>5} {:>6} {:>7.1}% {:>10.3} {:>10.3} {:>10}\n",
                label,
                r.trials,
                100.0 * r.success_rate,
                r.median_ms,
                r.p95_ms,
                r.median_length_ratio
                    .map_or("-".to_string(), |v| format!("{v:.3}"))
            )
        };
        for r in &self.rows {
            s.push_str(&line(r, r.count.to_string()));
        }
        s.push_str(&line(&self.overall(), "all".into()));
        s
    }
}

/// Quantile `q` in [0, 1] of `v` (nearest rank; NaN for an empty slice).
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let i = ((q.clamp(0.0, 1.0) * s.len() as f64).ceil() as usize).clamp(1, s.len()) - 1;
    s[i]
}

fn aggregate(count: usize, trials: &[Trial], lower_bound: f64) -> Row {
    let times: Vec<f64> = trials.iter().map(|t| t.time_ms).collect();
    let ratios: Vec<f64> = trials
        .iter()
        .filter_map(|t| t.length.map(|l| l / lower_bound))
        .collect();
    let successes = ratios.len();
    Row {
        count,
        trials: trials.len(),
        successes,
        success_rate: if trials.is_empty() {
            0.0
        } else {
            successes as f64 / trials.len() as f64
        },
        median_ms: quantile(&times, 0.5),
        p95_ms: quantile(&times, 0.95),
        median_length_ratio: (!ratios.is_empty()).then(|| quantile(&ratios, 0.5)),
    }
}

/// The study's base request (fig7: arena, start, goal, robot, time limit), its fields (count
/// lo..=hi x trials) and the obstacle diameter.
pub fn from_scenario(s: &Scenario) -> Result<(Problem, Vec<FieldInstance>, f64), PlanError> {
    let base = Problem::from_scenario(s)?;
    let diameter = match &s.obstacles {
        Some(Obstacles::Grid(g)) => g.diameter,
        _ => {
            return Err(PlanError::Invalid(
                "the study needs an [obstacles] grid".into(),
            ));
        }
    };
    let fields = fig7_fields(s).map_err(|e| PlanError::Invalid(e.to_string()))?;
    Ok((base, fields, diameter))
}

/// Plan every field with `planner`; `progress(done, total)` is called after each plan.
pub fn run(
    base: &Problem,
    fields: &[FieldInstance],
    diameter: f64,
    planner: &dyn Planner,
    mut progress: impl FnMut(usize, usize),
) -> Result<Report, PlanError> {
    let lower_bound = base.dubins_lower_bound();
    let mut trials = Vec::with_capacity(fields.len());
    let mut seen: Vec<(usize, usize)> = Vec::new();
    for (i, field) in fields.iter().enumerate() {
        let problem = base.with_obstacles(&field.obstacles(diameter))?;
        let trial = match seen.iter_mut().find(|(c, _)| *c == field.count) {
            Some((_, n)) => {
                *n += 1;
                *n - 1
            }
            None => {
                seen.push((field.count, 1));
                0
            }
        };
        let t0 = Instant::now();
        let result = planner.plan(&problem);
        let time_ms = t0.elapsed().as_secs_f64() * 1e3;
        trials.push(match result {
            Ok(plan) => Trial {
                count: field.count,
                trial,
                time_ms,
                length: Some(plan.length),
                expansions: plan.expansions,
                failure: None,
            },
            Err(e) => Trial {
                count: field.count,
                trial,
                time_ms,
                length: None,
                expansions: match e {
                    PlanError::Timeout { expansions, .. } | PlanError::NoPath { expansions } => {
                        expansions
                    }
                    _ => 0,
                },
                failure: Some(e.reason()),
            },
        });
        progress(i + 1, fields.len());
    }
    let mut counts: Vec<usize> = trials.iter().map(|t| t.count).collect();
    counts.sort_unstable();
    counts.dedup();
    let rows = counts
        .iter()
        .map(|&c| {
            let ts: Vec<Trial> = trials.iter().filter(|t| t.count == c).cloned().collect();
            aggregate(c, &ts, lower_bound)
        })
        .collect();
    Ok(Report {
        planner: planner.name(),
        lower_bound,
        rows,
        trials,
    })
}
