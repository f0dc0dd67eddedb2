//! The message contracts as data (docs/schema.md): every topic's service and event names, QoS and
//! payload layout, the header stamping rule and the fingerprint rule, printed by `srs schema` as
//! JSON, as a Python ctypes module and as a C header.
//!
//! Nothing here is kept by hand: layouts come from `#[derive(Layout)]` on the Rust payloads
//! (`srs_msgs::layout`), QoS from `Topic::qos`, codes from `#[derive(WireEnum)]`. The generated
//! files committed under `clients/` are checked against a fresh generation by this crate's tests.

mod c;
mod python;

pub use c::c_header;
pub use python::python_module;

use serde::Serialize;
use serde_json::{Value, json};
use srs_msgs::layout::{EnumLayout, Field, StructLayout, Ty, WireEnum, layout_of};
use srs_msgs::{
    ControlOp, ControlRequest, ControlResponse, ControllerKind, PathStatus, PlannerKind, RoleState,
    Topic, TrackStatus,
};

/// The iceoryx2 version every process of a station must use (the Rust crate's and PyPI's).
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// How a publisher fills the header of each message (docs/architecture.md#header-stamping).
pub const STAMPING: [(&str, &str); 4] = [
    ("snake", "the snake the port serves"),
    (
        "seq",
        "+1 per message of this publisher, from 1; a restarted publisher starts afresh",
    ),
    (
        "stamp_ns",
        "CLOCK_MONOTONIC at the send, ns (the sim time in a faster-than-real-time run)",
    ),
    (
        "origin_ns",
        "copied from the input this message was computed from, else equal to stamp_ns",
    ),
];

/// The wake-up convention (docs/architecture.md#waking-up-poll-and-event).
pub const WAKEUP: &str = "after each send the publisher notifies the topic's event service \
(`<service>/event`, default event id) once; event-mode subscribers attach a listener to a WaitSet";

/// How a type name's fingerprint is made (srs_msgs::layout).
pub const FINGERPRINT: &str = "type_name = base_name + '-' + 16 lowercase hex digits of FNV-1a 64 \
(offset basis 0xcbf29ce484222325, prime 0x100000001b3) over the UTF-8 canonical form \
'base_name{size=S;align=A;' + for each field 'name@offset:type;' + '}', where type is u8 u16 u32 \
u64 i8 i16 i32 i64 f32 f64, '[type;N]' for an array, 'strN' for a FixedStr<N> (u16 len at 0, N \
bytes at 2) or a nested struct's own canonical form";

/// The payload layout of a topic.
pub fn payload_of(topic: Topic) -> &'static StructLayout {
    srs_msgs::with_payload!(topic, M => layout_of::<M>())
}

/// The control channel's layouts (request-response on `srs/control`).
pub fn control_layouts() -> [&'static StructLayout; 2] {
    [
        layout_of::<ControlRequest>(),
        layout_of::<ControlResponse>(),
    ]
}

/// The codes carried in `u8` fields.
pub fn enums() -> [EnumLayout; 6] {
    [
        PlannerKind::ENUM,
        PathStatus::ENUM,
        TrackStatus::ENUM,
        ControllerKind::ENUM,
        RoleState::ENUM,
        ControlOp::ENUM,
    ]
}

/// The capacities of the fixed arrays.
pub fn constants() -> [(&'static str, usize); 5] {
    [
        ("MAX_MODULES", srs_msgs::MAX_MODULES),
        ("MAX_MARKERS", srs_msgs::MAX_MARKERS),
        ("MAX_OBSTACLES", srs_msgs::MAX_OBSTACLES),
        ("MAX_PATH_NODES", srs_msgs::MAX_PATH_NODES),
        ("MAX_CALIBRATION_ROWS", srs_msgs::MAX_CALIBRATION_ROWS),
    ]
}

/// Every struct of the contracts, each once, dependencies first (declaration order).
pub fn all_structs() -> Vec<&'static StructLayout> {
    let mut out: Vec<&'static StructLayout> = Vec::new();
    let tops = Topic::ALL
        .iter()
        .map(|t| payload_of(*t))
        .chain(control_layouts());
    for top in tops {
        for s in top.with_dependencies() {
            if !out.iter().any(|o| o.rust_name == s.rust_name) {
                out.push(s);
            }
        }
    }
    out
}

/// The capacities of the `FixedStr<N>` used, ascending.
pub fn str_capacities() -> Vec<usize> {
    let mut caps: Vec<usize> = all_structs()
        .iter()
        .flat_map(|s| s.fields.iter())
        .filter_map(|f| match f.ty.element().0 {
            Ty::Str(n) => Some(*n),
            _ => None,
        })
        .collect();
    caps.sort_unstable();
    caps.dedup();
    caps
}

