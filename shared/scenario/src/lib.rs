//! Scenario files of the SRS base station (`deploy/scenarios/*.toml`).
//!
//! [`Scenario::from_toml_str`] parses and validates a file; every bad value is a
//! [`ScenarioError`] whose message starts with the offending field, e.g.
//! `robot.primitives: must be odd and >= 1, got 20`. Unknown fields are refused.
//!
//! # Schema
//!
//! ```toml
//! name = "fig9"                 # required
//! duration = 20.0               # optional, s (sim runs)
//! seed = 4                      # optional, u64 (sim runs)
//! [arena]   min = [x, y]  max = [x, y]                       # impassable walls, m
//! [start]   pose = [x, y, theta]                             # m, m, rad
//! [goal]    pose = [x, y, theta]  position_tolerance = 0.1  heading_tolerance = 0.17
//! [robot]
//! speed = 0.12          # m/s (optional with a calibration table: the slowest row's speed)
//! step = 1.0            # s each motion primitive is held
//! alpha_max = 0.157     # rad per step (optional with a calibration table, see below)
//! primitives = 21       # N, odd
//! box_width = 0.25      # m, total width of the adaptive bounding box (linear box model)
//! box_max_shift = 0.05  # m, lateral shift of both sides at |alpha| = alpha_max
//! [[obstacle]] center = [x, y]  diameter = 0.3               # list form, <= 64
//! [obstacles]  diameter = 0.2  grid_x = [..]  grid_y = [..]  # fig7 grid-study form
//! [study]      counts = [1, 18]  trials_per_count = 100  seed = 7  time_limit = 1.0
//! [gait] [ilc] [variation] [sweep]                           # sim / ILC roles, see the types
//! ```
//!
//! ## Calibration table (`[[robot.calibration]]`, paper Table 3)
//!
//! Instead of `box_width`/`box_max_shift`, the box sides may come from measured rows, one per
//! steering offset:
//!
//! ```toml
//! [[robot.calibration]]
//! offset = 0.3        # steering offset phi of the gait (Eq. 1), unitless
//! speed = 0.1216      # m/s measured at that offset
//! left = 0.06         # m, distance from the centroid arc to the left side of the box (> 0;
//! right = 0.09        #    Table 3 prints the left side as a negative lateral coordinate)
//! radius = 0.7856     # m, signed radius of curvature: > 0 turns left (CCW, alpha > 0), < 0 right
//! ```
//!
//! At most [`MAX_CALIBRATION_ROWS`] rows; `radius = inf` (or `-inf`) marks a straight row.
//! Each row stands for the turning angle `alpha = speed * step / radius` per step; the box sides
//! at any primitive's alpha are interpolated linearly between rows sorted by alpha (held constant
//! beyond the ends). Without an explicit `alpha_max` it is the paper's choice (§5.3): the smaller
//! of the turning angles of the two extreme-offset rows; without `speed`, the slowest row's speed.
//!
//! # Sign convention
//!
//! Headings are CCW from +x; positive alpha turns CCW (left), as in Eq. 6's `theta' = theta + alpha`.
//! For the linear box model the outer side grows: `w_L = W/2 - s*alpha/alpha_max`,
//! `w_R = W/2 + s*alpha/alpha_max` (a left turn swings the body outward, to the right, as the
//! larger right sides at positive offsets in Table 3 show).

mod raw;
mod study;

pub use study::{FieldInstance, fields_from_json, fields_to_json, fig7_field, fig7_fields};

use std::path::Path;

use raw::RawScenario;
use srs_msgs::{CapacityError, Circle, WorldSpec};
use thiserror::Error;

/// Capacities of the message contracts (srs-msgs), re-exported so a scenario that loads also fits
/// the world, plan-request and path messages.
pub use srs_msgs::{MAX_CALIBRATION_ROWS, MAX_OBSTACLES, MAX_PATH_NODES};

