//! Conversions between the message contracts (srs-msgs) and the planner's own types, with no IPC:
//! the `srs-planner` binary only moves these messages. [`serve`] answers one [`PlanRequest`] with
//! one [`Path`], `Ok` or `Failed` with the reason, and never panics on what a request holds.
//!
//! Request conventions (the message has no optional fields):
//! * `time_limit` 0 means "no limit of the requester's own": the service applies its default;
//! * with calibration rows, `speed` or `alpha_max` 0 means "from the table", as an absent field in
//!   a scenario file, and `box_width`/`box_max_shift` must be 0 (the table gives the box);
//! * without calibration rows every robot field is required (`box_max_shift` may be 0).

use std::time::{Duration, Instant};

use srs_msgs::{
    self as m, MAX_CALIBRATION_ROWS, MAX_OBSTACLES, Path, PathNode, PlanRequest, PlannerKind,
    RobotSpec, WorldSpec,
};
use srs_scenario::{Arena, BoxModel, CalibrationRow, Obstacle, Robot, RobotParams, Scenario};

use crate::geometry::{Footprint, Pose};
use crate::plan::{Plan, PlanError, Problem};

fn invalid(field: &str, message: impl std::fmt::Display) -> PlanError {
    PlanError::Invalid(format!("{field}: {message}"))
}

/// The robot of a request, validated and resolved by the scenario loader's own conversion
/// ([`Robot::from_params`]), so a calibration table means the same in a file and in a message.
pub fn robot_from_spec(spec: &RobotSpec) -> Result<Robot, PlanError> {
    let n = usize::from(spec.n_calibration);
    if n > MAX_CALIBRATION_ROWS {
        return Err(invalid(
            "robot.n_calibration",
            format!("{n} exceeds the capacity of {MAX_CALIBRATION_ROWS}"),
        ));
    }
    let calibration: Vec<CalibrationRow> = spec
        .calibration()
        .iter()
        .map(|c| CalibrationRow {
            offset: c.phi,
            speed: c.speed,
            left: c.left,
            right: c.right,
            radius: c.radius,
        })
        .collect();
    let table = !calibration.is_empty();
    // 0 stands for "absent" only where a scenario file may leave the field out.
    let given = |v: f64| (!table || v != 0.0).then_some(v);
    let params = RobotParams {
        speed: given(spec.speed),
        step: spec.step,
        alpha_max: given(spec.alpha_max),
        primitives: i64::from(spec.primitives),
        box_width: given(spec.box_width),
        box_max_shift: given(spec.box_max_shift),
        calibration,
    };
    Robot::from_params(&params).map_err(|e| PlanError::Invalid(e.to_string()))
}

/// The message form of a resolved robot ([`robot_from_spec`] of it gives it back).
pub fn robot_to_spec(robot: &Robot) -> Result<RobotSpec, PlanError> {
    let (width, shift) = match &robot.box_model {
        BoxModel::Linear { width, max_shift } => (*width, *max_shift),
        BoxModel::Table(_) => (0.0, 0.0),
    };
    let primitives = u16::try_from(robot.primitives).map_err(|_| {
        invalid(
            "robot.primitives",
            format!("{} does not fit the message", robot.primitives),
        )
    })?;
    let rows: Vec<m::CalibrationRow> = robot
        .calibration
        .iter()
        .map(|c| m::CalibrationRow {
            phi: c.offset,
            speed: c.speed,
            left: c.left,
            right: c.right,
            radius: c.radius,
        })
        .collect();
    RobotSpec::new(
        robot.speed,
        robot.step,
        robot.alpha_max,
        primitives,
        width,
        shift,
        &rows,
    )
    .map_err(|e| PlanError::Invalid(e.to_string()))
}

