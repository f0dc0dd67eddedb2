//! The scene a person reads at a glance, as Foxglove scene entities, from the srs messages.
//!
//! A pure state machine: [`Scene::ingest`] takes one sample (the payload's exact fixed-layout
//! bytes, as a tap or an MCAP channel gives them) and [`Scene::tick`] the passing time; both return
//! the messages to publish ([`Out`]: topic, schema, encoded bytes). Per snake, on `srs/<snake>/scene`
//! (a `foxglove.SceneUpdate` in the frame [`FRAME`], metres, z up):
//!
//! | entity id   | from               | drawn as                                               |
//! |-------------|--------------------|--------------------------------------------------------|
//! | `arena`     | world              | the arena rectangle (line loop)                        |
//! | `obstacles` | world              | one cylinder per obstacle                              |
//! | `path`      | path               | the planned centroid path (line strip)                 |
//! | `boxes`     | path               | each adaptive bounding box's outline (the planner's own geometry) |
//! | `goal`      | plan request       | an arrow at the goal pose, a ring of the position tolerance |
//! | `body`      | mocap              | the markers head to tail (line strip and spheres, the head larger) |
//! | `track`     | state (pose_valid) | the centroid's recent track (at most [`TRACK_POINTS`] points) |
//! | `pose`      | state (pose_valid) | an arrow at the centroid pose                          |
//!
//! Role health from the heartbeats goes to `srs/health` (JSON with a JSON schema: one row per
//! process, with its age, so a process that went silent shows as `stale`), and every change of a
//! process's state to `srs/log` (a `foxglove.Log`, for the Log panel).
//!
//! Static entities (arena, obstacles, path, boxes, goal) are sent when they change and again
//! every [`REFRESH_NS`], so a viewer that connects late, or seeks in a recording, has them; the
//! track at most every [`TRACK_PERIOD_NS`]; body and pose at most every [`MOVING_PERIOD_NS`].
//! Input is never trusted: a wrong size is ignored, counts are clamped to the capacity,
//! non-finite numbers are left out of the drawing.

use foxglove::Encode;
use foxglove::messages::{
    ArrowPrimitive, Color, CylinderPrimitive, KeyValuePair, LinePrimitive, Log, Point3, Pose,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive, log,
};
use srs_msgs::{
    Heartbeat, Message, MocapFrame, Path, PathStatus, PlanRequest, RoleState, SnakeState, Topic,
    TopicName, World, WorldSpec,
};
use std::collections::{BTreeMap, VecDeque};

/// The frame every scene entity is in: the world frame of the messages (m, z up).
pub const FRAME: &str = "arena";
/// The health topic (JSON).
pub const HEALTH_TOPIC: &str = "srs/health";
/// The log topic (`foxglove.Log`, one per state change of a process).
pub const LOG_TOPIC: &str = "srs/log";
/// Points of the centroid track kept per snake (the oldest are dropped).
pub const TRACK_POINTS: usize = 2000;
/// A new track point only once the centroid moved this far from the last one, m.
pub const TRACK_STEP_M: f64 = 0.005;
/// The track is sent at most this often, ns.
pub const TRACK_PERIOD_NS: u64 = 200_000_000;
/// The body and the pose are sent at most this often per snake, ns (30 Hz: mocap comes at 120).
pub const MOVING_PERIOD_NS: u64 = 33_000_000;
/// Static entities are sent again this often, ns.
pub const REFRESH_NS: u64 = 1_000_000_000;
/// Health is sent this often, ns.
pub const HEALTH_PERIOD_NS: u64 = 500_000_000;
/// A process whose last heartbeat is older than this is `stale`, ns (heartbeats come at 10 Hz).
pub const STALE_NS: u64 = 1_000_000_000;
/// A process silent this long is forgotten, ns.
pub const FORGET_NS: u64 = 30_000_000_000;
/// Processes tracked at most (heartbeats of more are ignored until some are forgotten).
pub const MAX_PROCESSES: usize = 256;
/// Snakes drawn at most (a snake id past that many distinct ones is ignored).
pub const MAX_SNAKES: usize = 256;
/// Points per arc of a bounding box outline.
const ARC_POINTS: usize = 8;

/// The scene topic of a snake.
pub fn scene_topic(snake: u16) -> String {
    format!("srs/{snake}/scene")
}

/// What a published message is, hence its schema and encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// `foxglove.SceneUpdate`, protobuf.
    Scene,
    /// The health table, JSON.
    Health,
    /// `foxglove.Log`, protobuf.
    Log,
}

