//! The payloads. Field comments give units; arrays hold `n_*` valid entries, the rest zero.

use crate::{
    CapacityError, FixedStr, MAX_CALIBRATION_ROWS, MAX_MARKERS, MAX_MODULES, MAX_OBSTACLES,
    MAX_PATH_NODES, Message, Topic,
};
use serde_json::{Value, json};
use srs_msgs_derive::{Layout, WireEnum};

/// Starts every message (docs/architecture.md#header-stamping).
#[derive(Debug, Clone, Copy, Default, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Header/v1")]
pub struct Header {
    /// Which robot; a base station can run several.
    pub snake: u16,
    _reserved: [u8; 6],
    /// Per publisher, +1 per message; a gap is a lost message.
    pub seq: u64,
    /// CLOCK_MONOTONIC when published, ns (sim time in a faster-than-real-time run).
    #[unit("ns")]
    pub stamp_ns: u64,
    /// `stamp_ns` of the telemetry sample this message was computed from, ns:
    /// end-to-end latency = now − origin_ns.
    #[unit("ns")]
    pub origin_ns: u64,
}

impl Header {
    pub const fn new(snake: u16) -> Self {
        Self {
            snake,
            _reserved: [0; 6],
            seq: 0,
            stamp_ns: 0,
            origin_ns: 0,
        }
    }

    fn json(&self) -> Value {
        json!({"snake": self.snake, "seq": self.seq, "stamp_ns": self.stamp_ns, "origin_ns": self.origin_ns})
    }
}

/// A planar pose of the centroid in the world frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Pose/v1")]
pub struct Pose {
    /// m
    #[unit("m")]
    pub x: f64,
    /// m
    #[unit("m")]
    pub y: f64,
    /// rad, counter-clockwise from +x, in (−π, π]
    #[unit("rad")]
    pub theta: f64,
}

impl Pose {
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }
    fn json(&self) -> Value {
        json!([self.x, self.y, self.theta])
    }
}

/// The wire pose and srs-geom's pose are the same three numbers: these are the only conversions
/// between them, field for field.
impl From<srs_geom::Pose2> for Pose {
    fn from(p: srs_geom::Pose2) -> Self {
        Self::new(p.x, p.y, p.theta)
    }
}

impl From<Pose> for srs_geom::Pose2 {
    fn from(p: Pose) -> Self {
        Self::new(p.x, p.y, p.theta)
    }
}

fn cut<T: Copy>(a: &[T], n: usize) -> &[T] {
    &a[..n.min(a.len())]
}

macro_rules! message {
    ($ty:ty, $topic:expr) => {
        impl Message for $ty {
            const TOPIC: Topic = $topic;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
            fn to_json(&self) -> Value {
                self.json()
            }
            fn zeroed() -> Self {
                // SAFETY: every payload is repr(C) plain data (integers, floats, arrays of them)
                // for which the all-zero bit pattern is a valid value.
                unsafe { core::mem::zeroed() }
            }
        }
        impl Default for $ty {
            fn default() -> Self {
                <$ty as Message>::zeroed()
            }
        }
    };
}

/// What the robot (or the simulator standing in for it) reports at its telemetry rate.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Telemetry/v1")]
pub struct Telemetry {
    pub header: Header,
    /// Modules reported, ≤ MAX_MODULES, numbered head (0) to tail.
    pub n_modules: u8,
    /// 1 while the radio link (or sim) delivers, 0 after it went down.
    pub link_up: u8,
    /// 1 while the robot's dead man has vented the valves (no valid command for 250 ms).
    pub vented: u8,
    _reserved: [u8; 5],
    /// Sequence number of the last gait command the robot applied.
    pub cmd_seq: u64,
    /// Robot clock of the sample, ns (sim time in the simulator).
    #[unit("ns")]
    pub robot_time_ns: u64,
    /// Gait clock ωt of the robot, rad in [0, 2π).
    #[unit("rad")]
    pub gait_phase: f64,
    /// Module bending angle from the robot's own sensor calibration, rad; positive bends left.
    #[unit("rad")]
    pub angle: [f64; MAX_MODULES],
    /// Raw Hall-effect sensor reading, ADC counts.
    #[unit("count")]
    pub raw: [u16; MAX_MODULES],
    /// Valve PWM duty applied to the left (A) chamber, 0..=1.
    #[unit("ratio")]
    pub duty_a: [f32; MAX_MODULES],
    /// Valve PWM duty applied to the right (B) chamber, 0..=1.
    #[unit("ratio")]
    pub duty_b: [f32; MAX_MODULES],
    /// Received signal strength of the last frame, dBm (0 when unknown, e.g. the sim).
    #[unit("dBm")]
    pub rssi_dbm: f32,
    /// Share of telemetry frames lost over the last second, 0..=1.
    #[unit("ratio")]
    pub loss: f32,
    /// Last measured command round trip, ns (0 when unknown).
    #[unit("ns")]
    pub rtt_ns: u64,
}
message!(Telemetry, Topic::Telemetry);

