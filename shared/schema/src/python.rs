//! `srs schema --python`: a ctypes mirror of every payload, the codes, the topics with their QoS,
//! and a check at import that recomputes each type name's fingerprint from the ctypes layout.

use crate::{
    FINGERPRINT, ICEORYX2_VERSION, STAMPING, WAKEUP, all_structs, constants, enums, str_capacities,
    upper_snake,
};
use core::fmt::Write;
use srs_msgs::Topic;
use srs_msgs::layout::{Prim, StructLayout, Ty};

fn ctype(p: Prim) -> &'static str {
    match p {
        Prim::U8 => "ctypes.c_uint8",
        Prim::U16 => "ctypes.c_uint16",
        Prim::U32 => "ctypes.c_uint32",
        Prim::U64 => "ctypes.c_uint64",
        Prim::I8 => "ctypes.c_int8",
        Prim::I16 => "ctypes.c_int16",
        Prim::I32 => "ctypes.c_int32",
        Prim::I64 => "ctypes.c_int64",
        Prim::F32 => "ctypes.c_float",
        Prim::F64 => "ctypes.c_double",
    }
}

fn py_type(t: &Ty) -> String {
    match t {
        Ty::Prim(p) => ctype(*p).to_owned(),
        Ty::Array(inner, n) => format!("({}) * {n}", py_type(inner)),
        Ty::Struct(s) => s.rust_name.to_owned(),
        Ty::Str(n) => format!("FixedStr{n}"),
    }
}

/// A Python string literal (the docs are plain text; quotes and backslashes escaped).
fn lit(s: &str) -> String {
    format!("{s:?}")
}

fn class(out: &mut String, s: &StructLayout) {
    let _ = writeln!(out, "\n\nclass {}(ctypes.Structure):", s.rust_name);
    if !s.doc.is_empty() {
        let _ = writeln!(out, "    __doc__ = {}", lit(s.doc));
    }
    let _ = writeln!(out, "    _fields_ = [");
    for f in s.fields {
        let _ = writeln!(out, "        ({}, {}),", lit(f.name), py_type(&f.ty));
    }
    let _ = writeln!(out, "    ]");
    let _ = writeln!(out, "    _base_name_ = {}", lit(s.base_name));
    let units: Vec<String> = s
        .fields
        .iter()
        .filter(|f| !f.unit.is_empty())
        .map(|f| format!("{}: {}", lit(f.name), lit(f.unit)))
        .collect();
    let _ = writeln!(out, "    _units_ = {{{}}}", units.join(", "));
    let _ = writeln!(out, "\n    @staticmethod");
    let _ = writeln!(out, "    def type_name() -> str:");
    let _ = writeln!(out, "        return {}", lit(&s.type_name()));
}

const PRELUDE: &str = r#"import ctypes
import enum
import typing

"#;

const FIXED_STR: &str = r#"

class _FixedStr(ctypes.Structure):
    """A UTF-8 string of at most N bytes: `len` bytes of `bytes` are used."""

    def get(self) -> str:
        data = bytes(self.bytes[: min(self.len, len(self.bytes))])
        try:
            return data.decode("utf-8")
        except UnicodeDecodeError as e:
            return data[: e.start].decode("utf-8")

    def set(self, text: str) -> None:
        data = text.encode("utf-8")
        if len(data) > len(self.bytes):
            raise ValueError(
                f"text of {len(data)} bytes exceeds the capacity of {len(self.bytes)} bytes: {text!r}"
            )
        ctypes.memset(ctypes.addressof(self.bytes), 0, len(self.bytes))
        ctypes.memmove(ctypes.addressof(self.bytes), data, len(data))
        self.len = len(data)
"#;

const TAIL: &str = r#"

_PRIMS = {
    ctypes.c_uint8: "u8", ctypes.c_uint16: "u16", ctypes.c_uint32: "u32", ctypes.c_uint64: "u64",
    ctypes.c_int8: "i8", ctypes.c_int16: "i16", ctypes.c_int32: "i32", ctypes.c_int64: "i64",
    ctypes.c_float: "f32", ctypes.c_double: "f64",
}


def _canonical_type(t) -> str:
    if t in _PRIMS:
        return _PRIMS[t]
    if isinstance(t, type) and issubclass(t, _FixedStr):
        return f"str{t.bytes.size}"
    if isinstance(t, type) and issubclass(t, ctypes.Array):
        return f"[{_canonical_type(t._type_)};{t._length_}]"
    return canonical(t)


def canonical(cls) -> str:
    """The canonical form of a layout, computed from the ctypes class (see FINGERPRINT)."""
    fields = "".join(
        f"{name}@{getattr(cls, name).offset}:{_canonical_type(t)};" for name, t in cls._fields_
    )
    return f"{cls._base_name_}{{size={ctypes.sizeof(cls)};align={ctypes.alignment(cls)};{fields}}}"