impl Kind {
    /// The message encoding of the channel (`protobuf`, `json`).
    pub fn message_encoding(self) -> &'static str {
        match self {
            Kind::Scene | Kind::Log => "protobuf",
            Kind::Health => "json",
        }
    }

    /// The channel's schema.
    pub fn schema(self) -> foxglove::Schema {
        match self {
            Kind::Scene => SceneUpdate::get_schema().expect("well-known types have a schema"),
            Kind::Log => Log::get_schema().expect("well-known types have a schema"),
            Kind::Health => {
                foxglove::Schema::new("srs.Health", "jsonschema", HEALTH_SCHEMA.as_bytes())
            }
        }
    }
}

const HEALTH_SCHEMA: &str = r#"{"title":"srs.Health","type":"object","properties":{
"ready":{"type":"integer"},"degraded":{"type":"integer"},"stale":{"type":"integer"},
"processes":{"type":"array","items":{"type":"object","properties":{
"role":{"type":"string"},"implementation":{"type":"string"},"pid":{"type":"integer"},
"snake":{"type":"integer"},"state":{"type":"string"},"age_s":{"type":"number"},
"uptime_s":{"type":"number"},"msgs_in":{"type":"integer"},"msgs_out":{"type":"integer"},
"errors":{"type":"integer"},"last_error":{"type":"string"}}}}}}"#;

/// One message to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct Out {
    pub topic: String,
    pub kind: Kind,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// The payload of `bytes`, if they are exactly its size.
pub fn decode<M: Message>(bytes: &[u8]) -> Option<M> {
    if bytes.len() != size_of::<M>() {
        return None;
    }
    let mut m = M::zeroed();
    // SAFETY: every payload is `#[repr(C)]` plain data (integers, floats, arrays of them, enums
    // stored as u8) for which every bit pattern is a valid value; the sizes are equal.
    unsafe {
        core::ptr::copy_nonoverlapping(
            bytes.as_ptr(),
            (&mut m as *mut M).cast::<u8>(),
            size_of::<M>(),
        );
    }
    Some(m)
}

/// A drawn path: its stamp, the node poses and each bounding box's outline.
type Drawn = (u64, Vec<[f64; 3]>, Vec<Vec<[f64; 2]>>);

#[derive(Default)]
struct Snake {
    world: Option<(u64, WorldSpec)>,
    path: Option<Drawn>,
    goal: Option<(u64, [f64; 3], f64)>,
    track: VecDeque<[f64; 2]>,
    track_stamp: u64,
    track_dirty: bool,
    track_sent: u64,
    refreshed: u64,
    body_sent: Option<u64>,
    pose_sent: Option<u64>,
}

/// Whether something last sent at `last` is due again at `now`; marks it sent if so.
fn due(last: &mut Option<u64>, now: u64, period: u64) -> bool {
    if last.is_some_and(|l| now.saturating_sub(l) < period && now >= l) {
        return false;
    }
    *last = Some(now);
    true
}

#[derive(Debug, Clone)]
struct Process {
    snake: u16,
    role: String,
    implementation: String,
    pid: u32,
    state: String,
    seen: u64,
    uptime_s: f64,
    msgs_in: u64,
    msgs_out: u64,
    errors: u64,
    last_error: String,
}

/// The scene of every snake and the health of every process.
#[derive(Default)]
pub struct Scene {
    snakes: BTreeMap<u16, Snake>,
    processes: BTreeMap<(u32, String), Process>,
    health_sent: u64,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new(
        u32::try_from(ns / 1_000_000_000).unwrap_or(u32::MAX),
        (ns % 1_000_000_000) as u32,
    ))
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn pose(x: f64, y: f64, z: f64, theta: f64) -> Option<Pose> {
    let theta = if theta.is_finite() { theta } else { 0.0 };
    Some(Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: (theta / 2.0).sin(),
            w: (theta / 2.0).cos(),
        }),
    })
}

fn line(
    kind: line_primitive::Type,
    pts: &[[f64; 2]],
    z: f64,
    thickness: f64,
    c: Option<Color>,
) -> LinePrimitive {
    LinePrimitive {
        r#type: kind as i32,
        pose: pose(0.0, 0.0, 0.0, 0.0),
        thickness,
        scale_invariant: false,
        points: pts
            .iter()
            .filter(|p| finite(&p[..]))
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z,
            })
            .collect(),
        color: c,
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// An upright cylinder of radius `r` and height `h` standing on the floor at (x, y).
fn disc(x: f64, y: f64, r: f64, h: f64, c: Option<Color>) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: pose(x, y, h / 2.0, 0.0),
        size: Some(Vector3 {
            x: 2.0 * r,
            y: 2.0 * r,
            z: h,
        }),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color: c,
    }
}

