//! `astar`: a true bidirectional A* (docs/algorithms.md#bidirectional-search) over the motion
//! primitives of Eq. 6.
//!
//! * Lattice: nodes keep continuous poses (so every segment is an exact primitive); duplicates are
//!   pruned on a discretised (x, y, theta) lattice (hybrid-A* style closed set: the first node
//!   expanded in a cell closes it). Cells are v dt / 4 wide; heading bins are a whole number of
//!   primitive steps (about 3 degrees) centred on each tree's root heading, so headings reached by
//!   whole primitives fall on bin centres (for fig7 both roots have heading pi/4 and the bins are
//!   exactly one 6-degree step).
//! * Two trees: forward from the start, backward from the goal with its heading reversed (driving
//!   forward in the reversed frame; its segments are the plan's, traversed the other way, and its
//!   boxes are those of the forward segments they stand for).
//! * Scores: g = arc length, plus `turn_penalty` per step in proportion to |alpha| / alpha_max
//!   (so a path does not weave for free); h = obstacle-free Dubins distance with radius
//!   v dt / alpha_max to the other end (start reversed for the backward tree): admissible and
//!   consistent, every primitive being a curvature-bounded forward path. f = g + weight * h.
//! * Meeting: a node generated in one tree meets a node of the other within the connection
//!   distance with headings within the connection tolerance of opposite
//!   (docs/algorithms.md#bidirectional-search); the straight joining segment is collision-checked;
//!   the best meeting cost mu (g + g' + join, the join's jump priced by `join_penalty`) is kept.
//! * Termination: mu <= (1 + slack) * max(fmin_fwd, fmin_bwd) (Pohl's criterion: an unfound
//!   path costs at least the open minimum of either tree), exhaustion of both open sets (no path
//!   at this resolution: `NoPath`), or the expansion budget / wall-clock limit (`Timeout`, or the
//!   best meeting found so far). With weight w the plan's cost is within w (1 + slack) of the
//!   lattice optimum; the defaults (w = 1.5, slack = 0.1) are what makes fig7 plans take a
//!   median of about 20-40 expansions. `weight: 1.0, slack: 0.0` gives the exact criterion.
//! * Alternation: expand the tree with the smaller open set (Pohl's cardinality rule), so the
//!   search grows from the more constrained end. Ties and heap order are by (f, g, id): no
//!   randomness anywhere, so results are bit-for-bit deterministic.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::TAU;

use crate::dubins::{dubins_length, dubins_length_sc};
use crate::geometry::{Pose, headings_opposite, mod_tau};
use crate::plan::{
    Deadline, Dir, Expander, KeyMap, Node, Plan, PlanError, Planner, Prims, Problem, ROOT,
    assemble, join_segment, pack3,
};

/// Tuning of [`AStarPlanner`]. The defaults reach the fig7 goals (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AStarConfig {
    /// Lattice cell size in x and y as a fraction of the primitive length v dt.
    pub xy_cell: f64,
    /// Heading bin width in primitive steps (2 alpha_max / (N - 1)); 0 = automatic: the whole
    /// number of steps closest to `min_heading_bin` (at least one).
    pub heading_cell: f64,
    /// Target heading bin width for the automatic choice, rad. Fine primitive sets (0.9 degree
    /// steps for Table 4) would otherwise make the lattice needlessly fine.
    pub min_heading_bin: f64,
    /// Heuristic weight (1 = admissible A*; > 1 trades length for speed).
    pub weight: f64,
    /// Stop once mu <= (1 + slack) * max(fmin): 0 for the exact criterion.
    pub slack: f64,
    /// Expansion budget over both trees (deterministic timeout).
    pub max_expansions: usize,
    /// Extra cost per step, as a fraction of its length at |alpha| = alpha_max (linear in
    /// |alpha|): steps of equal length cost the same otherwise, so the search would not care
    /// how much a path weaves. Costs only grow, so the Dubins heuristic stays admissible.
    pub turn_penalty: f64,
    /// Extra cost per metre of the joining segment, on top of its length: the join is a jump
    /// of up to the connection distance (and heading tolerance) that the robot must absorb, so
    /// near-exact meetings are preferred when they cost little more.
    pub join_penalty: f64,
}

