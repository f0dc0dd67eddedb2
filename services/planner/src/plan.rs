//! The planning request, the plan, its errors, the [`Planner`] interface, and the machinery both
//! planners share (primitive table, collision-checked expansion, joining segment).

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::time::{Duration, Instant};

use srs_scenario::{Arena, MAX_OBSTACLES, MAX_PATH_NODES, Obstacle, Robot, Scenario};
use thiserror::Error;

use crate::dubins::dubins_length;
use crate::geometry::{Footprint, Pose, World, pose_cap, wrap_angle};

/// Why no plan came out. [`PlanError::reason`] is a short stable code for messages and logs.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    #[error("invalid request: {0}")]
    Invalid(String),
    #[error("start pose is in collision (with an obstacle or the arena walls)")]
    StartInCollision,
    #[error("goal pose is in collision (with an obstacle or the arena walls)")]
    GoalInCollision,
    #[error("timed out after {expansions} expansions ({elapsed_ms:.1} ms)")]
    Timeout { expansions: usize, elapsed_ms: f64 },
    #[error("no path at this resolution: search exhausted after {expansions} expansions")]
    NoPath { expansions: usize },
    #[error("path needs {nodes} nodes, more than the {max} a path holds")]
    TooManyNodes { nodes: usize, max: usize },
}

impl PlanError {
    pub fn reason(&self) -> &'static str {
        match self {
            PlanError::Invalid(_) => "invalid",
            PlanError::StartInCollision => "start_in_collision",
            PlanError::GoalInCollision => "goal_in_collision",
            PlanError::Timeout { .. } => "timeout",
            PlanError::NoPath { .. } => "no_path",
            PlanError::TooManyNodes { .. } => "too_many_nodes",
        }
    }
}

/// One planning request: world, start, goal with tolerances, robot, optional wall-clock limit.
#[derive(Debug, Clone)]
pub struct Problem {
    pub world: World,
    pub start: Pose,
    pub goal: Pose,
    /// Connection distance and goal position tolerance, m
    /// (docs/algorithms.md#bidirectional-search).
    pub position_tolerance: f64,
    /// Connection heading tolerance and goal heading tolerance, rad.
    pub heading_tolerance: f64,
    pub robot: Robot,
    pub time_limit: Option<Duration>,
}

