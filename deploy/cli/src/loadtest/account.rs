//! Message accounting: what the senders sent against what the receivers counted, per topic;
//! the telemetry origins through the chain; the ratios to the baseline and the budget.

use super::report::{PipelineResult, RawResult};
use anyhow::{Context, Result};
use serde::Serialize;
use srs_loadgen::report::{Received, Sent, SourceReport};

/// Sent and received messages of one topic, matched.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TopicAccount {
    pub topic: String,
    pub sent: u64,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub publishers: u64,
    pub corrupt: u64,
    /// sent − distinct received − never received: 0 when every message is accounted for.
    pub unaccounted: i64,
}

/// Matches what senders sent with what receivers counted, by topic.
pub(super) fn account(sent: &[Sent], received: &[Received]) -> Vec<TopicAccount> {
    let mut topics: Vec<&str> = sent
        .iter()
        .map(|s| s.topic.as_str())
        .chain(received.iter().map(|r| r.topic.as_str()))
        .collect();
    topics.sort_unstable();
    topics.dedup();
    topics
        .into_iter()
        .map(|t| {
            let s = sent.iter().filter(|s| s.topic == t).map(|s| s.sent).sum();
            let r = received
                .iter()
                .find(|r| r.topic == t)
                .cloned()
                .unwrap_or_default();
            // An out-of-order sample was first counted lost (the gap before it), then received.
            let distinct = r.received.saturating_sub(r.duplicated);
            let never = r.lost.saturating_sub(r.out_of_order);
            TopicAccount {
                topic: t.to_owned(),
                sent: s,
                received: r.received,
                lost: r.lost,
                duplicated: r.duplicated,
                out_of_order: r.out_of_order,
                publishers: r.publishers,
                corrupt: r.corrupt,
                unaccounted: s as i64 - distinct as i64 - never as i64,
            }
        })
        .collect()
}

/// Totals over topics.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Totals {
    pub topics: usize,
    pub sent: u64,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub corrupt: u64,
    pub unaccounted: i64,
}

pub(super) fn totals(a: &[TopicAccount]) -> Totals {
    a.iter().fold(
        Totals {
            topics: a.len(),
            ..Totals::default()
        },
        |mut t, x| {
            t.sent += x.sent;
            t.received += x.received;
            t.lost += x.lost;
            t.duplicated += x.duplicated;
            t.out_of_order += x.out_of_order;
            t.corrupt += x.corrupt;
            t.unaccounted += x.unaccounted;
            t
        },
    )
}

/// Telemetry origins through the chain, over every snake.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Origins {
    /// Telemetry samples sent.
    pub sent: u64,
    /// Distinct origins seen in states at the link's tap (station chain).
    pub in_states: Option<u64>,
    /// Origins answered by a command: the first command of each, what `end_to_end` counts.
    pub answered: u64,
    /// sent − answered: lost on the way (counted on the topics), or passed over.
    pub unanswered: u64,
    /// Station chain: origins that reached a state but got no command of their own (in_states −
    /// answered). The PID drains every state that waits and commands once, for the newest: a
    /// state that queued behind another is superseded, not lost (the newest one's end to end
    /// holds the wait). A state lost in the PID's own buffer looks the same from outside.
    pub passed_over: Option<u64>,
    /// Commands that answered no new origin: `repeated` + `foreign`.
    pub tick_commands: u64,
    /// Commands repeating an origin already answered (a controller's command-rate tick).
    pub repeated: u64,
    /// Commands with no origin the link sent (ticks before the controller's first state).
    pub foreign: u64,
    /// Station chain: states or first commands the tap could not match by origin (not timed).
    pub unmatched: u64,
}

/// Sent and received of a station-chain step. Sensing and srs-pid report no counts, so: the
/// telemetry of a snake counts as received when its origin reached a state at the tap; a state
/// or command topic as sent from the first to the last sequence number the link saw.
pub(super) fn station_accounts(src: &SourceReport) -> Result<(Vec<Sent>, Vec<Received>)> {
    let tap = src
        .tap
        .as_ref()
        .context("the link reported no state tap: run it with --tap-state")?;
    let mut sent = src.sent.clone();
    let mut received = Vec::new();
    for (t, st) in src.sent.iter().zip(&tap.streams) {
        received.push(Received {
            topic: t.topic.clone(),
            received: st.origins,
            lost: t.sent.saturating_sub(st.origins),
            publishers: 1,
            ..Received::default()
        });
        sent.push(Sent {
            topic: st.topic.clone(),
            sent: st.seq.count(),
        });
    }
    received.extend(tap.received.iter().cloned());
    sent.extend(src.answers.iter().map(|a| Sent {
        topic: a.topic.clone(),
        sent: a.seq.count(),
    }));
    received.extend(src.received.iter().cloned());
    Ok((sent, received))
}