fn arrow(x: f64, y: f64, theta: f64, len: f64, c: Option<Color>) -> ArrowPrimitive {
    ArrowPrimitive {
        pose: pose(x, y, 0.02, theta),
        shaft_length: len * 0.7,
        shaft_diameter: len * 0.1,
        head_length: len * 0.3,
        head_diameter: len * 0.25,
        color: c,
    }
}

fn entity(id: &str, stamp_ns: u64, snake: u16) -> SceneEntity {
    SceneEntity {
        timestamp: stamp(stamp_ns),
        frame_id: FRAME.to_owned(),
        id: id.to_owned(),
        metadata: vec![KeyValuePair {
            key: "snake".to_owned(),
            value: snake.to_string(),
        }],
        ..SceneEntity::default()
    }
}

impl Snake {
    fn static_entities(&self, snake: u16) -> Vec<SceneEntity> {
        let mut out = Vec::new();
        if let Some((t, w)) = &self.world {
            let (lo, hi) = (w.arena_min, w.arena_max);
            let mut arena = entity("arena", *t, snake);
            if finite(&lo) && finite(&hi) {
                let corners = [
                    [lo[0], lo[1]],
                    [hi[0], lo[1]],
                    [hi[0], hi[1]],
                    [lo[0], hi[1]],
                ];
                arena.lines.push(line(
                    line_primitive::Type::LineLoop,
                    &corners,
                    0.0,
                    0.02,
                    color(0.6, 0.6, 0.6, 1.0),
                ));
            }
            out.push(arena);
            let mut obs = entity("obstacles", *t, snake);
            for c in w.obstacles() {
                if !finite(&[c.x, c.y, c.r]) || c.r <= 0.0 {
                    continue;
                }
                obs.cylinders
                    .push(disc(c.x, c.y, c.r, 0.1, color(0.85, 0.3, 0.25, 0.8)));
            }
            out.push(obs);
        }
        if let Some((t, nodes, boxes)) = &self.path {
            let pts: Vec<[f64; 2]> = nodes.iter().map(|n| [n[0], n[1]]).collect();
            let mut path = entity("path", *t, snake);
            path.lines.push(line(
                line_primitive::Type::LineStrip,
                &pts,
                0.01,
                0.015,
                color(0.2, 0.75, 0.3, 1.0),
            ));
            out.push(path);
            let mut b = entity("boxes", *t, snake);
            for outline in boxes {
                b.lines.push(line(
                    line_primitive::Type::LineStrip,
                    outline,
                    0.005,
                    0.005,
                    color(0.3, 0.5, 0.95, 0.6),
                ));
            }
            out.push(b);
        }
        if let Some((t, g, tol)) = &self.goal {
            let mut goal = entity("goal", *t, snake);
            if finite(&g[..2]) {
                goal.arrows
                    .push(arrow(g[0], g[1], g[2], 0.15, color(0.95, 0.75, 0.1, 1.0)));
                if tol.is_finite() && *tol > 0.0 {
                    goal.cylinders
                        .push(disc(g[0], g[1], *tol, 0.002, color(0.95, 0.75, 0.1, 0.3)));
                }
            }
            out.push(goal);
        }
        out
    }

    fn track_entity(&self, snake: u16) -> SceneEntity {
        let mut e = entity("track", self.track_stamp, snake);
        let pts: Vec<[f64; 2]> = self.track.iter().copied().collect();
        e.lines.push(line(
            line_primitive::Type::LineStrip,
            &pts,
            0.008,
            0.01,
            color(0.7, 0.3, 0.9, 1.0),
        ));
        e
    }
}

impl Scene {
    pub fn new() -> Self {
        Self::default()
    }

    fn snake(&mut self, id: u16) -> Option<&mut Snake> {
        if !self.snakes.contains_key(&id) && self.snakes.len() >= MAX_SNAKES {
            return None;
        }
        Some(self.snakes.entry(id).or_default())
    }

