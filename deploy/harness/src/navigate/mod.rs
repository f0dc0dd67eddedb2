//! The closed loop of paper §5.3 in the simulator, as real processes: starts the navigation
//! pipeline through the launcher in a private prefix, asks the planner for a path, lets the
//! tracker follow it, records everything until the tracker is done (or fails, or time runs out)
//! and stops the pipeline. [`score`] judges what was recorded.
//!
//! What watches the run from outside (a progress bar, the fault injector of [`crate::chaos`])
//! is an [`Observer`]: the run calls it and knows nothing else about it.

pub mod calibration;
pub mod choose;
pub mod files;
pub mod graph;
pub mod report;
pub mod score;

pub use choose::{ChooseError, choose_implementation};
pub use graph::{Producer, Producers, ProducersError};
pub use score::{
    Asked, Ending, GoalJudgement, Record, Scored, Summary, TopicStats, body_points, judge_goal,
    score, secs,
};

use anyhow::Result;
use srs_msgs::{
    GaitCommand, Heartbeat, MocapFrame, Path, PathStatus, PlanRequest, RoleState, SnakeState,
    Steering, TrackStatus,
};
use srs_runtime::{ClockMode, CommonArgs, Flow, Shell, WaitMode};
use srs_scenario::Scenario;
use srs_supervisor::{Launcher, LauncherOptions, Pipeline, RunOutcome, StopHandle};
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Watches a navigation run. Every method has a default that does nothing.
pub trait Observer {
    /// The pipeline is about to start in `prefix`.
    fn launched(&mut self, _prefix: &str) {}
    /// A heartbeat arrived at `now`.
    fn heartbeat(&mut self, _h: &Heartbeat, _now: Instant) {}
    /// Messages on `topic` arrived at `now`.
    fn message(&mut self, _topic: &str, _now: Instant) {}
    /// Once per wake-up of the watcher; `tracking`: the tracker follows the path.
    fn tick(&mut self, _now: Instant, _tracking: bool) {}
    /// The supervisor reached its safe state: the run stops.
    fn safe_state(&mut self) {}
    /// Every role is ready: the plan is requested from `planner`.
    fn planning(&mut self, _planner: &str) {}
    /// The planner's path (status ok) came.
    fn path(&mut self, _path: &Path) {}
    /// The tracker's steering for the run's request, while it follows the path.
    fn steering(&mut self, _s: &Steering) {}
    /// The watcher stopped.
    fn finished(&mut self) {}
}

impl Observer for () {}

impl<T: Observer + ?Sized> Observer for &mut T {
    fn launched(&mut self, prefix: &str) {
        (**self).launched(prefix)
    }
    fn heartbeat(&mut self, h: &Heartbeat, now: Instant) {
        (**self).heartbeat(h, now)
    }
    fn message(&mut self, topic: &str, now: Instant) {
        (**self).message(topic, now)
    }
    fn tick(&mut self, now: Instant, tracking: bool) {
        (**self).tick(now, tracking)
    }
    fn safe_state(&mut self) {
        (**self).safe_state()
    }
    fn planning(&mut self, planner: &str) {
        (**self).planning(planner)
    }
    fn path(&mut self, path: &Path) {
        (**self).path(path)
    }
    fn steering(&mut self, s: &Steering) {
        (**self).steering(s)
    }
    fn finished(&mut self) {
        (**self).finished()
    }
}

/// Both observers, the first first.
impl<A: Observer, B: Observer> Observer for (A, B) {
    fn launched(&mut self, prefix: &str) {
        self.0.launched(prefix);
        self.1.launched(prefix);
    }
    fn heartbeat(&mut self, h: &Heartbeat, now: Instant) {
        self.0.heartbeat(h, now);
        self.1.heartbeat(h, now);
    }
    fn message(&mut self, topic: &str, now: Instant) {
        self.0.message(topic, now);
        self.1.message(topic, now);
    }
    fn tick(&mut self, now: Instant, tracking: bool) {
        self.0.tick(now, tracking);
        self.1.tick(now, tracking);
    }
    fn safe_state(&mut self) {
        self.0.safe_state();
        self.1.safe_state();
    }
    fn planning(&mut self, planner: &str) {
        self.0.planning(planner);
        self.1.planning(planner);
    }
    fn path(&mut self, path: &Path) {
        self.0.path(path);
        self.1.path(path);
    }
    fn steering(&mut self, s: &Steering) {
        self.0.steering(s);
        self.1.steering(s);
    }
    fn finished(&mut self) {
        self.0.finished();
        self.1.finished();
    }
}

