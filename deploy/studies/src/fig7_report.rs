//! Paper Fig. 7-8, as text: the failure counts, the side-by-side table and the summary CSV of
//! `srs study fig7`, pure functions of the planner study's reports.

use srs_planner::study::{Report, Row};
use std::fmt::Write as _;

/// "none" or e.g. "timeout 3, no_path 1".
pub fn failures(r: &Report) -> String {
    let mut counts: Vec<(&str, usize)> = Vec::new();
    for f in r.trials.iter().filter_map(|t| t.failure) {
        match counts.iter_mut().find(|(n, _)| *n == f) {
            Some((_, c)) => *c += 1,
            None => counts.push((f, 1)),
        }
    }
    if counts.is_empty() {
        return "none".into();
    }
    counts
        .iter()
        .map(|(n, c)| format!("{n} {c}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn cells(r: Option<&Row>) -> String {
    match r {
        Some(r) => format!(
            "{:>6.1}% {:>8.3} {:>8.3} {:>6}",
            100.0 * r.success_rate,
            r.median_ms,
            r.p95_ms,
            r.median_length_ratio
                .map_or("-".to_string(), |v| format!("{v:.3}"))
        ),
        None => format!("{:>7} {:>8} {:>8} {:>6}", "-", "-", "-", "-"),
    }
}

/// One line per count with every planner's success, median/p95 ms and length ratio.
pub fn side_by_side(reports: &[Report]) -> String {
    let mut s = format!("{:>5}", "k");
    for r in reports {
        let _ = write!(
            s,
            " | {:<32}",
            format!("{} success med/p95 ms len/D", r.planner)
        );
    }
    s.push('\n');
    let mut counts: Vec<usize> = reports
        .iter()
        .flat_map(|r| r.rows.iter().map(|x| x.count))
        .collect();
    counts.sort_unstable();
    counts.dedup();
    for k in counts {
        let _ = write!(s, "{k:>5}");
        for r in reports {
            let _ = write!(s, " | {}", cells(r.rows.iter().find(|x| x.count == k)));
        }
        s.push('\n');
    }
    let _ = write!(s, "{:>5}", "all");
    for r in reports {
        let _ = write!(s, " | {}", cells(Some(&r.overall())));
    }
    s
}

/// `fig7-summary.csv`: per planner and count (and `all`), success and plan times.
pub fn summary_csv(reports: &[Report]) -> String {
    let mut s = String::from(
        "planner,count,trials,successes,success_rate,median_ms,p95_ms,median_length_ratio\n",
    );
    for r in reports {
        let labelled = r
            .rows
            .iter()
            .map(|row| (row.count.to_string(), row.clone()))
            .chain(std::iter::once(("all".to_string(), r.overall())));
        for (label, row) in labelled {
            let _ = writeln!(
                s,
                "{},{label},{},{},{:.4},{:.4},{:.4},{}",
                r.planner,
                row.trials,
                row.successes,
                row.success_rate,
                row.median_ms,
                row.p95_ms,
                row.median_length_ratio
                    .map_or(String::new(), |v| format!("{v:.4}"))
            );
        }
    }
    s
}
