//! `paper`: the greedy bidirectional alternation of paper Fig. 6, step by step.
//!
//! 1. Expand the newest forward node into its N children (Eq. 6). Score each child with
//!    f = g + h: g the paper's curvature index of its primitive summed along its branch (0 straight,
//!    larger for sharper turns), h = ArcDistance(child, newest node of the other tree), and 10000
//!    for a child whose bounding box hits an obstacle or a wall (such children are never chosen).
//!    The best child becomes the newest forward node.
//! 2. Do the same for the backward tree (grown from the goal with its heading reversed), scoring
//!    against the newest forward node; alternate.
//! 3. Stop when the arc distance between the two newest nodes is within the connection distance
//!    and their headings are within the tolerance of opposite (joining segment collision-checked),
//!    or on time-out.
//!
//! Made precise where the paper is silent: the paper's printed g formula (`i`, `|i-N+1|`, `0`)
//! is not symmetric about the straight primitive; we use its stated intent `|i - (N-1)/2|` for
//! i = 0..N-1. g is in index units and h in metres; `g_weight` (m per index unit) converts, since
//! a unit weight would make one step of turning cost as much as a metre of distance. When every
//! child of the newest node is in collision or already visited, the tree backtracks to its best
//! scored, not yet expanded node (the paper's "exhaust all options"); visited states are pruned on
//! the same lattice as `astar`, so an exhausted search ends with `NoPath` instead of spinning
//! until the time-out.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::f64::consts::TAU;

use crate::geometry::{Pose, arc_distance, headings_opposite, mod_tau};
use crate::plan::{
    Deadline, Dir, Expander, KeyMap, Node, Plan, PlanError, Planner, Prims, Problem, ROOT,
    assemble, join_segment, pack3,
};

/// The paper's h for a colliding child.
pub const COLLISION_SCORE: f64 = 10000.0;

/// Tuning of [`PaperPlanner`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperConfig {
    /// Metres per curvature-index unit in f = g + h.
    pub g_weight: f64,
    /// Lattice cell of the visited set, as a fraction of v dt.
    pub xy_cell: f64,
    /// Expansion budget over both trees (deterministic time-out).
    pub max_expansions: usize,
}

impl Default for PaperConfig {
    fn default() -> Self {
        Self {
            g_weight: 0.01,
            xy_cell: 0.25,
            max_expansions: 200_000,
        }
    }
}

/// The paper's greedy bidirectional planner.
#[derive(Debug, Clone, Default)]
pub struct PaperPlanner {
    pub config: PaperConfig,
}

impl PaperPlanner {
    pub fn new(config: PaperConfig) -> Self {
        Self { config }
    }
}

#[derive(Clone, Copy)]
struct Scored {
    f: f64,
    id: u32,
}
impl PartialEq for Scored {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for Scored {}
impl PartialOrd for Scored {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Scored {
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then(o.id.cmp(&self.id))
    }
}

struct Tree {
    dir: Dir,
    nodes: Vec<Node>,
    expanded: Vec<bool>,
    open: BinaryHeap<Scored>,
    visited: KeyMap<()>,
    newest: u32,
    ref_theta: f64,
}

impl Planner for PaperPlanner {
    fn name(&self) -> &'static str {
        srs_msgs::PlannerKind::Paper.as_str()
    }

