//! What is printed: the line per step, the tables of a step, the summary, the sweeps and the
//! goals' verdicts (decided by the engine).

use indicatif::ProgressBar;
use srs_harness::loadtest::bytes;
use srs_harness::loadtest::goals::us;
use srs_harness::loadtest::report::{Chain, PipelineResult, Report, StepResult};
use srs_harness::loadtest::tables::{step_processes, topic_rows};
use srs_loadgen::Percentiles;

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

fn print_step(s: &StepResult) {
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
    println!(
        "  {:<26} {:>7} {:>10} {:>10} {:>7} {:>5} {:>5} {:>7} {:>11}",
        "topics", "streams", "sent", "received", "lost", "dup", "ooo", "corrupt", "unaccounted"
    );
    for (kind, t) in topic_rows(s) {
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
    if s.pipeline
        .as_ref()
        .is_some_and(|p| p.chain == Chain::Station)
    {
        println!(
            "  (station: telemetry is received once its origin reached a state at the tap; state and command \
             are sent from the first to the last seq the link saw: sensing and srs-pid report no counts)"
        );
    }
    println!(
        "  {:<28} {:>8} {:>12} {:>14} {:>14}",
        "process", "pid", "CPU % (load)", "CPU s (total)", "peak RSS MiB"
    );
    for (name, pid, cpu_pct, cpu_s, rss) in step_processes(s) {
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

const LABEL: usize = 60;

fn print_summary(steps: &[StepResult]) {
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

/// The report after the run: every step's tables, the summary, the sweeps and the goals.
pub(super) fn print_report(r: &Report) {
    for s in &r.steps {
        print_step(s);
    }
    if r.steps.len() > 1 {
        print_summary(&r.steps);
    }
    for s in &r.sweeps {
        println!(
            "sweep {} chain, {} Hz, {}, {}: largest N that held: {}; first that broke: {}",
            s.chain.as_str(),
            s.rate_hz,
            bytes(s.payload_bytes),
            s.wait.as_str(),
            s.largest_held.map_or("none".into(), |n| n.to_string()),
            match (&s.first_broken, &s.broken_reason) {
                (Some(n), Some(r)) => format!("{n} ({r})"),
                (Some(n), None) => n.to_string(),
                (None, _) => format!("none up to {}", s.max_snakes),
            }
        );
    }
    println!("\ngoals (measured, not asserted):");
    for g in &r.goals {
        let met = match g.met {
            Some(true) => "met",
            Some(false) => "NOT met",
            None => "not measured",
        };
        println!("  {:<72} {:<13} {}", g.goal, met, g.measured);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use srs_harness::loadtest::fixtures::{pipeline, report};

    #[test]
    fn a_sample_passed_over_is_said() {
        let mut p = pipeline(100.0, 0);
        p.origins.unanswered = 2;
        p.origins.passed_over = Some(2);
        assert!(
            step_line(&StepResult {
                pipeline: Some(p),
                ..report(&[(1, 224)], false).steps.remove(0)
            })
            .contains("2 passed over")
        );
    }
}