def fingerprint_name(cls) -> str:
    """`base_name-<FNV-1a 64 of canonical(cls)>`: what `type_name()` must return."""
    h = 0xCBF29CE484222325
    for b in canonical(cls).encode("utf-8"):
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return f"{cls._base_name_}-{h:016x}"


def service_name(topic: str, snake: int) -> str:
    """`srs/<snake>/<topic>`, or `srs/<topic>` for a global topic."""
    info = TOPICS[topic]
    if not 0 <= snake <= 0xFFFF:
        raise ValueError(f"snake {snake} is not in 0..=65535")
    return f"srs/{topic}" if info.is_global else f"srs/{snake}/{topic}"


def event_name(topic: str, snake: int) -> str:
    """The event service that wakes the subscribers of a topic: `<service>/event`."""
    return service_name(topic, snake) + "/event"


# A hand-edited layout (a field moved, a type changed) no longer matches its name: refuse it here
# rather than let iceoryx2 connect a same-size struct that reads garbage.
for _cls in LAYOUTS:
    if _cls.type_name() != fingerprint_name(_cls):
        raise ImportError(
            f"{_cls.__name__}: its ctypes layout gives {fingerprint_name(_cls)!r}, "
            f"not {_cls.type_name()!r}: regenerate this module with `srs schema --python`"
        )
"#;

/// The module text (`clients/python/srs_station/msgs.py`).
pub fn python_module() -> String {
    let mut out = String::new();
    out.push_str(
        "# Generated by `srs schema --python` from the Rust payloads (shared/msgs): do not edit.\n\
         # CI checks that this file equals a fresh generation (shared/schema/tests).\n",
    );
    let _ = writeln!(
        out,
        "\"\"\"The SRS station's message contracts: ctypes mirrors of every payload, codes, topics.\n"
    );
    let _ = writeln!(out, "Header stamping (every publisher):");
    for (k, v) in STAMPING {
        let _ = writeln!(out, "  {k}: {v}");
    }
    let _ = writeln!(out, "Wake-up: {WAKEUP}.");
    let _ = writeln!(out, "Fingerprint: {FINGERPRINT}.\n\"\"\"\n");
    out.push_str(PRELUDE);
    let _ = writeln!(out, "ICEORYX2_VERSION = {}", lit(ICEORYX2_VERSION));
    for (k, v) in constants() {
        let _ = writeln!(out, "{k} = {v}");
    }
    out.push_str(FIXED_STR);
    for n in str_capacities() {
        let _ = writeln!(out, "\n\nclass FixedStr{n}(_FixedStr):");
        let _ = writeln!(
            out,
            "    _fields_ = [(\"len\", ctypes.c_uint16), (\"bytes\", ctypes.c_uint8 * {n})]"
        );
    }
    let structs = all_structs();
    for s in &structs {
        class(&mut out, s);
    }
    for e in enums() {
        let _ = writeln!(out, "\n\nclass {}(enum.IntEnum):", e.name);
        if !e.doc.is_empty() {
            let _ = writeln!(out, "    __doc__ = {}", lit(e.doc));
        }
        for v in e.variants {
            let _ = writeln!(out, "    {} = {}", upper_snake(v.name), v.value);
        }
    }
    out.push_str(
        "\n\nclass Qos(typing.NamedTuple):\n    max_publishers: int\n    max_subscribers: int\n    \
         max_nodes: int\n    subscriber_buffer: int\n    tap_buffer: int\n    history: int\n",
    );
    out.push_str(
        "\n\nclass TopicInfo(typing.NamedTuple):\n    name: str\n    payload: type\n    \
         is_global: bool\n    is_streamed: bool\n    qos: Qos\n",
    );
    let _ = writeln!(out, "\n\nTOPICS = {{");
    for t in Topic::ALL {
        let q = t.qos();
        let _ = writeln!(
            out,
            "    {name}: TopicInfo({name}, {payload}, {global}, {streamed}, Qos({}, {}, {}, {}, {}, {})),",
            q.max_publishers,
            q.max_subscribers,
            q.max_nodes,
            q.subscriber_buffer,
            q.tap_buffer,
            q.history,
            name = lit(t.as_str()),
            payload = crate::payload_of(t).rust_name,
            global = if t.is_global() { "True" } else { "False" },
            streamed = if t.is_streamed() { "True" } else { "False" },
        );
    }
    let _ = writeln!(out, "}}");
    let names: Vec<&str> = structs.iter().map(|s| s.rust_name).collect();
    let _ = writeln!(out, "\nLAYOUTS = ({},)", names.join(", "));
    out.push_str(TAIL);
    out
}