impl Problem {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        arena: Arena,
        obstacles: &[Obstacle],
        start: Pose,
        goal: Pose,
        position_tolerance: f64,
        heading_tolerance: f64,
        robot: Robot,
        time_limit: Option<Duration>,
    ) -> Result<Self, PlanError> {
        if !(arena.min[0] < arena.max[0] && arena.min[1] < arena.max[1]) {
            return Err(PlanError::Invalid(format!("arena is empty: {arena:?}")));
        }
        let p = Self {
            world: World::new(arena, obstacles),
            start,
            goal,
            position_tolerance,
            heading_tolerance,
            robot,
            time_limit,
        };
        if obstacles.len() > MAX_OBSTACLES {
            return Err(PlanError::Invalid(format!(
                "{} obstacles, at most {MAX_OBSTACLES}",
                obstacles.len()
            )));
        }
        p.validate()?;
        Ok(p)
    }

    /// Every value a planner relies on (the fields are public, so planners check again).
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |m: String| Err(PlanError::Invalid(m));
        let a = &self.world.arena;
        let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !(fin(&a.min) && fin(&a.max) && a.min[0] < a.max[0] && a.min[1] < a.max[1]) {
            return bad(format!("arena is empty or not finite: {a:?}"));
        }
        if self.world.circles.len() > MAX_OBSTACLES {
            return bad(format!(
                "{} obstacles, at most {MAX_OBSTACLES}",
                self.world.circles.len()
            ));
        }
        for (i, c) in self.world.circles.iter().enumerate() {
            if !fin(c) || c[2] <= 0.0 {
                return bad(format!("obstacle[{i}]: bad centre or radius {c:?}"));
            }
        }
        for (n, p) in [("start", self.start), ("goal", self.goal)] {
            if !fin(&[p.x, p.y, p.theta]) {
                return bad(format!("{n}: pose must be finite, got {p:?}"));
            }
        }
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !ok(self.position_tolerance) || !ok(self.heading_tolerance) {
            return bad("tolerances must be finite and > 0".into());
        }
        let r = &self.robot;
        if !ok(r.speed)
            || !ok(r.step)
            || !ok(r.alpha_max)
            || r.alpha_max > std::f64::consts::PI
            || r.primitives.is_multiple_of(2)
            || r.primitives > 1001
        {
            return bad(format!("robot parameters out of range: {r:?}"));
        }
        for alpha in r.alphas() {
            let (wl, wr) = r.box_sides(alpha);
            let inner = if alpha > 0.0 { wl } else { wr };
            if !(wl.is_finite() && wr.is_finite() && wl >= 0.0 && wr >= 0.0)
                || (alpha != 0.0 && inner >= r.speed * r.step / alpha.abs())
            {
                return bad(format!("box sides ({wl}, {wr}) invalid at alpha {alpha}"));
            }
        }
        Ok(())
    }

    /// The request a scenario describes, with its `[[obstacle]]` list (the grid form has no fixed
    /// obstacles: use [`Problem::with_obstacles`] per study field).
    pub fn from_scenario(s: &Scenario) -> Result<Self, PlanError> {
        let p = s
            .planning()
            .map_err(|e| PlanError::Invalid(e.to_string()))?;
        let time_limit = s
            .study
            .map(|st| Duration::from_secs_f64(st.time_limit.clamp(0.0, 1e6)));
        Self::new(
            *p.arena,
            s.obstacle_list(),
            *p.start,
            p.goal.pose,
            p.goal.position_tolerance,
            p.goal.heading_tolerance,
            p.robot.clone(),
            time_limit,
        )
    }

    /// The same request with other obstacles.
    pub fn with_obstacles(&self, obstacles: &[Obstacle]) -> Result<Self, PlanError> {
        let mut p = self.clone();
        p.world = World::new(self.world.arena, obstacles);
        p.validate()?;
        Ok(p)
    }

    /// Arc length of one primitive, v dt.
    pub fn step_length(&self) -> f64 {
        self.robot.speed * self.robot.step
    }

    /// Minimum turning radius v dt / alpha_max.
    pub fn min_radius(&self) -> f64 {
        self.step_length() / self.robot.alpha_max
    }

    /// Obstacle-free Dubins distance start -> goal: no plan can be shorter (up to the tolerances).
    pub fn dubins_lower_bound(&self) -> f64 {
        dubins_length(self.start, self.goal, self.min_radius())
    }

    /// Footprint of the primitive `alpha` driven forward from `p`.
    pub fn footprint(&self, p: Pose, alpha: f64) -> Footprint {
        let (wl, wr) = self.robot.box_sides(alpha);
        Footprint::new(p, alpha, self.step_length(), wl, wr)
    }

    /// The request must be valid, and start and goal free: the body's cross-section (the box end
    /// cap) at each pose.
    pub fn check_endpoints(&self) -> Result<(), PlanError> {
        self.validate()?;
        let (wl, wr) = self.robot.box_sides(0.0);
        if self.world.collides(&pose_cap(self.start, wl, wr)) {
            return Err(PlanError::StartInCollision);
        }
        if self.world.collides(&pose_cap(self.goal, wl, wr)) {
            return Err(PlanError::GoalInCollision);
        }
        Ok(())
    }
}

/// One segment of a plan, from node i to node i+1.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PlanSegment {
    /// Turning angle over the segment (the primitive's alpha; 0 for the joining segment).
    pub alpha: f64,
    /// s.
    pub duration: f64,
    /// Arc length, m.
    pub length: f64,
    /// Box sides of this segment, m.
    pub w_left: f64,
    pub w_right: f64,
    /// The short straight segment where the two trees meet (at most the connection distance long,
    /// along the chord; the heading may change by up to the heading tolerance across it).
    pub join: bool,
}

/// A planned path: node poses and times, one segment per consecutive pair (serialises to JSON
/// for the CLI).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Plan {
    pub planner: &'static str,
    pub poses: Vec<Pose>,
    /// s from the start, per node.
    pub times: Vec<f64>,
    pub segments: Vec<PlanSegment>,
    /// m.
    pub length: f64,
    /// Search nodes expanded (both trees).
    pub expansions: usize,
}

impl Plan {
    pub fn end(&self) -> Pose {
        self.poses.last().copied().unwrap_or_default()
    }

    /// The bounding box of segment `i`.
    pub fn footprint(&self, i: usize) -> Footprint {
        let s = &self.segments[i];
        let a = self.poses[i];
        if s.join {
            let b = self.poses[i + 1];
            let chord = (b.y - a.y).atan2(b.x - a.x);
            let dir = if s.length > 0.0 { chord } else { a.theta };
            Footprint::new(Pose::new(a.x, a.y, dir), 0.0, s.length, s.w_left, s.w_right)
        } else {
            Footprint::new(a, s.alpha, s.length, s.w_left, s.w_right)
        }
    }