    /// One sample of the service `name`: its exact payload bytes, received at `now` (ns).
    /// Returns what to publish now; a sample of the wrong size gives nothing.
    pub fn ingest(&mut self, name: TopicName, bytes: &[u8], now: u64) -> Vec<Out> {
        let snake = name.snake;
        let mut ents = Vec::new();
        match name.topic {
            Topic::World => {
                let Some(w) = decode::<World>(bytes) else {
                    return Vec::new();
                };
                let Some(s) = self.snake(snake) else {
                    return Vec::new();
                };
                s.world = Some((w.header.stamp_ns, w.world));
                ents = s.static_entities(snake);
                ents.retain(|e| e.id == "arena" || e.id == "obstacles");
            }
            Topic::PlanRequest => {
                let Some(r) = decode::<PlanRequest>(bytes) else {
                    return Vec::new();
                };
                let Some(s) = self.snake(snake) else {
                    return Vec::new();
                };
                let g = r.goal;
                s.goal = Some((r.header.stamp_ns, [g.x, g.y, g.theta], r.position_tolerance));
                ents = s.static_entities(snake);
                ents.retain(|e| e.id == "goal");
            }
            Topic::Path => {
                let Some(p) = decode::<Path>(bytes) else {
                    return Vec::new();
                };
                let Some(s) = self.snake(snake) else {
                    return Vec::new();
                };
                let (nodes, boxes) = if p.status() == PathStatus::Ok {
                    let nodes = p
                        .nodes()
                        .iter()
                        .map(|n| [n.pose.x, n.pose.y, n.pose.theta])
                        .collect();
                    let boxes = srs_planner::msgs::footprints_of_path(&p)
                        .iter()
                        .map(|f| f.outline(ARC_POINTS))
                        .collect();
                    (nodes, boxes)
                } else {
                    (Vec::new(), Vec::new())
                };
                s.path = Some((p.header.stamp_ns, nodes, boxes));
                ents = s.static_entities(snake);
                ents.retain(|e| e.id == "path" || e.id == "boxes");
            }
            Topic::Mocap => {
                let Some(m) = decode::<MocapFrame>(bytes) else {
                    return Vec::new();
                };
                let Some(s) = self.snake(snake) else {
                    return Vec::new();
                };
                if !due(&mut s.body_sent, now, MOVING_PERIOD_NS) {
                    return self.tick(now);
                }
                let mut body = entity("body", m.header.stamp_ns, snake);
                let pts = m.markers();
                body.lines.push(line(
                    line_primitive::Type::LineStrip,
                    pts,
                    0.03,
                    0.02,
                    color(0.1, 0.8, 0.85, 1.0),
                ));
                for (i, p) in pts.iter().enumerate().filter(|(_, p)| finite(&p[..])) {
                    let d = if i == 0 { 0.04 } else { 0.025 };
                    body.spheres.push(SpherePrimitive {
                        pose: pose(p[0], p[1], 0.03, 0.0),
                        size: Some(Vector3 { x: d, y: d, z: d }),
                        color: color(0.05, 0.55, 0.6, 1.0),
                    });
                }
                ents.push(body);
            }
            Topic::State => {
                let Some(st) = decode::<SnakeState>(bytes) else {
                    return Vec::new();
                };
                let p = st.pose;
                if st.pose_valid == 0 || !finite(&[p.x, p.y]) {
                    return Vec::new();
                }
                let Some(s) = self.snake(snake) else {
                    return Vec::new();
                };
                let moved = s
                    .track
                    .back()
                    .is_none_or(|q| (q[0] - p.x).hypot(q[1] - p.y) >= TRACK_STEP_M);
                if moved {
                    if s.track.len() >= TRACK_POINTS {
                        s.track.pop_front();
                    }
                    s.track.push_back([p.x, p.y]);
                    s.track_stamp = st.header.stamp_ns;
                    s.track_dirty = true;
                }
                if !due(&mut s.pose_sent, now, MOVING_PERIOD_NS) {
                    return self.tick(now);
                }
                let mut e = entity("pose", st.header.stamp_ns, snake);
                e.arrows
                    .push(arrow(p.x, p.y, p.theta, 0.12, color(0.7, 0.3, 0.9, 1.0)));
                ents.push(e);
            }
            Topic::Heartbeat => {
                if let Some(h) = decode::<Heartbeat>(bytes) {
                    return self.heartbeat(&h, now);
                }
                return Vec::new();
            }
            Topic::Telemetry | Topic::Steering | Topic::Command => return Vec::new(),
        }
        let mut out = vec![scene_out(snake, ents)];
        out.extend(self.tick(now));
        out
    }

