//! `srs navigate SCENARIO`: the closed loop of paper §5.3 in the simulator, as real processes.
//!
//! Starts the navigation pipeline (sim, sensing, planner, tracker, ILC) through the launcher in
//! a private prefix, asks the planner for a path, lets the tracker follow it, watches everything
//! until the tracker is done (or fails, or time runs out), stops the pipeline, and writes the
//! planned path with its boxes, the body outline over time, the bending angles and a summary.

use crate::chaos_cmd::Monkey;
use crate::outcome::{Code, Outcome, positive};
use crate::plot::{Panel, Series, write_svg};
use anyhow::{Context, Result, bail};
use clap::Args;
use srs_msgs::{
    GaitCommand, Heartbeat, MocapFrame, Path, PathStatus, PlanRequest, RoleState, SnakeState,
    Steering, TrackStatus, wrap_angle,
};
use srs_planner::geometry::Footprint;
use srs_runtime::{ClockMode, CommonArgs, Flow, Shell, WaitMode};
use srs_scenario::Scenario;
use srs_supervisor::{Launcher, LauncherOptions, Pipeline, StopHandle, Supervision};
use std::fmt::Write as _;
use std::path::{Path as FsPath, PathBuf};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Args)]
pub struct NavArgs {
    /// Scenario with arena, start, goal, robot and obstacles (e.g. deploy/scenarios/fig10a.toml).
    pub scenario: PathBuf,
    /// Output directory (default out/navigate-<scenario name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Sim seconds per wall second (1 = real time).
    #[arg(long, default_value_t = 1.0, value_parser = positive, allow_negative_numbers = true)]
    pub speed: f64,
    /// Limit the change of the steering offset, per second (the paper's overshoot remedy).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub phi_rate_limit: Option<f64>,
    /// Pipeline file (default deploy/pipelines/navigate.toml of this checkout).
    #[arg(long)]
    pub pipeline: Option<PathBuf>,
    /// Give up this many sim seconds after the plan arrived (default: 3 × the planned time + 30 s).
    #[arg(long, value_parser = positive, allow_negative_numbers = true)]
    pub timeout: Option<f64>,
    /// Box sides from a table written by `srs calibrate` (×1.5, the paper's safety factor).
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Replaces the pipeline's `[supervision]` (`srs chaos` sets the limits its plan needs).
    #[arg(skip)]
    pub supervision: Option<Supervision>,
}

/// What one navigation run measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub scenario: String,
    pub reached: bool,
    pub tracker_status: String,
    pub final_position_error_m: f64,
    pub final_heading_error_rad: f64,
    pub time_to_goal_s: f64,
    pub planned_time_s: f64,
    pub path_length_m: f64,
    pub max_cross_track_m: f64,
    pub body_inside_boxes: f64,
    /// Farthest any body point got outside the boxes, m.
    pub max_excursion_m: f64,
    pub collision_samples: usize,
    pub mocap_samples: usize,
    pub phi_rate_limit: Option<f64>,
    /// `reached`, `missed`, `timed_out` or `interrupted`: what the exit code says
    /// (docs/exit-codes.md).
    pub outcome: &'static str,
    /// Why the run did not do what was asked (`None` when it did): `goal missed by d m …`,
    /// `timed out after T s …`, `safe state: role R given up after …`.
    pub failure: Option<String>,
    /// The supervisor's safe state, when a role was given up: its message.
    pub safe_state: Option<String>,
    /// When the safe state was reached, s since the pipeline started.
    pub safe_state_at_s: Option<f64>,
    /// Role restarts during the run.
    pub restarts: u32,
    /// Sequence accounting of what the watcher received, per topic.
    pub topics: Vec<TopicStats>,
}

impl Summary {
    /// The exit code and reason when the run did not do what was asked.
    pub fn outcome(&self) -> Option<Outcome> {
        let reason = self.failure.clone()?;
        Some(match self.outcome {
            "timed_out" => Outcome::timed_out(reason),
            "interrupted" => Outcome::interrupted(reason),
            _ => Outcome::missed(reason),
        })
    }
}

