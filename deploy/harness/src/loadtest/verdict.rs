//! The verdicts on measurements: the ratios of a step to its baseline, whether it held the
//! budget, and whether the run as a whole missed it (pure).

use super::report::{Budget, PipelineResult, Ratios, RawResult, Report};

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0 && a.is_finite()).then(|| a / b)
}

/// The echo chain's hops against the baseline's one; `None` for the station chain, whose hops
/// hold a role's work besides the transport (no like to compare with).
pub fn ratios(p: &PipelineResult, r: &RawResult) -> Option<Ratios> {
    let (sr, srt) = (
        p.source_to_relay.as_ref()?,
        p.source_to_relay_transport.as_ref()?,
    );
    Some(Ratios {
        source_to_relay_p50: ratio(sr.p50_us, r.hop.p50_us),
        source_to_relay_p99: ratio(sr.p99_us, r.hop.p99_us),
        source_to_relay_transport_p50: ratio(srt.p50_us, r.hop_transport.p50_us),
        source_to_relay_transport_p99: ratio(srt.p99_us, r.hop_transport.p99_us),
        relay_to_sink_p50: ratio(p.relay_to_sink.p50_us, r.hop_transport.p50_us),
        relay_to_sink_p99: ratio(p.relay_to_sink.p99_us, r.hop_transport.p99_us),
    })
}

/// Whether the baseline alone broke the budget (see [`Budget::baseline_broke`]).
pub fn baseline_broke(raw: Option<&RawResult>, limit_us: f64) -> bool {
    raw.is_some_and(|r| r.totals.lost > 0 || r.totals.unaccounted != 0 || r.hop.p99_us > limit_us)
}

/// Whether a step's pipeline result held the budget: no loss, commands back, p99 end to end
/// within `limit_us`.
pub fn budget(p: Option<&PipelineResult>, error: Option<&str>, limit_us: f64) -> Budget {
    let reason = match (p, error) {
        (_, Some(e)) => Some(format!("the run failed: {e}")),
        (None, None) => Some("no pipeline result".into()),
        (Some(p), None) => {
            let t = &p.totals;
            if t.lost > 0 || t.unaccounted != 0 {
                Some(format!(
                    "loss: {} lost, {} unaccounted of {} sent",
                    t.lost, t.unaccounted, t.sent
                ))
            } else if p.end_to_end.count == 0 {
                Some("no command came back".into())
            } else if p.end_to_end.p99_us > limit_us {
                Some(format!(
                    "p99 end to end {:.0} µs > {limit_us:.0} µs",
                    p.end_to_end.p99_us
                ))
            } else {
                None
            }
        }
    };
    Budget {
        p99_limit_us: limit_us,
        held: reason.is_none(),
        reason,
        baseline_broke: false,
    }
}

/// Steps whose baseline or pipeline failed to run.
pub fn failed_steps(report: &Report) -> usize {
    report
        .steps
        .iter()
        .filter(|s| s.pipeline_error.is_some() || s.raw_error.is_some())
        .count()
}