/// One navigation run to do.
pub struct RunSpec<'a> {
    /// The scenario, its robot's boxes as planned (a calibration already applied).
    pub scenario: &'a Scenario,
    /// Its file, absolute: the simulator role reads it (`{scenario}`).
    pub scenario_file: PathBuf,
    pub pipeline: Pipeline,
    /// Who produces the watched topics ([`Producers::of_pipeline`]).
    pub producers: Producers,
    /// Sim seconds per wall second.
    pub speed: f64,
    /// Sim seconds allowed after the plan (default 3 × the planned time + 30 s).
    pub timeout: Option<f64>,
    /// The tracker's config file, absolute (`{tracker_config}`).
    pub tracker_config: PathBuf,
    /// Where the role binaries are.
    pub bin_dirs: Vec<PathBuf>,
}

/// What a run left: the record (or why the watcher failed) and the launcher's outcome.
pub struct Ran {
    pub record: Result<Record>,
    pub outcome: RunOutcome,
}

/// Runs the pipeline of `spec` until the tracker is done, a deadline passes or Ctrl-C.
pub fn run(spec: RunSpec<'_>, observer: &mut dyn Observer) -> Result<Ran> {
    let request = srs_planner::msgs::request_from_scenario(spec.scenario, 1)?;
    let prefix = format!("nav_{}_", std::process::id());
    let common = CommonArgs {
        prefix: prefix.clone(),
        wait: WaitMode::Event,
        clock: if spec.speed == 1.0 {
            ClockMode::Monotonic
        } else {
            ClockMode::Source
        },
        ..CommonArgs::default()
    };
    let launcher = Launcher::new(
        spec.pipeline,
        LauncherOptions {
            common: common.clone(),
            bin_dirs: spec.bin_dirs,
            stop_timeout: Duration::from_secs(3),
            vars: vec![
                ("scenario".into(), spec.scenario_file.display().to_string()),
                ("speed".into(), spec.speed.to_string()),
                (
                    "tracker_config".into(),
                    spec.tracker_config.display().to_string(),
                ),
            ],
            // Roles log warnings only, unless the user asked for more.
            env: vec![(
                "RUST_LOG".into(),
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )],
        },
    )?;
    observer.launched(&prefix);
    let stop = StopHandle::default();
    let launcher_stop = stop.clone();
    let pipeline_thread = std::thread::spawn(move || launcher.run_until(&launcher_stop));
    let needed = spec.producers.roles();
    let record = watch(&common, request, spec.timeout, &needed, observer);
    stop.stop();
    let outcome = pipeline_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the launcher thread panicked"))??;
    Ok(Ran { record, outcome })
}

/// Drains a subscriber into `into`, telling the observer when something came.
fn drain<M: Copy + std::fmt::Debug + srs_msgs::Message>(
    sub: &mut srs_runtime::Sub<M>,
    into: &mut Vec<M>,
    topic: &str,
    now: Instant,
    observer: &mut dyn Observer,
) -> Result<()> {
    let n = into.len();
    while let Some(m) = sub.recv()? {
        into.push(m);
    }
    if into.len() > n {
        observer.message(topic, now);
    }
    Ok(())
}

