//! Message accounting: what the senders sent against what the receivers counted, per topic,
//! and the telemetry origins through the chain (pure: from the processes' reports).

use super::report::{Origins, TopicAccount, Totals};
use anyhow::{Context, Result};
use srs_loadgen::report::{Received, Sent, SourceReport};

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

/// Sums the accounts of `a`.
pub fn totals(a: &[TopicAccount]) -> Totals {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::fixtures::pct;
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
}
