//! The fault plan of a chaos run, the checks made before it starts (does it fit the run, which
//! supervision limits it needs) and the verdict after it: all pure.

use super::Monkey;
use crate::navigate::{Producers, Summary};
use anyhow::{Context, Result};
use srs_scenario::Scenario;
use srs_supervisor::Supervision;
use std::collections::BTreeMap;

/// What the up-front check assumes a SIGKILL takes to heal (restart and first message, s);
/// measured well below this (see the chaos table), so a plan that passes has room.
pub const KILL_HEAL_S: f64 = 0.5;
/// The shortest interval: a fault is only sent once the previous one has healed anyway.
pub const MIN_INTERVAL_S: f64 = 0.5;

/// What a chaos run is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub struct ChaosConfig {
    /// Wall seconds between faults, once the tracker follows the path.
    pub interval_s: f64,
    /// Rounds over the victims (each round kills every one once).
    pub rounds: u32,
    /// The role frozen with SIGSTOP once, after the first round of kills.
    pub stop_role: String,
    /// Kill order within a round.
    pub victims: Vec<String>,
}

impl ChaosConfig {
    /// The victims are the producers of the watched topics, the link (the first, everything
    /// depends on it) last: the others' restarts are timed on a running sim.
    pub fn new(interval_s: f64, rounds: u32, stop_role: &str, producers: &Producers) -> Self {
        let mut victims = producers.roles();
        victims.reverse();
        Self {
            interval_s,
            rounds,
            stop_role: stop_role.to_owned(),
            victims,
        }
    }

    /// The faults in the order they are sent: each round SIGKILLs every victim once; after the
    /// first round, one role is frozen (SIGSTOP).
    pub fn plan(&self) -> Vec<(String, i32)> {
        self.plan_of(self.rounds)
    }

    fn plan_of(&self, rounds: u32) -> Vec<(String, i32)> {
        let mut plan = Vec::new();
        for round in 0..rounds.max(1) {
            plan.extend(self.victims.iter().map(|r| (r.clone(), libc::SIGKILL)));
            if round == 0 {
                plan.push((self.stop_role.clone(), libc::SIGSTOP));
            }
        }
        plan
    }
}

/// Wall seconds of path following a plan needs: the first fault an interval after tracking
/// starts, each next one an interval later or once the previous has healed (a SIGSTOP heals
/// only after the supervisor's heartbeat timeout), and the last one healed.
pub fn needed_s(plan: &[(String, i32)], interval: f64, heartbeat_timeout_s: f64) -> f64 {
    let heal = |sig: i32| {
        if sig == libc::SIGSTOP {
            heartbeat_timeout_s + KILL_HEAL_S
        } else {
            KILL_HEAL_S
        }
    };
    let between: f64 = plan.windows(2).map(|w| interval.max(heal(w[0].1))).sum();
    interval + between + plan.last().map_or(0.0, |f| heal(f.1))
}

/// Refuses a plan that cannot be sent and healed while the path is followed at `speed`, saying
/// how long a run it needs and what would fit.
pub fn check_fits(
    cfg: &ChaosConfig,
    speed: f64,
    planned_s: f64,
    sup: &Supervision,
) -> Result<(), String> {
    let plan = cfg.plan();
    let interval = cfg.interval_s;
    let need = needed_s(&plan, interval, sup.heartbeat_timeout_s);
    let have = planned_s / speed;
    if need <= have {
        return Ok(());
    }
    let hb = sup.heartbeat_timeout_s;
    // Truncated, so the suggestion itself fits.
    let mut fixes = vec![format!(
        "--speed {:.2} or slower",
        (planned_s / need * 100.0).floor() / 100.0
    )];
    if let Some(r) = (1..cfg.rounds)
        .rev()
        .find(|&r| needed_s(&cfg.plan_of(r), interval, hb) <= have)
    {
        fixes.push(format!("--rounds {r}"));
    }
    if interval > MIN_INTERVAL_S && needed_s(&plan, MIN_INTERVAL_S, hb) <= have {
        fixes.push(format!("--interval {MIN_INTERVAL_S}"));
    }
    Err(format!(
        "the fault plan does not fit the run: {} faults ({} round(s) × {} SIGKILLs + 1 SIGSTOP) \
         every {interval} s need about {need:.1} s of path following (a SIGKILL heals in ≤ \
         {KILL_HEAL_S} s, the SIGSTOP after the {hb} s heartbeat timeout), but the path is \
         planned to take {planned_s:.1} s: {have:.1} s at --speed {speed}. Use {}",
        plan.len(),
        cfg.rounds.max(1),
        cfg.victims.len(),
        fixes.join(", or "),
    ))
}