impl Telemetry {
    pub fn new(snake: u16, n_modules: usize) -> Result<Self, CapacityError> {
        CapacityError::check("telemetry.n_modules", n_modules, MAX_MODULES)?;
        let mut t = Self::zeroed();
        t.header = Header::new(snake);
        t.n_modules = n_modules as u8;
        Ok(t)
    }
    fn json(&self) -> Value {
        let n = self.n_modules as usize;
        json!({
            "header": self.header.json(), "n_modules": n, "link_up": self.link_up != 0,
            "vented": self.vented != 0, "cmd_seq": self.cmd_seq, "robot_time_ns": self.robot_time_ns,
            "gait_phase_rad": self.gait_phase, "angle_rad": cut(&self.angle, n), "raw": cut(&self.raw, n),
            "duty_a": cut(&self.duty_a, n), "duty_b": cut(&self.duty_b, n),
            "rssi_dbm": self.rssi_dbm, "loss": self.loss, "rtt_ns": self.rtt_ns,
        })
    }
}

/// Marker points along the body from motion capture, head first.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::MocapFrame/v1")]
pub struct MocapFrame {
    pub header: Header,
    /// Frame time of the mocap clock converted to ours, ns.
    #[unit("ns")]
    pub capture_ns: u64,
    /// Frame number of the mocap system.
    pub frame: u64,
    pub n_markers: u16,
    _reserved: [u8; 6],
    /// Marker positions in the world frame, m, ordered head to tail.
    #[unit("m")]
    pub markers: [[f64; 2]; MAX_MARKERS],
}
message!(MocapFrame, Topic::Mocap);

impl MocapFrame {
    pub fn new(snake: u16, markers: &[[f64; 2]]) -> Result<Self, CapacityError> {
        CapacityError::check("mocap.markers", markers.len(), MAX_MARKERS)?;
        let mut m = Self::zeroed();
        m.header = Header::new(snake);
        m.n_markers = markers.len() as u16;
        m.markers[..markers.len()].copy_from_slice(markers);
        Ok(m)
    }
    pub fn markers(&self) -> &[[f64; 2]] {
        cut(&self.markers, self.n_markers as usize)
    }
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "capture_ns": self.capture_ns, "frame": self.frame,
               "markers_m": self.markers()})
    }
}

/// The estimated state of one snake (sensing's output).
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::SnakeState/v1")]
pub struct SnakeState {
    pub header: Header,
    /// Centroid pose; heading averaged over the undulation.
    pub pose: Pose,
    /// Centroid speed over the ground, m/s.
    #[unit("m/s")]
    pub speed: f64,
    /// Gait clock of the telemetry this came from, rad in [0, 2π).
    #[unit("rad")]
    pub gait_phase: f64,
    /// Index of the last completed gait period (0 before the first); one ILC iteration each.
    pub period: u32,
    pub n_modules: u8,
    /// 1 when `pose` and `speed` come from a recent mocap frame.
    pub pose_valid: u8,
    /// 1 when the amplitudes below describe a completed period.
    pub amplitudes_valid: u8,
    _reserved: u8,
    /// Bending angle, rad; positive bends left.
    #[unit("rad")]
    pub angle: [f64; MAX_MODULES],
    /// Largest positive bending angle in the last completed period, rad.
    #[unit("rad")]
    pub amp_pos: [f64; MAX_MODULES],
    /// Magnitude of the most negative bending angle in the last completed period, rad.
    #[unit("rad")]
    pub amp_neg: [f64; MAX_MODULES],
}
message!(SnakeState, Topic::State);