/// Why a scenario or fields file was refused.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The file is not valid TOML/JSON for the schema (syntax, types, unknown fields).
    #[error("parse error: {0}")]
    Parse(String),
    /// A value is out of range; `field` is the dotted path of the offending field.
    #[error("{field}: {message}")]
    Invalid { field: String, message: String },
    /// The file could not be read, or is over the size limit (refused before parsing).
    #[error(transparent)]
    Read(#[from] srs_msgs::files::ReadError),
}

pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid {
        field: field.into(),
        message: message.into(),
    }
}

type Result<T> = std::result::Result<T, ScenarioError>;

/// A pose of the robot centroid: m, m, rad (CCW from +x), srs-geom's pose. The files write it
/// as `pose = [x, y, theta]` (see `raw.rs`), validated by [`pose`].
pub use srs_geom::Pose2 as PoseSpec;

/// The arena rectangle; its edges are impassable walls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arena {
    pub min: [f64; 2],
    pub max: [f64; 2],
}

impl Arena {
    /// Whether a point lies inside the arena (edges included).
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
}

/// The goal pose and the tolerances a plan's end must meet (also the bidirectional
/// connection distance and heading tolerance, docs/algorithms.md#bidirectional-search).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    pub pose: PoseSpec,
    pub position_tolerance: f64,
    pub heading_tolerance: f64,
}

/// A circular obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub center: [f64; 2],
    pub diameter: f64,
}

impl Obstacle {
    pub fn radius(&self) -> f64 {
        0.5 * self.diameter
    }
}

/// One measured row of the calibration table (paper Table 3), see the crate docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationRow {
    pub offset: f64,
    pub speed: f64,
    pub left: f64,
    pub right: f64,
    pub radius: f64,
}

/// How the adaptive bounding box sides depend on the primitive's turning angle.
#[derive(Debug, Clone, PartialEq)]
pub enum BoxModel {
    /// Total width `width`, both sides shifted linearly in alpha up to `max_shift` at alpha_max.
    Linear { width: f64, max_shift: f64 },
    /// Interpolated from calibration rows, stored as `(alpha, left, right)` sorted by alpha.
    Table(Vec<(f64, f64, f64)>),
}

impl BoxModel {
    /// `(w_L, w_R)`: distances from the centroid arc to the left and right sides for turning
    /// angle `alpha` per step (positive = left turn).
    pub fn sides(&self, alpha: f64, alpha_max: f64) -> (f64, f64) {
        match self {
            BoxModel::Linear { width, max_shift } => {
                let s = if alpha_max > 0.0 {
                    max_shift * (alpha / alpha_max).clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                (0.5 * width - s, 0.5 * width + s)
            }
            BoxModel::Table(rows) => interpolate(rows, alpha),
        }
    }
}

fn interpolate(rows: &[(f64, f64, f64)], alpha: f64) -> (f64, f64) {
    let Some(first) = rows.first() else {
        return (0.0, 0.0);
    };
    if alpha <= first.0 {
        return (first.1, first.2);
    }
    for w in rows.windows(2) {
        let (a, b) = (w[0], w[1]);
        if alpha <= b.0 {
            let t = if b.0 > a.0 {
                (alpha - a.0) / (b.0 - a.0)
            } else {
                1.0
            };
            return (a.1 + t * (b.1 - a.1), a.2 + t * (b.2 - a.2));
        }
    }
    let last = rows[rows.len() - 1];
    (last.1, last.2)
}

/// The robot's planning parameters, resolved (calibration applied).
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    /// m/s, constant.
    pub speed: f64,
    /// s each motion primitive is held.
    pub step: f64,
    /// rad per step.
    pub alpha_max: f64,
    /// N, odd.
    pub primitives: usize,
    pub box_model: BoxModel,
    /// The calibration rows as written, if any.
    pub calibration: Vec<CalibrationRow>,
}

impl Robot {
    /// The N turning angles evenly spread over [-alpha_max, alpha_max] (index (N-1)/2 is 0).
    pub fn alphas(&self) -> Vec<f64> {
        let n = self.primitives;
        if n <= 1 {
            return vec![0.0];
        }
        let c = (n - 1) / 2;
        (0..n)
            .map(|i| self.alpha_max * (i as f64 - c as f64) / c as f64)
            .collect()
    }

