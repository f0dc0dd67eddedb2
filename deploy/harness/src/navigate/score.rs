//! The score of a navigation run, computed from what the run recorded and nothing else: a pure
//! function of the messages (states, path, steering, mocap), the scenario and the launcher's
//! outcome, testable without processes.

use srs_msgs::{
    GaitCommand, MocapFrame, Path, PathStatus, SnakeState, Steering, TrackStatus, wrap_angle,
};
use srs_planner::geometry::Footprint;
use srs_scenario::{Goal, Scenario};
use srs_supervisor::RunOutcome;

/// What the watcher recorded during one navigation run.
#[derive(Debug, Clone, Default)]
pub struct Record {
    pub states: Vec<SnakeState>,
    pub steering: Vec<Steering>,
    pub mocap: Vec<MocapFrame>,
    pub commands: Vec<GaitCommand>,
    pub topics: Vec<TopicStats>,
    pub path: Option<Path>,
    /// Sim time the tracker started following the path, s.
    pub tracking_from: Option<f64>,
    /// Sim time the tracker said done (or failed), s.
    pub done_at: Option<f64>,
    pub status: Option<TrackStatus>,
    /// Why the watcher stopped before the tracker finished (a deadline passed).
    pub timed_out: Option<String>,
    /// Stopped by Ctrl-C.
    pub interrupted: bool,
}

/// Received messages of a topic, the sequence numbers skipped within a publisher (messages this
/// watcher missed), and how many publishers (processes) sent them.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TopicStats {
    pub topic: &'static str,
    pub received: u64,
    pub lost: u64,
    pub duplicated: u64,
    pub out_of_order: u64,
    pub publishers: u64,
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
    /// The calibration table the boxes came from (`--calibration`), `None`: the scenario's.
    pub calibration: Option<String>,
    /// The planned boxes' sides left and right of the path, [smallest, largest], m.
    pub box_left_m: [f64; 2],
    pub box_right_m: [f64; 2],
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

/// A run that ended before there was a path to score, and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Ending {
    Missed(String),
    TimedOut(String),
    Interrupted(String),
    /// Not a verdict on the run: something did not work.
    Error(String),
}

/// The score, and what the pictures and files of the run are drawn from.
#[derive(Debug, Clone)]
pub struct Scored {
    pub summary: Summary,
    /// The planned boxes (one per path segment).
    pub boxes: Vec<Footprint>,
    /// The mocap frames between the start of tracking and its end (indices into the record).
    pub tracked: Vec<usize>,
    /// (sim time, how far the body was outside the boxes), for every tracked frame outside.
    pub outside: Vec<(f64, f64)>,
}

/// How the final pose compares to the goal: the judgement as data.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalJudgement {
    pub reached: bool,
    pub position_error_m: f64,
    pub heading_error_rad: f64,
    pub status: TrackStatus,
    /// Why the goal was not reached (`None` when it was).
    pub reason: Option<String>,
}

/// A stamp in ns as seconds.
pub fn secs(ns: u64) -> f64 {
    ns as f64 * 1e-9
}