impl SnakeState {
    pub fn new(snake: u16, n_modules: usize) -> Result<Self, CapacityError> {
        CapacityError::check("state.n_modules", n_modules, MAX_MODULES)?;
        let mut s = Self::zeroed();
        s.header = Header::new(snake);
        s.n_modules = n_modules as u8;
        Ok(s)
    }
    fn json(&self) -> Value {
        let n = self.n_modules as usize;
        json!({"header": self.header.json(), "pose": self.pose.json(), "pose_valid": self.pose_valid != 0,
               "speed_mps": self.speed, "gait_phase_rad": self.gait_phase, "period": self.period,
               "angle_rad": cut(&self.angle, n), "amplitudes_valid": self.amplitudes_valid != 0,
               "amp_pos_rad": cut(&self.amp_pos, n), "amp_neg_rad": cut(&self.amp_neg, n)})
    }
}

/// A circular obstacle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Circle/v1")]
pub struct Circle {
    /// Centre, m.
    #[unit("m")]
    pub x: f64,
    /// Centre, m.
    #[unit("m")]
    pub y: f64,
    /// Radius, m.
    #[unit("m")]
    pub r: f64,
}

/// The arena (impassable walls) and its obstacles.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::WorldSpec/v1")]
pub struct WorldSpec {
    /// Lower-left corner, m.
    #[unit("m")]
    pub arena_min: [f64; 2],
    /// Upper-right corner, m.
    #[unit("m")]
    pub arena_max: [f64; 2],
    pub n_obstacles: u16,
    _reserved: [u8; 6],
    pub obstacles: [Circle; MAX_OBSTACLES],
}

impl WorldSpec {
    pub fn new(
        arena_min: [f64; 2],
        arena_max: [f64; 2],
        obstacles: &[Circle],
    ) -> Result<Self, CapacityError> {
        CapacityError::check("world.obstacles", obstacles.len(), MAX_OBSTACLES)?;
        let mut w = Self {
            arena_min,
            arena_max,
            n_obstacles: obstacles.len() as u16,
            _reserved: [0; 6],
            obstacles: [Circle::default(); MAX_OBSTACLES],
        };
        w.obstacles[..obstacles.len()].copy_from_slice(obstacles);
        Ok(w)
    }
    pub fn obstacles(&self) -> &[Circle] {
        cut(&self.obstacles, self.n_obstacles as usize)
    }
    fn json(&self) -> Value {
        json!({"arena_min_m": self.arena_min, "arena_max_m": self.arena_max,
               "obstacles": self.obstacles().iter().map(|c| json!({"x": c.x, "y": c.y, "r": c.r})).collect::<Vec<_>>()})
    }
}

/// The world as published for every role (tracker, navigation, dashboards).
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::World/v1")]
pub struct World {
    pub header: Header,
    pub world: WorldSpec,
}
message!(World, Topic::World);

impl World {
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "world": self.world.json()})
    }
}

/// One row of a steering calibration (paper Table 3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::CalibrationRow/v1")]
pub struct CalibrationRow {
    /// Steering offset φ of Eq. 1, dimensionless.
    pub phi: f64,
    /// Linear speed, m/s.
    #[unit("m/s")]
    pub speed: f64,
    /// Left bounding-box distance from the centroid path, m.
    #[unit("m")]
    pub left: f64,
    /// Right bounding-box distance from the centroid path, m.
    #[unit("m")]
    pub right: f64,
    /// Radius of curvature, m (infinity for straight).
    #[unit("m")]
    pub radius: f64,
}