    /// Minimum turning radius v*dt/alpha_max (infinite if alpha_max is 0).
    pub fn min_turning_radius(&self) -> f64 {
        self.speed * self.step / self.alpha_max
    }

    /// Box sides `(w_L, w_R)` for turning angle `alpha`.
    pub fn box_sides(&self, alpha: f64) -> (f64, f64) {
        self.box_model.sides(alpha, self.alpha_max)
    }

    /// Validates and resolves robot parameters as given (a `[robot]` section, or the robot of a
    /// plan request): the one conversion of a calibration table, so every source of a robot gets
    /// the same box sides and bounds. Errors name `robot.*` fields.
    pub fn from_params(p: &RobotParams) -> Result<Robot> {
        validate_robot(p)
    }

    /// The parameters this robot resolves from: [`Robot::from_params`] of them gives it back.
    /// Speed and alpha_max are the resolved values (explicit even with a calibration table).
    pub fn params(&self) -> RobotParams {
        let (box_width, box_max_shift) = match &self.box_model {
            BoxModel::Linear { width, max_shift } => (Some(*width), Some(*max_shift)),
            BoxModel::Table(_) => (None, None),
        };
        RobotParams {
            speed: Some(self.speed),
            step: self.step,
            alpha_max: Some(self.alpha_max),
            primitives: i64::try_from(self.primitives).unwrap_or(i64::MAX),
            box_width,
            box_max_shift,
            calibration: self.calibration.clone(),
        }
    }
}

/// Robot parameters before validation, field for field as in `[robot]` (see the crate docs):
/// `None` means absent (derived from the calibration table where it can be).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotParams {
    pub speed: Option<f64>,
    pub step: f64,
    pub alpha_max: Option<f64>,
    pub primitives: i64,
    pub box_width: Option<f64>,
    pub box_max_shift: Option<f64>,
    /// Unchecked rows, in the order given (offsets must increase).
    pub calibration: Vec<CalibrationRow>,
}

/// The fig7 grid-study obstacle slots.
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleGrid {
    pub diameter: f64,
    pub grid_x: Vec<f64>,
    pub grid_y: Vec<f64>,
}

impl ObstacleGrid {
    /// Slot centres, row-major: slot `iy * grid_x.len() + ix`.
    pub fn slots(&self) -> Vec<[f64; 2]> {
        self.grid_y
            .iter()
            .flat_map(|&y| self.grid_x.iter().map(move |&x| [x, y]))
            .collect()
    }
}

/// Obstacles of a scenario: an explicit list, or the grid of the fig7 study.
#[derive(Debug, Clone, PartialEq)]
pub enum Obstacles {
    List(Vec<Obstacle>),
    Grid(ObstacleGrid),
}

/// The fig7 study settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Study {
    /// Inclusive range of obstacle counts.
    pub counts: (usize, usize),
    pub trials_per_count: usize,
    pub seed: u64,
    /// s per plan before it counts as a failure.
    pub time_limit: f64,
}

/// `[gait]` (Eq. 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gait {
    /// Hz.
    pub frequency: f64,
    /// rad between neighbouring modules (default pi/2).
    pub phase_delay: f64,
    /// Steering offset phi (default 0).
    pub steering_offset: f64,
    /// Initial duty of every chamber, [0, 1] (default 1).
    pub duty: f64,
    /// Supply pressure, psi.
    pub supply_psi: Option<f64>,
}

/// `[ilc]` (Eq. 5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ilc {
    /// Learning gain k (default 0.3).
    pub gain: f64,
    /// Open-loop periods before observing (default 1.5).
    pub open_loop_periods: f64,
}

/// `[variation]`: relative fabrication spread, uniform +-.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variation {
    pub chamber_gain: f64,
    pub flow_rate: f64,
}

/// `[sweep]`: frequency sweep of appendix Fig. A1.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// Hz.
    pub frequencies: Vec<f64>,
    pub phase_delay: Option<f64>,
    /// Repeats per frequency (default 1).
    pub repeats: usize,
}