    fn plan(&self, problem: &Problem) -> Result<Plan, PlanError> {
        let cfg = self.config;
        if !(cfg.g_weight >= 0.0 && cfg.xy_cell > 0.0) {
            return Err(PlanError::Invalid(format!(
                "paper config out of range: {cfg:?}"
            )));
        }
        problem.check_endpoints()?;
        let deadline = Deadline::new(problem.time_limit);
        let prims = Prims::new(problem);
        let n = prims.alphas.len();
        let step_angle = if n > 1 {
            2.0 * problem.robot.alpha_max / (n - 1) as f64
        } else {
            problem.robot.alpha_max
        };
        let nbins = ((TAU / step_angle).round() as i64).clamp(8, 4096);
        let bin = TAU / nbins as f64;
        let xy = prims.len * cfg.xy_cell;
        let key = |p: Pose, r: f64| {
            pack3(
                (p.x / xy).floor() as i64,
                (p.y / xy).floor() as i64,
                ((mod_tau(p.theta - r) / bin).round() as i64).rem_euclid(nbins),
            )
        };

        let mk = |dir: Dir, root: Pose| {
            let mut t = Tree {
                dir,
                nodes: vec![Node {
                    pose: root,
                    g: 0.0,
                    parent: ROOT,
                    prim: 0,
                }],
                expanded: vec![false],
                open: BinaryHeap::new(),
                visited: KeyMap::default(),
                newest: 0,
                ref_theta: root.theta,
            };
            t.visited.insert(key(root, root.theta), ());
            t
        };
        let mut trees = [
            mk(Dir::Fwd, problem.start),
            mk(Dir::Bwd, problem.goal.reversed()),
        ];
        let mut expander = Expander::new(&problem.world, &prims);
        let mut expansions = 0usize;
        let mut side = 0usize;
        let tol = problem.position_tolerance;
        loop {
            // Step 4 (1): the two newest nodes meet.
            let f = trees[0].nodes[trees[0].newest as usize].pose;
            let b = trees[1].nodes[trees[1].newest as usize].pose;
            if arc_distance(f, [b.x, b.y], COLLISION_SCORE) <= tol
                && headings_opposite(f.theta, b.theta, problem.heading_tolerance)
                && join_segment(problem, f, b).is_some()
            {
                return assemble(
                    "paper",
                    problem,
                    &prims,
                    &trees[0].nodes,
                    trees[0].newest,
                    &trees[1].nodes,
                    trees[1].newest,
                    expansions,
                );
            }
            // Step 4 (2): time-out.
            if expansions >= cfg.max_expansions
                || (expansions.is_multiple_of(32) && deadline.expired())
            {
                return Err(PlanError::Timeout {
                    expansions,
                    elapsed_ms: deadline.elapsed_ms(),
                });
            }
            let (a, bb) = trees.split_at_mut(1);
            let (tree, other) = if side == 0 {
                (&mut a[0], &bb[0])
            } else {
                (&mut bb[0], &a[0])
            };
            let target = other.nodes[other.newest as usize].pose;
            let target = [target.x, target.y];

            // Steps 1-3: expand the newest node, the best collision-free child becomes the newest.
            let cur = tree.newest;
            let mut chosen: Option<Scored> = None;
            if !tree.expanded[cur as usize] {
                tree.expanded[cur as usize] = true;
                expansions += 1;
                let node = tree.nodes[cur as usize];
                expander.at(node.pose);
                let sc = node.pose.theta.sin_cos();
                for i in 0..n {
                    let child = prims.child(node.pose, sc, i);
                    let k = key(child, tree.ref_theta);
                    if tree.visited.contains_key(&k) {
                        continue;
                    }
                    let g = node.g + prims.curvature_index(i) as f64;
                    let h = if expander.free(&prims.footprint(tree.dir, node.pose, sc, i)) {
                        arc_distance(child, target, COLLISION_SCORE)
                    } else {
                        COLLISION_SCORE
                    };
                    if h >= COLLISION_SCORE {
                        continue;
                    }
                    tree.visited.insert(k, ());
                    let id = tree.nodes.len() as u32;
                    tree.nodes.push(Node {
                        pose: child,
                        g,
                        parent: cur,
                        prim: i as u16,
                    });
                    tree.expanded.push(false);
                    let s = Scored {
                        f: cfg.g_weight * g + h,
                        id,
                    };
                    if chosen.is_none_or(|c| s > c) {
                        chosen = Some(s);
                    }
                    tree.open.push(s);
                }
            }
            let next = match chosen {
                Some(c) => Some(c.id),
                None => {
                    // Dead end: back off to the best scored node not yet expanded.
                    let mut pick = None;
                    while let Some(s) = tree.open.pop() {
                        if !tree.expanded[s.id as usize] {
                            pick = Some(s.id);
                            break;
                        }
                    }
                    pick
                }
            };
            match next {
                Some(id) => tree.newest = id,
                None if other.open.iter().all(|s| other.expanded[s.id as usize])
                    && other.expanded[other.newest as usize] =>
                {
                    return Err(PlanError::NoPath { expansions });
                }
                None => {}
            }
            side = 1 - side;
        }
    }
}
