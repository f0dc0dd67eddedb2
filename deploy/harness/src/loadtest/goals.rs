//! The goals of issue 9 as data: thresholds in a table ([`Goals`]) and one pure function that
//! holds the measured steps and sweeps against them ([`evaluate`]). Reported, never asserted.

use super::report::{Chain, Goal, Ratios, StepResult, SweepResult};
use srs_loadgen::payload::TELEMETRY_BYTES;
use srs_runtime::WaitMode;

/// What a load test is held against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goals {
    /// Every hop of the echo chain at most this many times raw iceoryx2's, at p50 and p99.
    pub hop_ratio_max: f64,
    /// Telemetry → command p99 of one snake at [`Goals::e2e_rate_hz`] at most this, µs.
    pub e2e_p99_max_us: f64,
    pub e2e_rate_hz: f64,
    /// A sweep at [`Goals::snakes_rate_hz`] holds at least this many snakes, without loss.
    pub snakes_min: u16,
    pub snakes_rate_hz: f64,
}

/// The goals of issue 9.
pub const ISSUE_9: Goals = Goals {
    hop_ratio_max: 2.0,
    e2e_p99_max_us: 250.0,
    e2e_rate_hz: 1000.0,
    snakes_min: 256,
    snakes_rate_hz: 60.0,
};