    pub fn footprints(&self) -> Vec<Footprint> {
        (0..self.segments.len())
            .map(|i| self.footprint(i))
            .collect()
    }

    /// Independent check of a plan against its request: capacity, start, continuity of every
    /// primitive (Eq. 6), collision of every box (joining one included), end within tolerances.
    pub fn verify(&self, problem: &Problem) -> Result<(), VerifyError> {
        if self.poses.is_empty() || self.poses.len() > MAX_PATH_NODES {
            return Err(VerifyError::NodeCount(self.poses.len()));
        }
        if self.segments.len() + 1 != self.poses.len() || self.times.len() != self.poses.len() {
            return Err(VerifyError::Lengths);
        }
        if self.poses[0].distance(&problem.start) > 1e-9 {
            return Err(VerifyError::Start);
        }
        for (i, s) in self.segments.iter().enumerate() {
            let a = self.poses[i];
            let b = self.poses[i + 1];
            if !s.join {
                let e = crate::geometry::step_pose(a, s.alpha, s.length);
                if e.distance(&b) > 1e-6 || wrap_angle(e.theta - b.theta).abs() > 1e-6 {
                    return Err(VerifyError::Discontinuous(i));
                }
            } else if a.distance(&b) > problem.position_tolerance + 1e-9
                || wrap_angle(a.theta - b.theta).abs() > problem.heading_tolerance + 1e-9
            {
                return Err(VerifyError::Join(i));
            }
            if problem.world.collides(&self.footprint(i)) {
                return Err(VerifyError::Collision(i));
            }
        }
        let end = self.end();
        if end.distance(&problem.goal) > problem.position_tolerance + 1e-9
            || wrap_angle(end.theta - problem.goal.theta).abs() > problem.heading_tolerance + 1e-9
        {
            return Err(VerifyError::Goal(end));
        }
        Ok(())
    }
}

/// Why [`Plan::verify`] rejects a plan (a planner bug: a planner returns only verified plans).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum VerifyError {
    #[error("{0} nodes")]
    NodeCount(usize),
    #[error("inconsistent lengths")]
    Lengths,
    #[error("does not begin at the start")]
    Start,
    /// Segment `i` (a primitive of Eq. 6) does not end at node `i + 1`.
    #[error("segment {0} does not end at node {next}", next = .0 + 1)]
    Discontinuous(usize),
    #[error("join {0} exceeds the connection tolerances")]
    Join(usize),
    #[error("segment {0} collides")]
    Collision(usize),
    /// The plan ends at this pose.
    #[error("ends at {0:?}, not within tolerance of the goal")]
    Goal(Pose),
}

/// A path planner over the motion primitives of Eq. 6.
pub trait Planner: Send + Sync {
    fn name(&self) -> &'static str;
    fn plan(&self, problem: &Problem) -> Result<Plan, PlanError>;
}

// ---------------------------------------------------------------------------------------------
// Shared search machinery.

/// splitmix64-finalised hasher for the lattice keys (std's SipHash dominates the run time here).
#[derive(Default, Clone, Copy)]
pub(crate) struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0 ^ u64::from(*b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, i: u64) {
        self.0 ^= i;
    }
    fn finish(&self) -> u64 {
        let mut z = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}

pub(crate) type KeyMap<V> = HashMap<u64, V, BuildHasherDefault<KeyHasher>>;

pub(crate) fn pack3(a: i64, b: i64, c: i64) -> u64 {
    let m = (1u64 << 21) - 1;
    ((a as u64 & m) << 42) | ((b as u64 & m) << 21) | (c as u64 & m)
}

/// Which tree a node belongs to. Backward nodes live in the reversed frame: the tree grows from
/// the goal with its heading reversed, driving forward (docs/algorithms.md#bidirectional-search).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Dir {
    Fwd,
    Bwd,
}

/// The N primitives, precomputed once per request.
pub(crate) struct Prims {
    pub alphas: Vec<f64>,
    /// (sin, cos) of each alpha, to rotate a parent's heading into the child's.
    sc_alpha: Vec<(f64, f64)>,
    disp: Vec<(f64, f64)>,
    /// Each primitive's box in its parent's frame (parent at the origin, heading 0), per tree.
    canon_fwd: Vec<Footprint>,
    canon_bwd: Vec<Footprint>,
    /// Box sides of the forward segment each primitive stands for, per direction: a backward
    /// primitive alpha is the forward segment -alpha driven from the child to the parent.
    sides_fwd: Vec<(f64, f64)>,
    sides_bwd: Vec<(f64, f64)>,
    pub len: f64,
    /// Nothing a primitive sweeps is farther than this from its parent node.
    pub reach: f64,
}

