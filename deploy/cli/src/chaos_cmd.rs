//! `srs chaos SCENARIO`: the navigation run of `srs navigate` while roles are killed in turn
//! (SIGKILL, every role at least once, the link included) and one is frozen (SIGSTOP, found by
//! the supervisor from its silent heartbeat). The run must still reach the goal without a
//! collision; the table gives, per fault, the time from the signal to the role's first message
//! again, and the longest gap between gait commands.
//!
//! A plan that cannot fit the run is refused before anything starts (exit 2); the supervision
//! limits are raised for the run when the plan needs it (and said so); the run exits with
//! `srs`'s codes (docs/exit-codes.md), printing every check that failed (docs/supervision.md).

use crate::navigate_cmd::{self, NavArgs};
use crate::outcome::Outcome;
use anyhow::{Context, Result};
use clap::Args;
use srs_msgs::{Heartbeat, RoleState};
use srs_scenario::Scenario;
use srs_supervisor::{Pipeline, Supervision};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// What the up-front check assumes a SIGKILL takes to heal (restart and first message, s);
/// measured well below this (see the chaos table), so a plan that passes has room.
const KILL_HEAL_S: f64 = 0.5;
/// The shortest --interval: a fault is only sent once the previous one has healed anyway.
const MIN_INTERVAL_S: f64 = 0.5;

#[derive(Debug, Clone, Args)]
pub struct ChaosArgs {
    #[command(flatten)]
    pub nav: NavArgs,
    /// Wall seconds between faults, once the tracker follows the path (at least 0.5).
    #[arg(long, default_value_t = 3.0, value_parser = crate::outcome::positive, allow_negative_numbers = true)]
    pub interval: f64,
    /// Rounds over the roles (each round kills every role once).
    #[arg(long, default_value_t = 1)]
    pub rounds: u32,
    /// The role frozen with SIGSTOP once, after the first round of kills.
    #[arg(long, default_value = "planner")]
    pub stop_role: String,
}

/// Kill order: the link last in a round, so the others' restarts are timed on a running sim.
const VICTIMS: [&str; 5] = ["controller", "tracker", "sensing", "planner", "link"];

/// One fault and what came of it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Fault {
    pub role: String,
    pub signal: &'static str,
    pub old_pid: u32,
    pub new_pid: Option<u32>,
    /// Signal → the new process's ready heartbeat, ms.
    pub ready_ms: Option<f64>,
    /// Signal → the role's first message again (its output topic; the heartbeat for a role
    /// that publishes only on request), ms.
    pub back_ms: Option<f64>,
    /// When the signal was sent, CLOCK_MONOTONIC s: the stamps of a real-time run's messages
    /// (state.csv, body.csv), to find what a fault did to the snake.
    pub monotonic_s: f64,
    #[serde(skip)]
    at: Instant,
}

/// The chaos monkey, driven from the navigation watcher's loop.
pub struct Monkey {
    interval: Duration,
    plan: Vec<(String, i32)>,
    next: usize,
    next_at: Option<Instant>,
    pids: BTreeMap<String, u32>,
    pub faults: Vec<Fault>,
    last_command: Option<Instant>,
    pub longest_command_gap_ms: f64,
}

/// The topic whose messages show a role is back (`None`: its heartbeat).
fn output_of(role: &str) -> Option<&'static str> {
    match role {
        "controller" => Some("command"),
        "tracker" => Some("steering"),
        "sensing" => Some("state"),
        "link" => Some("mocap"),
        _ => None,
    }
}

impl Monkey {
    pub fn new(a: &ChaosArgs) -> Self {
        Self {
            interval: Duration::from_secs_f64(a.interval.max(MIN_INTERVAL_S)),
            plan: fault_plan(a.rounds, &a.stop_role),
            next: 0,
            next_at: None,
            pids: BTreeMap::new(),
            faults: Vec::new(),
            last_command: None,
            longest_command_gap_ms: 0.0,
        }
    }

    pub fn on_heartbeat(&mut self, h: &Heartbeat, now: Instant) {
        let role = h.role.as_str();
        if !VICTIMS.contains(&role) || h.state() != Some(RoleState::Ready) {
            return;
        }
        self.pids.insert(role.to_owned(), h.pid);
        for f in self.faults.iter_mut().filter(|f| f.role == role) {
            if f.new_pid.is_none() && h.pid != f.old_pid {
                f.new_pid = Some(h.pid);
                f.ready_ms = Some(ms(f.at, now));
                if output_of(role).is_none() {
                    f.back_ms = f.ready_ms;
                }
            }
        }
    }