/// Robot parameters the planner needs (paper Tables 3–4).
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::RobotSpec/v1")]
pub struct RobotSpec {
    /// m/s
    #[unit("m/s")]
    pub speed: f64,
    /// s each motion primitive is held
    #[unit("s")]
    pub step: f64,
    /// rad turned per step at most
    #[unit("rad")]
    pub alpha_max: f64,
    /// total width of the bounding box, m
    #[unit("m")]
    pub box_width: f64,
    /// lateral shift of the box at |α| = α_max, m
    #[unit("m")]
    pub box_max_shift: f64,
    /// number of motion primitives N (odd)
    pub primitives: u16,
    pub n_calibration: u16,
    _reserved: [u8; 4],
    pub calibration: [CalibrationRow; MAX_CALIBRATION_ROWS],
}

impl RobotSpec {
    pub fn new(
        speed: f64,
        step: f64,
        alpha_max: f64,
        primitives: u16,
        box_width: f64,
        box_max_shift: f64,
        calibration: &[CalibrationRow],
    ) -> Result<Self, CapacityError> {
        CapacityError::check("robot.calibration", calibration.len(), MAX_CALIBRATION_ROWS)?;
        let mut r = Self {
            speed,
            step,
            alpha_max,
            box_width,
            box_max_shift,
            primitives,
            n_calibration: calibration.len() as u16,
            _reserved: [0; 4],
            calibration: [CalibrationRow::default(); MAX_CALIBRATION_ROWS],
        };
        r.calibration[..calibration.len()].copy_from_slice(calibration);
        Ok(r)
    }
    pub fn calibration(&self) -> &[CalibrationRow] {
        cut(&self.calibration, self.n_calibration as usize)
    }
    fn json(&self) -> Value {
        json!({"speed_mps": self.speed, "step_s": self.step, "alpha_max_rad": self.alpha_max,
               "primitives": self.primitives, "box_width_m": self.box_width, "box_max_shift_m": self.box_max_shift,
               "calibration": self.calibration().iter().map(|c| json!({"phi": c.phi, "speed_mps": c.speed,
                   "left_m": c.left, "right_m": c.right, "radius_m": c.radius})).collect::<Vec<_>>()})
    }
}

/// Which planner serves a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum PlannerKind {
    Astar = 0,
    Paper = 1,
}

impl PlannerKind {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Astar),
            1 => Some(Self::Paper),
            _ => None,
        }
    }
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Astar => "astar",
            Self::Paper => "paper",
        }
    }
}

/// A request to plan from start to goal in a world.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::PlanRequest/v1")]
pub struct PlanRequest {
    pub header: Header,
    /// Chosen by the requester; the path answering it carries the same id.
    pub request_id: u64,
    pub start: Pose,
    pub goal: Pose,
    /// m
    #[unit("m")]
    pub position_tolerance: f64,
    /// rad
    #[unit("rad")]
    pub heading_tolerance: f64,
    /// s of planning before the request fails
    #[unit("s")]
    pub time_limit: f64,
    /// `PlannerKind` as u8
    pub planner: u8,
    _reserved: [u8; 7],
    pub robot: RobotSpec,
    pub world: WorldSpec,
}
message!(PlanRequest, Topic::PlanRequest);

impl PlanRequest {
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "request_id": self.request_id, "start": self.start.json(),
               "goal": self.goal.json(), "position_tolerance_m": self.position_tolerance,
               "heading_tolerance_rad": self.heading_tolerance, "time_limit_s": self.time_limit,
               "planner": PlannerKind::from_u8(self.planner).map(|p| p.as_str()).unwrap_or("unknown"),
               "robot": self.robot.json(), "world": self.world.json()})
    }
    pub fn set_planner(&mut self, p: PlannerKind) {
        self.planner = p as u8;
    }
}

/// One node of a path; the segment fields describe the motion primitive from this node to the next
/// (zero on the last node).
#[derive(Debug, Clone, Copy, Default, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::PathNode/v1")]
pub struct PathNode {
    pub pose: Pose,
    /// Planned time of arrival from the start, s.
    #[unit("s")]
    pub t: f64,
    /// Turning angle α of the primitive to the next node, rad (Eq. 6).
    #[unit("rad")]
    pub alpha: f64,
    /// Left side of that primitive's bounding box, m.
    #[unit("m")]
    pub w_left: f64,
    /// Right side of that primitive's bounding box, m.
    #[unit("m")]
    pub w_right: f64,
}

/// Outcome of a plan request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum PathStatus {
    /// Nothing planned yet.
    None = 0,
    Ok = 1,
    Failed = 2,
}

