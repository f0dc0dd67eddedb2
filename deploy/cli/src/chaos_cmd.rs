//! `srs chaos SCENARIO`: the navigation run of `srs navigate` while roles are killed in turn
//! (SIGKILL, every role at least once, the link included) and one is frozen (SIGSTOP, found by
//! the supervisor from its silent heartbeat). The run must still reach the goal without a
//! collision; the table gives, per fault, the time from the signal to the role's first message
//! again, and the longest gap between gait commands.

use crate::navigate_cmd::{self, NavArgs};
use anyhow::Result;
use clap::Args;
use srs_msgs::{Heartbeat, RoleState};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Args)]
pub struct ChaosArgs {
    #[command(flatten)]
    pub nav: NavArgs,
    /// Wall seconds between faults, once the tracker follows the path.
    #[arg(long, default_value_t = 3.0)]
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
        let mut plan = Vec::new();
        for round in 0..a.rounds.max(1) {
            plan.extend(VICTIMS.iter().map(|r| (r.to_string(), libc::SIGKILL)));
            if round == 0 {
                plan.push((a.stop_role.clone(), libc::SIGSTOP));
            }
        }
        Self {
            interval: Duration::from_secs_f64(a.interval.max(0.5)),
            plan,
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
            at: now,
        });
        self.next += 1;
        self.next_at = Some(now + self.interval);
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
        let kills: Vec<f64> = self
            .faults
            .iter()
            .filter(|f| f.signal == "SIGKILL")
            .filter_map(|f| f.back_ms)
            .collect();
        if !kills.is_empty() {
            let mut k = kills.clone();
            k.sort_by(f64::total_cmp);
            println!(
                "SIGKILL → first message again: median {:.0} ms, max {:.0} ms over {} kills (goal ≤ 200 ms)",
                k[k.len() / 2],
                k[k.len() - 1],
                k.len()
            );
        }
        println!(
            "longest gap between gait commands: {:.0} ms",
            self.longest_command_gap_ms
        );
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

pub fn run(a: &ChaosArgs) -> Result<()> {
    let mut monkey = Monkey::new(a);
    let result = navigate_cmd::run_with(&a.nav, Some(&mut monkey));
    monkey.print();
    let summary = result?;
    let healed = monkey.done();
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
    let json = serde_json::json!({
        "seq_gaps_accounted": accounted,
        "topics": summary.topics,
        "reached": summary.reached,
        "collision_samples": summary.collision_samples,
        "faults": monkey.faults,
        "all_faults_healed": healed,
        "longest_command_gap_ms": monkey.longest_command_gap_ms,
    });
    std::fs::write(out.join("chaos.json"), serde_json::to_string_pretty(&json)?)?;
    println!("chaos report: {}", out.join("chaos.json").display());
    if !healed {
        anyhow::bail!(
            "not every fault was sent and healed before the run ended ({} of {} planned)",
            monkey.faults.len(),
            monkey.plan.len()
        );
    }
    if !accounted {
        anyhow::bail!("a topic had more or fewer publishers than its producer had restarts");
    }
    if !summary.reached || summary.collision_samples > 0 {
        anyhow::bail!(
            "under chaos the snake did not make it: reached {}, {} collision samples",
            summary.reached,
            summary.collision_samples
        );
    }
    Ok(())
}