fn obstacles_from_world(w: &WorldSpec) -> Result<Vec<Obstacle>, PlanError> {
    let n = usize::from(w.n_obstacles);
    if n > MAX_OBSTACLES {
        return Err(invalid(
            "world.n_obstacles",
            format!("{n} exceeds the capacity of {MAX_OBSTACLES}"),
        ));
    }
    w.obstacles()
        .iter()
        .enumerate()
        .map(|(i, c)| {
            if !(c.x.is_finite() && c.y.is_finite()) {
                return Err(invalid(
                    &format!("world.obstacles[{i}]"),
                    format!("centre must be finite, got ({}, {})", c.x, c.y),
                ));
            }
            if !(c.r.is_finite() && c.r > 0.0) {
                return Err(invalid(
                    &format!("world.obstacles[{i}].r"),
                    format!("must be finite and > 0, got {}", c.r),
                ));
            }
            Ok(Obstacle {
                center: [c.x, c.y],
                diameter: 2.0 * c.r,
            })
        })
        .collect()
}

fn pose_from(field: &str, p: &m::Pose) -> Result<Pose, PlanError> {
    if !p.is_finite() {
        return Err(invalid(
            field,
            format!("must be finite, got ({}, {}, {})", p.x, p.y, p.theta),
        ));
    }
    Ok((*p).into())
}

fn positive(field: &str, v: f64) -> Result<f64, PlanError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be finite and > 0, got {v}")))
    }
}

/// Which planner a request asks for.
pub fn planner_kind(req: &PlanRequest) -> Result<PlannerKind, PlanError> {
    PlannerKind::from_u8(req.planner).ok_or_else(|| {
        invalid(
            "planner",
            format!(
                "unknown planner kind {} (0 = astar, 1 = paper)",
                req.planner
            ),
        )
    })
}

/// The planning problem a request describes; every bad value is an [`PlanError::Invalid`] naming
/// the message field. `time_limit` 0 gives `None` (the caller applies its default).
pub fn problem_from_request(req: &PlanRequest) -> Result<Problem, PlanError> {
    let w = &req.world;
    for (field, v) in [
        ("world.arena_min", w.arena_min),
        ("world.arena_max", w.arena_max),
    ] {
        if !(v[0].is_finite() && v[1].is_finite()) {
            return Err(invalid(field, format!("must be finite, got {v:?}")));
        }
    }
    if !(w.arena_min[0] < w.arena_max[0] && w.arena_min[1] < w.arena_max[1]) {
        return Err(invalid(
            "world.arena_min",
            format!(
                "must be < world.arena_max on both axes, got {:?} vs {:?}",
                w.arena_min, w.arena_max
            ),
        ));
    }
    let arena = Arena {
        min: w.arena_min,
        max: w.arena_max,
    };
    let obstacles = obstacles_from_world(w)?;
    let start = pose_from("start", &req.start)?;
    let goal = pose_from("goal", &req.goal)?;
    let position_tolerance = positive("position_tolerance", req.position_tolerance)?;
    let heading_tolerance = positive("heading_tolerance", req.heading_tolerance)?;
    let t = req.time_limit;
    let time_limit = if t == 0.0 {
        None
    } else if t.is_finite() && t > 0.0 {
        Some(Duration::from_secs_f64(t.min(1e6)))
    } else {
        return Err(invalid(
            "time_limit",
            format!("must be finite and >= 0 s (0 = service default), got {t}"),
        ));
    };
    let robot = robot_from_spec(&req.robot)?;
    Problem::new(
        arena,
        &obstacles,
        start,
        goal,
        position_tolerance,
        heading_tolerance,
        robot,
        time_limit,
    )
}

/// A scenario as a plan request (planner `astar`; change it with [`PlanRequest::set_planner`]):
/// its arena, `[[obstacle]]` list, start, goal, robot, and the `[study]` time limit if any.
pub fn request_from_scenario(s: &Scenario, request_id: u64) -> Result<PlanRequest, PlanError> {
    let p = s
        .planning()
        .map_err(|e| PlanError::Invalid(e.to_string()))?;
    let mut req = PlanRequest::default();
    req.request_id = request_id;
    req.start = (*p.start).into();
    req.goal = p.goal.pose.into();
    req.position_tolerance = p.goal.position_tolerance;
    req.heading_tolerance = p.goal.heading_tolerance;
    req.time_limit = s.study.map_or(0.0, |st| st.time_limit);
    req.set_planner(PlannerKind::Astar);
    req.robot = robot_to_spec(p.robot)?;
    req.world = srs_scenario::world_spec(p.arena, s.obstacle_list())
        .map_err(|e| PlanError::Invalid(e.to_string()))?;
    Ok(req)
}