pub(super) fn origins(src: &SourceReport) -> Origins {
    let sent: u64 = src.sent.iter().map(|s| s.sent).sum();
    let answered: u64 = src.answers.iter().map(|a| a.answered).sum();
    let repeated: u64 = src.answers.iter().map(|a| a.repeated).sum();
    let foreign: u64 = src.answers.iter().map(|a| a.foreign).sum();
    let in_states: Option<u64> = src
        .tap
        .as_ref()
        .map(|t| t.streams.iter().map(|s| s.origins).sum());
    Origins {
        sent,
        in_states,
        passed_over: in_states.map(|n| n.saturating_sub(answered)),
        answered,
        unanswered: sent.saturating_sub(answered),
        tick_commands: repeated + foreign,
        repeated,
        foreign,
        unmatched: src.tap.as_ref().map_or(0, |t| {
            t.streams
                .iter()
                .map(|s| s.unmatched_telemetry + s.unmatched_state)
                .sum()
        }),
    }
}

/// Pipeline ÷ raw at p50 and p99; `None` where raw is missing or zero.
#[derive(Debug, Clone, Copy, Serialize, Default)]
pub struct Ratios {
    /// Source → relay, both from the intended send time.
    pub source_to_relay_p50: Option<f64>,
    pub source_to_relay_p99: Option<f64>,
    /// Source → relay, both from the publish stamp.
    pub source_to_relay_transport_p50: Option<f64>,
    pub source_to_relay_transport_p99: Option<f64>,
    /// Relay → sink (from the relay's publish stamp) ÷ raw from the publish stamp.
    pub relay_to_sink_p50: Option<f64>,
    pub relay_to_sink_p99: Option<f64>,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0 && a.is_finite()).then(|| a / b)
}

/// The echo chain's hops against the baseline's one; `None` for the station chain, whose hops
/// hold a role's work besides the transport (no like to compare with).
pub(super) fn ratios(p: &PipelineResult, r: &RawResult) -> Option<Ratios> {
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

/// Whether a step stayed within the sweep's budget.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Budget {
    pub p99_limit_us: f64,
    pub held: bool,
    /// Why not, when it did not.
    pub reason: Option<String>,
    /// The raw baseline of the same step broke it alone (loss, or one hop over the whole
    /// budget): the machine or iceoryx2 itself, not the runtime, was the limit then.
    pub baseline_broke: bool,
}

/// Whether the baseline alone broke the budget (see [`Budget::baseline_broke`]).
pub(super) fn baseline_broke(raw: Option<&RawResult>, limit_us: f64) -> bool {
    raw.is_some_and(|r| r.totals.lost > 0 || r.totals.unaccounted != 0 || r.hop.p99_us > limit_us)
}