    fn heartbeat(&mut self, h: &Heartbeat, now: u64) -> Vec<Out> {
        let key = (h.pid, h.role.as_str().to_owned());
        if !self.processes.contains_key(&key) && self.processes.len() >= MAX_PROCESSES {
            return Vec::new();
        }
        let state = h
            .state()
            .map(RoleState::as_str)
            .unwrap_or("unknown")
            .to_owned();
        let p = self.processes.entry(key).or_insert_with(|| Process {
            snake: h.header.snake,
            role: h.role.as_str().to_owned(),
            implementation: String::new(),
            pid: h.pid,
            state: String::new(),
            seen: now,
            uptime_s: 0.0,
            msgs_in: 0,
            msgs_out: 0,
            errors: 0,
            last_error: String::new(),
        });
        let changed = p.state != state;
        p.snake = h.header.snake;
        p.implementation = h.implementation.as_str().to_owned();
        p.state = state;
        p.seen = now;
        p.uptime_s = h.uptime_ns as f64 * 1e-9;
        p.msgs_in = h.msgs_in;
        p.msgs_out = h.msgs_out;
        p.errors = h.errors;
        p.last_error = h.last_error.as_str().to_owned();
        let mut out = Vec::new();
        if changed {
            let p = p.clone();
            out.push(log_out(&p, now));
        }
        out.extend(self.tick(now));
        out
    }

    /// What time alone makes due at `now` (ns): the track, the periodic refresh of the static
    /// entities, the health table, and the processes that went stale.
    pub fn tick(&mut self, now: u64) -> Vec<Out> {
        let mut out = Vec::new();
        for (&id, s) in self.snakes.iter_mut() {
            let mut ents = Vec::new();
            if s.track_dirty && now.saturating_sub(s.track_sent) >= TRACK_PERIOD_NS {
                s.track_dirty = false;
                s.track_sent = now;
                ents.push(s.track_entity(id));
            }
            if now.saturating_sub(s.refreshed) >= REFRESH_NS {
                s.refreshed = now;
                ents.extend(s.static_entities(id));
                if !s.track.is_empty() && !ents.iter().any(|e| e.id == "track") {
                    ents.push(s.track_entity(id));
                }
            }
            if !ents.is_empty() {
                out.push(scene_out(id, ents));
            }
        }
        if now.saturating_sub(self.health_sent) >= HEALTH_PERIOD_NS && !self.processes.is_empty() {
            self.health_sent = now;
            self.processes
                .retain(|_, p| now.saturating_sub(p.seen) < FORGET_NS);
            for p in self.processes.values_mut() {
                if now.saturating_sub(p.seen) >= STALE_NS && p.state != "stale" {
                    p.state = "stale".to_owned();
                    out.push(log_out(p, now));
                }
            }
            out.push(self.health(now));
        }
        out
    }

    fn health(&self, now: u64) -> Out {
        let count = |s: &str| self.processes.values().filter(|p| p.state == s).count();
        let rows: Vec<serde_json::Value> = self
            .processes
            .values()
            .map(|p| {
                serde_json::json!({
                    "role": p.role, "implementation": p.implementation, "pid": p.pid,
                    "snake": p.snake, "state": p.state,
                    "age_s": now.saturating_sub(p.seen) as f64 * 1e-9, "uptime_s": p.uptime_s,
                    "msgs_in": p.msgs_in, "msgs_out": p.msgs_out, "errors": p.errors,
                    "last_error": p.last_error,
                })
            })
            .collect();
        let v = serde_json::json!({
            "ready": count("ready"), "degraded": count("degraded"), "stale": count("stale"),
            "processes": rows,
        });
        Out {
            topic: HEALTH_TOPIC.to_owned(),
            kind: Kind::Health,
            data: serde_json::to_vec(&v).expect("JSON of plain values"),
        }
    }
}

fn scene_out(snake: u16, entities: Vec<SceneEntity>) -> Out {
    let update = SceneUpdate {
        deletions: Vec::new(),
        entities,
    };
    let mut data = Vec::with_capacity(update.encoded_len().unwrap_or(0));
    update
        .encode(&mut data)
        .expect("a Vec grows as protobuf needs");
    Out {
        topic: scene_topic(snake),
        kind: Kind::Scene,
        data,
    }
}

fn log_out(p: &Process, now: u64) -> Out {
    let level = match p.state.as_str() {
        "ready" => log::Level::Info,
        "starting" | "stopping" => log::Level::Info,
        "degraded" => log::Level::Warning,
        _ => log::Level::Error,
    };
    let mut message = format!(
        "{} ({}) pid {} snake {}: {}",
        p.role, p.implementation, p.pid, p.snake, p.state
    );
    if p.state == "degraded" && !p.last_error.is_empty() {
        message.push_str(": ");
        message.push_str(&p.last_error);
    }
    let msg = Log {
        timestamp: stamp(now),
        level: level as i32,
        message,
        name: p.role.clone(),
        file: String::new(),
        line: 0,
    };
    let mut data = Vec::new();
    msg.encode(&mut data)
        .expect("a Vec grows as protobuf needs");
    Out {
        topic: LOG_TOPIC.to_owned(),
        kind: Kind::Log,
        data,
    }
}

#[cfg(test)]
mod tests;