/// Why the run missed its budget, if it did: a plain run when a step broke it, a sweep when not
/// even its first count held.
pub fn budget_missed(report: &Report) -> Option<String> {
    let limit = report.settings.budget_p99_ms;
    if report.settings.sweep {
        let none: Vec<String> = report
            .sweeps
            .iter()
            .filter(|s| s.largest_held.is_none())
            .map(|s| format!("{} chain at {} Hz", s.chain.as_str(), s.rate_hz))
            .collect();
        return (!none.is_empty()).then(|| {
            format!(
                "no snake count held the budget (p99 ≤ {limit} ms, no loss): {}",
                none.join(", ")
            )
        });
    }
    let broke: Vec<String> = report
        .steps
        .iter()
        .filter(|s| !s.budget.held)
        .map(|s| {
            format!(
                "{} snake(s) at {} Hz: {}",
                s.spec.snakes,
                s.spec.rate_hz,
                s.budget.reason.as_deref().unwrap_or("broke")
            )
        })
        .collect();
    (!broke.is_empty()).then(|| {
        format!(
            "the budget (p99 ≤ {limit} ms, no loss) broke: {}",
            broke.join("; ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::fixtures::{pct, pipeline, raw_result, report};
    use crate::loadtest::report::{Chain, SweepResult};
    use srs_runtime::WaitMode;

    #[test]
    fn budget_breaks_on_latency_loss_or_failure() {
        assert!(budget(Some(&pipeline(4_000.0, 0)), None, 5_000.0).held);
        let b = budget(Some(&pipeline(6_000.0, 0)), None, 5_000.0);
        assert!(!b.held && b.reason.unwrap().contains("p99"));
        let b = budget(Some(&pipeline(100.0, 1)), None, 5_000.0);
        assert!(!b.held && b.reason.unwrap().contains("loss"));
        assert!(!budget(None, Some("boom"), 5_000.0).held);
        let mut raw = raw_result();
        assert!(!baseline_broke(Some(&raw), 5_000.0));
        raw.hop.p99_us = 6_000.0;
        assert!(baseline_broke(Some(&raw), 5_000.0));
        raw.hop.p99_us = 10.0;
        raw.totals.lost = 1;
        assert!(baseline_broke(Some(&raw), 5_000.0));
        assert!(!baseline_broke(None, 5_000.0));
    }

    #[test]
    fn ratios_compare_like_with_like() {
        let raw = raw_result();
        let r = ratios(&pipeline(100.0, 0), &raw).unwrap();
        assert_eq!(r.source_to_relay_p50, Some(2.0));
        assert_eq!(r.source_to_relay_p99, Some(2.0));
        assert_eq!(r.source_to_relay_transport_p50, Some(2.0));
        assert_eq!(r.relay_to_sink_p99, Some(2.0));
        assert_eq!(ratio(1.0, 0.0), None);
        // The station chain's hops hold a role's work: nothing to compare with.
        let station = PipelineResult {
            chain: Chain::Station,
            source_to_relay: None,
            source_to_relay_transport: None,
            intended_to_state: Some(pct(30.0, 90.0)),
            ..pipeline(100.0, 0)
        };
        assert!(ratios(&station, &raw).is_none());
        assert_eq!(station.first_hop().map(|p| p.p99_us), Some(90.0));
    }

    #[test]
    fn a_sample_passed_over_is_no_loss() {
        let mut p = pipeline(100.0, 0);
        p.origins.unanswered = 2;
        p.origins.passed_over = Some(2);
        assert!(budget(Some(&p), None, 5_000.0).held);
    }

    #[test]
    fn the_exit_code_follows_the_budget() {
        let mut r = report(&[(1, 64), (2, 64)], false);
        for s in &mut r.steps {
            s.budget = budget(s.pipeline.as_ref(), None, 5_000.0);
        }
        assert_eq!(budget_missed(&r), None);
        assert_eq!(failed_steps(&r), 0);
        r.steps[1].budget = budget(Some(&pipeline(6_000.0, 0)), None, 5_000.0);
        assert_eq!(
            budget_missed(&r).as_deref(),
            Some(
                "the budget (p99 ≤ 5 ms, no loss) broke: 2 snake(s) at 60 Hz: p99 end to end \
                 6000 µs > 5000 µs"
            )
        );
        // A sweep expects its last counts to break: only no count held at all misses.
        r.settings.sweep = true;
        let sweep = |held| SweepResult {
            chain: Chain::Echo,
            max_snakes: 8,
            rate_hz: 1000.0,
            payload_bytes: 64,
            wait: WaitMode::Event,
            largest_held: held,
            first_broken: Some(8),
            broken_reason: None,
        };
        r.sweeps = vec![sweep(Some(4))];
        assert_eq!(budget_missed(&r), None);
        r.sweeps.push(sweep(None));
        assert_eq!(
            budget_missed(&r).as_deref(),
            Some("no snake count held the budget (p99 ≤ 5 ms, no loss): echo chain at 1000 Hz")
        );
        r.steps[0].pipeline_error = Some("boom".into());
        assert_eq!(failed_steps(&r), 1);
    }
}