/// The navigation node: waits for the roles, requests the plan, records until the end.
fn watch(
    common: &CommonArgs,
    request: PlanRequest,
    timeout: Option<f64>,
    needed: &[String],
    observer: &mut dyn Observer,
) -> Result<Record> {
    let mut own = common.clone();
    own.clock = ClockMode::Monotonic;
    let mut shell = Shell::new("navigate", "cli", &own)?;
    let mut heartbeats = shell.subscriber::<Heartbeat>()?;
    let mut states = shell.subscriber::<SnakeState>()?;
    let mut paths = shell.subscriber::<Path>()?;
    let mut steering = shell.subscriber::<Steering>()?;
    let mut mocap = shell.subscriber::<MocapFrame>()?;
    let mut commands = shell.subscriber::<GaitCommand>()?;
    let mut requests = shell.publisher::<PlanRequest>()?;
    let mut ready = BTreeSet::new();
    let mut rec = Record::default();
    let started = Instant::now();
    let mut requested: Option<Instant> = None;
    // Sim time to give up at, and the seconds allowed.
    let mut deadline: Option<(f64, f64)> = None;
    let mut failure: Option<String> = None;
    // Set on every stop of ours: `Shell::run` ending without it was Ctrl-C (SIGINT/SIGTERM).
    let mut ended = false;
    let stop = |ended: &mut bool| {
        *ended = true;
        Flow::Stop
    };
    shell.run(|ctx| {
        let now = ctx.now;
        let mut safe_state = false;
        while let Some(h) = heartbeats.recv()? {
            if h.state() == Some(RoleState::Ready) {
                ready.insert(h.role.as_str().to_owned());
            }
            // The supervisor degrades when it gives a role up and holds the roles that command
            // the snake: nothing moves any more, so the run is over (its reason comes with the
            // launcher's outcome).
            safe_state |= h.role.as_str() == "supervisor" && h.state() == Some(RoleState::Degraded);
            observer.heartbeat(&h, now);
        }
        if safe_state {
            observer.safe_state();
            return Ok(stop(&mut ended));
        }
        drain(&mut states, &mut rec.states, "state", now, observer)?;
        drain(&mut mocap, &mut rec.mocap, "mocap", now, observer)?;
        drain(&mut commands, &mut rec.commands, "command", now, observer)?;
        observer.tick(now, rec.tracking_from.is_some());
        let now_sim = rec.states.last().map(|s| secs(s.header.stamp_ns));
        let Some(requested_at) = requested else {
            if started.elapsed() > Duration::from_secs(60) {
                failure = Some(format!(
                    "timed out after 60 s waiting for the roles: have {ready:?}, need {needed:?}"
                ));
                return Ok(stop(&mut ended));
            }
            let pose_ok = rec.states.last().is_some_and(|s| s.pose_valid != 0);
            if needed.iter().all(|r| ready.contains(r)) && pose_ok {
                observer.planning(
                    srs_msgs::PlannerKind::from_u8(request.planner).map_or("?", |p| p.as_str()),
                );
                requests.send(request)?;
                requested = Some(Instant::now());
            }
            return Ok(Flow::Continue);
        };
        if rec.path.is_none() && requested_at.elapsed() > Duration::from_secs(60) {
            failure = Some("timed out after 60 s waiting for the planner's path".into());
            return Ok(stop(&mut ended));
        }
        while let Some(p) = paths.recv()? {
            if p.request_id == request.request_id && rec.path.is_none() {
                if p.status() != PathStatus::Ok {
                    rec.path = Some(p);
                    return Ok(stop(&mut ended));
                }
                let planned = p.nodes().last().map_or(0.0, |n| n.t);
                observer.path(&p);
                rec.path = Some(p);
                let allowed = timeout.unwrap_or(3.0 * planned + 30.0);
                deadline = Some((now_sim.unwrap_or(0.0) + allowed, allowed));
            }
        }
        while let Some(s) = steering.recv()? {
            observer.message("steering", now);
            let status = TrackStatus::from_u8(s.status);
            if rec.path.is_some() && s.request_id == request.request_id {
                if status == TrackStatus::Tracking && rec.tracking_from.is_none() {
                    rec.tracking_from = Some(secs(s.header.stamp_ns));
                }
                observer.steering(&s);
                if matches!(status, TrackStatus::Done | TrackStatus::Failed)
                    && rec.tracking_from.is_some()
                {
                    rec.status = Some(status);
                    rec.done_at = Some(secs(s.header.stamp_ns));
                    rec.steering.push(s);
                    observer.finished();
                    return Ok(stop(&mut ended));
                }
                rec.status = Some(status);
            }
            rec.steering.push(s);
        }
        if let (Some((d, allowed)), Some(t)) = (deadline, now_sim)
            && t > d
        {
            failure = Some(format!(
                "timed out after {allowed:.1} s (sim) following the path, before the tracker \
                 finished"
            ));
            return Ok(stop(&mut ended));
        }
        Ok(Flow::Continue)
    })?;
    observer.finished();
    let stats = |topic, s: srs_runtime::SubStats| TopicStats {
        topic,
        received: s.received,
        lost: s.lost,
        duplicated: s.duplicated,
        out_of_order: s.out_of_order,
        publishers: s.publishers,
    };
    rec.topics = vec![
        stats("mocap", mocap.stats()),
        stats("state", states.stats()),
        stats("steering", steering.stats()),
        stats("command", commands.stats()),
        stats("path", paths.stats()),
    ];
    // Said by the caller, with the distance left.
    rec.timed_out = failure;
    rec.interrupted = !ended;
    Ok(rec)
}

#[cfg(test)]
mod tests;