/// A validated scenario. Sections absent from the file are `None`.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub duration: Option<f64>,
    pub seed: Option<u64>,
    pub arena: Option<Arena>,
    pub start: Option<PoseSpec>,
    pub goal: Option<Goal>,
    pub robot: Option<Robot>,
    pub obstacles: Option<Obstacles>,
    pub study: Option<Study>,
    pub gait: Option<Gait>,
    pub ilc: Option<Ilc>,
    pub variation: Option<Variation>,
    pub sweep: Option<Sweep>,
}

/// The sections a planning request needs, borrowed from a scenario.
#[derive(Debug, Clone, Copy)]
pub struct PlanningSetup<'a> {
    pub arena: &'a Arena,
    pub start: &'a PoseSpec,
    pub goal: &'a Goal,
    pub robot: &'a Robot,
}

impl Scenario {
    /// Parse and validate TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let raw: RawScenario =
            toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        validate(raw)
    }

    /// Read, parse and validate a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = srs_msgs::files::read_input(path, "scenario")?;
        Self::from_toml_str(&text)
    }

    /// Arena, start, goal and robot, or an error naming the first missing section.
    pub fn planning(&self) -> Result<PlanningSetup<'_>> {
        let missing = |f: &str| invalid(f, "required for planning, missing");
        Ok(PlanningSetup {
            arena: self.arena.as_ref().ok_or_else(|| missing("arena"))?,
            start: self.start.as_ref().ok_or_else(|| missing("start"))?,
            goal: self.goal.as_ref().ok_or_else(|| missing("goal"))?,
            robot: self.robot.as_ref().ok_or_else(|| missing("robot"))?,
        })
    }

    /// The explicit obstacle list (empty for none or for the grid form).
    pub fn obstacle_list(&self) -> &[Obstacle] {
        match &self.obstacles {
            Some(Obstacles::List(v)) => v,
            _ => &[],
        }
    }

    /// The arena and the obstacle list as the `World` message carries them; `None` without an
    /// arena.
    pub fn world(&self) -> std::result::Result<Option<WorldSpec>, CapacityError> {
        self.arena
            .as_ref()
            .map(|a| world_spec(a, self.obstacle_list()))
            .transpose()
    }
}

/// An arena and obstacles as the `World` message carries them (an error past its capacity).
pub fn world_spec(
    arena: &Arena,
    obstacles: &[Obstacle],
) -> std::result::Result<WorldSpec, CapacityError> {
    let circles: Vec<Circle> = obstacles
        .iter()
        .map(|o| Circle {
            x: o.center[0],
            y: o.center[1],
            r: o.radius(),
        })
        .collect();
    WorldSpec::new(arena.min, arena.max, &circles)
}

fn finite(field: &str, v: f64) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be finite, got {v}")))
    }
}

fn positive(field: &str, v: f64) -> Result<f64> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be > 0, got {v}")))
    }
}

fn non_negative(field: &str, v: f64) -> Result<f64> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(field, format!("must be >= 0, got {v}")))
    }
}

fn finite_all<const N: usize>(field: &str, v: [f64; N]) -> Result<[f64; N]> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(v)
}

fn count(field: &str, v: i64, min: i64) -> Result<usize> {
    if v < min {
        return Err(invalid(field, format!("must be >= {min}, got {v}")));
    }
    usize::try_from(v).map_err(|_| invalid(field, format!("too large, got {v}")))
}

fn pose(field: &str, p: [f64; 3]) -> Result<PoseSpec> {
    let p = finite_all(field, p)?;
    Ok(PoseSpec::new(p[0], p[1], p[2]))
}