impl Default for AStarConfig {
    fn default() -> Self {
        Self {
            xy_cell: 0.25,
            heading_cell: 0.0,
            min_heading_bin: 0.05,
            weight: 1.5,
            slack: 0.1,
            max_expansions: 200_000,
            turn_penalty: 0.15,
            join_penalty: 40.0,
        }
    }
}

/// The bidirectional A* planner.
#[derive(Debug, Clone, Default)]
pub struct AStarPlanner {
    pub config: AStarConfig,
}

impl AStarPlanner {
    pub fn new(config: AStarConfig) -> Self {
        Self { config }
    }
}

#[derive(Clone, Copy)]
struct Entry {
    f: f64,
    g: f64,
    id: u32,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    // Max-heap inverted: smallest f first, then larger g (deeper), then smaller id.
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f)
            .then(self.g.total_cmp(&o.g))
            .then(o.id.cmp(&self.id))
    }
}

struct Tree {
    dir: Dir,
    nodes: Vec<Node>,
    open: BinaryHeap<Entry>,
    /// Lattice cell -> best g generated so far; `closed` once expanded.
    best: KeyMap<(f64, bool)>,
    /// Meeting index: cell of the connection distance -> newest node id, chained through `next`.
    cells: KeyMap<u32>,
    next: Vec<u32>,
    ref_theta: f64,
    /// Heuristic target (the other end, in this tree's frame) and the (sin, cos) of its heading.
    target: Pose,
    target_sc: (f64, f64),
}

struct Lattice {
    xy: f64,
    bin: f64,
    nbins: i64,
    meet: f64,
}

impl Lattice {
    fn key(&self, p: Pose, ref_theta: f64) -> u64 {
        let ix = (p.x / self.xy).floor() as i64;
        let iy = (p.y / self.xy).floor() as i64;
        let ih = ((mod_tau(p.theta - ref_theta) / self.bin).round() as i64).rem_euclid(self.nbins);
        pack3(ix, iy, ih)
    }
    fn meet_cell(&self, x: f64, y: f64) -> (i64, i64) {
        (
            (x / self.meet).floor() as i64,
            (y / self.meet).floor() as i64,
        )
    }
}

impl Tree {
    fn new(dir: Dir, root: Pose, target: Pose) -> Self {
        Self {
            dir,
            nodes: Vec::new(),
            open: BinaryHeap::new(),
            best: KeyMap::with_capacity_and_hasher(4096, Default::default()),
            cells: KeyMap::with_capacity_and_hasher(1024, Default::default()),
            next: Vec::new(),
            ref_theta: root.theta,
            target,
            target_sc: target.theta.sin_cos(),
        }
    }

    fn index(&mut self, lat: &Lattice, id: u32) {
        let p = self.nodes[id as usize].pose;
        let (cx, cy) = lat.meet_cell(p.x, p.y);
        let head = self.cells.entry(pack3(cx, cy, 0)).or_insert(ROOT);
        self.next.push(*head);
        *head = id;
    }

    /// Smallest f among live open entries (stale ones dropped).
    fn fmin(&mut self, lat: &Lattice) -> Option<f64> {
        while let Some(e) = self.open.peek() {
            let n = self.nodes[e.id as usize];
            match self.best.get(&lat.key(n.pose, self.ref_theta)) {
                Some(&(g, closed)) if !closed && g >= e.g => return Some(e.f),
                _ => {
                    self.open.pop();
                }
            }
        }
        None
    }
}

struct Best {
    cost: f64,
    fwd: u32,
    bwd: u32,
}