/// µs as printed: 3 significant digits or so.
pub fn us(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// `1 kHz`, `60 Hz`.
fn hz(r: f64) -> String {
    if r >= 1000.0 && r % 1000.0 == 0.0 {
        format!("{} kHz", r / 1000.0)
    } else {
        format!("{r} Hz")
    }
}

/// The goals `g` against what was measured: one verdict per wait mode for the hops, per
/// one-snake step at the goal's rate for end to end (the station chain when it ran, else the
/// echo stand-in, said so), per sweep at the goal's rate for the snakes.
pub fn evaluate(g: &Goals, steps: &[StepResult], sweeps: &[SweepResult]) -> Vec<Goal> {
    let mut goals: Vec<Goal> = [WaitMode::Poll, WaitMode::Event]
        .into_iter()
        .map(|w| hop_goal(g, steps, w))
        .collect();
    goals.extend(e2e_goals(g, steps));
    for sw in sweeps.iter().filter(|s| s.rate_hz == g.snakes_rate_hz) {
        goals.push(Goal {
            goal: format!(
                "≥ {} snakes at {}, no loss ({} chain, {})",
                g.snakes_min,
                hz(g.snakes_rate_hz),
                sw.chain.as_str(),
                sw.wait.as_str()
            ),
            measured: format!(
                "largest N that held: {}{}",
                sw.largest_held.map_or("none".into(), |n| n.to_string()),
                if sw.max_snakes < g.snakes_min {
                    format!(" (at most {} tried)", sw.max_snakes)
                } else {
                    String::new()
                }
            ),
            met: Some(sw.largest_held.is_some_and(|n| n >= g.snakes_min)),
        });
    }
    goals
}

fn hop_goal(g: &Goals, steps: &[StepResult], w: WaitMode) -> Goal {
    let worst = |v: &mut dyn Iterator<Item = Option<f64>>| {
        v.flatten()
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    // Overhead per hop means something within the budget; an overloaded step is the sweep's.
    // Only the echo chain's hops are the transport alone (a station hop holds a role's work).
    let held: Vec<Ratios> = steps
        .iter()
        .filter(|s| s.spec.wait == w && s.spec.chain == Chain::Echo && s.budget.held)
        .filter_map(|s| s.ratio_to_raw)
        .collect();
    let intended = worst(
        &mut held
            .iter()
            .flat_map(|r| [r.source_to_relay_p50, r.source_to_relay_p99]),
    );
    let published = worst(&mut held.iter().flat_map(|r| {
        [
            r.source_to_relay_transport_p50,
            r.source_to_relay_transport_p99,
            r.relay_to_sink_p50,
            r.relay_to_sink_p99,
        ]
    }));
    Goal {
        goal: format!(
            "per hop ≤ {}× raw iceoryx2 (echo chain, {}, p50 and p99)",
            g.hop_ratio_max,
            w.as_str()
        ),
        measured: match (intended, published) {
            (Some(i), Some(p)) => format!(
                "worst over {} step(s) within budget: {i:.2} from intended, {p:.2} from published",
                held.len()
            ),
            _ => "no echo-chain step with a baseline within budget".into(),
        },
        met: intended.map(|v| v <= g.hop_ratio_max),
    }
}

fn e2e_goals(g: &Goals, steps: &[StepResult]) -> Vec<Goal> {
    let one_snake = |chain: Chain| -> Vec<&StepResult> {
        steps
            .iter()
            .filter(|s| {
                s.spec.snakes == 1
                    && s.spec.rate_hz == g.e2e_rate_hz
                    && s.spec.payload_bytes == TELEMETRY_BYTES
                    && s.spec.chain == chain
            })
            .collect()
    };
    // The real chain when it ran; else the stand-in, said so.
    let (chain, one_snake) = match one_snake(Chain::Station) {
        v if v.is_empty() => (Chain::Echo, one_snake(Chain::Echo)),
        v => (Chain::Station, v),
    };
    one_snake
        .into_iter()
        .map(|s| {
            let p99 = s.pipeline.as_ref().map(|p| p.end_to_end.p99_us);
            // Also without the load generator's own timer lateness, which a real link,
            // publishing when a frame arrives, does not have.
            let from_published = s.pipeline.as_ref().map_or(String::new(), |p| {
                format!(
                    "; from the publish {} µs",
                    us(p.end_to_end_published.p99_us)
                )
            });
            Goal {
                goal: format!(
                    "telemetry → command p99 ≤ {} µs, {}, 1 snake ({} chain, {})",
                    g.e2e_p99_max_us,
                    hz(g.e2e_rate_hz),
                    chain.as_str(),
                    s.spec.wait.as_str(),
                ),
                measured: match (p99, chain) {
                    (None, _) => "failed".into(),
                    (Some(v), Chain::Station) => {
                        format!("p99 {} µs (sensing + PID){from_published}", us(v))
                    }
                    (Some(v), Chain::Echo) => format!(
                        "p99 {} µs{from_published} with the echo stand-in, not the real chain \
                         (--chain station)",
                        us(v)
                    ),
                },
                met: p99.map(|v| v <= g.e2e_p99_max_us),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::fixtures::{pipeline, report};
    use crate::loadtest::verdict::budget;

    #[test]
    fn goals_hold_the_steps_against_the_table() {
        let mut r = report(&[(1, TELEMETRY_BYTES), (2, TELEMETRY_BYTES)], false);
        for s in &mut r.steps {
            s.spec.rate_hz = 1000.0;
            s.budget = budget(s.pipeline.as_ref(), None, 5_000.0);
            s.ratio_to_raw = Some(Ratios {
                source_to_relay_p50: Some(1.5),
                source_to_relay_p99: Some(1.9),
                relay_to_sink_p99: Some(2.5),
                ..Ratios::default()
            });
        }
        let g = evaluate(&ISSUE_9, &r.steps, &[]);
        let names: Vec<&str> = g.iter().map(|g| g.goal.as_str()).collect();
        assert_eq!(
            names,
            [
                "per hop ≤ 2× raw iceoryx2 (echo chain, poll, p50 and p99)",
                "per hop ≤ 2× raw iceoryx2 (echo chain, event, p50 and p99)",
                "telemetry → command p99 ≤ 250 µs, 1 kHz, 1 snake (echo chain, event)",
            ]
        );
        assert_eq!(g[0].met, None, "no poll step");
        assert_eq!(g[1].met, Some(true), "judged from the intended time");
        assert_eq!(
            g[1].measured,
            "worst over 2 step(s) within budget: 1.90 from intended, 2.50 from published"
        );
        // The first step's e2e p99 is 100 µs (fixtures); a stricter table misses it.
        assert_eq!(g[2].met, Some(true));
        assert!(g[2].measured.contains("echo stand-in"), "{}", g[2].measured);
        let strict = Goals {
            e2e_p99_max_us: 50.0,
            hop_ratio_max: 1.5,
            ..ISSUE_9
        };
        let g = evaluate(&strict, &r.steps, &[]);
        assert_eq!((g[1].met, g[2].met), (Some(false), Some(false)));
        // A step over the budget says nothing of the overhead per hop.
        r.steps[0].pipeline = Some(pipeline(9_000.0, 0));
        r.steps[0].budget = budget(r.steps[0].pipeline.as_ref(), None, 5_000.0);
        r.steps[1].budget = r.steps[0].budget.clone();
        let g = evaluate(&ISSUE_9, &r.steps, &[]);
        assert_eq!(g[1].met, None);
        assert_eq!(g[2].met, Some(false));
    }

    #[test]
    fn a_sweep_is_held_against_the_snakes() {
        let sweep = |held, max| SweepResult {
            chain: Chain::Station,
            rate_hz: 60.0,
            payload_bytes: TELEMETRY_BYTES,
            wait: WaitMode::Event,
            largest_held: held,
            first_broken: None,
            max_snakes: max,
            broken_reason: None,
        };
        let g = evaluate(
            &ISSUE_9,
            &[],
            &[
                sweep(Some(300), 1024),
                sweep(Some(100), 120),
                sweep(None, 8),
            ],
        );
        let g = &g[2..];
        assert_eq!(
            g[0].goal,
            "≥ 256 snakes at 60 Hz, no loss (station chain, event)"
        );
        assert_eq!(
            g.iter().map(|g| g.met).collect::<Vec<_>>(),
            [Some(true), Some(false), Some(false)]
        );
        assert_eq!(
            g[1].measured,
            "largest N that held: 100 (at most 120 tried)"
        );
        assert_eq!(g[2].measured, "largest N that held: none (at most 8 tried)");
        assert_eq!(hz(1000.0), "1 kHz");
        assert_eq!(hz(60.0), "60 Hz");
    }
}
