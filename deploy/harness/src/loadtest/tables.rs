//! The rows of the tables printed for a step, grouped (pure): with many snakes, one row per kind
//! of process and per kind of topic rather than one per snake.

use super::account::totals;
use super::report::{Chain, ProcessReport, StepResult, TopicAccount, Totals};

/// A process row: name, pid, CPU % (load), CPU s (total), peak RSS KiB.
pub type ProcessRow = (String, String, Option<f64>, f64, u64);

/// `sensing 12` → `sensing`: the kind of a per-snake process.
fn process_kind(name: &str) -> &str {
    match name.rsplit_once(' ') {
        Some((kind, n)) if n.parse::<u16>().is_ok() => kind,
        _ => name,
    }
}

/// The processes of a step for the table: each one, or with many snakes one row per kind
/// (CPU summed, the largest peak RSS).
pub fn process_rows(procs: &[&ProcessReport]) -> Vec<ProcessRow> {
    const EACH_UP_TO: usize = 12;
    if procs.len() <= EACH_UP_TO {
        return procs
            .iter()
            .map(|p| {
                (
                    p.name.clone(),
                    p.pid.to_string(),
                    p.cpu_pct,
                    p.cpu_s,
                    p.peak_rss_kib,
                )
            })
            .collect();
    }
    let mut kinds: Vec<(&str, Vec<&ProcessReport>)> = Vec::new();
    for p in procs {
        let k = process_kind(&p.name);
        match kinds.iter_mut().find(|(n, _)| *n == k) {
            Some((_, v)) => v.push(p),
            None => kinds.push((k, vec![p])),
        }
    }
    kinds
        .into_iter()
        .map(|(k, v)| {
            let cpu: Vec<f64> = v.iter().filter_map(|p| p.cpu_pct).collect();
            (
                if v.len() == 1 {
                    v[0].name.clone()
                } else {
                    format!("{k} ×{} (sum)", v.len())
                },
                if v.len() == 1 {
                    v[0].pid.to_string()
                } else {
                    "-".into()
                },
                (!cpu.is_empty()).then(|| cpu.iter().sum()),
                v.iter().map(|p| p.cpu_s).sum(),
                v.iter().map(|p| p.peak_rss_kib).max().unwrap_or(0),
            )
        })
        .collect()
}

/// The processes of a step, the baseline's then the pipeline's, as rows ([`process_rows`]).
pub fn step_processes(s: &StepResult) -> Vec<ProcessRow> {
    let procs: Vec<&ProcessReport> = s
        .raw
        .iter()
        .flat_map(|r| &r.processes)
        .chain(s.pipeline.iter().flat_map(|p| &p.processes))
        .collect();
    process_rows(&procs)
}

/// The topics of a step by kind (`srs/<snake>/telemetry` of every snake is one row), the
/// baseline's then the pipeline's, with their totals.
pub fn topic_rows(s: &StepResult) -> Vec<(String, Totals)> {
    let accounts = s
        .raw
        .iter()
        .map(|r| ("raw", &r.topics))
        .chain(s.pipeline.iter().map(|p| {
            (
                if p.chain == Chain::Station {
                    "station"
                } else {
                    "pipeline"
                },
                &p.topics,
            )
        }));
    let mut rows = Vec::new();
    for (what, topics) in accounts {
        let mut kinds: Vec<(String, Vec<TopicAccount>)> = Vec::new();
        for t in topics.iter() {
            let kind = match (what, topic_kind(&t.topic)) {
                ("station", "telemetry") => "station telemetry → state".to_owned(),
                (w, k) => format!("{w} {k}"),
            };
            match kinds.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, v)) => v.push(t.clone()),
                None => kinds.push((kind, vec![t.clone()])),
            }
        }
        rows.extend(kinds.into_iter().map(|(k, v)| (k, totals(&v))));
    }
    rows
}

/// `srs/12/telemetry` → `telemetry`; `loadgen/raw/3` → `iceoryx2`.
fn topic_kind(t: &str) -> &str {
    if t.starts_with("loadgen/raw/") {
        "iceoryx2"
    } else {
        t.rsplit('/').next().unwrap_or(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::fixtures::report;

    #[test]
    fn many_processes_are_one_row_per_kind() {
        assert_eq!(process_kind("controller (pid) 12"), "controller (pid)");
        assert_eq!(process_kind("link (source)"), "link (source)");
        let procs: Vec<ProcessReport> = (0..14)
            .map(|k| ProcessReport {
                name: if k == 0 {
                    "link (source)".into()
                } else {
                    format!("sensing {k}")
                },
                pid: k,
                cpu_s: 1.0,
                cpu_pct: Some(2.0),
                peak_rss_kib: 1000 + u64::from(k),
                samples: 1,
                self_reported: None,
            })
            .collect();
        let refs: Vec<&ProcessReport> = procs.iter().collect();
        let rows = process_rows(&refs);
        assert_eq!(rows.len(), 2, "many: one row per kind");
        assert_eq!(rows[1].0, "sensing ×13 (sum)");
        assert_eq!((rows[1].2, rows[1].3, rows[1].4), (Some(26.0), 13.0, 1013));
        assert_eq!(process_rows(&refs[..5]).len(), 5, "few: each");
    }

    #[test]
    fn topics_are_one_row_per_kind() {
        assert_eq!(topic_kind("srs/12/telemetry"), "telemetry");
        assert_eq!(topic_kind("loadgen/raw/3"), "iceoryx2");
        let mut s = report(&[(2, 224)], false).steps.remove(0);
        let p = s.pipeline.as_mut().unwrap();
        let mut t1 = p.topics[0].clone();
        t1.topic = "srs/1/telemetry".into();
        p.topics.push(t1);
        let rows = topic_rows(&s);
        assert_eq!(rows.len(), 1, "the fixture's baseline has no topics");
        assert_eq!(rows[0].0, "pipeline telemetry");
        assert_eq!((rows[0].1.topics, rows[0].1.sent), (2, 200));
    }
}