/// A planned path, or the reason there is none.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Path/v1")]
pub struct Path {
    pub header: Header,
    pub request_id: u64,
    /// Total length of the centroid path, m.
    #[unit("m")]
    pub length: f64,
    /// Wall time the planner took, s.
    #[unit("s")]
    pub plan_time: f64,
    /// `PathStatus` as u8.
    pub status: u8,
    /// `PlannerKind` as u8.
    pub planner: u8,
    pub n_nodes: u16,
    _reserved: [u8; 4],
    /// Why planning failed (empty on success).
    pub reason: FixedStr<118>,
    pub nodes: [PathNode; MAX_PATH_NODES],
}
message!(Path, Topic::Path);

impl Path {
    pub fn new(snake: u16, request_id: u64, nodes: &[PathNode]) -> Result<Self, CapacityError> {
        CapacityError::check("path.nodes", nodes.len(), MAX_PATH_NODES)?;
        let mut p = Self::zeroed();
        p.header = Header::new(snake);
        p.request_id = request_id;
        p.status = PathStatus::Ok as u8;
        p.n_nodes = nodes.len() as u16;
        p.nodes[..nodes.len()].copy_from_slice(nodes);
        Ok(p)
    }
    pub fn failed(snake: u16, request_id: u64, reason: &str) -> Self {
        let mut p = Self::zeroed();
        p.header = Header::new(snake);
        p.request_id = request_id;
        p.status = PathStatus::Failed as u8;
        p.reason = FixedStr::new_marked(reason);
        p
    }
    pub fn nodes(&self) -> &[PathNode] {
        cut(&self.nodes, self.n_nodes as usize)
    }
    pub fn status(&self) -> PathStatus {
        match self.status {
            1 => PathStatus::Ok,
            2 => PathStatus::Failed,
            _ => PathStatus::None,
        }
    }
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "request_id": self.request_id,
               "status": format!("{:?}", self.status()).to_lowercase(), "reason": self.reason.as_str(),
               "planner": PlannerKind::from_u8(self.planner).map(|p| p.as_str()).unwrap_or("unknown"),
               "length_m": self.length, "plan_time_s": self.plan_time,
               "nodes": self.nodes().iter().map(|n| json!({"pose": n.pose.json(), "t_s": n.t,
                   "alpha_rad": n.alpha, "w_left_m": n.w_left, "w_right_m": n.w_right})).collect::<Vec<_>>()})
    }
}

/// What the tracker is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum TrackStatus {
    Idle = 0,
    Tracking = 1,
    Done = 2,
    Failed = 3,
}

impl TrackStatus {
    pub fn from_u8(v: u8) -> Self {
        match v {
            1 => Self::Tracking,
            2 => Self::Done,
            3 => Self::Failed,
            _ => Self::Idle,
        }
    }
}

/// The tracker's steering offset (Eq. 7) and status.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Steering/v1")]
pub struct Steering {
    pub header: Header,
    /// Steering offset φ of Eq. 1, clamped to the calibrated range.
    pub phi: f64,
    /// Distance of the centroid from the planned path, m.
    #[unit("m")]
    pub cross_track: f64,
    /// Request id of the path being tracked.
    pub request_id: u64,
    /// Index of the waypoint being approached.
    pub waypoint: u16,
    pub n_waypoints: u16,
    /// `TrackStatus` as u8.
    pub status: u8,
    _reserved: [u8; 3],
}
message!(Steering, Topic::Steering);

impl Steering {
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "phi": self.phi, "cross_track_m": self.cross_track,
               "request_id": self.request_id, "waypoint": self.waypoint, "n_waypoints": self.n_waypoints,
               "status": format!("{:?}", TrackStatus::from_u8(self.status)).to_lowercase()})
    }
}

/// Which controller produced a gait command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum ControllerKind {
    OpenLoop = 0,
    Ilc = 1,
    Pid = 2,
    Hold = 3,
}

