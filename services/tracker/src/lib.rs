//! Waypoint tracking, paper §5.1 and Eq. 7:
//!
//! `φ = wrap(atan2(y_w − y, x_w − x) − θ)`, clamped to the calibrated offset range [−0.3, 0.3].
//!
//! Each node of the planned path is a waypoint; the tracker steers at the current one and moves
//! to the next once the centroid is within the proximity threshold of it, or has passed it (the
//! line through the waypoint perpendicular to the path), so a snake that swings wide of a
//! waypoint does not turn back for it. It finishes at the last waypoint. A positive φ turns the
//! snake counter-clockwise (left), as in the simulator and Eq. 1.
//!
//! An optional rate limit on φ (rad of offset per second) is the paper's own suggestion for the
//! overshoot after large steering changes (§5.3); it is off by default.
//!
//! Warm restart (docs/run-state.md#checkpoints): a restarted tracker takes up the path and the
//! waypoint of its predecessor's [`Checkpoint`] ([`Tracker::resume`]), if it is of this format,
//! role, snake and config and its path and waypoint are ones the tracker could have been following
//! ([`decode_checkpoint`]). The path stays the current one only while the planner's path of the
//! same request is the same path: another path of that request replaces it ([`Tracker::follows`]).

use serde::{Deserialize, Serialize};
use srs_msgs::{Path, PathNode, PathStatus, Pose, TrackStatus, wrap_angle};

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Distance at which a waypoint counts as reached, m.
    pub proximity: f64,
    /// The same for the last waypoint, m: the goal pose is the point of the run, so the snake
    /// goes on until it is this close or has passed it.
    pub final_proximity: f64,
    /// Largest |φ| (the calibrated range).
    pub phi_limit: f64,
    /// Largest change of φ per second; `None` = no limit.
    pub phi_rate_limit: Option<f64>,
    /// Also advance when the centroid has passed the waypoint along the path.
    pub advance_when_passed: bool,
    /// Give up (status failed) when the centroid is farther than this from the path, m.
    pub max_cross_track: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            proximity: 0.06,
            final_proximity: 0.03,
            phi_limit: 0.3,
            phi_rate_limit: None,
            advance_when_passed: true,
            max_cross_track: 1.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackerError {
    #[error("tracker.{field}: {value} {why}")]
    Config {
        field: &'static str,
        value: f64,
        why: &'static str,
    },
    #[error("path {request_id}: {why}")]
    BadPath { request_id: u64, why: String },
    #[error("pose ({x}, {y}, {theta}) is not finite")]
    BadPose { x: f64, y: f64, theta: f64 },
}

impl TrackerConfig {
    pub fn validate(&self) -> Result<(), TrackerError> {
        let bad = |field, value, why| Err(TrackerError::Config { field, value, why });
        if !(self.proximity.is_finite() && self.proximity > 0.0) {
            return bad("proximity", self.proximity, "must be > 0 m");
        }
        if !(self.final_proximity.is_finite() && self.final_proximity > 0.0) {
            return bad("final_proximity", self.final_proximity, "must be > 0 m");
        }
        if !(self.phi_limit.is_finite() && self.phi_limit > 0.0 && self.phi_limit <= 1.0) {
            return bad("phi_limit", self.phi_limit, "must be in (0, 1]");
        }
        if let Some(r) = self.phi_rate_limit
            && !(r.is_finite() && r > 0.0)
        {
            return bad("phi_rate_limit", r, "must be > 0 per second");
        }
        if !(self.max_cross_track.is_finite() && self.max_cross_track > 0.0) {
            return bad("max_cross_track", self.max_cross_track, "must be > 0 m");
        }
        Ok(())
    }
}

/// What the tracker says after one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub phi: f64,
    pub waypoint: usize,
    pub cross_track: f64,
    pub status: TrackStatus,
}

#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    nodes: Vec<PathNode>,
    request_id: u64,
    /// Index of the waypoint being approached.
    current: usize,
    status: TrackStatus,
    phi: f64,
    last_t: Option<f64>,
}

