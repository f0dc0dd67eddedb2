//! ros2msg schemas of the payloads, so an MCAP reader (Foxglove, `mcap-ros2-support`) decodes every
//! field without a plugin.
//!
//! XCDR1 little endian (encapsulation header `00 01 00 00`) aligns each primitive to its own size,
//! counted from the end of that header, and adds nothing at the start or end of a nested struct.
//! Every payload is `#[repr(C)]` with its padding spelled out as `_reserved` fields, so its raw
//! bytes after the 4-byte header are already the CDR body — provided the schema lists every field
//! in layout order, the padding included. The tests pin that: per type, the schema's fields are
//! naturally aligned, lie at the Rust offsets and sum exactly to `size_of`.
//!
//! ros2msg has no multi-dimensional arrays, so `MocapFrame::markers` (`[[f64; 2]; 24]`) is
//! `float64[48]` (x0, y0, x1, y1, …). Padding fields are named `reserved` (ros2msg field names
//! cannot start with `_`). A `FixedStr<N>` is a message `FixedStrN` of `uint16 len` and
//! `uint8[N] data` (UTF-8, `len` bytes used).

use srs_msgs::{
    MAX_CALIBRATION_ROWS, MAX_MARKERS, MAX_MODULES, MAX_OBSTACLES, MAX_PATH_NODES, Topic,
};

/// Primitive field types of the payloads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    U8,
    U16,
    U32,
    U64,
    F32,
    F64,
}

impl Prim {
    pub const fn size(self) -> usize {
        match self {
            Prim::U8 => 1,
            Prim::U16 => 2,
            Prim::U32 | Prim::F32 => 4,
            Prim::U64 | Prim::F64 => 8,
        }
    }
    pub const fn ros2(self) -> &'static str {
        match self {
            Prim::U8 => "uint8",
            Prim::U16 => "uint16",
            Prim::U32 => "uint32",
            Prim::U64 => "uint64",
            Prim::F32 => "float32",
            Prim::F64 => "float64",
        }
    }
}