/// Points along the body from a mocap frame: markers and the midpoints between them.
pub fn body_points(m: &MocapFrame) -> Vec<[f64; 2]> {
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

/// The goal judgement from the tracker's last status, the last valid state and the steering.
pub fn judge_goal(
    status: TrackStatus,
    last: Option<&SnakeState>,
    goal: &Goal,
    steering: &[Steering],
) -> GoalJudgement {
    let (pos_err, head_err) = last.map_or((f64::NAN, f64::NAN), |s| {
        (
            ((s.pose.x - goal.pose.x).powi(2) + (s.pose.y - goal.pose.y).powi(2)).sqrt(),
            wrap_angle(s.pose.theta - goal.pose.theta),
        )
    });
    let reached = status == TrackStatus::Done
        && pos_err <= goal.position_tolerance
        && head_err.abs() <= goal.heading_tolerance;
    let reason = if reached {
        None
    } else if status == TrackStatus::Failed {
        let worst = steering.iter().map(|s| s.cross_track).fold(0.0, f64::max);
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
    GoalJudgement {
        reached,
        position_error_m: pos_err,
        heading_error_rad: head_err,
        status,
        reason,
    }
}

/// The boxes extended by half a body behind the start and past the goal: the boxes sweep the
/// centroid, so at the start the tail and at the goal the head stick out along the path; the
/// in-box share counts those parts as inside.
fn extended_boxes(path: &Path, boxes: &[Footprint]) -> Vec<Footprint> {
    let b = srs_sim::SimParams::default().body;
    let half_body = 0.5
        * (b.modules as f64 * b.module_arc_m
            + (b.modules as f64 - 1.0) * b.connector_m
            + 2.0 * b.end_cap_m);
    let nodes = path.nodes();
    let mut extended = boxes.to_vec();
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
    extended
}

/// [smallest, largest] of the segments' box sides (the last node has none).
fn side_range(path: &Path, side: impl Fn(&srs_msgs::PathNode) -> f64) -> [f64; 2] {
    let nodes = path.nodes();
    let segs = &nodes[..nodes.len().saturating_sub(1)];
    let lo = segs.iter().map(&side).fold(f64::INFINITY, f64::min);
    let hi = segs.iter().map(&side).fold(f64::NEG_INFINITY, f64::max);
    if segs.is_empty() {
        [0.0, 0.0]
    } else {
        [lo, hi]
    }
}

/// What the run was asked for beyond the scenario, said in the summary.
#[derive(Debug, Clone, Default)]
pub struct Asked {
    pub phi_rate_limit: Option<f64>,
    pub calibration: Option<String>,
}

/// Scores a run: the summary, or why there is nothing to score.
pub fn score(
    sc: &Scenario,
    rec: &Record,
    run: &RunOutcome,
    asked: &Asked,
) -> Result<Scored, Ending> {
    let setup = sc
        .planning()
        .map_err(|e| Ending::Error(format!("scenario {} cannot be navigated: {e}", sc.name)))?;
    let (arena, goal) = (*setup.arena, *setup.goal);
    let safe_state = run
        .safe_state
        .as_ref()
        .map(|s| format!("safe state: {}", s.message));
    let Some(path) = &rec.path else {
        // Nothing was followed, so there is nothing to summarise: only the reason.
        return Err(match (&rec.timed_out, safe_state) {
            _ if rec.interrupted => Ending::Interrupted("interrupted before a path came".into()),
            (_, Some(s)) => Ending::Missed(s),
            (Some(t), None) => Ending::TimedOut(t.clone()),
            (None, None) => Ending::Error("no path came back from the planner".into()),
        });
    };
    if path.status() != PathStatus::Ok {
        return Err(Ending::Missed(format!(
            "the planner could not plan {}: {}",
            sc.name, path.reason
        )));
    }
    let boxes = srs_planner::msgs::footprints_of_path(path);
    let extended = extended_boxes(path, &boxes);
    let planned_time = path.nodes().last().map_or(0.0, |n| n.t);
    let t0 = rec.tracking_from.unwrap_or(0.0);
    let in_window = |m: &MocapFrame| {
        secs(m.header.stamp_ns) >= t0 && rec.done_at.is_none_or(|d| secs(m.header.stamp_ns) <= d)
    };
    let tracked: Vec<usize> = (0..rec.mocap.len())
        .filter(|&i| in_window(&rec.mocap[i]))
        .collect();
    let len = tracked.len();
    let obstacles: Vec<[f64; 3]> = sc
        .obstacle_list()
        .iter()
        .map(|o| [o.center[0], o.center[1], o.radius()])
        .collect();
    let mut inside = 0usize;
    let mut outside: Vec<(f64, f64)> = Vec::new();
    let mut collisions = 0usize;
    for m in tracked.iter().map(|&i| &rec.mocap[i]) {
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
    let last = rec.states.iter().rev().find(|s| s.pose_valid != 0);
    let status = rec.status.unwrap_or(TrackStatus::Idle);
    let judged = judge_goal(status, last, &goal, &rec.steering);
    let pos_err = judged.position_error_m;
    // The first cause first: a given-up role explains a timeout or a miss that follows it, and
    // a timeout the distance left. A collision is said as well, whatever came first.
    let first = if rec.interrupted {
        Some("interrupted before the tracker finished".to_owned())
    } else if let Some(s) = &safe_state {
        Some(s.clone())
    } else if let Some(t) = &rec.timed_out {
        Some(format!("{t} ({pos_err:.3} m from the goal)"))
    } else {
        judged.reason.clone()
    };
    let collision = (collisions > 0).then(|| {
        format!("collision: the body touched an obstacle or a wall in {collisions} mocap samples")
    });
    let failure = match (first, collision) {
        (Some(f), Some(c)) => Some(format!("{f}; {c}")),
        (f, c) => f.or(c),
    };
    let outcome = match &failure {
        None => "reached",
        Some(_) if rec.interrupted => "interrupted",
        Some(_) if safe_state.is_none() && rec.timed_out.is_some() => "timed_out",
        Some(_) => "missed",
    };
    let summary = Summary {
        scenario: sc.name.clone(),
        reached: judged.reached,
        tracker_status: format!("{status:?}").to_lowercase(),
        final_position_error_m: pos_err,
        final_heading_error_rad: judged.heading_error_rad,
        time_to_goal_s: rec.done_at.map_or(f64::NAN, |d| d - t0),
        planned_time_s: planned_time,
        path_length_m: path.length,
        max_cross_track_m: rec
            .steering
            .iter()
            .filter(|s| s.status == TrackStatus::Tracking as u8)
            .map(|s| s.cross_track)
            .fold(0.0, f64::max),
        body_inside_boxes: if len == 0 {
            0.0
        } else {
            inside as f64 / len as f64
        },
        max_excursion_m: outside.iter().map(|o| o.1).fold(0.0, f64::max),
        collision_samples: collisions,
        mocap_samples: len,
        phi_rate_limit: asked.phi_rate_limit,
        calibration: asked.calibration.clone(),
        box_left_m: side_range(path, |n| n.w_left),
        box_right_m: side_range(path, |n| n.w_right),
        outcome,
        failure,
        safe_state: run.safe_state.as_ref().map(|s| s.message.clone()),
        safe_state_at_s: run.safe_state.as_ref().map(|s| s.at_s),
        restarts: run.restarts,
        topics: rec.topics.clone(),
    };
    Ok(Scored {
        summary,
        boxes,
        tracked,
        outside,
    })
}