pub(super) fn budget(p: Option<&PipelineResult>, error: Option<&str>, limit_us: f64) -> Budget {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::Chain;
    use crate::loadtest::fixtures::{pct, pipeline, raw_result, report};
    use crate::loadtest::print::step_line;
    use crate::loadtest::report::StepResult;
    use srs_loadgen::report::Usage;

    #[test]
    fn accounting_matches_senders_and_receivers() {
        let sent = vec![
            Sent {
                topic: "srs/0/telemetry".into(),
                sent: 10,
            },
            Sent {
                topic: "srs/1/telemetry".into(),
                sent: 5,
            },
        ];
        let received = vec![
            Received {
                topic: "srs/0/telemetry".into(),
                received: 9,
                lost: 1,
                publishers: 1,
                ..Received::default()
            },
            // Samples 1, 3, 2, 2, 4: a step back and a repeat, nothing missing in the end.
            Received {
                topic: "srs/1/telemetry".into(),
                received: 5,
                lost: 1,
                duplicated: 1,
                out_of_order: 1,
                publishers: 1,
                ..Received::default()
            },
            Received {
                topic: "srs/2/command".into(),
                received: 3,
                ..Received::default()
            },
        ];
        let a = account(&sent, &received);
        assert_eq!(a.len(), 3);
        assert_eq!(a[0].unaccounted, 0);
        assert_eq!(
            a[1].unaccounted, 1,
            "4 distinct of 5 sent, none counted lost"
        );
        assert_eq!((a[2].sent, a[2].unaccounted), (0, -3));
        let t = totals(&a);
        assert_eq!((t.topics, t.sent, t.received, t.lost), (3, 15, 17, 2));
        // A topic nobody received: everything it sent is unaccounted.
        let a = account(&sent[..1], &[]);
        assert_eq!(a[0].unaccounted, 10);
    }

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

    fn source_report() -> SourceReport {
        use srs_loadgen::SeqSpan;
        use srs_loadgen::report::{Answers, Load, TapReport, TapStream};
        let usage = Usage {
            pid: 1,
            cpu_s: 0.0,
            max_rss_kib: 1,
        };
        SourceReport {
            load: Load {
                streams: 2,
                rate_hz: 60.0,
                payload_bytes: 224,
                payload_type: "t".into(),
                wait: "event".into(),
                poll_interval_us: 200,
                spread: true,
                start_ns: 0,
                end_ns: 1,
            },
            sent: (0..2)
                .map(|k| Sent {
                    topic: format!("srs/{k}/telemetry"),
                    sent: 100,
                })
                .collect(),
            received: (0..2)
                .map(|k| Received {
                    topic: format!("srs/{k}/command"),
                    received: 103 - k,
                    lost: k,
                    publishers: 1,
                    ..Received::default()
                })
                .collect(),
            send_lag: pct(1.0, 2.0),
            end_to_end: pct(1.0, 2.0),
            end_to_end_published: pct(1.0, 2.0),
            hop: pct(1.0, 2.0),
            waited_for_peers_s: 0.0,
            usage,
            // Snake 1: one command lost, one origin passed over by the controller.
            answers: (0..2)
                .map(|k| Answers {
                    topic: format!("srs/{k}/command"),
                    answered: 100 - k,
                    repeated: 1,
                    foreign: 2,
                    seq: SeqSpan {
                        first: 1,
                        last: 103,
                    },
                })
                .collect(),
            tap: Some(TapReport {
                received: (0..2)
                    .map(|k| Received {
                        topic: format!("srs/{k}/state"),
                        received: 100 - k,
                        lost: k,
                        publishers: 1,
                        ..Received::default()
                    })
                    .collect(),
                streams: (0..2)
                    .map(|k| TapStream {
                        topic: format!("srs/{k}/state"),
                        origins: 100 - k,
                        unmatched_state: k,
                        seq: SeqSpan {
                            first: 1,
                            last: 100,
                        },
                        ..TapStream::default()
                    })
                    .collect(),
                intended_to_state: pct(1.0, 2.0),
                telemetry_to_state: pct(1.0, 2.0),
                state_to_command: pct(1.0, 2.0),
            }),
        }
    }

    #[test]
    fn station_accounting_follows_the_origins() {
        let src = source_report();
        let (sent, received) = station_accounts(&src).unwrap();
        let a = account(&sent, &received);
        let row = |t: &str| a.iter().find(|x| x.topic == t).unwrap().clone();
        let tel = row("srs/1/telemetry");
        assert_eq!(
            (tel.sent, tel.received, tel.lost, tel.unaccounted),
            (100, 99, 1, 0)
        );
        let st = row("srs/1/state");
        assert_eq!(
            (st.sent, st.received, st.lost, st.unaccounted),
            (100, 99, 1, 0)
        );
        let cmd = row("srs/1/command");
        assert_eq!(
            (cmd.sent, cmd.received, cmd.lost, cmd.unaccounted),
            (103, 102, 1, 0)
        );
        assert_eq!(a.len(), 6);
        let o = origins(&src);
        assert_eq!(
            (o.sent, o.in_states, o.answered, o.unanswered, o.passed_over),
            (200, Some(199), 199, 1, Some(0))
        );
        assert_eq!(
            (o.tick_commands, o.repeated, o.foreign, o.unmatched),
            (6, 2, 4, 1)
        );
        let mut no_tap = src;
        no_tap.tap = None;
        assert!(station_accounts(&no_tap).is_err());
    }

    #[test]
    fn a_sample_passed_over_is_no_loss() {
        let mut p = pipeline(100.0, 0);
        p.origins.unanswered = 2;
        p.origins.passed_over = Some(2);
        assert!(budget(Some(&p), None, 5_000.0).held);
        assert!(
            step_line(&StepResult {
                pipeline: Some(p),
                ..report(&[(1, 224)], false).steps.remove(0)
            })
            .contains("2 passed over")
        );
    }
}