/// What a field holds.
#[derive(Debug, Clone, Copy)]
pub enum Ty {
    Prim(Prim),
    /// A fixed array `T[N]` (ros2msg `T[]` would expect a length prefix).
    Array(Prim, usize),
    Msg(&'static Def),
    MsgArray(&'static Def, usize),
}

/// One field of a message definition, in layout order.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    pub ty: Ty,
}

/// A message definition: its name (`Header`, printed `srs_msgs/Header`) and its fields.
#[derive(Debug)]
pub struct Def {
    pub name: &'static str,
    pub fields: &'static [Field],
}

const fn p(name: &'static str, t: Prim) -> Field {
    Field {
        name,
        ty: Ty::Prim(t),
    }
}
const fn a(name: &'static str, t: Prim, n: usize) -> Field {
    Field {
        name,
        ty: Ty::Array(t, n),
    }
}
const fn m(name: &'static str, d: &'static Def) -> Field {
    Field {
        name,
        ty: Ty::Msg(d),
    }
}
const fn ma(name: &'static str, d: &'static Def, n: usize) -> Field {
    Field {
        name,
        ty: Ty::MsgArray(d, n),
    }
}

use Prim::{F32, F64, U8, U16, U32, U64};

pub static HEADER: Def = Def {
    name: "Header",
    fields: &[
        p("snake", U16),
        a("reserved", U8, 6),
        p("seq", U64),
        p("stamp_ns", U64),
        p("origin_ns", U64),
    ],
};
pub static POSE: Def = Def {
    name: "Pose",
    fields: &[p("x", F64), p("y", F64), p("theta", F64)],
};
pub static CIRCLE: Def = Def {
    name: "Circle",
    fields: &[p("x", F64), p("y", F64), p("r", F64)],
};
pub static WORLD_SPEC: Def = Def {
    name: "WorldSpec",
    fields: &[
        a("arena_min", F64, 2),
        a("arena_max", F64, 2),
        p("n_obstacles", U16),
        a("reserved", U8, 6),
        ma("obstacles", &CIRCLE, MAX_OBSTACLES),
    ],
};
pub static CALIBRATION_ROW: Def = Def {
    name: "CalibrationRow",
    fields: &[
        p("phi", F64),
        p("speed", F64),
        p("left", F64),
        p("right", F64),
        p("radius", F64),
    ],
};
pub static ROBOT_SPEC: Def = Def {
    name: "RobotSpec",
    fields: &[
        p("speed", F64),
        p("step", F64),
        p("alpha_max", F64),
        p("box_width", F64),
        p("box_max_shift", F64),
        p("primitives", U16),
        p("n_calibration", U16),
        a("reserved", U8, 4),
        ma("calibration", &CALIBRATION_ROW, MAX_CALIBRATION_ROWS),
    ],
};
pub static PATH_NODE: Def = Def {
    name: "PathNode",
    fields: &[
        m("pose", &POSE),
        p("t", F64),
        p("alpha", F64),
        p("w_left", F64),
        p("w_right", F64),
    ],
};
pub static FIXED_STR_30: Def = Def {
    name: "FixedStr30",
    fields: &[p("len", U16), a("data", U8, 30)],
};
pub static FIXED_STR_118: Def = Def {
    name: "FixedStr118",
    fields: &[p("len", U16), a("data", U8, 118)],
};
pub static FIXED_STR_126: Def = Def {
    name: "FixedStr126",
    fields: &[p("len", U16), a("data", U8, 126)],
};

pub static TELEMETRY: Def = Def {
    name: "Telemetry",
    fields: &[
        m("header", &HEADER),
        p("n_modules", U8),
        p("link_up", U8),
        p("vented", U8),
        a("reserved", U8, 5),
        p("cmd_seq", U64),
        p("robot_time_ns", U64),
        p("gait_phase", F64),
        a("angle", F64, MAX_MODULES),
        a("raw", U16, MAX_MODULES),
        a("duty_a", F32, MAX_MODULES),
        a("duty_b", F32, MAX_MODULES),
        p("rssi_dbm", F32),
        p("loss", F32),
        p("rtt_ns", U64),
    ],
};
pub static MOCAP_FRAME: Def = Def {
    name: "MocapFrame",
    fields: &[
        m("header", &HEADER),
        p("capture_ns", U64),
        p("frame", U64),
        p("n_markers", U16),
        a("reserved", U8, 6),
        a("markers", F64, 2 * MAX_MARKERS),
    ],
};
pub static SNAKE_STATE: Def = Def {
    name: "SnakeState",
    fields: &[
        m("header", &HEADER),
        m("pose", &POSE),
        p("speed", F64),
        p("gait_phase", F64),
        p("period", U32),
        p("n_modules", U8),
        p("pose_valid", U8),
        p("amplitudes_valid", U8),
        p("reserved", U8),
        a("angle", F64, MAX_MODULES),
        a("amp_pos", F64, MAX_MODULES),
        a("amp_neg", F64, MAX_MODULES),
    ],
};
pub static WORLD: Def = Def {
    name: "World",
    fields: &[m("header", &HEADER), m("world", &WORLD_SPEC)],
};
pub static PLAN_REQUEST: Def = Def {
    name: "PlanRequest",
    fields: &[
        m("header", &HEADER),
        p("request_id", U64),
        m("start", &POSE),
        m("goal", &POSE),
        p("position_tolerance", F64),
        p("heading_tolerance", F64),
        p("time_limit", F64),
        p("planner", U8),
        a("reserved", U8, 7),
        m("robot", &ROBOT_SPEC),
        m("world", &WORLD_SPEC),
    ],
};
pub static PATH: Def = Def {
    name: "Path",
    fields: &[
        m("header", &HEADER),
        p("request_id", U64),
        p("length", F64),
        p("plan_time", F64),
        p("status", U8),
        p("planner", U8),
        p("n_nodes", U16),
        a("reserved", U8, 4),
        m("reason", &FIXED_STR_118),
        ma("nodes", &PATH_NODE, MAX_PATH_NODES),
    ],
};
pub static STEERING: Def = Def {
    name: "Steering",
    fields: &[
        m("header", &HEADER),
        p("phi", F64),
        p("cross_track", F64),
        p("request_id", U64),
        p("waypoint", U16),
        p("n_waypoints", U16),
        p("status", U8),
        a("reserved", U8, 3),
    ],
};
pub static GAIT_COMMAND: Def = Def {
    name: "GaitCommand",
    fields: &[
        m("header", &HEADER),
        p("frequency", F64),
        p("phase_delay", F64),
        p("phi", F64),
        p("iteration", U32),
        p("n_modules", U8),
        p("enable", U8),
        p("controller", U8),
        p("reserved", U8),
        a("duty_pos", F64, MAX_MODULES),
        a("duty_neg", F64, MAX_MODULES),
        a("desired_pos", F64, MAX_MODULES),
        a("desired_neg", F64, MAX_MODULES),
    ],
};
pub static HEARTBEAT: Def = Def {
    name: "Heartbeat",
    fields: &[
        m("header", &HEADER),
        m("role", &FIXED_STR_30),
        m("implementation", &FIXED_STR_30),
        p("pid", U32),
        p("state", U8),
        a("reserved", U8, 3),
        p("uptime_ns", U64),
        p("msgs_in", U64),
        p("msgs_out", U64),
        p("errors", U64),
        m("last_error", &FIXED_STR_126),
    ],
};

/// The definition of a topic's payload.
pub fn def_of(topic: Topic) -> &'static Def {
    match topic {
        Topic::Telemetry => &TELEMETRY,
        Topic::Mocap => &MOCAP_FRAME,
        Topic::State => &SNAKE_STATE,
        Topic::World => &WORLD,
        Topic::PlanRequest => &PLAN_REQUEST,
        Topic::Path => &PATH,
        Topic::Steering => &STEERING,
        Topic::Command => &GAIT_COMMAND,
        Topic::Heartbeat => &HEARTBEAT,
    }
}