fn validate(raw: RawScenario) -> Result<Scenario> {
    if raw.name.trim().is_empty() {
        return Err(invalid("name", "must not be empty"));
    }
    let duration = raw.duration.map(|d| positive("duration", d)).transpose()?;
    let seed = raw
        .seed
        .map(|s| u64::try_from(s).map_err(|_| invalid("seed", format!("must be >= 0, got {s}"))))
        .transpose()?;

    let arena = match raw.arena {
        Some(a) => {
            let min = finite_all("arena.min", a.min)?;
            let max = finite_all("arena.max", a.max)?;
            if min[0] >= max[0] || min[1] >= max[1] {
                return Err(invalid(
                    "arena.min",
                    format!("must be < arena.max on both axes, got {min:?} vs {max:?}"),
                ));
            }
            Some(Arena { min, max })
        }
        None => None,
    };

    let start = raw.start.map(|s| pose("start.pose", s.pose)).transpose()?;
    let goal = match raw.goal {
        Some(g) => Some(Goal {
            pose: pose("goal.pose", g.pose)?,
            position_tolerance: positive("goal.position_tolerance", g.position_tolerance)?,
            heading_tolerance: positive("goal.heading_tolerance", g.heading_tolerance)?,
        }),
        None => None,
    };
    if let Some(a) = &arena {
        if let Some(s) = &start
            && !a.contains([s.x, s.y])
        {
            return Err(invalid(
                "start.pose",
                format!("({}, {}) is outside the arena", s.x, s.y),
            ));
        }
        if let Some(g) = &goal
            && !a.contains([g.pose.x, g.pose.y])
        {
            return Err(invalid(
                "goal.pose",
                format!("({}, {}) is outside the arena", g.pose.x, g.pose.y),
            ));
        }
    }

    let robot = raw
        .robot
        .map(|r| Robot::from_params(&r.into_params()))
        .transpose()?;

    let obstacles = match (raw.obstacle.is_empty(), raw.obstacles) {
        (false, Some(_)) => {
            return Err(invalid(
                "obstacles",
                "give either [[obstacle]] entries or an [obstacles] grid, not both",
            ));
        }
        (true, None) => None,
        (false, None) => {
            if raw.obstacle.len() > MAX_OBSTACLES {
                return Err(invalid(
                    "obstacle",
                    format!(
                        "at most {MAX_OBSTACLES} obstacles, got {}",
                        raw.obstacle.len()
                    ),
                ));
            }
            let mut list = Vec::with_capacity(raw.obstacle.len());
            for (i, o) in raw.obstacle.iter().enumerate() {
                let ob = Obstacle {
                    center: finite_all(&format!("obstacle[{i}].center"), o.center)?,
                    diameter: positive(&format!("obstacle[{i}].diameter"), o.diameter)?,
                };
                for (what, p) in [
                    ("start.pose", start.map(|s| [s.x, s.y])),
                    ("goal.pose", goal.map(|g| [g.pose.x, g.pose.y])),
                ] {
                    if let Some(p) = p
                        && (p[0] - ob.center[0]).hypot(p[1] - ob.center[1]) <= ob.radius()
                    {
                        return Err(invalid(
                            what,
                            format!("({}, {}) is inside obstacle[{i}]", p[0], p[1]),
                        ));
                    }
                }
                list.push(ob);
            }
            Some(Obstacles::List(list))
        }
        (true, Some(g)) => {
            let diameter = positive("obstacles.diameter", g.diameter)?;
            for (i, x) in g.grid_x.iter().enumerate() {
                finite(&format!("obstacles.grid_x[{i}]"), *x)?;
            }
            for (i, y) in g.grid_y.iter().enumerate() {
                finite(&format!("obstacles.grid_y[{i}]"), *y)?;
            }
            let slots = g.grid_x.len() * g.grid_y.len();
            if slots == 0 {
                return Err(invalid("obstacles.grid_x", "grid has no slots"));
            }
            if slots > MAX_OBSTACLES {
                return Err(invalid(
                    "obstacles.grid_x",
                    format!("grid has {slots} slots, at most {MAX_OBSTACLES}"),
                ));
            }
            Some(Obstacles::Grid(ObstacleGrid {
                diameter,
                grid_x: g.grid_x,
                grid_y: g.grid_y,
            }))
        }
    };

    let study = match raw.study {
        Some(s) => {
            let lo = count("study.counts[0]", s.counts[0], 0)?;
            let hi = count("study.counts[1]", s.counts[1], 0)?;
            if lo > hi {
                return Err(invalid(
                    "study.counts",
                    format!("must be an increasing range, got [{lo}, {hi}]"),
                ));
            }
            let slots = match &obstacles {
                Some(Obstacles::Grid(g)) => g.grid_x.len() * g.grid_y.len(),
                _ => return Err(invalid("study", "needs an [obstacles] grid")),
            };
            if hi > slots {
                return Err(invalid(
                    "study.counts[1]",
                    format!("must be <= the {slots} grid slots, got {hi}"),
                ));
            }
            Some(Study {
                counts: (lo, hi),
                trials_per_count: count("study.trials_per_count", s.trials_per_count, 1)?,
                seed: u64::try_from(s.seed)
                    .map_err(|_| invalid("study.seed", format!("must be >= 0, got {}", s.seed)))?,
                time_limit: positive("study.time_limit", s.time_limit)?,
            })
        }
        None => None,
    };

    let gait = match raw.gait {
        Some(g) => {
            let duty = finite("gait.duty", g.duty.unwrap_or(1.0))?;
            if !(0.0..=1.0).contains(&duty) {
                return Err(invalid(
                    "gait.duty",
                    format!("must be in [0, 1], got {duty}"),
                ));
            }
            Some(Gait {
                frequency: positive("gait.frequency", g.frequency)?,
                phase_delay: finite(
                    "gait.phase_delay",
                    g.phase_delay.unwrap_or(std::f64::consts::FRAC_PI_2),
                )?,
                steering_offset: finite("gait.steering_offset", g.steering_offset.unwrap_or(0.0))?,
                duty,
                supply_psi: g
                    .supply_psi
                    .map(|p| positive("gait.supply_psi", p))
                    .transpose()?,
            })
        }
        None => None,
    };
    let ilc = match raw.ilc {
        Some(i) => Some(Ilc {
            gain: non_negative("ilc.gain", i.gain.unwrap_or(0.3))?,
            open_loop_periods: non_negative(
                "ilc.open_loop_periods",
                i.open_loop_periods.unwrap_or(1.5),
            )?,
        }),
        None => None,
    };
    let variation = match raw.variation {
        Some(v) => Some(Variation {
            chamber_gain: non_negative("variation.chamber_gain", v.chamber_gain.unwrap_or(0.0))?,
            flow_rate: non_negative("variation.flow_rate", v.flow_rate.unwrap_or(0.0))?,
        }),
        None => None,
    };
    let sweep = match raw.sweep {
        Some(s) => {
            if s.frequencies.is_empty() {
                return Err(invalid("sweep.frequencies", "must not be empty"));
            }
            for (i, f) in s.frequencies.iter().enumerate() {
                positive(&format!("sweep.frequencies[{i}]"), *f)?;
            }
            Some(Sweep {
                frequencies: s.frequencies,
                phase_delay: s
                    .phase_delay
                    .map(|p| finite("sweep.phase_delay", p))
                    .transpose()?,
                repeats: count("sweep.repeats", s.repeats.unwrap_or(1), 1)?,
            })
        }
        None => None,
    };

    Ok(Scenario {
        name: raw.name,
        duration,
        seed,
        arena,
        start,
        goal,
        robot,
        obstacles,
        study,
        gait,
        ilc,
        variation,
        sweep,
    })
}

