//! The fault injector of `srs chaos`: while the navigation run follows its path, roles are
//! killed in turn (SIGKILL, every producer at least once, the link last) and one is frozen
//! (SIGSTOP, found by the supervisor from its silent heartbeat). [`Monkey`] watches the run as a
//! [`crate::navigate::Observer`] and times, per fault, the signal to the role's first message
//! again. The plan, its up-front checks and the verdict are in [`plan`].

pub mod plan;
pub mod report;

pub use plan::{
    ChaosConfig, KILL_HEAL_S, MIN_INTERVAL_S, RestartTimes, TopicAccount, account, check_fits,
    needed_s, planned_time_s, supervision_for, verdict,
};

use crate::navigate::{Observer, Producers};
use srs_msgs::{Heartbeat, RoleState};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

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
    /// The faults in the order they are sent: (role, signal).
    pub plan: Vec<(String, i32)>,
    pub(crate) next: usize,
    next_at: Option<Instant>,
    pids: BTreeMap<String, u32>,
    producers: Producers,
    pub faults: Vec<Fault>,
    last_command: Option<Instant>,
    pub longest_command_gap_ms: f64,
}

fn ms(from: Instant, to: Instant) -> f64 {
    to.saturating_duration_since(from).as_secs_f64() * 1e3
}

impl Monkey {
    pub fn new(cfg: &ChaosConfig, producers: Producers) -> Self {
        Self {
            interval: Duration::from_secs_f64(cfg.interval_s.max(MIN_INTERVAL_S)),
            plan: cfg.plan(),
            next: 0,
            next_at: None,
            pids: BTreeMap::new(),
            producers,
            faults: Vec::new(),
            last_command: None,
            longest_command_gap_ms: 0.0,
        }
    }

    fn is_victim(&self, role: &str) -> bool {
        self.plan.iter().any(|(r, _)| r == role)
    }

    /// SIGKILL → first message again over the kills that healed.
    pub fn restart_times(&self) -> Option<RestartTimes> {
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
}

impl Observer for Monkey {
    fn heartbeat(&mut self, h: &Heartbeat, now: Instant) {
        let role = h.role.as_str();
        if !self.is_victim(role) || h.state() != Some(RoleState::Ready) {
            return;
        }
        self.pids.insert(role.to_owned(), h.pid);
        let heartbeat_only = self.producers.output_of(role).is_none();
        for f in self.faults.iter_mut().filter(|f| f.role == role) {
            if f.new_pid.is_none() && h.pid != f.old_pid {
                f.new_pid = Some(h.pid);
                f.ready_ms = Some(ms(f.at, now));
                if heartbeat_only {
                    f.back_ms = f.ready_ms;
                }
            }
        }
    }

    fn message(&mut self, topic: &str, now: Instant) {
        if topic == "command" {
            if let Some(prev) = self.last_command {
                self.longest_command_gap_ms = self.longest_command_gap_ms.max(ms(prev, now));
            }
            self.last_command = Some(now);
        }
        for f in &mut self.faults {
            // Only from the new process: its ready heartbeat is seen first.
            if f.back_ms.is_none()
                && f.new_pid.is_some()
                && self.producers.output_of(&f.role) == Some(topic)
            {
                f.back_ms = Some(ms(f.at, now));
            }
        }
    }

    /// Sends the next fault when it is due (only while the path is followed).
    fn tick(&mut self, now: Instant, tracking: bool) {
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
}

#[cfg(test)]
mod tests;