impl Prims {
    pub fn new(problem: &Problem) -> Self {
        let len = problem.step_length();
        let alphas = problem.robot.alphas();
        let disp = alphas
            .iter()
            .map(|&a| crate::geometry::local_displacement(a, len))
            .collect();
        let sides_fwd: Vec<_> = alphas.iter().map(|&a| problem.robot.box_sides(a)).collect();
        let sides_bwd: Vec<_> = alphas
            .iter()
            .map(|&a| problem.robot.box_sides(-a))
            .collect();
        let origin = Pose::new(0.0, 0.0, 0.0);
        let canon_fwd = alphas
            .iter()
            .zip(&sides_fwd)
            .map(|(&a, &(wl, wr))| Footprint::new(origin, a, len, wl, wr))
            .collect();
        let canon_bwd = alphas
            .iter()
            .zip(&sides_bwd)
            .map(|(&a, &(wl, wr))| {
                let child = crate::geometry::step_pose(origin, a, len);
                Footprint::new(child.reversed(), -a, len, wl, wr)
            })
            .collect();
        let wmax = sides_fwd
            .iter()
            .chain(&sides_bwd)
            .map(|s| s.0.max(s.1))
            .fold(0.0, f64::max);
        Self {
            sc_alpha: alphas.iter().map(|a| a.sin_cos()).collect(),
            alphas,
            disp,
            canon_fwd,
            canon_bwd,
            sides_fwd,
            sides_bwd,
            len,
            reach: len + wmax + 1e-9,
        }
    }

    /// The paper's per-step curvature index (0 straight, larger for sharper turns).
    pub fn curvature_index(&self, i: usize) -> usize {
        let c = (self.alphas.len() - 1) / 2;
        i.abs_diff(c)
    }

    /// (sin, cos) of the heading of child `i` of a node whose heading has (sin, cos) `sc`.
    pub fn child_sc(&self, sc: (f64, f64), i: usize) -> (f64, f64) {
        let (sa, ca) = self.sc_alpha[i];
        (sc.0 * ca + sc.1 * sa, sc.1 * ca - sc.0 * sa)
    }

    pub fn child(&self, p: Pose, sc: (f64, f64), i: usize) -> Pose {
        let (s, c) = sc;
        let (dx, dy) = self.disp[i];
        Pose::new(
            p.x + c * dx - s * dy,
            p.y + s * dx + c * dy,
            wrap_angle(p.theta + self.alphas[i]),
        )
    }

    /// The forward segment's bounding box for primitive `i` from `parent` (whose heading has
    /// (sin, cos) `sc`): a backward primitive alpha is the forward segment -alpha from the child
    /// (reversed) to the parent (reversed), the same region.
    pub fn footprint(&self, dir: Dir, parent: Pose, sc: (f64, f64), i: usize) -> Footprint {
        let canon = match dir {
            Dir::Fwd => &self.canon_fwd[i],
            Dir::Bwd => &self.canon_bwd[i],
        };
        canon.transformed(parent.x, parent.y, sc)
    }

    /// Box sides of the forward segment for primitive `i` of a tree.
    pub fn sides(&self, dir: Dir, i: usize) -> (f64, f64) {
        match dir {
            Dir::Fwd => self.sides_fwd[i],
            Dir::Bwd => self.sides_bwd[i],
        }
    }
}

/// Collision-checks every child of one node against a prefiltered obstacle list.
pub(crate) struct Expander<'a> {
    pub world: &'a World,
    pub prims: &'a Prims,
    near: Vec<[f64; 3]>,
    walls: bool,
}

impl<'a> Expander<'a> {
    pub fn new(world: &'a World, prims: &'a Prims) -> Self {
        Self {
            world,
            prims,
            near: Vec::with_capacity(world.circles.len()),
            walls: true,
        }
    }

    /// Prepare for the children of `p`.
    pub fn at(&mut self, p: Pose) {
        self.world
            .near([p.x, p.y], self.prims.reach, &mut self.near);
        self.walls = !self.world.clear_of_walls([p.x, p.y], self.prims.reach);
    }

    pub fn free(&self, f: &Footprint) -> bool {
        if self.walls && !f.inside_arena(&self.world.arena) {
            return false;
        }
        !self.near.iter().any(|c| f.hits_circle([c[0], c[1]], c[2]))
    }
}