impl Tracker {
    pub fn new(cfg: TrackerConfig) -> Result<Self, TrackerError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            nodes: Vec::new(),
            request_id: 0,
            current: 0,
            status: TrackStatus::Idle,
            phi: 0.0,
            last_t: None,
        })
    }

    pub fn request_id(&self) -> u64 {
        self.request_id
    }

    pub fn waypoints(&self) -> usize {
        self.nodes.len()
    }

    /// How far along its path the tracker is (`None` before the first path).
    pub fn progress(&self) -> Option<Progress> {
        (!self.nodes.is_empty()).then_some(Progress {
            request_id: self.request_id,
            waypoint: self.current,
            n_waypoints: self.nodes.len(),
        })
    }

    /// Takes a planned path. The same request again is ignored (so a republished path does not
    /// restart the tracking); `resume_at` continues from that waypoint (warm restart).
    pub fn set_path(
        &mut self,
        path: &Path,
        resume_at: Option<usize>,
    ) -> Result<bool, TrackerError> {
        // A failed answer to the request being tracked leaves the path as it is.
        if path.request_id == self.request_id
            && !self.nodes.is_empty()
            && (self.follows(path) || path.status() != PathStatus::Ok)
        {
            return Ok(false);
        }
        let bad = |why: String| TrackerError::BadPath {
            request_id: path.request_id,
            why,
        };
        if path.status() != PathStatus::Ok {
            return Err(bad(format!(
                "not a planned path (status {:?}): {}",
                path.status(),
                path.reason
            )));
        }
        let nodes = path.nodes();
        if nodes.len() < 2 {
            return Err(bad(format!(
                "{} nodes; a path needs at least 2",
                nodes.len()
            )));
        }
        if let Some(i) = nodes.iter().position(|n| !n.pose.is_finite()) {
            return Err(bad(format!("node {i} has a non-finite pose")));
        }
        self.nodes = nodes.to_vec();
        self.request_id = path.request_id;
        // Node 0 is the start pose: steer at node 1 first.
        self.current = resume_at.unwrap_or(1).clamp(1, self.nodes.len() - 1);
        self.status = TrackStatus::Tracking;
        Ok(true)
    }

    /// Whether `path` is the path being tracked: the same request and the same waypoints (to
    /// 1 nm and 1 nrad: a checkpoint's JSON may round the last digit).
    pub fn follows(&self, path: &Path) -> bool {
        let close = |a: &Pose, b: &Pose| {
            (a.x - b.x).abs() <= 1e-9
                && (a.y - b.y).abs() <= 1e-9
                && (a.theta - b.theta).abs() <= 1e-9
        };
        path.request_id == self.request_id
            && path.nodes().len() == self.nodes.len()
            && path
                .nodes()
                .iter()
                .zip(&self.nodes)
                .all(|(a, b)| close(&a.pose, &b.pose))
    }

    /// Distance from the centroid to the path polyline, m.
    pub fn cross_track(&self, x: f64, y: f64) -> f64 {
        self.nodes
            .windows(2)
            .map(|w| {
                let (a, b) = (w[0].pose, w[1].pose);
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let len2 = dx * dx + dy * dy;
                let s = if len2 > 0.0 {
                    (((x - a.x) * dx + (y - a.y) * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                ((x - a.x - s * dx).powi(2) + (y - a.y - s * dy).powi(2)).sqrt()
            })
            .fold(f64::INFINITY, f64::min)
    }

    fn reached(&self, i: usize, x: f64, y: f64) -> bool {
        let w = self.nodes[i].pose;
        let proximity = if i + 1 == self.nodes.len() {
            self.cfg.final_proximity
        } else {
            self.cfg.proximity
        };
        if ((x - w.x).powi(2) + (y - w.y).powi(2)).sqrt() <= proximity {
            return true;
        }
        if !self.cfg.advance_when_passed {
            return false;
        }
        // Past the line through w perpendicular to the path's direction there.
        let prev = self.nodes[i - 1].pose;
        let (dx, dy) = (w.x - prev.x, w.y - prev.y);
        (x - w.x) * dx + (y - w.y) * dy > 0.0
    }

    /// One tracking step at time `t` (s) from the centroid pose.
    pub fn update(&mut self, pose: Pose, t: f64) -> Result<Output, TrackerError> {
        if !pose.is_finite() || !t.is_finite() {
            return Err(TrackerError::BadPose {
                x: pose.x,
                y: pose.y,
                theta: pose.theta,
            });
        }
        let dt = self.last_t.map_or(0.0, |l| (t - l).max(0.0));
        self.last_t = Some(t);
        if self.status != TrackStatus::Tracking {
            return Ok(self.output(0.0, f64::NAN));
        }
        while self.current < self.nodes.len() && self.reached(self.current, pose.x, pose.y) {
            self.current += 1;
        }
        let cross = self.cross_track(pose.x, pose.y);
        if self.current >= self.nodes.len() {
            self.current = self.nodes.len() - 1;
            self.status = TrackStatus::Done;
            self.phi = 0.0;
            return Ok(self.output(0.0, cross));
        }
        if cross > self.cfg.max_cross_track {
            self.status = TrackStatus::Failed;
            self.phi = 0.0;
            return Ok(self.output(0.0, cross));
        }
        let w = self.nodes[self.current].pose;
        // Eq. 7.
        let target = wrap_angle((w.y - pose.y).atan2(w.x - pose.x) - pose.theta)
            .clamp(-self.cfg.phi_limit, self.cfg.phi_limit);
        self.phi = match self.cfg.phi_rate_limit {
            Some(rate) if dt > 0.0 => self.phi + (target - self.phi).clamp(-rate * dt, rate * dt),
            _ => target,
        };
        Ok(self.output(self.phi, cross))
    }

    fn output(&self, phi: f64, cross_track: f64) -> Output {
        Output {
            phi,
            waypoint: self.current,
            cross_track,
            status: self.status,
        }
    }
}

/// The waypoint being approached on the path of one request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress {
    pub request_id: u64,
    pub waypoint: usize,
    pub n_waypoints: usize,
}

/// The format of [`Checkpoint`]; a file of any other version is refused.
pub const CHECKPOINT_VERSION: u32 = 1;
/// The role name in the checkpoint (and its file name, `tracker-<snake>`).
pub const CHECKPOINT_ROLE: &str = "tracker";

/// Which configuration a tracker runs.
pub use srs_msgs::files::FileId as ConfigId;

/// Whose checkpoints a tracker writes and reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResumeContext {
    pub snake: u16,
    pub config: ConfigId,
}

