//! What is printed: the line per step, the tables of a step, the summary, and the goals.

use super::Chain;
use super::account::{Ratios, TopicAccount, totals};
use super::procs::ProcessReport;
use super::report::{Goal, PipelineResult, StepResult, SweepResult};
use indicatif::ProgressBar;
use srs_loadgen::Percentiles;
use srs_loadgen::payload::TELEMETRY_BYTES;
use srs_runtime::WaitMode;

pub(super) fn us(v: f64) -> String {
    if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// A line above the progress bar, or on stdout when there is no bar (not a terminal), where
/// indicatif would drop it.
pub(super) fn say(bar: &ProgressBar, line: &str) {
    if bar.is_hidden() {
        println!("{line}");
    } else {
        bar.println(line);
    }
}

pub(super) fn step_line(s: &StepResult) -> String {
    let p = s.pipeline.as_ref();
    let e2e = p.map_or("-".into(), |p| {
        format!(
            "p50 {} p99 {} µs",
            us(p.end_to_end.p50_us),
            us(p.end_to_end.p99_us)
        )
    });
    let loss = p.map_or(String::new(), |p| {
        format!(
            ", lost {} unaccounted {}{}",
            p.totals.lost,
            p.totals.unaccounted,
            match p.origins.passed_over {
                Some(n) if n > 0 => format!(", {n} passed over by the controller"),
                _ => String::new(),
            }
        )
    });
    let verdict = if s.budget.held {
        "held".to_owned()
    } else {
        format!("BROKE: {}", s.budget.reason.as_deref().unwrap_or("?"))
    };
    let verdict = if s.budget.baseline_broke {
        format!("{verdict} (the raw iceoryx2 baseline broke it as well)")
    } else {
        verdict
    };
    let retry = if s.attempt > 0 {
        format!(" (attempt {})", s.attempt + 1)
    } else {
        String::new()
    };
    format!(
        "{}{retry}: end to end {e2e}{loss} → {verdict}",
        s.spec.label()
    )
}

const ROW: usize = 42;

fn pct_row(name: &str, p: &Percentiles) -> String {
    format!(
        "  {:<ROW$} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        name,
        p.count,
        us(p.p50_us),
        us(p.p90_us),
        us(p.p99_us),
        us(p.p999_us),
        us(p.max_us)
    )
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.digits$}"))
}

/// `sensing 12` → `sensing`: the kind of a per-snake process.
fn process_kind(name: &str) -> &str {
    match name.rsplit_once(' ') {
        Some((kind, n)) if n.parse::<u16>().is_ok() => kind,
        _ => name,
    }
}