/// The path message of a plan: one node per pose; a node's alpha and box sides are those of the
/// segment to the next node (zero on the last). More than `MAX_PATH_NODES` is an error, never a
/// truncation.
pub fn path_from_plan(
    request_id: u64,
    kind: PlannerKind,
    plan: &Plan,
    plan_time_s: f64,
) -> Result<Path, PlanError> {
    let nodes: Vec<PathNode> = plan
        .poses
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let seg = plan.segments.get(i);
            PathNode {
                pose: (*q).into(),
                t: plan.times.get(i).copied().unwrap_or(0.0),
                alpha: seg.map_or(0.0, |s| s.alpha),
                w_left: seg.map_or(0.0, |s| s.w_left),
                w_right: seg.map_or(0.0, |s| s.w_right),
            }
        })
        .collect();
    let mut path = Path::new(0, request_id, &nodes).map_err(|e| PlanError::TooManyNodes {
        nodes: e.got,
        max: e.capacity,
    })?;
    path.length = plan.length;
    path.plan_time = plan_time_s;
    path.planner = kind as u8;
    Ok(path)
}

/// The answer to a request that could not be planned: status `Failed`, the reason as
/// `"<code>: <message>"` (cut with a visible mark if longer than the field).
pub fn failed_path(
    request_id: u64,
    kind: Option<PlannerKind>,
    err: &PlanError,
    plan_time_s: f64,
) -> Path {
    let text = match err {
        // The code already says "invalid"; the message names the field.
        PlanError::Invalid(m) => format!("invalid: {m}"),
        e => format!("{}: {e}", e.reason()),
    };
    let mut path = Path::failed(0, request_id, &text);
    // An unknown requested kind shows as "unknown" (u8::MAX), not as astar (the zero value).
    path.planner = kind.map_or(u8::MAX, |k| k as u8);
    path.plan_time = plan_time_s;
    path
}

/// Answers one request: validate, plan with the requested planner, convert. `default_limit` is
/// the wall-clock budget for requests that leave `time_limit` at 0, and the cap for every request
/// (a requester cannot stall the service longer than that). The header's origin is the
/// request's, so end-to-end latency spans the request.
pub fn serve(req: &PlanRequest, default_limit: Duration) -> Path {
    let t0 = Instant::now();
    let kind = planner_kind(req).ok();
    let result = planner_kind(req).and_then(|kind| {
        let mut problem = problem_from_request(req)?;
        problem.time_limit = Some(
            problem
                .time_limit
                .map_or(default_limit, |t| t.min(default_limit)),
        );
        let plan = crate::registry::planner(kind).plan(&problem)?;
        path_from_plan(req.request_id, kind, &plan, t0.elapsed().as_secs_f64())
    });
    let mut path = match result {
        Ok(p) => p,
        Err(e) => failed_path(req.request_id, kind, &e, t0.elapsed().as_secs_f64()),
    };
    path.header.origin_ns = req.header.origin_ns;
    path
}

/// The inverse of [`path_from_plan`] for the boxes: the bounding box of each segment of a
/// published path (Eq. 6 primitives; the joining segment is
/// a straight box along its chord).
pub fn footprints_of_path(path: &Path) -> Vec<Footprint> {
    let nodes = path.nodes();
    nodes
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let chord = ((b.pose.x - a.pose.x).powi(2) + (b.pose.y - a.pose.y).powi(2)).sqrt();
            let p = Pose::from(a.pose);
            if a.alpha.abs() < 1e-12 {
                let dir = (b.pose.y - a.pose.y).atan2(b.pose.x - a.pose.x);
                let p = Pose::new(
                    a.pose.x,
                    a.pose.y,
                    if chord > 0.0 { dir } else { a.pose.theta },
                );
                Footprint::new(p, 0.0, chord, a.w_left, a.w_right)
            } else {
                // Arc length from the chord: L = chord · α / (2 sin(α/2)).
                let len = chord * a.alpha / (2.0 * (a.alpha / 2.0).sin());
                Footprint::new(p, a.alpha, len.abs(), a.w_left, a.w_right)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests;