/// Received messages of a topic, the sequence numbers skipped within a publisher (messages this
/// watcher missed), and how many publishers (processes) sent them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TopicStats {
    pub topic: &'static str,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub publishers: u64,
}

#[derive(Default)]
struct Record {
    states: Vec<SnakeState>,
    steering: Vec<Steering>,
    mocap: Vec<MocapFrame>,
    commands: Vec<GaitCommand>,
    topics: Vec<TopicStats>,
    path: Option<Path>,
    tracking_from: Option<f64>,
    done_at: Option<f64>,
    status: Option<TrackStatus>,
    /// Why the watcher stopped before the tracker finished (a deadline passed).
    timed_out: Option<String>,
    /// Stopped by Ctrl-C.
    interrupted: bool,
}

fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Points along the body from a mocap frame: markers and the midpoints between them.
fn body_points(m: &MocapFrame) -> Vec<[f64; 2]> {
    let mk = m.markers();
    let mut pts = Vec::with_capacity(mk.len() * 2);
    for (i, p) in mk.iter().enumerate() {
        pts.push(*p);
        if let Some(q) = mk.get(i + 1) {
            pts.push([(p[0] + q[0]) / 2.0, (p[1] + q[1]) / 2.0]);
        }
    }
    pts
}

pub fn run(a: &NavArgs) -> Result<()> {
    let summary = run_with(a, None)?;
    match summary.outcome() {
        Some(o) => Err(o.into()),
        None => Ok(()),
    }
}

/// The output directory of a run.
pub fn out_dir(a: &NavArgs) -> Result<PathBuf> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    Ok(a.out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("out/navigate-{}", sc.name))))
}

/// The pipeline file of a run.
pub fn pipeline_path(a: &NavArgs) -> PathBuf {
    a.pipeline
        .clone()
        .unwrap_or_else(|| crate::repo_file("deploy/pipelines/navigate.toml"))
}