/// The gait the robot must run (Eq. 1), with the controller's learned state.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::GaitCommand/v1")]
pub struct GaitCommand {
    pub header: Header,
    /// Gait frequency ω/2π, Hz.
    #[unit("Hz")]
    pub frequency: f64,
    /// Phase delay Δβ between neighbouring modules, rad.
    #[unit("rad")]
    pub phase_delay: f64,
    /// Steering offset φ of Eq. 1.
    pub phi: f64,
    /// ILC iteration (gait periods learned so far); 0 for other controllers.
    pub iteration: u32,
    pub n_modules: u8,
    /// 0 stops the gait: every chamber vents.
    pub enable: u8,
    /// `ControllerKind` as u8.
    pub controller: u8,
    _reserved: u8,
    /// Duty u⁺ of module i in its positive half-period, 0..=1.
    #[unit("ratio")]
    pub duty_pos: [f64; MAX_MODULES],
    /// Duty u⁻ of module i in its negative half-period, 0..=1.
    #[unit("ratio")]
    pub duty_neg: [f64; MAX_MODULES],
    /// Desired positive amplitude the controller tracks, rad (0 when none).
    #[unit("rad")]
    pub desired_pos: [f64; MAX_MODULES],
    /// Desired negative amplitude the controller tracks, rad (0 when none).
    #[unit("rad")]
    pub desired_neg: [f64; MAX_MODULES],
}
message!(GaitCommand, Topic::Command);

impl GaitCommand {
    pub fn new(snake: u16, n_modules: usize) -> Result<Self, CapacityError> {
        CapacityError::check("command.n_modules", n_modules, MAX_MODULES)?;
        let mut c = Self::zeroed();
        c.header = Header::new(snake);
        c.n_modules = n_modules as u8;
        Ok(c)
    }
    fn json(&self) -> Value {
        let n = self.n_modules as usize;
        json!({"header": self.header.json(), "frequency_hz": self.frequency, "phase_delay_rad": self.phase_delay,
               "phi": self.phi, "enable": self.enable != 0, "controller": self.controller, "iteration": self.iteration,
               "duty_pos": cut(&self.duty_pos, n), "duty_neg": cut(&self.duty_neg, n),
               "desired_pos_rad": cut(&self.desired_pos, n), "desired_neg_rad": cut(&self.desired_neg, n)})
    }
}

/// Life cycle state a process reports in its heartbeat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, WireEnum)]
#[repr(u8)]
pub enum RoleState {
    Starting = 0,
    Ready = 1,
    /// Running but something is wrong (see `last_error`).
    Degraded = 2,
    Stopping = 3,
}

impl RoleState {
    pub fn from_u8(v: u8) -> Option<Self> {
        match v {
            0 => Some(Self::Starting),
            1 => Some(Self::Ready),
            2 => Some(Self::Degraded),
            3 => Some(Self::Stopping),
            _ => None,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Ready => "ready",
            Self::Degraded => "degraded",
            Self::Stopping => "stopping",
        }
    }
}

/// Liveness and counters of one process, at 10 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Layout)]
#[repr(C)]
#[layout("srs::Heartbeat/v1")]
pub struct Heartbeat {
    pub header: Header,
    /// Role served, e.g. "link", "controller".
    pub role: FixedStr<30>,
    /// Implementation, e.g. "sim", "ilc".
    pub implementation: FixedStr<30>,
    pub pid: u32,
    /// `RoleState` as u8.
    pub state: u8,
    _reserved: [u8; 3],
    /// Since the process started, ns.
    #[unit("ns")]
    pub uptime_ns: u64,
    pub msgs_in: u64,
    pub msgs_out: u64,
    pub errors: u64,
    pub last_error: FixedStr<126>,
}
message!(Heartbeat, Topic::Heartbeat);

impl Heartbeat {
    pub fn state(&self) -> Option<RoleState> {
        RoleState::from_u8(self.state)
    }
    fn json(&self) -> Value {
        json!({"header": self.header.json(), "role": self.role.as_str(), "implementation": self.implementation.as_str(),
               "pid": self.pid, "state": self.state().map(|s| s.as_str()).unwrap_or("unknown"),
               "uptime_s": self.uptime_ns as f64 * 1e-9, "msgs_in": self.msgs_in, "msgs_out": self.msgs_out,
               "errors": self.errors, "last_error": self.last_error.as_str()})
    }
}