/// Best meeting of `pose` (tree `mine`, g) with the other tree's nodes, joining segment checked.
#[allow(clippy::too_many_arguments)] // called per generated child; a context struct would only rename them
fn meet(
    problem: &Problem,
    lat: &Lattice,
    mine: Dir,
    pose: Pose,
    g: f64,
    id: u32,
    other: &Tree,
    best: &mut Option<Best>,
    join_penalty: f64,
    rho: f64,
) {
    let tol = problem.position_tolerance;
    // Cells are 2 tol wide: every node within `tol` lies in the 2 x 2 block on this side.
    let fx = pose.x / lat.meet;
    let fy = pose.y / lat.meet;
    let (cx, cy) = (fx.floor() as i64, fy.floor() as i64);
    let sx = if fx - cx as f64 >= 0.5 { 1 } else { -1 };
    let sy = if fy - cy as f64 >= 0.5 { 1 } else { -1 };
    for (ix, iy) in [(cx, cy), (cx + sx, cy), (cx, cy + sy), (cx + sx, cy + sy)] {
        let Some(&head) = other.cells.get(&pack3(ix, iy, 0)) else {
            continue;
        };
        let mut oid = head;
        while oid != ROOT {
            let o = other.nodes[oid as usize];
            let cur = oid;
            oid = other.next[oid as usize];
            let (dx, dy) = (pose.x - o.pose.x, pose.y - o.pose.y);
            let d2 = dx * dx + dy * dy;
            if d2 > tol * tol
                || !headings_opposite(pose.theta, o.pose.theta, problem.heading_tolerance)
            {
                continue;
            }
            let d = d2.sqrt();
            let mis =
                crate::geometry::wrap_angle(pose.theta - o.pose.theta - std::f64::consts::PI).abs();
            let cost = g + o.g + d + join_penalty * (d + rho * mis);
            if best.as_ref().is_some_and(|b| b.cost <= cost) {
                continue;
            }
            let (f, b) = match mine {
                Dir::Fwd => ((pose, id), (o.pose, cur)),
                Dir::Bwd => ((o.pose, cur), (pose, id)),
            };
            if join_segment(problem, f.0, b.0).is_some() {
                *best = Some(Best {
                    cost,
                    fwd: f.1,
                    bwd: b.1,
                });
            }
        }
    }
}