#[derive(Serialize)]
struct FieldOut {
    name: &'static str,
    offset: usize,
    size: usize,
    /// `u8` … `f64`, `str` (a `FixedStr`) or a struct's name.
    #[serde(rename = "type")]
    ty: &'static str,
    /// Dimensions of a (nested) array, outermost first.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    array: Vec<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    capacity: Option<usize>,
    unit: &'static str,
    reserved: bool,
    doc: &'static str,
}

fn field_out(f: &Field) -> FieldOut {
    let (elem, dims) = f.ty.element();
    let (ty, capacity) = match elem {
        Ty::Prim(p) => (p.name(), None),
        Ty::Struct(s) => (s.rust_name, None),
        Ty::Str(n) => ("str", Some(*n)),
        Ty::Array(..) => unreachable!("element() strips every array"),
    };
    FieldOut {
        name: f.name,
        offset: f.offset,
        size: f.size,
        ty,
        array: dims,
        capacity,
        unit: f.unit,
        reserved: f.is_reserved(),
        doc: f.doc,
    }
}

#[derive(Serialize)]
struct StructOut {
    name: &'static str,
    type_name: String,
    base_name: &'static str,
    size: usize,
    align: usize,
    doc: &'static str,
    fields: Vec<FieldOut>,
}

#[derive(Serialize)]
struct QosOut {
    max_publishers: usize,
    max_subscribers: usize,
    max_nodes: usize,
    subscriber_buffer: usize,
    tap_buffer: usize,
    history: usize,
}

#[derive(Serialize)]
struct TopicOut {
    topic: &'static str,
    service: String,
    event: String,
    payload: &'static str,
    type_name: String,
    size: usize,
    align: usize,
    global: bool,
    streamed: bool,
    qos: QosOut,
}

#[derive(Serialize)]
struct SchemaOut {
    schema: &'static str,
    iceoryx2: &'static str,
    topics: Vec<TopicOut>,
    user_header: &'static str,
    stamping: Value,
    wakeup: &'static str,
    fingerprint: &'static str,
    control: Value,
    constants: Value,
    enums: Value,
    types: Vec<StructOut>,
}

/// The whole schema as a JSON value (keys sorted; [`json_text`] keeps the order).
pub fn json() -> Value {
    serde_json::to_value(schema()).expect("the schema serializes")
}

fn schema() -> SchemaOut {
    let topics = Topic::ALL
        .iter()
        .map(|&t| {
            let q = t.qos();
            let p = payload_of(t);
            let service = if t.is_global() {
                format!("srs/{t}")
            } else {
                format!("srs/{{snake}}/{t}")
            };
            TopicOut {
                topic: t.as_str(),
                event: format!("{service}/event"),
                service,
                payload: p.rust_name,
                type_name: p.type_name(),
                size: p.size,
                align: p.align,
                global: t.is_global(),
                streamed: t.is_streamed(),
                qos: QosOut {
                    max_publishers: q.max_publishers,
                    max_subscribers: q.max_subscribers,
                    max_nodes: q.max_nodes,
                    subscriber_buffer: q.subscriber_buffer,
                    tap_buffer: q.tap_buffer,
                    history: q.history,
                },
            }
        })
        .collect();
    let [req, resp] = control_layouts();
    SchemaOut {
        schema: "srs-station-contracts",
        iceoryx2: ICEORYX2_VERSION,
        topics,
        user_header: "() (iceoryx2's default, empty)",
        stamping: STAMPING.iter().map(|(k, v)| json!({"field": k, "rule": v})).collect(),
        wakeup: WAKEUP,
        fingerprint: FINGERPRINT,
        control: json!({"service": srs_msgs::CONTROL_SERVICE, "pattern": "request-response",
                        "request": req.rust_name, "response": resp.rust_name}),
        constants: constants().iter().map(|(k, v)| (k.to_string(), json!(v))).collect(),
        enums: enums().iter().map(|e| json!({
            "name": e.name, "doc": e.doc, "storage": "u8",
            "variants": e.variants.iter().map(|v| json!({"name": v.name, "value": v.value, "doc": v.doc})).collect::<Vec<_>>(),
        })).collect(),
        types: all_structs()
            .iter()
            .map(|s| StructOut {
                name: s.rust_name,
                type_name: s.type_name(),
                base_name: s.base_name,
                size: s.size,
                align: s.align,
                doc: s.doc,
                fields: s.fields.iter().map(field_out).collect(),
            })
            .collect(),
    }
}

/// `srs schema --json`: the schema, pretty, with a final newline.
pub fn json_text() -> String {
    let mut s = serde_json::to_string_pretty(&schema()).expect("the schema serializes");
    s.push('\n');
    s
}

/// `PathStatus` → `PATH_STATUS`, `OpenLoop` → `OPEN_LOOP`.
pub(crate) fn upper_snake(name: &str) -> String {
    let mut out = String::new();
    for (i, ch) in name.chars().enumerate() {
        if ch.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.extend(ch.to_uppercase());
    }
    out
}

#[cfg(test)]
mod tests;