/// The tracker's checkpoint: the path it follows and the waypoint it approaches, and whose they
/// are. With it a restarted tracker carries on at once, whatever became of the path topic's
/// history (it goes with a restarted planner).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Checkpoint {
    pub version: u32,
    pub role: String,
    pub snake: u16,
    pub config: ConfigId,
    pub request_id: u64,
    pub waypoint: usize,
    /// The waypoints' poses `[x, y, θ]`, m and rad.
    #[serde(deserialize_with = "poses_or_nan")]
    pub poses: Vec<[f64; 3]>,
}

/// serde_json writes a non-finite number as null: it is read back as NaN, for the validation to
/// name the pose.
fn poses_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
    let v = Vec::<[Option<f64>; 3]>::deserialize(d)?;
    Ok(v.into_iter()
        .map(|p| p.map(|x| x.unwrap_or(f64::NAN)))
        .collect())
}

/// Why a checkpoint was refused: `checkpoint tracker-0: waypoint 99 is past the path's last
/// waypoint 2`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("checkpoint {CHECKPOINT_ROLE}-{snake}: {why}")]
pub struct CheckpointError {
    /// The snake of the process that refused it.
    pub snake: u16,
    pub why: Refusal,
}

/// The rule a checkpoint broke.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("not a checkpoint of this format: {0}")]
    Format(String),
    #[error("version {0}; this build reads version {CHECKPOINT_VERSION}")]
    Version(String),
    #[error("role {0:?}; this process is {CHECKPOINT_ROLE:?}")]
    Role(String),
    #[error("snake {got}; this process tracks snake {expected}")]
    Snake { got: u16, expected: u16 },
    #[error("config {got}; this tracker runs {expected}")]
    Config { got: ConfigId, expected: ConfigId },
    #[error("the path has {0} waypoints; a path has 2 to {MAX_PATH_NODES}", MAX_PATH_NODES = srs_msgs::MAX_PATH_NODES)]
    Waypoints(usize),
    #[error("poses[{node}] = {pose:?} is not finite")]
    NotFinite { node: usize, pose: [f64; 3] },
    #[error("waypoint 0 is the path's start; tracking begins at waypoint 1")]
    StartWaypoint,
    #[error("waypoint {got} is past the path's last waypoint {last}")]
    PastTheEnd { got: usize, last: usize },
}