impl Planner for AStarPlanner {
    fn name(&self) -> &'static str {
        srs_msgs::PlannerKind::Astar.as_str()
    }

    fn plan(&self, problem: &Problem) -> Result<Plan, PlanError> {
        let cfg = self.config;
        if !(cfg.xy_cell > 0.0
            && cfg.heading_cell >= 0.0
            && cfg.min_heading_bin >= 0.0
            && cfg.weight >= 1.0
            && cfg.slack >= 0.0
            && cfg.turn_penalty >= 0.0
            && cfg.join_penalty >= 0.0)
        {
            return Err(PlanError::Invalid(format!(
                "astar config out of range: {cfg:?}"
            )));
        }
        problem.check_endpoints()?;
        let deadline = Deadline::new(problem.time_limit);
        let prims = Prims::new(problem);
        let rho = problem.min_radius();
        let step_angle = if prims.alphas.len() > 1 {
            2.0 * problem.robot.alpha_max / (prims.alphas.len() - 1) as f64
        } else {
            problem.robot.alpha_max
        };
        // Whole primitive steps per bin, so headings reached by primitives sit on bin centres.
        let steps = if cfg.heading_cell > 0.0 {
            cfg.heading_cell
        } else {
            (cfg.min_heading_bin / step_angle).round().max(1.0)
        };
        let nbins = ((TAU / (step_angle * steps)).round() as i64).clamp(8, 4096);
        let lat = Lattice {
            xy: prims.len * cfg.xy_cell,
            bin: TAU / nbins as f64,
            nbins,
            meet: 2.0 * problem.position_tolerance,
        };

        let start = problem.start;
        let goal_rev = problem.goal.reversed();
        let mut trees = [
            Tree::new(Dir::Fwd, start, problem.goal),
            Tree::new(Dir::Bwd, goal_rev, start.reversed()),
        ];
        for t in &mut trees {
            let root = Node {
                pose: if t.dir == Dir::Fwd { start } else { goal_rev },
                g: 0.0,
                parent: ROOT,
                prim: 0,
            };
            t.nodes.push(root);
            t.best.insert(lat.key(root.pose, t.ref_theta), (0.0, false));
            let h = dubins_length(root.pose, t.target, rho);
            t.open.push(Entry {
                f: cfg.weight * h,
                g: 0.0,
                id: 0,
            });
            t.index(&lat, 0);
        }
        // The start may already meet the goal.
        let mut best: Option<Best> = None;
        meet(
            problem,
            &lat,
            Dir::Fwd,
            start,
            0.0,
            0,
            &trees[1],
            &mut best,
            cfg.join_penalty,
            rho,
        );

        let step_cost: Vec<f64> = prims
            .alphas
            .iter()
            .map(|a| prims.len * (1.0 + cfg.turn_penalty * (a / problem.robot.alpha_max).abs()))
            .collect();
        let mut expander = Expander::new(&problem.world, &prims);
        let mut expansions = 0usize;
        loop {
            let f0 = trees[0].fmin(&lat);
            let f1 = trees[1].fmin(&lat);
            if let Some(b) = &best {
                let bound = f0.unwrap_or(f64::INFINITY).max(f1.unwrap_or(f64::INFINITY));
                if b.cost <= (1.0 + cfg.slack) * bound {
                    return assemble(
                        "astar",
                        problem,
                        &prims,
                        &trees[0].nodes,
                        b.fwd,
                        &trees[1].nodes,
                        b.bwd,
                        expansions,
                    );
                }
            }
            let side = match (f0, f1) {
                (None, None) => return Err(PlanError::NoPath { expansions }),
                (Some(_), None) => 0,
                (None, Some(_)) => 1,
                (Some(_), Some(_)) => usize::from(trees[1].open.len() < trees[0].open.len()),
            };
            if expansions >= cfg.max_expansions
                || (expansions.is_multiple_of(32) && deadline.expired())
            {
                // Out of budget: a found meeting is still a valid plan, only not proven best.
                return match &best {
                    Some(b) => assemble(
                        "astar",
                        problem,
                        &prims,
                        &trees[0].nodes,
                        b.fwd,
                        &trees[1].nodes,
                        b.bwd,
                        expansions,
                    ),
                    None => Err(PlanError::Timeout {
                        expansions,
                        elapsed_ms: deadline.elapsed_ms(),
                    }),
                };
            }
            let (a, b) = trees.split_at_mut(1);
            let (tree, other) = if side == 0 {
                (&mut a[0], &mut b[0])
            } else {
                (&mut b[0], &mut a[0])
            };
            let Some(e) = tree.open.pop() else { continue };
            let node = tree.nodes[e.id as usize];
            let key = lat.key(node.pose, tree.ref_theta);
            if let Some(slot) = tree.best.get_mut(&key) {
                slot.1 = true;
            }
            expansions += 1;
            expander.at(node.pose);
            let sc = node.pose.theta.sin_cos();
            for (i, &cost) in step_cost.iter().enumerate() {
                let child = prims.child(node.pose, sc, i);
                let g = node.g + cost;
                let ck = lat.key(child, tree.ref_theta);
                if let Some(&(bg, closed)) = tree.best.get(&ck)
                    && (closed || bg <= g)
                {
                    continue;
                }
                if !expander.free(&prims.footprint(tree.dir, node.pose, sc, i)) {
                    continue;
                }
                let id = tree.nodes.len() as u32;
                tree.nodes.push(Node {
                    pose: child,
                    g,
                    parent: e.id,
                    prim: i as u16,
                });
                tree.best.insert(ck, (g, false));
                let h = dubins_length_sc(
                    child,
                    prims.child_sc(sc, i),
                    tree.target,
                    tree.target_sc,
                    rho,
                );
                tree.open.push(Entry {
                    f: g + cfg.weight * h,
                    g,
                    id,
                });
                tree.index(&lat, id);
                meet(
                    problem,
                    &lat,
                    tree.dir,
                    child,
                    g,
                    id,
                    other,
                    &mut best,
                    cfg.join_penalty,
                    rho,
                );
            }
        }
    }
}
