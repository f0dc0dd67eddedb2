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
//!
//! The definitions are made from the payloads' layouts (`srs_msgs::layout`, docs/schema.md), not
//! kept by hand.

use srs_msgs::Topic;
use srs_msgs::layout::{self, StructLayout};
use std::sync::{Mutex, OnceLock};

/// Primitive field types of the payloads: the layouts' own.
pub use srs_msgs::layout::Prim;

/// The ros2msg name of a primitive.
pub const fn ros2(p: Prim) -> &'static str {
    match p {
        Prim::U8 => "uint8",
        Prim::U16 => "uint16",
        Prim::U32 => "uint32",
        Prim::U64 => "uint64",
        Prim::I8 => "int8",
        Prim::I16 => "int16",
        Prim::I32 => "int32",
        Prim::I64 => "int64",
        Prim::F32 => "float32",
        Prim::F64 => "float64",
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

/// The definitions made so far, by name: each is made once and lives for the process.
fn made() -> &'static Mutex<Vec<&'static Def>> {
    static MADE: OnceLock<Mutex<Vec<&'static Def>>> = OnceLock::new();
    MADE.get_or_init(|| Mutex::new(Vec::new()))
}

fn intern(name: String, fields: Vec<Field>) -> &'static Def {
    let mut made = made().lock().unwrap_or_else(|p| p.into_inner());
    if let Some(d) = made.iter().find(|d| d.name == name) {
        return d;
    }
    let d: &'static Def = Box::leak(Box::new(Def {
        name: Box::leak(name.into_boxed_str()),
        fields: Box::leak(fields.into_boxed_slice()),
    }));
    made.push(d);
    d
}

/// `FixedStrN`: `uint16 len`, `uint8[N] data`.
fn fixed_str(n: usize) -> &'static Def {
    intern(
        format!("FixedStr{n}"),
        vec![
            Field {
                name: "len",
                ty: Ty::Prim(Prim::U16),
            },
            Field {
                name: "data",
                ty: Ty::Array(Prim::U8, n),
            },
        ],
    )
}

/// The definition of a layout (`srs_msgs::layout`, from `#[derive(Layout)]`): fields in layout
/// order, `_reserved` renamed `reserved`, nested arrays flattened.
pub fn def_from(l: &'static StructLayout) -> &'static Def {
    if let Some(d) = made()
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .iter()
        .find(|d| d.name == l.rust_name)
    {
        return d;
    }
    let fields = l
        .fields
        .iter()
        .map(|f| {
            let (elem, dims) = f.ty.element();
            let n: usize = dims.iter().product();
            let ty = match (elem, dims.is_empty()) {
                (layout::Ty::Prim(p), true) => Ty::Prim(*p),
                (layout::Ty::Prim(p), false) => Ty::Array(*p, n),
                (layout::Ty::Struct(s), true) => Ty::Msg(def_from(s)),
                (layout::Ty::Struct(s), false) => Ty::MsgArray(def_from(s), n),
                (layout::Ty::Str(c), true) => Ty::Msg(fixed_str(*c)),
                (layout::Ty::Str(c), false) => Ty::MsgArray(fixed_str(*c), n),
                (layout::Ty::Array(..), _) => unreachable!("element() strips every array"),
            };
            Field {
                name: if f.is_reserved() { "reserved" } else { f.name },
                ty,
            }
        })
        .collect();
    intern(l.rust_name.to_owned(), fields)
}

/// The definition of a topic's payload.
pub fn def_of(topic: Topic) -> &'static Def {
    def_from(srs_msgs::with_payload!(topic, M => layout::layout_of::<M>()))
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
            Ty::Prim(p) => ros2(p).to_owned(),
            Ty::Array(p, n) => format!("{}[{n}]", ros2(p)),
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