    /// A message on `topic` arrived at `now`.
    pub fn on_message(&mut self, topic: &str, now: Instant) {
        if topic == "command" {
            if let Some(prev) = self.last_command {
                self.longest_command_gap_ms = self.longest_command_gap_ms.max(ms(prev, now));
            }
            self.last_command = Some(now);
        }
        for f in &mut self.faults {
            // Only from the new process: its ready heartbeat is seen first.
            if f.back_ms.is_none() && f.new_pid.is_some() && output_of(&f.role) == Some(topic) {
                f.back_ms = Some(ms(f.at, now));
            }
        }
    }

    /// Sends the next fault when it is due (only while the path is followed).
    pub fn tick(&mut self, now: Instant, tracking: bool) {
        if !tracking || self.next >= self.plan.len() {
            return;
        }
        // A fault only once the previous one has healed, so each is timed on its own.
        if self.faults.last().is_some_and(|f| f.back_ms.is_none()) {
            return;
        }
        let due = *self.next_at.get_or_insert(now + self.interval);
        if now < due {
            return;
        }
        let (role, signal) = self.plan[self.next].clone();
        let Some(&pid) = self.pids.get(&role) else {
            return;
        };
        // SAFETY: a signal to a role process of this private pipeline, by its heartbeat pid.
        unsafe { libc::kill(pid as libc::pid_t, signal) };
        let name = if signal == libc::SIGSTOP {
            "SIGSTOP"
        } else {
            "SIGKILL"
        };
        eprintln!("chaos: {name} {role} (pid {pid})");
        self.faults.push(Fault {
            role,
            signal: name,
            old_pid: pid,
            new_pid: None,
            ready_ms: None,
            back_ms: None,
            monotonic_s: srs_runtime::now_ns() as f64 * 1e-9,
            at: now,
        });
        self.next += 1;
        self.next_at = Some(now + self.interval);
    }

    /// SIGKILL → first message again over the kills that healed.
    fn restart_times(&self) -> Option<RestartTimes> {
        let kills: Vec<f64> = self
            .faults
            .iter()
            .filter(|f| f.signal == "SIGKILL")
            .filter_map(|f| f.back_ms)
            .collect();
        RestartTimes::of(&kills)
    }

    /// Every planned fault sent and healed.
    pub fn done(&self) -> bool {
        self.next >= self.plan.len() && self.faults.iter().all(|f| f.back_ms.is_some())
    }

    pub fn print(&self) {
        println!();
        println!(
            "{:<11} {:<8} {:>8} {:>8} {:>10} {:>12}",
            "ROLE", "SIGNAL", "OLD PID", "NEW PID", "READY MS", "BACK MS"
        );
        let opt = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.0}"));
        for f in &self.faults {
            println!(
                "{:<11} {:<8} {:>8} {:>8} {:>10} {:>12}",
                f.role,
                f.signal,
                f.old_pid,
                f.new_pid.map_or("-".into(), |p| p.to_string()),
                opt(f.ready_ms),
                opt(f.back_ms)
            );
        }
        if let Some(r) = self.restart_times() {
            println!(
                "SIGKILL → first message again: p50 {:.0} ms, p99 {:.0} ms, max {:.0} ms over {} kills (goal p99 ≤ 200 ms)",
                r.p50_ms, r.p99_ms, r.max_ms, r.kills
            );
        }
        println!(
            "longest gap between gait commands: {:.0} ms",
            self.longest_command_gap_ms
        );
    }
}

/// The faults in the order they are sent: each round SIGKILLs every role once, the link last;
/// after the first round, one role is frozen (SIGSTOP).
fn fault_plan(rounds: u32, stop_role: &str) -> Vec<(String, i32)> {
    let mut plan = Vec::new();
    for round in 0..rounds.max(1) {
        plan.extend(VICTIMS.iter().map(|r| (r.to_string(), libc::SIGKILL)));
        if round == 0 {
            plan.push((stop_role.to_owned(), libc::SIGSTOP));
        }
    }
    plan
}