/// The supervision of a chaos run: the pipeline's, with the intensity limit raised so that the
/// plan's own restarts never give a role up (with room for two more per role). The note says
/// what was done.
pub fn supervision_for(plan: &[(String, i32)], pipeline: &Supervision) -> (Supervision, String) {
    let mut per_role = BTreeMap::<&str, u32>::new();
    for (role, _) in plan {
        *per_role.entry(role).or_default() += 1;
    }
    let most = per_role.values().copied().max().unwrap_or(0);
    let needed = most + 2;
    if pipeline.max_restarts >= needed {
        return (
            pipeline.clone(),
            format!(
                "chaos: supervision as the pipeline sets it (max_restarts = {} within {} s): the plan restarts a role at most {most} times",
                pipeline.max_restarts, pipeline.within_s
            ),
        );
    }
    let s = Supervision {
        max_restarts: needed,
        ..pipeline.clone()
    };
    let note = format!(
        "chaos: [supervision] max_restarts = {needed} within {} s for this run (the plan restarts a role up to {most} times; the pipeline allows {})",
        s.within_s, pipeline.max_restarts
    );
    (s, note)
}

/// Restart times over the healed SIGKILLs, ms (nearest rank).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RestartTimes {
    pub kills: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

impl RestartTimes {
    pub fn of(ms: &[f64]) -> Option<Self> {
        let mut v = ms.to_vec();
        v.sort_by(f64::total_cmp);
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        (!v.is_empty()).then(|| Self {
            kills: v.len(),
            p50_ms: rank(0.5),
            p99_ms: rank(0.99),
            max_ms: v[v.len() - 1],
        })
    }
}

/// The planned duration of the scenario's path, s (the planner role plans the same).
pub fn planned_time_s(sc: &Scenario) -> Result<f64> {
    let problem = srs_planner::Problem::from_scenario(sc)
        .with_context(|| format!("scenario {} cannot be planned", sc.name))?;
    let planner = srs_planner::planner_by_name("astar").context("planner not built in")?;
    let plan = planner
        .plan(&problem)
        .with_context(|| format!("planning {}", sc.name))?;
    Ok(plan.times.last().copied().unwrap_or(0.0))
}

/// A watched topic's publishers against its producer's faults: every sequence gap is a new
/// publisher (a restarted process) or a counted miss of the watcher.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicAccount {
    pub topic: &'static str,
    pub received: u64,
    pub lost: u64,
    pub publishers: u64,
    pub producer: String,
    pub faults: u64,
    /// One publisher, and one more per fault of its producer.
    pub explained: bool,
}

/// The account of every watched topic that has a producer.
pub fn account(summary: &Summary, producers: &Producers, monkey: &Monkey) -> Vec<TopicAccount> {
    summary
        .topics
        .iter()
        .filter_map(|t| {
            let role = producers.producer_of(t.topic)?;
            // The on-request path is not accounted: its planner is only asked once.
            producers.output_of(role)?;
            let faults = monkey.faults.iter().filter(|f| f.role == role).count() as u64;
            Some(TopicAccount {
                topic: t.topic,
                received: t.received,
                lost: t.lost,
                publishers: t.publishers,
                producer: role.to_owned(),
                faults,
                explained: t.publishers == 1 + faults,
            })
        })
        .collect()
}

/// Every check of the run that failed, the safe state first.
pub fn verdict(summary: &Summary, monkey: &Monkey, accounted: bool) -> Vec<String> {
    let mut failed = Vec::new();
    if let Some(s) = &summary.safe_state {
        failed.push(format!(
            "safe state: {s} (at {:.1} s)",
            summary.safe_state_at_s.unwrap_or(f64::NAN)
        ));
    }
    if !summary.reached || summary.collision_samples > 0 {
        failed.push(format!(
            "the goal was {} (tracker {}, final position error {:.3} m, heading error \
                 {:+.3} rad: tolerances in the summary above), {} samples with a collision",
            if summary.reached { "reached" } else { "missed" },
            summary.tracker_status,
            summary.final_position_error_m,
            summary.final_heading_error_rad,
            summary.collision_samples
        ));
    }
    let sent = monkey.faults.len();
    let healed = monkey.faults.iter().filter(|f| f.back_ms.is_some()).count();
    if !monkey.done() {
        failed.push(format!(
            "{sent} of {} planned faults sent, {healed} healed, before the run ended",
            monkey.plan.len()
        ));
    }
    if !accounted {
        failed.push("a topic had more or fewer publishers than its producer had restarts".into());
    }
    failed
}
