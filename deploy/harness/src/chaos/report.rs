//! The chaos run's tables as text (what `srs chaos` prints): pure functions of the monkey and
//! the topic accounting.

use super::{Monkey, TopicAccount};
use crate::navigate::Summary;
use srs_supervisor::Supervision;
use std::fmt::Write as _;

/// The faults as `srs chaos` prints them: one line each, then the restart times and the
/// longest gap between gait commands.
pub fn faults_table(monkey: &Monkey) -> String {
    let mut out = String::new();
    let _ = writeln!(out);
    let _ = writeln!(
        out,
        "{:<11} {:<8} {:>8} {:>8} {:>10} {:>12}",
        "ROLE", "SIGNAL", "OLD PID", "NEW PID", "READY MS", "BACK MS"
    );
    let opt = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.0}"));
    for f in &monkey.faults {
        let _ = writeln!(
            out,
            "{:<11} {:<8} {:>8} {:>8} {:>10} {:>12}",
            f.role,
            f.signal,
            f.old_pid,
            f.new_pid.map_or("-".into(), |p| p.to_string()),
            opt(f.ready_ms),
            opt(f.back_ms)
        );
    }
    if let Some(r) = monkey.restart_times() {
        let _ = writeln!(
            out,
            "SIGKILL → first message again: p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms over {} kills (goal p99 ≤ 200 ms)",
            r.p50_ms, r.p99_ms, r.max_ms, r.kills
        );
    }
    let _ = writeln!(
        out,
        "longest gap between gait commands: {:.0} ms",
        monkey.longest_command_gap_ms
    );
    out
}

/// The topic accounting as `srs chaos` prints it; an unexplained count is marked.
pub fn accounts_table(topics: &[TopicAccount]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<9} {:>9} {:>6} {:>10} {:>11} {:>16}",
        "TOPIC", "RECEIVED", "LOST", "PUBLISHERS", "PRODUCER", "FAULTS OF IT"
    );
    for t in topics {
        let _ = writeln!(
            out,
            "{:<9} {:>9} {:>6} {:>10} {:>11} {:>16}{}",
            t.topic,
            t.received,
            t.lost,
            t.publishers,
            t.producer,
            t.faults,
            if t.explained { "" } else { "  ← unexplained" }
        );
    }
    out
}

/// `chaos.json`: the verdict (`exit_code`, `failed`), the supervision the run had, every fault
/// and the accounting.
pub fn json(
    summary: &Summary,
    monkey: &Monkey,
    supervision: &Supervision,
    accounted: bool,
    failed: &[String],
    exit_code: u8,
) -> serde_json::Value {
    serde_json::json!({
        "exit_code": exit_code,
        "failed": failed,
        "safe_state": summary.safe_state,
        "safe_state_at_s": summary.safe_state_at_s,
        "supervision": {
            "max_restarts": supervision.max_restarts,
            "within_s": supervision.within_s,
            "heartbeat_timeout_s": supervision.heartbeat_timeout_s,
            "healthy_after_s": supervision.healthy_after_s,
        },
        "planned_faults": monkey.plan.len(),
        "restart_ms": monkey.restart_times(),
        "seq_gaps_accounted": accounted,
        "topics": summary.topics,
        "reached": summary.reached,
        "collision_samples": summary.collision_samples,
        "faults": monkey.faults,
        "all_faults_healed": monkey.done(),
        "longest_command_gap_ms": monkey.longest_command_gap_ms,
    })
}