/// The checkpoint in `value` (the JSON the runtime's checkpoint file holds), if it passes
/// [`Checkpoint::validate`].
pub fn decode_checkpoint(
    value: serde_json::Value,
    ctx: &ResumeContext,
) -> Result<Checkpoint, CheckpointError> {
    let refused = |why| CheckpointError {
        snake: ctx.snake,
        why,
    };
    srs_msgs::files::check_version(&value, CHECKPOINT_VERSION)
        .map_err(|v| refused(Refusal::Version(v.found)))?;
    let c: Checkpoint =
        serde_json::from_value(value).map_err(|e| refused(Refusal::Format(e.to_string())))?;
    c.validate(ctx)?;
    Ok(c)
}

impl Checkpoint {
    /// Whether this checkpoint is of `ctx`'s format, role, snake and config, with a path the
    /// tracker can follow (2 to 256 finite waypoints) and a waypoint on it past the start.
    pub fn validate(&self, ctx: &ResumeContext) -> Result<(), CheckpointError> {
        self.check(ctx).map_err(|why| CheckpointError {
            snake: ctx.snake,
            why,
        })
    }

    fn check(&self, ctx: &ResumeContext) -> Result<(), Refusal> {
        if self.version != CHECKPOINT_VERSION {
            return Err(Refusal::Version(self.version.to_string()));
        }
        if self.role != CHECKPOINT_ROLE {
            return Err(Refusal::Role(self.role.clone()));
        }
        if self.snake != ctx.snake {
            return Err(Refusal::Snake {
                got: self.snake,
                expected: ctx.snake,
            });
        }
        if self.config != ctx.config {
            return Err(Refusal::Config {
                got: self.config.clone(),
                expected: ctx.config.clone(),
            });
        }
        let n = self.poses.len();
        if !(2..=srs_msgs::MAX_PATH_NODES).contains(&n) {
            return Err(Refusal::Waypoints(n));
        }
        if let Some(node) = self
            .poses
            .iter()
            .position(|p| p.iter().any(|v| !v.is_finite()))
        {
            return Err(Refusal::NotFinite {
                node,
                pose: self.poses[node],
            });
        }
        match self.waypoint {
            0 => Err(Refusal::StartWaypoint),
            w if w >= n => Err(Refusal::PastTheEnd {
                got: w,
                last: n - 1,
            }),
            _ => Ok(()),
        }
    }
}

impl Tracker {
    /// The checkpoint of the path being tracked, for `ctx`'s snake and config.
    pub fn checkpoint(&self, ctx: &ResumeContext) -> Option<Checkpoint> {
        (!self.nodes.is_empty()).then(|| Checkpoint {
            version: CHECKPOINT_VERSION,
            role: CHECKPOINT_ROLE.to_owned(),
            snake: ctx.snake,
            config: ctx.config.clone(),
            request_id: self.request_id,
            waypoint: self.current,
            poses: self
                .nodes
                .iter()
                .map(|n| [n.pose.x, n.pose.y, n.pose.theta])
                .collect(),
        })
    }