fn validate_robot(r: &RobotParams) -> Result<Robot> {
    let step = positive("robot.step", r.step)?;
    if r.primitives < 1 || r.primitives % 2 == 0 {
        return Err(invalid(
            "robot.primitives",
            format!("must be odd and >= 1, got {}", r.primitives),
        ));
    }
    let primitives = count("robot.primitives", r.primitives, 1)?;
    if primitives > 1001 {
        return Err(invalid(
            "robot.primitives",
            format!("must be <= 1001, got {primitives}"),
        ));
    }

    if r.calibration.len() > MAX_CALIBRATION_ROWS {
        return Err(invalid(
            "robot.calibration",
            format!(
                "at most {MAX_CALIBRATION_ROWS} rows, got {}",
                r.calibration.len()
            ),
        ));
    }
    let mut calibration = Vec::with_capacity(r.calibration.len());
    for (i, c) in r.calibration.iter().enumerate() {
        let f = |n: &str| format!("robot.calibration[{i}].{n}");
        // +-inf stands for a straight row (the message contract's convention); NaN never.
        let radius = c.radius;
        if radius.is_nan() {
            return Err(invalid(f("radius"), "must not be NaN"));
        }
        if radius == 0.0 {
            return Err(invalid(f("radius"), "must not be 0"));
        }
        calibration.push(CalibrationRow {
            offset: finite(&f("offset"), c.offset)?,
            speed: positive(&f("speed"), c.speed)?,
            left: positive(&f("left"), c.left)?,
            right: positive(&f("right"), c.right)?,
            radius,
        });
    }
    for (i, w) in calibration.windows(2).enumerate() {
        if w[1].offset <= w[0].offset {
            return Err(invalid(
                format!("robot.calibration[{}].offset", i + 1),
                format!(
                    "offsets must increase, got {} after {}",
                    w[1].offset, w[0].offset
                ),
            ));
        }
    }

    let speed = match (r.speed, calibration.is_empty()) {
        (Some(v), _) => positive("robot.speed", v)?,
        (None, false) => calibration
            .iter()
            .map(|c| c.speed)
            .fold(f64::INFINITY, f64::min),
        (None, true) => return Err(invalid("robot.speed", "missing")),
    };
    let alpha_max = match (r.alpha_max, calibration.is_empty()) {
        (Some(a), _) => positive("robot.alpha_max", a)?,
        (None, false) => {
            // §5.3: the smallest turning angle of the extreme offsets is the achievable bound.
            let a = |c: &CalibrationRow| (c.speed * step / c.radius).abs();
            let first = a(&calibration[0]);
            let last = a(&calibration[calibration.len() - 1]);
            positive("robot.alpha_max", first.min(last))?
        }
        (None, true) => return Err(invalid("robot.alpha_max", "missing")),
    };
    if alpha_max > std::f64::consts::PI {
        return Err(invalid(
            "robot.alpha_max",
            format!("must be <= pi, got {alpha_max}"),
        ));
    }

    let box_model = if calibration.is_empty() {
        let width = r
            .box_width
            .ok_or_else(|| invalid("robot.box_width", "missing (or give [[robot.calibration]])"))?;
        let width = positive("robot.box_width", width)?;
        let max_shift = non_negative("robot.box_max_shift", r.box_max_shift.unwrap_or(0.0))?;
        if max_shift >= 0.5 * width {
            return Err(invalid(
                "robot.box_max_shift",
                format!("must be < box_width/2 = {}, got {max_shift}", 0.5 * width),
            ));
        }
        BoxModel::Linear { width, max_shift }
    } else {
        if r.box_width.is_some() || r.box_max_shift.is_some() {
            return Err(invalid(
                "robot.calibration",
                "give either box_width/box_max_shift or a calibration table, not both",
            ));
        }
        let mut rows: Vec<(f64, f64, f64)> = calibration
            .iter()
            .map(|c| (c.speed * step / c.radius, c.left, c.right))
            .collect();
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        BoxModel::Table(rows)
    };

    let robot = Robot {
        speed,
        step,
        alpha_max,
        primitives,
        box_model,
        calibration,
    };
    // The inner side must stay outside the centre of curvature, or the two concentric arcs of the
    // adaptive box (docs/algorithms.md#adaptive-bounding-box) no longer describe the swept area.
    for alpha in robot.alphas() {
        if alpha == 0.0 {
            continue;
        }
        let radius = speed * step / alpha.abs();
        let (wl, wr) = robot.box_sides(alpha);
        let inner = if alpha > 0.0 { wl } else { wr };
        if inner >= radius {
            let field = if robot.calibration.is_empty() {
                "robot.box_width"
            } else {
                "robot.calibration"
            };
            return Err(invalid(
                field,
                format!(
                    "inner box side {inner} must be smaller than the turning radius {radius} at alpha {alpha}"
                ),
            ));
        }
    }
    Ok(robot)
}

#[cfg(test)]
mod tests;