/// One navigation run, with a chaos monkey sending faults while the path is followed.
pub fn run_with(a: &NavArgs, monkey: Option<&mut Monkey>) -> Result<Summary> {
    let sc = Scenario::load(&a.scenario)
        .with_context(|| format!("loading scenario {}", a.scenario.display()))?;
    let setup = sc
        .planning()
        .with_context(|| format!("scenario {} cannot be navigated", a.scenario.display()))?;
    let (arena, goal) = (*setup.arena, *setup.goal);
    if !(a.speed.is_finite() && a.speed > 0.0 && a.speed <= 50.0) {
        bail!("--speed {}: must be in (0, 50]", a.speed);
    }
    let out = out_dir(a)?;
    crate::outfile::create_dir(&out)?;
    let scenario_abs = std::fs::canonicalize(&a.scenario)
        .with_context(|| format!("resolving {}", a.scenario.display()))?;
    let tracker_cfg = out.join("tracker.toml");
    let mut tcfg = String::new();
    if let Some(r) = a.phi_rate_limit {
        let _ = writeln!(tcfg, "phi_rate_limit = {r}");
    }
    crate::outfile::write(&tracker_cfg, tcfg)?;
    let mut pipeline = Pipeline::load(&pipeline_path(a))?;
    if let Some(s) = &a.supervision {
        pipeline.supervision = s.clone();
    }
    let prefix = format!("nav_{}_", std::process::id());
    let common = CommonArgs {
        prefix: prefix.clone(),
        wait: WaitMode::Event,
        clock: if a.speed == 1.0 {
            ClockMode::Monotonic
        } else {
            ClockMode::Source
        },
        ..CommonArgs::default()
    };
    let exe_dir = std::env::current_exe()?
        .parent()
        .map(PathBuf::from)
        .unwrap_or_default();
    let launcher = Launcher::new(
        pipeline,
        LauncherOptions {
            common: common.clone(),
            bin_dirs: vec![exe_dir],
            stop_timeout: Duration::from_secs(3),
            vars: vec![
                ("scenario".into(), scenario_abs.display().to_string()),
                ("speed".into(), a.speed.to_string()),
                (
                    "tracker_config".into(),
                    std::fs::canonicalize(&tracker_cfg)
                        .with_context(|| format!("resolving {}", tracker_cfg.display()))?
                        .display()
                        .to_string(),
                ),
            ],
            // Roles log warnings only, unless the user asked for more.
            env: vec![(
                "RUST_LOG".into(),
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )],
        },
    )?;
    println!(
        "srs navigate: {} (prefix {prefix}, sim speed {}×), output in {}",
        sc.name,
        a.speed,
        out.display()
    );
    let stop = StopHandle::default();
    let launcher_stop = stop.clone();
    let pipeline_thread = std::thread::spawn(move || launcher.run_until(&launcher_stop));
    let request = srs_planner::msgs::request_from_scenario(&sc, 1)?;
    let rec = watch(&common, request, a.timeout, monkey);
    stop.stop();
    let outcome = pipeline_thread
        .join()
        .map_err(|_| anyhow::anyhow!("the launcher thread panicked"))??;
    let restarts = outcome.restarts;
    if let Some(safe) = &outcome.safe_state {
        println!("safe state: {} at {:.1} s", safe.message, safe.at_s);
    }
    let rec = rec?;
    if restarts > 0 {
        println!("note: {restarts} role restart(s) during the run");
    }
    let safe_state = outcome
        .safe_state
        .as_ref()
        .map(|s| format!("safe state: {}", s.message));
    let Some(path) = rec.path else {
        // Nothing was followed, so there is nothing to summarise: only the reason.
        return Err(match (rec.timed_out, safe_state) {
            _ if rec.interrupted => Outcome::interrupted("interrupted before a path came").into(),
            (_, Some(s)) => Outcome::missed(s).into(),
            (Some(t), None) => Outcome::timed_out(t).into(),
            (None, None) => anyhow::anyhow!("no path came back from the planner"),
        });
    };
    if path.status() != PathStatus::Ok {
        return Err(Outcome::missed(format!(
            "the planner could not plan {}: {}",
            sc.name, path.reason
        ))
        .into());
    }
    let boxes = srs_planner::msgs::footprints_of_path(&path);
    let nodes = path.nodes();
    // The boxes sweep the centroid, so at the start the tail and at the goal the head stick out
    // along the path by up to half a body; the in-box share counts those parts as inside.
    let b = srs_sim::SimParams::default().body;
    let half_body = 0.5
        * (b.modules as f64 * b.module_arc_m
            + (b.modules as f64 - 1.0) * b.connector_m
            + 2.0 * b.end_cap_m);
    let mut extended = boxes.clone();
    if let (Some(first), Some(last)) = (nodes.first(), nodes.get(nodes.len().saturating_sub(2)..)) {
        let p = first.pose;
        let back = srs_planner::Pose::new(p.x, p.y, p.theta + std::f64::consts::PI);
        extended.push(Footprint::new(
            back,
            0.0,
            half_body,
            first.w_right,
            first.w_left,
        ));
        if let [before, end] = last {
            let e = end.pose;
            extended.push(Footprint::new(
                srs_planner::Pose::new(e.x, e.y, e.theta),
                0.0,
                half_body,
                before.w_left,
                before.w_right,
            ));
        }
    }
    let planned_time = nodes.last().map_or(0.0, |n| n.t);
    let t0 = rec.tracking_from.unwrap_or(0.0);
    let tracked_mocap: Vec<&MocapFrame> = rec
        .mocap
        .iter()
        .filter(|m| {
            secs(m.header.stamp_ns) >= t0
                && rec.done_at.is_none_or(|d| secs(m.header.stamp_ns) <= d)
        })
        .collect();
    let obstacles: Vec<[f64; 3]> = sc
        .obstacle_list()
        .iter()
        .map(|o| [o.center[0], o.center[1], o.radius()])
        .collect();
    let mut inside = 0usize;
    let mut outside: Vec<(f64, f64)> = Vec::new();
    let mut collisions = 0usize;
    for m in &tracked_mocap {
        let pts = body_points(m);
        // How far the worst body point is from every box (0 when the body is inside).
        let excursion = pts
            .iter()
            .map(|p| {
                extended
                    .iter()
                    .map(|b| b.distance_to_point(*p))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max);
        if excursion == 0.0 {
            inside += 1;
        } else {
            outside.push((secs(m.header.stamp_ns), excursion));
        }
        let hit = pts.iter().any(|p| {
            p[0] <= arena.min[0]
                || p[1] <= arena.min[1]
                || p[0] >= arena.max[0]
                || p[1] >= arena.max[1]
                || obstacles
                    .iter()
                    .any(|o| ((p[0] - o[0]).powi(2) + (p[1] - o[1]).powi(2)).sqrt() <= o[2])
        });
        if hit {
            collisions += 1;
        }
    }
    let last = rec.states.iter().rev().find(|s| s.pose_valid != 0).copied();
    let (pos_err, head_err) = last.map_or((f64::NAN, f64::NAN), |s| {
        (
            ((s.pose.x - goal.pose.x).powi(2) + (s.pose.y - goal.pose.y).powi(2)).sqrt(),
            wrap_angle(s.pose.theta - goal.pose.theta),
        )
    });
    let status = rec.status.unwrap_or(TrackStatus::Idle);
    let reached = status == TrackStatus::Done
        && pos_err <= goal.position_tolerance
        && head_err.abs() <= goal.heading_tolerance;
    // The first cause first: a given-up role explains a timeout or a miss that follows it, and
    // a timeout the distance left. A collision is said as well, whatever came first.
    let goal_reason = if reached {
        None
    } else if status == TrackStatus::Failed {
        let worst = rec
            .steering
            .iter()
            .map(|s| s.cross_track)
            .fold(0.0, f64::max);
        Some(format!(
            "goal missed by {pos_err:.3} m: the tracker gave up (cross-track error {worst:.3} m \
             over its limit)"
        ))
    } else if status != TrackStatus::Done {
        Some(format!("the tracker did not finish (status {status:?})"))
    } else if pos_err.is_nan() || pos_err > goal.position_tolerance {
        Some(format!(
            "goal missed by {pos_err:.3} m (tolerance {:.3} m)",
            goal.position_tolerance
        ))
    } else {
        Some(format!(
            "goal heading missed by {:.3} rad (tolerance {:.3} rad)",
            head_err.abs(),
            goal.heading_tolerance
        ))
    };
    let first = if rec.interrupted {
        Some("interrupted before the tracker finished".to_owned())
    } else if let Some(s) = &safe_state {
        Some(s.clone())
    } else if let Some(t) = &rec.timed_out {
        Some(format!("{t} ({pos_err:.3} m from the goal)"))
    } else {
        goal_reason
    };
    let collision = (collisions > 0).then(|| {
        format!("collision: the body touched an obstacle or a wall in {collisions} mocap samples")
    });
    let failure = match (first, collision) {
        (Some(f), Some(c)) => Some(format!("{f}; {c}")),
        (f, c) => f.or(c),
    };
    let code = match &failure {
        None => Code::Done,
        Some(_) if rec.interrupted => Code::Interrupted,
        Some(_) if safe_state.is_none() && rec.timed_out.is_some() => Code::TimedOut,
        Some(_) => Code::Missed,
    };
    let summary = Summary {
        scenario: sc.name.clone(),
        reached,
        tracker_status: format!("{status:?}").to_lowercase(),
        final_position_error_m: pos_err,
        final_heading_error_rad: head_err,
        time_to_goal_s: rec.done_at.map_or(f64::NAN, |d| d - t0),
        planned_time_s: planned_time,
        path_length_m: path.length,
        max_cross_track_m: rec
            .steering
            .iter()
            .filter(|s| s.status == TrackStatus::Tracking as u8)
            .map(|s| s.cross_track)
            .fold(0.0, f64::max),
        body_inside_boxes: if tracked_mocap.is_empty() {
            0.0
        } else {
            inside as f64 / tracked_mocap.len() as f64
        },
        max_excursion_m: outside.iter().map(|o| o.1).fold(0.0, f64::max),
        collision_samples: collisions,
        mocap_samples: tracked_mocap.len(),
        phi_rate_limit: a.phi_rate_limit,
        outcome: match code {
            Code::Done => "reached",
            Code::TimedOut => "timed_out",
            Code::Interrupted => "interrupted",
            _ => "missed",
        },
        failure,
        safe_state: outcome.safe_state.as_ref().map(|s| s.message.clone()),
        safe_state_at_s: outcome.safe_state.as_ref().map(|s| s.at_s),
        restarts,
        topics: rec.topics.clone(),
    };
    // The summary first: a full disk below must not hide what the run did.
    print_summary(&summary, &goal);
    let mut csv = String::from("t_s,excursion_m\n");
    for (t, e) in &outside {
        let _ = writeln!(csv, "{t:.4},{e:.4}");
    }
    write_outputs(
        &out,
        &sc,
        &path,
        &boxes,
        &rec.states,
        &rec.steering,
        &tracked_mocap,
        &rec.commands,
        &summary,
        csv,
    )?;
    println!("picture: {}", out.join("navigate.svg").display());
    Ok(summary)
}

fn print_summary(s: &Summary, goal: &srs_scenario::Goal) {
    println!();
    println!(
        "{:<34} {}",
        "reached the goal",
        if s.reached { "yes" } else { "NO" }
    );
    println!("{:<34} {}", "tracker", s.tracker_status);
    println!(
        "{:<34} {:.3} m (tolerance {:.3})",
        "final position error", s.final_position_error_m, goal.position_tolerance
    );
    println!(
        "{:<34} {:+.3} rad (tolerance {:.3})",
        "final heading error", s.final_heading_error_rad, goal.heading_tolerance
    );
    println!(
        "{:<34} {:.1} s (planned {:.1} s)",
        "time to goal", s.time_to_goal_s, s.planned_time_s
    );
    println!("{:<34} {:.2} m", "planned path length", s.path_length_m);
    println!(
        "{:<34} {:.3} m",
        "max cross-track error", s.max_cross_track_m
    );
    println!(
        "{:<34} {:.1} % of {} mocap samples",
        "whole body inside the boxes",
        s.body_inside_boxes * 100.0,
        s.mocap_samples
    );
    println!(
        "{:<34} {:.3} m",
        "farthest outside the boxes", s.max_excursion_m
    );
    println!("{:<34} {}", "samples with a collision", s.collision_samples);
    if let Some(f) = &s.failure {
        println!("{:<34} {f}", "why not");
    }
}

/// The navigation node: waits for the roles, requests the plan, records until the end.
fn watch(
    common: &CommonArgs,
    request: PlanRequest,
    timeout: Option<f64>,
    mut monkey: Option<&mut Monkey>,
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
    let needed = ["link", "sensing", "planner", "tracker", "controller"];
    let mut ready = std::collections::BTreeSet::new();
    let mut rec = Record::default();
    let started = Instant::now();
    let mut requested: Option<Instant> = None;
    let mut bar: Option<indicatif::ProgressBar> = None;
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
            if let Some(m) = monkey.as_deref_mut() {
                m.on_heartbeat(&h, now);
            }
        }
        if safe_state {
            eprintln!("the supervisor reached a safe state; stopping");
            return Ok(stop(&mut ended));
        }
        let mut seen = |topic: &str, n: usize| {
            if n > 0
                && let Some(m) = monkey.as_deref_mut()
            {
                m.on_message(topic, now);
            }
        };
        let n = rec.states.len();
        while let Some(s) = states.recv()? {
            rec.states.push(s);
        }
        seen("state", rec.states.len() - n);
        let n = rec.mocap.len();
        while let Some(m) = mocap.recv()? {
            rec.mocap.push(m);
        }
        seen("mocap", rec.mocap.len() - n);
        let n = rec.commands.len();
        while let Some(c) = commands.recv()? {
            rec.commands.push(c);
        }
        seen("command", rec.commands.len() - n);
        if let Some(m) = monkey.as_deref_mut() {
            m.tick(now, rec.tracking_from.is_some());
        }
        let now_sim = rec.states.last().map(|s| secs(s.header.stamp_ns));
        let Some(requested_at) = requested else {
            if started.elapsed() > Duration::from_secs(60) {
                failure = Some(format!(
                    "timed out after 60 s waiting for the roles: have {ready:?}, need {needed:?}"
                ));
                return Ok(stop(&mut ended));
            }
            let pose_ok = rec.states.last().is_some_and(|s| s.pose_valid != 0);
            if needed.iter().all(|r| ready.contains(*r)) && pose_ok {
                eprintln!(
                    "all roles ready; planning with {}",
                    srs_msgs::PlannerKind::from_u8(request.planner).map_or("?", |p| p.as_str())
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
                eprintln!(
                    "path: {} nodes, {:.2} m, {:.1} s planned, planned in {:.2} ms",
                    p.n_nodes,
                    p.length,
                    planned,
                    p.plan_time * 1e3
                );
                let b = indicatif::ProgressBar::new(u64::from(p.n_nodes.saturating_sub(1)));
                b.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{msg} [{bar:40}] waypoint {pos}/{len} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                );
                bar = Some(b);
                rec.path = Some(p);
                let allowed = timeout.unwrap_or(3.0 * planned + 30.0);
                deadline = Some((now_sim.unwrap_or(0.0) + allowed, allowed));
            }
        }
        while let Some(s) = steering.recv()? {
            if let Some(m) = monkey.as_deref_mut() {
                m.on_message("steering", now);
            }
            let status = TrackStatus::from_u8(s.status);
            if rec.path.is_some() && s.request_id == request.request_id {
                if status == TrackStatus::Tracking && rec.tracking_from.is_none() {
                    rec.tracking_from = Some(secs(s.header.stamp_ns));
                }
                if let Some(b) = &bar {
                    b.set_position(u64::from(s.waypoint));
                    b.set_message(format!("phi {:+.2} xtrack {:.3} m", s.phi, s.cross_track));
                }
                if matches!(status, TrackStatus::Done | TrackStatus::Failed)
                    && rec.tracking_from.is_some()
                {
                    rec.status = Some(status);
                    rec.done_at = Some(secs(s.header.stamp_ns));
                    rec.steering.push(s);
                    if let Some(b) = &bar {
                        b.finish_and_clear();
                    }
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
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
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

#[allow(clippy::too_many_arguments)]
fn write_outputs(
    out: &FsPath,
    sc: &Scenario,
    path: &Path,
    boxes: &[Footprint],
    states: &[SnakeState],
    steering: &[Steering],
    mocap: &[&MocapFrame],
    commands: &[GaitCommand],
    summary: &Summary,
    outside_csv: String,
) -> Result<()> {
    // Every file is tried: one that does not fit (a quota, a full disk) does not cost the others.
    let mut failed: Vec<String> = Vec::new();
    let mut put = |name: &str, bytes: String| {
        if let Err(e) = crate::outfile::write(&out.join(name), bytes) {
            failed.push(format!("{e:#}"));
        }
    };
    put("summary.json", serde_json::to_string_pretty(summary)?);
    put(
        "path.json",
        serde_json::to_string_pretty(&srs_msgs::Message::to_json(path))?,
    );
    put("outside.csv", outside_csv);
    let mut trace = String::from("t_s,x_m,y_m,theta_rad,speed_mps,angle0,angle1,angle2,angle3\n");
    for s in states {
        let _ = writeln!(
            trace,
            "{:.4},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4},{:.4},{:.4}",
            secs(s.header.stamp_ns),
            s.pose.x,
            s.pose.y,
            s.pose.theta,
            s.speed,
            s.angle[0],
            s.angle[1],
            s.angle[2],
            s.angle[3]
        );
    }
    put("state.csv", trace);
    let mut st = String::from("t_s,phi,waypoint,cross_track_m,status\n");
    for s in steering {
        let _ = writeln!(
            st,
            "{:.4},{:.4},{},{:.4},{}",
            secs(s.header.stamp_ns),
            s.phi,
            s.waypoint,
            s.cross_track,
            s.status
        );
    }
    put("steering.csv", st);
    let mut body = String::from("t_s,markers_xy\n");
    for m in mocap {
        let pts: Vec<String> = m
            .markers()
            .iter()
            .map(|p| format!("{:.4} {:.4}", p[0], p[1]))
            .collect();
        let _ = writeln!(body, "{:.4},{}", secs(m.header.stamp_ns), pts.join(" "));
    }
    put("body.csv", body);
    let mut cmd = String::from(
        "t_s,phi,iteration,enable,duty_pos0,duty_neg0,duty_pos1,duty_neg1,duty_pos2,duty_neg2,duty_pos3,duty_neg3\n",
    );
    for c in commands {
        let _ = write!(
            cmd,
            "{:.4},{:.4},{},{}",
            secs(c.header.stamp_ns),
            c.phi,
            c.iteration,
            c.enable
        );
        for i in 0..4 {
            let _ = write!(cmd, ",{:.4},{:.4}", c.duty_pos[i], c.duty_neg[i]);
        }
        cmd.push('\n');
    }
    put("commands.csv", cmd);

    // The picture: arena, obstacles, boxes, plan, body outlines every 2 s, centroid track.
    let Some(arena) = sc.arena.as_ref() else {
        bail!("scenario without an arena");
    };
    let mut series = vec![
        Series::line(
            "",
            vec![
                (arena.min[0], arena.min[1]),
                (arena.max[0], arena.min[1]),
                (arena.max[0], arena.max[1]),
                (arena.min[0], arena.max[1]),
                (arena.min[0], arena.min[1]),
            ],
        )
        .with_color((0, 0, 0)),
    ];
    for (k, b) in boxes.iter().enumerate() {
        let mut o: Vec<(f64, f64)> = b.outline(12).iter().map(|p| (p[0], p[1])).collect();
        if let Some(f) = o.first().copied() {
            o.push(f);
        }
        series.push(
            Series::dashed(if k == 0 { "bounding boxes" } else { "" }, o)
                .with_color((255, 150, 40)),
        );
    }
    series.push(
        Series::line(
            "planned path",
            path.nodes().iter().map(|n| (n.pose.x, n.pose.y)).collect(),
        )
        .with_color((214, 39, 40)),
    );
    let mut next_outline = f64::NEG_INFINITY;
    let mut first = true;
    for m in mocap {
        let t = secs(m.header.stamp_ns);
        if t >= next_outline {
            next_outline = t + 2.0;
            series.push(
                Series::line(
                    if first { "body every 2 s" } else { "" },
                    m.markers().iter().map(|p| (p[0], p[1])).collect(),
                )
                .with_color((31, 119, 180)),
            );
            first = false;
        }
    }
    let track: Vec<(f64, f64)> = mocap
        .iter()
        .map(|m| {
            let mk = m.markers();
            let n = mk.len().max(1) as f64;
            (
                mk.iter().map(|p| p[0]).sum::<f64>() / n,
                mk.iter().map(|p| p[1]).sum::<f64>() / n,
            )
        })
        .collect();
    series.push(Series::line("centroid", track).with_color((44, 160, 44)));
    let circles = sc
        .obstacle_list()
        .iter()
        .map(|o| (o.center[0], o.center[1], o.radius()))
        .collect();
    let plan_panel = Panel {
        title: format!(
            "{}: plan, boxes and the snake (reached: {})",
            sc.name,
            if summary.reached { "yes" } else { "no" }
        ),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        series,
        circles,
        equal_aspect: true,
        ..Default::default()
    };
    let angle_panel = Panel {
        title: "bending angles".into(),
        x_label: "t (s)".into(),
        y_label: "angle (rad)".into(),
        series: (0..4)
            .map(|i| {
                Series::line(
                    format!("module {}", i + 1),
                    states
                        .iter()
                        .map(|s| (secs(s.header.stamp_ns), s.angle[i]))
                        .collect(),
                )
            })
            .collect(),
        ..Default::default()
    };
    for (name, size, panel) in [
        ("navigate.svg", (1000, 800), plan_panel),
        ("angles.svg", (1200, 400), angle_panel),
    ] {
        if let Err(e) = write_svg(&out.join(name), size, 1, 1, &[panel]) {
            failed.push(format!("{e:#}"));
        }
    }
    if !failed.is_empty() {
        bail!(
            "{} output file(s) not written: {}",
            failed.len(),
            failed.join("; ")
        );
    }
    Ok(())
}