    /// Takes up a checkpoint's path at its waypoint (warm restart), if it passes
    /// [`Checkpoint::validate`]. The planner's path of the same request is then ignored, not
    /// started again, while it is the same path ([`Tracker::follows`]).
    pub fn resume(&mut self, cp: &Checkpoint, ctx: &ResumeContext) -> Result<(), CheckpointError> {
        cp.validate(ctx)?;
        let nodes: Vec<PathNode> = cp
            .poses
            .iter()
            .map(|p| PathNode {
                pose: Pose::new(p[0], p[1], p[2]),
                ..Default::default()
            })
            .collect();
        let refused = |why: String| CheckpointError {
            snake: ctx.snake,
            why: Refusal::Format(why),
        };
        let path = Path::new(0, cp.request_id, &nodes).map_err(|e| refused(e.to_string()))?;
        self.set_path(&path, Some(cp.waypoint))
            .map(|_| ())
            .map_err(|e| refused(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn straight_path(n: usize) -> Path {
        let nodes: Vec<PathNode> = (0..n)
            .map(|i| PathNode {
                pose: Pose::new(0.12 * i as f64, 0.0, 0.0),
                t: i as f64,
                ..Default::default()
            })
            .collect();
        Path::new(0, 7, &nodes).unwrap()
    }

    #[test]
    fn eq7_steers_toward_the_waypoint() {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.set_path(&straight_path(10), None).unwrap();
        // Below the path, heading along it: the waypoint is to the left → positive φ.
        let o = tr.update(Pose::new(0.0, -0.02, 0.0), 0.0).unwrap();
        let expect = (0.02f64).atan2(0.12);
        assert!((o.phi - expect).abs() < 1e-12, "{o:?}");
        assert_eq!(o.waypoint, 1);
        assert!((o.cross_track - 0.02).abs() < 1e-12);
        // Facing away: clamped to the calibrated range.
        let o = tr.update(Pose::new(0.0, -0.05, -2.0), 0.1).unwrap();
        assert_eq!(o.phi, 0.3);
    }

    #[test]
    fn advances_and_finishes() {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.set_path(&straight_path(5), None).unwrap();
        let mut last = None;
        for k in 0..100 {
            let o = tr
                .update(Pose::new(0.01 * k as f64, 0.0, 0.0), k as f64 * 0.1)
                .unwrap();
            last = Some(o);
            if o.status == TrackStatus::Done {
                break;
            }
        }
        let o = last.unwrap();
        assert_eq!(o.status, TrackStatus::Done);
        assert_eq!(o.waypoint, 4);
        // The same path again does not restart; a resumed one starts where it was.
        assert!(!tr.set_path(&straight_path(5), None).unwrap());
        let mut again = Tracker::new(TrackerConfig::default()).unwrap();
        again.set_path(&straight_path(5), Some(3)).unwrap();
        assert_eq!(
            again
                .update(Pose::new(0.0, 0.0, 0.0), 0.0)
                .unwrap()
                .waypoint,
            3
        );
    }

    #[test]
    fn rate_limit_slows_phi() {
        let cfg = TrackerConfig {
            phi_rate_limit: Some(0.5),
            ..TrackerConfig::default()
        };
        let mut tr = Tracker::new(cfg).unwrap();
        tr.set_path(&straight_path(10), None).unwrap();
        tr.update(Pose::new(0.0, 0.0, 0.0), 0.0).unwrap();
        let o = tr.update(Pose::new(0.0, 0.0, -1.0), 0.1).unwrap();
        assert!((o.phi - 0.05).abs() < 1e-12, "{o:?}");
    }

    #[test]
    fn bad_input_is_named() {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        let failed = Path::failed(0, 3, "goal inside obstacle 1");
        let e = tr.set_path(&failed, None).unwrap_err().to_string();
        assert!(e.contains("goal inside obstacle 1"), "{e}");
        assert!(
            tr.set_path(&Path::new(0, 4, &[PathNode::default()]).unwrap(), None)
                .is_err()
        );
        assert!(tr.update(Pose::new(f64::NAN, 0.0, 0.0), 0.0).is_err());
        assert_eq!(
            tr.update(Pose::new(0.0, 0.0, 0.0), 0.0).unwrap().status,
            TrackStatus::Idle
        );
        assert!(
            Tracker::new(TrackerConfig {
                proximity: 0.0,
                ..Default::default()
            })
            .is_err()
        );
    }

    #[test]
    fn far_off_the_path_fails() {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.set_path(&straight_path(10), None).unwrap();
        let o = tr.update(Pose::new(0.5, 2.0, 0.0), 0.0).unwrap();
        assert_eq!(o.status, TrackStatus::Failed);
    }

    #[test]
    fn a_restart_resumes_at_the_saved_waypoint() {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        assert_eq!(tr.progress(), None);
        assert_eq!(tr.checkpoint(&ctx()), None);
        tr.set_path(&straight_path(10), None).unwrap();
        for k in 0..40 {
            tr.update(Pose::new(0.01 * f64::from(k), 0.0, 0.0), f64::from(k) * 0.1)
                .unwrap();
        }
        assert_eq!(
            tr.progress(),
            Some(Progress {
                request_id: 7,
                waypoint: 4,
                n_waypoints: 10
            })
        );
        let json = serde_json::to_string(&tr.checkpoint(&ctx()).unwrap()).unwrap();
        let cp = decode_checkpoint(serde_json::from_str(&json).unwrap(), &ctx()).unwrap();
        // A new process goes on at waypoint 4, not 1.
        let mut again = Tracker::new(TrackerConfig::default()).unwrap();
        again.resume(&cp, &ctx()).unwrap();
        assert_eq!(again.progress(), tr.progress());
        let o = again.update(Pose::new(0.39, 0.0, 0.0), 4.0).unwrap();
        assert_eq!((o.waypoint, o.status), (4, TrackStatus::Tracking));
        // The planner's path of the same request does not start it over.
        assert!(!again.set_path(&straight_path(10), None).unwrap());
        // The snake moved on during the gap: waypoints it passed are skipped at once.
        let o = again.update(Pose::new(0.62, 0.0, 0.0), 4.1).unwrap();
        assert_eq!(o.waypoint, 6);
        // A new request does start from its beginning.
        let other = Path::new(0, 8, straight_path(10).nodes()).unwrap();
        assert!(again.set_path(&other, None).unwrap());
        assert_eq!(again.progress().unwrap().waypoint, 1);
    }

    fn ctx() -> ResumeContext {
        ResumeContext {
            snake: 0,
            config: ConfigId::builtin(),
        }
    }

    /// A checkpoint of [`ctx`] at waypoint 3 of the 10-node straight path of request 7.
    fn checkpoint() -> Checkpoint {
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.set_path(&straight_path(10), Some(3)).unwrap();
        tr.checkpoint(&ctx()).unwrap()
    }

    /// The message of refusing checkpoint JSON `v` in [`ctx`].
    fn refused(v: serde_json::Value) -> String {
        decode_checkpoint(v, &ctx()).unwrap_err().to_string()
    }

    fn json(c: &Checkpoint) -> serde_json::Value {
        serde_json::to_value(c).unwrap()
    }

    #[test]
    fn a_bad_path_or_waypoint_is_refused() {
        let mut cp = checkpoint();
        cp.poses[2][1] = f64::NAN;
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        assert_eq!(
            tr.resume(&cp, &ctx()).unwrap_err().to_string(),
            "checkpoint tracker-0: poses[2] = [0.24, NaN, 0.0] is not finite"
        );
        // serde_json writes NaN as null.
        assert_eq!(
            refused(json(&cp)),
            "checkpoint tracker-0: poses[2] = [0.24, NaN, 0.0] is not finite"
        );
        let one = Checkpoint {
            poses: vec![[0.0; 3]],
            ..checkpoint()
        };
        assert_eq!(
            refused(json(&one)),
            "checkpoint tracker-0: the path has 1 waypoints; a path has 2 to 256"
        );
        let huge = Checkpoint {
            poses: vec![[0.0; 3]; srs_msgs::MAX_PATH_NODES + 1],
            ..checkpoint()
        };
        assert!(matches!(
            tr.resume(&huge, &ctx()).unwrap_err().why,
            Refusal::Waypoints(257)
        ));
        assert_eq!(tr.progress(), None);
        // A waypoint past the end is not the last one: the file is not what a tracker wrote.
        let mut v = json(&checkpoint());
        v["waypoint"] = 99.into();
        assert_eq!(
            refused(v),
            "checkpoint tracker-0: waypoint 99 is past the path's last waypoint 9"
        );
        let mut v = json(&checkpoint());
        v["waypoint"] = 10.into();
        assert!(refused(v).ends_with("waypoint 10 is past the path's last waypoint 9"));
        let mut v = json(&checkpoint());
        v["waypoint"] = 0.into();
        assert_eq!(
            refused(v),
            "checkpoint tracker-0: waypoint 0 is the path's start; tracking begins at waypoint 1"
        );
        for garbage in [
            serde_json::json!({"version": 1, "request_id": -1}),
            serde_json::json!({"version": 1, "waypoint": "a"}),
        ] {
            assert!(
                refused(garbage)
                    .starts_with("checkpoint tracker-0: not a checkpoint of this format")
            );
        }
    }

    #[test]
    fn another_version_role_snake_or_config_is_refused() {
        let mut v = json(&checkpoint());
        v["version"] = 0.into();
        assert_eq!(
            refused(v),
            "checkpoint tracker-0: version 0; this build reads version 1"
        );
        // The format before versions.
        let old =
            serde_json::json!({"request_id": 7, "waypoint": 3, "poses": [[0, 0, 0], [1, 0, 0]]});
        assert_eq!(
            refused(old),
            "checkpoint tracker-0: version missing; this build reads version 1"
        );
        let mut v = json(&checkpoint());
        v["role"] = "link-sim".into();
        assert_eq!(
            refused(v),
            "checkpoint tracker-0: role \"link-sim\"; this process is \"tracker\""
        );
        let mut v = json(&checkpoint());
        v["snake"] = 2.into();
        assert_eq!(
            refused(v),
            "checkpoint tracker-0: snake 2; this process tracks snake 0"
        );
        let other = ResumeContext {
            snake: 0,
            config: ConfigId::of_file("tracker.toml", b"proximity = 0.1\n"),
        };
        let e = decode_checkpoint(json(&checkpoint()), &other)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("checkpoint tracker-0: config built-in (fnv1a64:")
                && e.contains("this tracker runs \"tracker.toml\" (fnv1a64:"),
            "{e}"
        );
    }

    #[test]
    fn the_planners_other_path_of_the_request_replaces_a_resumed_one() {
        // A checkpoint whose poses are not the planner's path of request 7 (edited, or the
        // planner answered the request otherwise since).
        let mut cp = checkpoint();
        cp.poses[5][1] = 0.4;
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.resume(&cp, &ctx()).unwrap();
        let planned = straight_path(10);
        assert!(!tr.follows(&planned));
        assert!(tr.set_path(&planned, None).unwrap());
        assert_eq!(tr.progress().unwrap().waypoint, 1);
        assert!(tr.follows(&planned));
        // The same path again, or a failed answer to the same request, changes nothing.
        assert!(!tr.set_path(&planned, None).unwrap());
        assert!(!tr.set_path(&Path::failed(0, 7, "timed out"), None).unwrap());
        // The checkpoint's own path after a JSON round trip is the planner's path.
        let cp = decode_checkpoint(json(&checkpoint()), &ctx()).unwrap();
        let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
        tr.resume(&cp, &ctx()).unwrap();
        assert!(tr.follows(&planned));
        assert!(!tr.set_path(&planned, None).unwrap());
        assert_eq!(tr.progress().unwrap().waypoint, 3);
    }

    proptest! {
        /// Every waypoint on the path past the start is resumed at; every other one is refused.
        #[test]
        fn a_waypoint_is_taken_only_on_the_path(n in 2usize..40, w in 0usize..80) {
            let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
            tr.set_path(&straight_path(n), None).unwrap();
            let mut cp = tr.checkpoint(&ctx()).unwrap();
            cp.waypoint = w;
            let mut tr = Tracker::new(TrackerConfig::default()).unwrap();
            let r = tr.resume(&cp, &ctx());
            if (1..n).contains(&w) {
                prop_assert!(r.is_ok());
                prop_assert_eq!(tr.progress().unwrap().waypoint, w);
            } else {
                prop_assert!(r.is_err());
                prop_assert_eq!(tr.progress(), None);
            }
        }

        #[test]
        fn phi_is_always_in_range(x in -5.0f64..5.0, y in -5.0f64..5.0, th in -10.0f64..10.0) {
            let mut tr = Tracker::new(TrackerConfig { max_cross_track: 100.0, ..Default::default() }).unwrap();
            tr.set_path(&straight_path(10), None).unwrap();
            let o = tr.update(Pose::new(x, y, th), 0.0).unwrap();
            prop_assert!(o.phi.abs() <= 0.3 + 1e-12);
        }
    }
}