/// The joining segment between forward pose `f` and backward pose `b` (reversed frame): straight
/// along the chord to `b.reversed()`, with the straight box. `None` if it collides.
pub(crate) fn join_segment(problem: &Problem, f: Pose, b: Pose) -> Option<(Pose, PlanSegment)> {
    let end = b.reversed();
    let d = f.distance(&end);
    let (wl, wr) = problem.robot.box_sides(0.0);
    let dir = if d > 0.0 {
        (end.y - f.y).atan2(end.x - f.x)
    } else {
        f.theta
    };
    let fp = Footprint::new(Pose::new(f.x, f.y, dir), 0.0, d, wl, wr);
    if problem.world.collides(&fp) {
        return None;
    }
    Some((
        end,
        PlanSegment {
            alpha: 0.0,
            duration: d / problem.robot.speed,
            length: d,
            w_left: wl,
            w_right: wr,
            join: true,
        },
    ))
}

/// One node of a search tree.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Node {
    pub pose: Pose,
    pub g: f64,
    pub parent: u32,
    pub prim: u16,
}

pub(crate) const ROOT: u32 = u32::MAX;

/// Build the plan start -> f (forward tree) -> join -> b -> goal (backward tree, reversed).
#[allow(clippy::too_many_arguments)] // both trees and the meeting pair, from two call sites
pub(crate) fn assemble(
    planner: &'static str,
    problem: &Problem,
    prims: &Prims,
    fwd: &[Node],
    f: u32,
    bwd: &[Node],
    b: u32,
    expansions: usize,
) -> Result<Plan, PlanError> {
    let mut chain = Vec::new();
    let mut i = f;
    while i != ROOT {
        chain.push(i);
        i = fwd[i as usize].parent;
    }
    chain.reverse();
    let mut poses = Vec::new();
    let mut segments = Vec::new();
    for (k, &id) in chain.iter().enumerate() {
        let n = fwd[id as usize];
        if k > 0 {
            let p = n.prim as usize;
            let (wl, wr) = prims.sides(Dir::Fwd, p);
            segments.push(PlanSegment {
                alpha: prims.alphas[p],
                duration: problem.robot.step,
                length: prims.len,
                w_left: wl,
                w_right: wr,
                join: false,
            });
        }
        poses.push(n.pose);
    }
    let fpose = fwd[f as usize].pose;
    let bnode = bwd[b as usize];
    let (end, seg) = join_segment(problem, fpose, bnode.pose)
        .ok_or_else(|| PlanError::Invalid("internal: accepted join collides".into()))?;
    // Kept even when the trees met exactly (zero length): the heading may still change there.
    segments.push(seg);
    poses.push(end);
    let mut i = b;
    while i != ROOT {
        let n = bwd[i as usize];
        if n.parent == ROOT {
            break;
        }
        let p = n.prim as usize;
        let (wl, wr) = prims.sides(Dir::Bwd, p);
        segments.push(PlanSegment {
            alpha: -prims.alphas[p],
            duration: problem.robot.step,
            length: prims.len,
            w_left: wl,
            w_right: wr,
            join: false,
        });
        poses.push(bwd[n.parent as usize].pose.reversed());
        i = n.parent;
    }
    // Message contract: angles in (-pi, pi] (the start pose may come in unwrapped).
    for p in &mut poses {
        p.theta = wrap_angle(p.theta);
    }
    if poses.len() > MAX_PATH_NODES {
        return Err(PlanError::TooManyNodes {
            nodes: poses.len(),
            max: MAX_PATH_NODES,
        });
    }
    let mut times = Vec::with_capacity(poses.len());
    let mut t = 0.0;
    times.push(t);
    for s in &segments {
        t += s.duration;
        times.push(t);
    }
    let length = segments.iter().map(|s| s.length).sum();
    Ok(Plan {
        planner,
        poses,
        times,
        segments,
        length,
        expansions,
    })
}

/// Wall-clock budget check, sampled every few expansions.
pub(crate) struct Deadline {
    start: Instant,
    limit: Option<Duration>,
}

impl Deadline {
    pub fn new(limit: Option<Duration>) -> Self {
        Self {
            start: Instant::now(),
            limit,
        }
    }
    pub fn expired(&self) -> bool {
        self.limit.is_some_and(|l| self.start.elapsed() >= l)
    }
    pub fn elapsed_ms(&self) -> f64 {
        self.start.elapsed().as_secs_f64() * 1e3
    }
}