/// The processes of a step for the table: each one, or with many snakes one row per kind
/// (CPU summed, the largest peak RSS).
fn process_rows(procs: &[&ProcessReport]) -> Vec<(String, String, Option<f64>, f64, u64)> {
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

pub(super) fn print_step(s: &StepResult) {
    println!(
        "\n== {} — {} s, poll interval {} µs, {} phases, load average before {}",
        s.spec.label(),
        s.duration_s,
        s.poll_interval_us,
        if s.spread { "spread" } else { "aligned" },
        opt(s.loadavg_before, 2)
    );
    match s.spec.chain {
        Chain::Echo => {
            println!("  chain: echo (srs-loadgen echo stands in for sensing + controller)")
        }
        Chain::Station => println!(
            "  chain: station (srs-sensing + srs-pid per snake; hops timed by the link's tap on the states)"
        ),
    }
    println!(
        "  {:<ROW$} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "latency (µs)", "count", "p50", "p90", "p99", "p99.9", "max"
    );
    if let Some(r) = &s.raw {
        println!("{}", pct_row("raw iceoryx2: intended → sub", &r.hop));
        println!(
            "{}",
            pct_row("raw iceoryx2: published → sub", &r.hop_transport)
        );
        println!("{}", pct_row("raw-pub send lag", &r.send_lag));
    }
    if let Some(e) = &s.raw_error {
        println!("  raw baseline failed: {e}");
    }
    if let Some(p) = &s.pipeline {
        for (name, h) in p.hops() {
            println!("{}", pct_row(name, h));
        }
        println!(
            "{}",
            pct_row("end to end (intended → command)", &p.end_to_end)
        );
        println!(
            "{}",
            pct_row("end to end (published → command)", &p.end_to_end_published)
        );
        println!(
            "{}",
            pct_row("link send lag (published − intended)", &p.send_lag)
        );
        let o = &p.origins;
        println!(
            "  origins: {} sent{}, {} answered (timed end to end: the first command of each), {} never answered{}",
            o.sent,
            o.in_states
                .map_or(String::new(), |n| format!(", {n} reached a state")),
            o.answered,
            o.unanswered,
            o.passed_over.map_or(String::new(), |n| format!(
                " ({n} passed over: drained with a newer state, which was commanded)"
            ))
        );
        println!(
            "  tick commands (not timed): {} — {} repeating an answered origin, {} before the first state{}",
            o.tick_commands,
            o.repeated,
            o.foreign,
            if o.unmatched > 0 {
                format!("; {} not matched by the tap (left its ring)", o.unmatched)
            } else {
                String::new()
            }
        );
    }
    if let Some(e) = &s.pipeline_error {
        println!("  pipeline failed: {e}");
    }
    if let Some(r) = &s.ratio_to_raw {
        println!(
            "  ratio to raw p50/p99: source → relay {}/{} (from intended), {}/{} (from published); relay → sink {}/{}",
            opt(r.source_to_relay_p50, 2),
            opt(r.source_to_relay_p99, 2),
            opt(r.source_to_relay_transport_p50, 2),
            opt(r.source_to_relay_transport_p99, 2),
            opt(r.relay_to_sink_p50, 2),
            opt(r.relay_to_sink_p99, 2)
        );
    }
    println!("  one memcpy of the payload here: {} µs", us(s.memcpy_us));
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
    println!(
        "  {:<26} {:>7} {:>10} {:>10} {:>7} {:>5} {:>5} {:>7} {:>11}",
        "topics", "streams", "sent", "received", "lost", "dup", "ooo", "corrupt", "unaccounted"
    );
    for (what, topics) in accounts {
        // Grouped by topic kind: srs/<snake>/telemetry for every snake is one row.
        let mut kinds: Vec<(String, Vec<&TopicAccount>)> = Vec::new();
        for t in topics.iter() {
            let kind = match (what, topic_kind(&t.topic)) {
                ("station", "telemetry") => "station telemetry → state".to_owned(),
                (w, k) => format!("{w} {k}"),
            };
            match kinds.iter_mut().find(|(k, _)| *k == kind) {
                Some((_, v)) => v.push(t),
                None => kinds.push((kind, vec![t])),
            }
        }
        for (kind, v) in kinds {
            let owned: Vec<TopicAccount> = v.into_iter().cloned().collect();
            let t = totals(&owned);
            println!(
                "  {:<26} {:>7} {:>10} {:>10} {:>7} {:>5} {:>5} {:>7} {:>11}",
                kind,
                t.topics,
                t.sent,
                t.received,
                t.lost,
                t.duplicated,
                t.out_of_order,
                t.corrupt,
                t.unaccounted
            );
        }
    }
    if s.pipeline
        .as_ref()
        .is_some_and(|p| p.chain == Chain::Station)
    {
        println!(
            "  (station: telemetry is received once its origin reached a state at the tap; state and command \
             are sent from the first to the last seq the link saw: sensing and srs-pid report no counts)"
        );
    }
    let procs: Vec<&ProcessReport> = s
        .raw
        .iter()
        .flat_map(|r| &r.processes)
        .chain(s.pipeline.iter().flat_map(|p| &p.processes))
        .collect();
    println!(
        "  {:<28} {:>8} {:>12} {:>14} {:>14}",
        "process", "pid", "CPU % (load)", "CPU s (total)", "peak RSS MiB"
    );
    for (name, pid, cpu_pct, cpu_s, rss) in process_rows(&procs) {
        println!(
            "  {:<28} {:>8} {:>12} {:>14.2} {:>14.1}",
            name,
            pid,
            opt(cpu_pct, 1),
            cpu_s,
            rss as f64 / 1024.0
        );
    }
    let left: Vec<&String> = s
        .raw
        .iter()
        .flat_map(|r| &r.leftovers)
        .chain(s.pipeline.iter().flat_map(|p| &p.leftovers))
        .collect();
    if !left.is_empty() {
        println!("  left in shared memory: {left:?}");
    }
    println!(
        "  budget (p99 end to end ≤ {} µs, no loss): {}",
        us(s.budget.p99_limit_us),
        if s.budget.held {
            "held".into()
        } else {
            format!("broke — {}", s.budget.reason.as_deref().unwrap_or("?"))
        }
    );
    if s.budget.baseline_broke {
        println!(
            "  the raw iceoryx2 baseline broke the budget alone here: the machine or the transport was the limit"
        );
    }
}

/// `srs/12/telemetry` → `telemetry`; `loadgen/raw/3` → `iceoryx2`.
fn topic_kind(t: &str) -> &str {
    if t.starts_with("loadgen/raw/") {
        "iceoryx2"
    } else {
        t.rsplit('/').next().unwrap_or(t)
    }
}

const LABEL: usize = 60;

pub(super) fn print_summary(steps: &[StepResult]) {
    println!(
        "\n{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7} {:>6}",
        "summary (µs; hop1 = source → relay or → state)",
        "raw p50",
        "raw p99",
        "hop1 p50",
        "hop1 p99",
        "e2e p50",
        "e2e p99",
        "e2e p99.9",
        "×raw50",
        "×raw99",
        "lost"
    );
    for s in steps {
        let (r50, r99) = s.raw.as_ref().map_or(("-".into(), "-".into()), |r| {
            (us(r.hop.p50_us), us(r.hop.p99_us))
        });
        let p = s.pipeline.as_ref();
        let f = |g: &dyn Fn(&PipelineResult) -> Option<f64>| p.and_then(g).map_or("-".into(), us);
        println!(
            "{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>7} {:>7} {:>6}",
            s.spec.label(),
            r50,
            r99,
            f(&|p| Some(p.first_hop()?.p50_us)),
            f(&|p| Some(p.first_hop()?.p99_us)),
            f(&|p| Some(p.end_to_end.p50_us)),
            f(&|p| Some(p.end_to_end.p99_us)),
            f(&|p| Some(p.end_to_end.p999_us)),
            opt(s.ratio_to_raw.and_then(|r| r.source_to_relay_p50), 2),
            opt(s.ratio_to_raw.and_then(|r| r.source_to_relay_p99), 2),
            p.map_or("-".into(), |p| p.totals.lost.to_string()),
        );
    }
    println!(
        "\n{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>8} {:>6} {:>6}",
        "from published (µs): →relay/→state, relay/controller→link",
        "raw p50",
        "raw p99",
        "hop1 p50",
        "hop1 p99",
        "→link50",
        "→link99",
        "×raw50",
        "×raw99",
        "memcpy",
        "link%",
        "chain%"
    );
    for s in steps {
        let (r50, r99) = s.raw.as_ref().map_or(("-".into(), "-".into()), |r| {
            (us(r.hop_transport.p50_us), us(r.hop_transport.p99_us))
        });
        let p = s.pipeline.as_ref();
        let f = |g: &dyn Fn(&PipelineResult) -> Option<f64>| p.and_then(g).map_or("-".into(), us);
        let link = opt(
            p.and_then(|p| {
                p.processes
                    .iter()
                    .find(|x| x.name == "link (source)")?
                    .cpu_pct
            }),
            0,
        );
        println!(
            "{:<LABEL$} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>7} {:>8} {:>6} {:>6}",
            s.spec.label(),
            r50,
            r99,
            f(&|p| Some(p.first_hop_published()?.p50_us)),
            f(&|p| Some(p.first_hop_published()?.p99_us)),
            f(&|p| Some(p.relay_to_sink.p50_us)),
            f(&|p| Some(p.relay_to_sink.p99_us)),
            opt(
                s.ratio_to_raw.and_then(|r| r.source_to_relay_transport_p50),
                2
            ),
            opt(
                s.ratio_to_raw.and_then(|r| r.source_to_relay_transport_p99),
                2
            ),
            us(s.memcpy_us),
            link,
            opt(p.and_then(PipelineResult::chain_cpu_pct), 0),
        );
    }
}

pub(super) fn goals(steps: &[StepResult], sweeps: &[SweepResult]) -> Vec<Goal> {
    let mut goals = Vec::new();
    let worst = |v: &mut dyn Iterator<Item = Option<f64>>| {
        v.flatten()
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))))
    };
    for w in [WaitMode::Poll, WaitMode::Event] {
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
        goals.push(Goal {
            goal: format!(
                "per hop ≤ 2× raw iceoryx2 (echo chain, {}, p50 and p99)",
                w.as_str()
            ),
            measured: match (intended, published) {
                (Some(i), Some(p)) => format!(
                    "worst over {} step(s) within budget: {i:.2} from intended, {p:.2} from published",
                    held.len()
                ),
                _ => "no echo-chain step with a baseline within budget".into(),
            },
            met: intended.map(|v| v <= 2.0),
        });
    }
    let one_k = |chain: Chain| -> Vec<&StepResult> {
        steps
            .iter()
            .filter(|s| {
                s.spec.snakes == 1
                    && s.spec.rate_hz == 1000.0
                    && s.spec.payload_bytes == TELEMETRY_BYTES
                    && s.spec.chain == chain
            })
            .collect()
    };
    // The real chain when it ran; else the stand-in, said so.
    let (chain, one_k) = match one_k(Chain::Station) {
        v if v.is_empty() => (Chain::Echo, one_k(Chain::Echo)),
        v => (Chain::Station, v),
    };
    for s in one_k {
        let p99 = s.pipeline.as_ref().map(|p| p.end_to_end.p99_us);
        // Also without the load generator's own timer lateness, which a real link, publishing
        // when a frame arrives, does not have.
        let from_published = s.pipeline.as_ref().map_or(String::new(), |p| {
            format!(
                "; from the publish {} µs",
                us(p.end_to_end_published.p99_us)
            )
        });
        goals.push(Goal {
            goal: format!(
                "telemetry → command p99 ≤ 250 µs, 1 kHz, 1 snake ({} chain, {})",
                chain.as_str(),
                s.spec.wait.as_str(),
            ),
            measured: match (p99, chain) {
                (None, _) => "failed".into(),
                (Some(v), Chain::Station) => {
                    format!("p99 {} µs (sensing + PID){from_published}", us(v))
                }
                (Some(v), Chain::Echo) => format!(
                    "p99 {} µs{from_published} with the echo stand-in, not the real chain (--chain station)",
                    us(v)
                ),
            },
            met: p99.map(|v| v <= 250.0),
        });
    }
    for sw in sweeps.iter().filter(|s| s.rate_hz == 60.0) {
        goals.push(Goal {
            goal: format!(
                "≥ 256 snakes at 60 Hz, no loss ({} chain, {})",
                sw.chain.as_str(),
                sw.wait.as_str()
            ),
            measured: format!(
                "largest N that held: {}{}",
                sw.largest_held.map_or("none".into(), |n| n.to_string()),
                if sw.max_snakes < 256 {
                    format!(" (at most {} tried)", sw.max_snakes)
                } else {
                    String::new()
                }
            ),
            met: Some(sw.largest_held.is_some_and(|n| n >= 256)),
        });
    }
    goals
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::loadtest::procs::process_name;
    use crate::loadtest::{bytes, size};
    use srs_msgs::Heartbeat;

    #[test]
    fn sizes_and_labels() {
        assert_eq!(size("1M"), Ok(1 << 20));
        assert!(size("100").unwrap_err().contains("100 bytes"));
        assert_eq!(bytes(224), "224 B (Telemetry)");
        assert_eq!(bytes(4096), "4 KiB");
        assert_eq!(topic_kind("srs/12/telemetry"), "telemetry");
        assert_eq!(topic_kind("loadgen/raw/3"), "iceoryx2");
    }

    fn heartbeat(role: &str, implementation: &str, snake: u16) -> Heartbeat {
        use srs_msgs::{FixedStr, Message};
        let mut hb = Heartbeat::zeroed();
        hb.role = FixedStr::new_marked(role);
        hb.implementation = FixedStr::new_marked(implementation);
        hb.header.snake = snake;
        hb
    }

    #[test]
    fn processes_are_named_by_role_and_snake() {
        let name = |r, i, k| process_name(&heartbeat(r, i, k));
        assert_eq!(name("link", "loadgen", 0).unwrap(), "link (source)");
        assert_eq!(name("controller", "echo", 0).unwrap(), "controller (echo)");
        assert_eq!(name("sensing", "sensing", 3).unwrap(), "sensing 3");
        assert_eq!(name("controller", "pid", 3).unwrap(), "controller (pid) 3");
        assert_eq!(name("supervisor", "launcher", 0), None);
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
}