/// Wall seconds of path following a plan needs: the first fault an interval after tracking
/// starts, each next one an interval later or once the previous has healed (a SIGSTOP heals
/// only after the supervisor's heartbeat timeout), and the last one healed.
fn needed_s(plan: &[(String, i32)], interval: f64, heartbeat_timeout_s: f64) -> f64 {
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

/// Refuses a plan that cannot be sent and healed while the path is followed, saying how long
/// a run it needs and what would fit.
fn check_fits(
    a: &ChaosArgs,
    plan: &[(String, i32)],
    planned_s: f64,
    sup: &Supervision,
) -> Result<(), String> {
    let speed = a.nav.speed;
    let interval = a.interval;
    let need = needed_s(plan, interval, sup.heartbeat_timeout_s);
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
    if let Some(r) = (1..a.rounds)
        .rev()
        .find(|&r| needed_s(&fault_plan(r, &a.stop_role), interval, hb) <= have)
    {
        fixes.push(format!("--rounds {r}"));
    }
    if interval > MIN_INTERVAL_S && needed_s(plan, MIN_INTERVAL_S, hb) <= have {
        fixes.push(format!("--interval {MIN_INTERVAL_S}"));
    }
    Err(format!(
        "the fault plan does not fit the run: {} faults ({} round(s) × {} SIGKILLs + 1 SIGSTOP) \
         every {interval} s need about {need:.1} s of path following (a SIGKILL heals in ≤ \
         {KILL_HEAL_S} s, the SIGSTOP after the {hb} s heartbeat timeout), but the path is \
         planned to take {planned_s:.1} s: {have:.1} s at --speed {speed}. Use {}",
        plan.len(),
        a.rounds.max(1),
        VICTIMS.len(),
        fixes.join(", or "),
    ))
}

/// The supervision of a chaos run: the pipeline's, with the intensity limit raised so that the
/// plan's own restarts never give a role up (with room for two more per role). The note says
/// what was done.
fn supervision_for(plan: &[(String, i32)], pipeline: &Supervision) -> (Supervision, String) {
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
#[derive(Debug, Clone, Copy, serde::Serialize)]
struct RestartTimes {
    kills: usize,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
}

impl RestartTimes {
    fn of(ms: &[f64]) -> Option<Self> {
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

/// The role that publishes a topic of the navigation pipeline.
fn producer_of(topic: &str) -> Option<&'static str> {
    Some(match topic {
        "mocap" => "link",
        "state" => "sensing",
        "steering" => "tracker",
        "command" => "controller",
        _ => return None,
    })
}

fn ms(from: Instant, to: Instant) -> f64 {
    to.saturating_duration_since(from).as_secs_f64() * 1e3
}

/// The planned duration of the scenario's path, s (the planner role plans the same).
fn planned_time_s(a: &NavArgs) -> Result<f64> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let problem = srs_planner::Problem::from_scenario(&sc)
        .with_context(|| format!("scenario {} cannot be planned", a.scenario.display()))?;
    let planner = srs_planner::planner_by_name("astar").context("planner not built in")?;
    let plan = planner
        .plan(&problem)
        .with_context(|| format!("planning {}", a.scenario.display()))?;
    Ok(plan.times.last().copied().unwrap_or(0.0))
}

/// Every check of the run that failed, the safe state first.
fn verdict(summary: &navigate_cmd::Summary, monkey: &Monkey, accounted: bool) -> Vec<String> {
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

pub fn run(a: &ChaosArgs) -> Result<()> {
    // The supervisor's errors (a role given up, a start that failed, a silent role killed) say
    // why a run went wrong; its per-restart notes are left to RUST_LOG. Roles inherit this.
    if std::env::var_os("RUST_LOG").is_none() {
        // SAFETY: no other thread exists yet (the pipeline starts below).
        unsafe { std::env::set_var("RUST_LOG", "warn,srs_supervisor=error") };
    }
    srs_runtime::init_tracing(srs_runtime::LogFormat::Text);
    if !(a.interval.is_finite() && a.interval >= MIN_INTERVAL_S) {
        return Err(Outcome::usage(format!(
            "--interval {}: must be at least {MIN_INTERVAL_S} s",
            a.interval
        ))
        .into());
    }
    if !(a.nav.speed.is_finite() && a.nav.speed > 0.0 && a.nav.speed <= 50.0) {
        return Err(Outcome::usage(format!("--speed {}: must be in (0, 50]", a.nav.speed)).into());
    }
    let pipeline = Pipeline::load(&navigate_cmd::pipeline_path(&a.nav))?;
    let mut monkey = Monkey::new(a);
    let planned = planned_time_s(&a.nav)?;
    let base = a.nav.supervision.as_ref().unwrap_or(&pipeline.supervision);
    if let Err(why) = check_fits(a, &monkey.plan, planned, base) {
        return Err(Outcome::usage(format!("chaos: {why}")).into());
    }
    let (supervision, note) = supervision_for(&monkey.plan, base);
    println!("{note}");
    let nav = NavArgs {
        supervision: Some(supervision.clone()),
        ..a.nav.clone()
    };
    let result = navigate_cmd::run_with(&nav, Some(&mut monkey));
    monkey.print();
    let summary = result?;
    let out = navigate_cmd::out_dir(&a.nav)?;
    // Every sequence gap is a new publisher (a restarted process) or a counted miss of ours.
    let mut accounted = true;
    println!();
    println!(
        "{:<9} {:>9} {:>6} {:>10} {:>11} {:>16}",
        "TOPIC", "RECEIVED", "LOST", "PUBLISHERS", "PRODUCER", "FAULTS OF IT"
    );
    for t in &summary.topics {
        let Some(role) = producer_of(t.topic) else {
            continue;
        };
        let faults = monkey.faults.iter().filter(|f| f.role == role).count() as u64;
        let ok = t.publishers == 1 + faults;
        accounted &= ok;
        println!(
            "{:<9} {:>9} {:>6} {:>10} {:>11} {:>16}{}",
            t.topic,
            t.received,
            t.lost,
            t.publishers,
            role,
            faults,
            if ok { "" } else { "  ← unexplained" }
        );
    }
    let failed = verdict(&summary, &monkey, accounted);
    let outcome = chaos_outcome(&summary, &failed);
    let code = outcome.as_ref().map_or(0, |o| o.code as u8);
    println!();
    if failed.is_empty() {
        println!(
            "chaos: passed: goal reached, 0 collisions, every fault healed, every gap explained"
        );
    }
    for why in &failed {
        println!("chaos: FAILED (exit {code}): {why}");
    }
    let json = serde_json::json!({
        "exit_code": code,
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
    });
    let file = out.join("chaos.json");
    crate::outfile::write(&file, serde_json::to_string_pretty(&json)?)?;
    println!("chaos report: {}", file.display());
    match outcome {
        Some(o) => Err(o.into()),
        None => Ok(()),
    }
}

/// The run's outcome when a check failed: timed out or interrupted as the navigation was,
/// otherwise missed (exit 1); every failed check is in the reason.
fn chaos_outcome(summary: &navigate_cmd::Summary, failed: &[String]) -> Option<Outcome> {
    if failed.is_empty() {
        return None;
    }
    let reason = format!("chaos: {}", failed.join("; "));
    Some(match summary.outcome {
        "timed_out" => Outcome::timed_out(reason),
        "interrupted" => Outcome::interrupted(reason),
        _ => Outcome::missed(reason),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chaos_args(rounds: u32, speed: f64, interval: f64) -> ChaosArgs {
        ChaosArgs {
            nav: NavArgs {
                scenario: "x.toml".into(),
                out: None,
                speed,
                phi_rate_limit: None,
                pipeline: None,
                timeout: None,
                calibration: None,
                supervision: None,
            },
            interval,
            rounds,
            stop_role: "planner".into(),
        }
    }

    #[test]
    fn a_plan_that_cannot_fit_is_refused_with_what_would() {
        let sup = Supervision::default();
        let args = chaos_args;
        // 6 rounds: 30 SIGKILLs + 1 SIGSTOP every 0.5 s ≈ 0.5 + 29 × 0.5 + 2.5 + 0.5 = 18 s.
        let plan = fault_plan(6, "planner");
        assert_eq!(plan.len(), 31);
        let need = needed_s(&plan, 0.5, sup.heartbeat_timeout_s);
        assert!((need - 18.0).abs() < 1e-9, "{need}");
        assert!(check_fits(&args(6, 1.0, 0.5), &plan, 29.1, &sup).is_ok());
        // The case: 10 rounds at 4× on a 29 s path.
        let plan = fault_plan(10, "planner");
        let e = check_fits(&args(10, 4.0, 1.0), &plan, 29.1, &sup).unwrap_err();
        assert!(
            e.contains("51 faults")
                && e.contains("need about 53.0 s")
                && e.contains("7.3 s at --speed 4"),
            "{e}"
        );
        // Not even one round fits at 4× (5 faults + the SIGSTOP ≈ 9 s): only a slower run.
        assert!(
            !e.contains("--rounds") && !e.contains("--interval 0.5"),
            "{e}"
        );
        // The suggested speed fits.
        let speed: f64 = e
            .split("Use --speed ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .and_then(|v| v.parse().ok())
            .expect("a suggested speed");
        assert!(check_fits(&args(10, speed, 1.0), &plan, 29.1, &sup).is_ok());
        // At 2× (14.6 s): fewer rounds would do; for 2 rounds every 3 s, a shorter interval.
        let e = check_fits(&args(10, 2.0, 1.0), &plan, 29.1, &sup).unwrap_err();
        assert!(e.ends_with("or --rounds 2"), "{e}");
        let two = fault_plan(2, "planner");
        let e = check_fits(&args(2, 2.0, 3.0), &two, 29.1, &sup).unwrap_err();
        assert!(e.ends_with("or --interval 0.5"), "{e}");
    }

    #[test]
    fn chaos_raises_the_intensity_limit_only_when_its_plan_needs_it() {
        let sup = Supervision::default();
        let (s, note) = supervision_for(&fault_plan(1, "planner"), &sup);
        assert_eq!(s, sup, "{note}");
        let (s, note) = supervision_for(&fault_plan(6, "planner"), &sup);
        assert_eq!(s.max_restarts, 9, "planner: 6 kills + 1 stop + 2");
        assert!(note.contains("max_restarts = 9 within 30 s"), "{note}");
    }

    #[test]
    fn the_verdict_says_why_and_picks_the_exit_code() {
        let mut summary = navigate_cmd::Summary {
            scenario: "fig10a".into(),
            reached: true,
            tracker_status: "done".into(),
            final_position_error_m: 0.05,
            final_heading_error_rad: 0.01,
            time_to_goal_s: 30.0,
            planned_time_s: 29.1,
            path_length_m: 3.5,
            max_cross_track_m: 0.1,
            body_inside_boxes: 1.0,
            max_excursion_m: 0.0,
            collision_samples: 0,
            mocap_samples: 3000,
            phi_rate_limit: None,
            outcome: "reached",
            failure: None,
            safe_state: None,
            safe_state_at_s: None,
            restarts: 0,
            topics: Vec::new(),
        };
        let args = chaos_args(1, 1.0, 0.5);
        let mut monkey = Monkey::new(&args);
        monkey.next = monkey.plan.len();
        assert!(verdict(&summary, &monkey, true).is_empty(), "all well");
        assert!(chaos_outcome(&summary, &[]).is_none());
        let v = verdict(&summary, &monkey, false);
        assert_eq!(v.len(), 1);
        assert!(v[0].contains("more or fewer publishers"), "{v:?}");
        assert_eq!(
            chaos_outcome(&summary, &v).map(|o| o.code),
            Some(crate::outcome::Code::Missed)
        );
        monkey.next = 2;
        let v = verdict(&summary, &monkey, true);
        assert_eq!(v.len(), 1);
        assert!(v[0].contains("planned faults sent"), "{v:?}");
        summary.reached = false;
        summary.tracker_status = "failed".into();
        summary.safe_state =
            Some("role planner given up after 6 restarts in 20.1 s (limit 5 within 30 s)".into());
        summary.safe_state_at_s = Some(31.0);
        let v = verdict(&summary, &monkey, true);
        assert_eq!(
            v[0],
            "safe state: role planner given up after 6 restarts in 20.1 s (limit 5 within 30 s) (at 31.0 s)"
        );
        assert_eq!(v.len(), 3, "{v:?}");
        assert!(v[1].starts_with("the goal was missed"), "{v:?}");
        assert!(
            v[2].contains("0 of 6 planned faults sent, 0 healed"),
            "{v:?}"
        );
        summary.outcome = "timed_out";
        let o = chaos_outcome(&summary, &v).unwrap();
        assert_eq!(o.code, crate::outcome::Code::TimedOut);
        assert!(
            o.reason.starts_with("chaos: safe state: role planner"),
            "{o}"
        );
    }

    #[test]
    fn restart_times_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let r = RestartTimes::of(&v).unwrap();
        assert_eq!((r.p50_ms, r.p99_ms, r.max_ms), (50.0, 99.0, 100.0));
        let r = RestartTimes::of(&[7.0]).unwrap();
        assert_eq!((r.p50_ms, r.p99_ms), (7.0, 7.0));
        assert!(RestartTimes::of(&[]).is_none());
    }
}