/// The MCAP schema name of a topic's payload, e.g. `srs_msgs/msg/Telemetry`.
pub fn schema_name(topic: Topic) -> String {
    format!("srs_msgs/msg/{}", def_of(topic).name)
}

impl Def {
    /// Size of the CDR body: also `size_of` of the Rust type (checked by the tests).
    pub fn cdr_size(&self) -> usize {
        let mut off = 0;
        walk(self, "", &mut off, &mut |_, _, _| {});
        off
    }

    /// Every primitive (or primitive array) with its dotted path and CDR offset, in order.
    pub fn leaves(&self) -> Vec<(String, usize, Ty)> {
        let mut out = Vec::new();
        let mut off = 0;
        walk(self, "", &mut off, &mut |path, o, ty| {
            out.push((path, o, ty))
        });
        out
    }

    /// The ros2msg text: this definition, then every nested one once, depth first, each after a
    /// `====…` line and `MSG: srs_msgs/<Name>`.
    pub fn ros2msg(&self) -> String {
        let mut text = body(self);
        let mut seen: Vec<&'static Def> = Vec::new();
        nested(self, &mut seen);
        for d in seen {
            text.push_str(&"=".repeat(80));
            text.push_str(&format!("\nMSG: srs_msgs/{}\n", d.name));
            text.push_str(&body(d));
        }
        text
    }
}

fn nested(d: &Def, seen: &mut Vec<&'static Def>) {
    for f in d.fields {
        if let Ty::Msg(n) | Ty::MsgArray(n, _) = f.ty
            && !seen.iter().any(|s| s.name == n.name)
        {
            seen.push(n);
            nested(n, seen);
        }
    }
}

fn body(d: &Def) -> String {
    let mut s = String::new();
    for f in d.fields {
        let ty = match f.ty {
            Ty::Prim(p) => p.ros2().to_owned(),
            Ty::Array(p, n) => format!("{}[{n}]", p.ros2()),
            Ty::Msg(m) => format!("srs_msgs/{}", m.name),
            Ty::MsgArray(m, n) => format!("srs_msgs/{}[{n}]", m.name),
        };
        s.push_str(&format!("{ty} {}\n", f.name));
    }
    s
}

/// Walks the leaves in CDR order, aligning each primitive to its size (XCDR1); nested structs add
/// no alignment of their own.
fn walk(d: &Def, prefix: &str, off: &mut usize, f: &mut dyn FnMut(String, usize, Ty)) {
    for field in d.fields {
        let path = if prefix.is_empty() {
            field.name.to_owned()
        } else {
            format!("{prefix}.{}", field.name)
        };
        match field.ty {
            Ty::Prim(p) | Ty::Array(p, _) => {
                let n = if let Ty::Array(_, n) = field.ty { n } else { 1 };
                *off = off.next_multiple_of(p.size());
                f(path, *off, field.ty);
                *off += p.size() * n;
            }
            Ty::Msg(m) => walk(m, &path, off, f),
            Ty::MsgArray(m, n) => {
                for i in 0..n {
                    walk(m, &format!("{path}[{i}]"), off, f);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests;
