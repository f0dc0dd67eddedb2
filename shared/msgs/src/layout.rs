//! The layout of every payload as data (docs/schema.md): what `srs schema` prints, what the
//! generated Python and C mirrors are made from, and where each type name's fingerprint comes from.
//!
//! `#[derive(Layout)]` fills a [`StructLayout`] from the struct itself (`offset_of!`, `size_of`,
//! the field types' [`FieldType`]), so no table is kept by hand. The type name iceoryx2 compares is
//! `<base>-<fingerprint>`, e.g. `srs::SnakeState/v1-3f0c…`: the fingerprint is FNV-1a 64 of
//! [`StructLayout::canonical`], which lists every field's name, offset and type, nested structs
//! included. iceoryx2 checks only name, size and alignment; with the field list in the name, a
//! same-size struct with one field moved is refused too.

use core::fmt::Write;
use std::hash::Hasher;

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    U8,
    U16,
    U32,
    U64,
    I8,
    I16,
    I32,
    I64,
    F32,
    F64,
}

impl Prim {
    pub const fn size(self) -> usize {
        match self {
            Prim::U8 | Prim::I8 => 1,
            Prim::U16 | Prim::I16 => 2,
            Prim::U32 | Prim::I32 | Prim::F32 => 4,
            Prim::U64 | Prim::I64 | Prim::F64 => 8,
        }
    }
    /// The Rust spelling, also the canonical form's.
    pub const fn name(self) -> &'static str {
        match self {
            Prim::U8 => "u8",
            Prim::U16 => "u16",
            Prim::U32 => "u32",
            Prim::U64 => "u64",
            Prim::I8 => "i8",
            Prim::I16 => "i16",
            Prim::I32 => "i32",
            Prim::I64 => "i64",
            Prim::F32 => "f32",
            Prim::F64 => "f64",
        }
    }
}

/// What a field holds.
#[derive(Debug, Clone, Copy)]
pub enum Ty {
    Prim(Prim),
    /// `[T; N]`.
    Array(&'static Ty, usize),
    Struct(&'static StructLayout),
    /// `FixedStr<N>`: `u16` length at 0, `N` UTF-8 bytes at 2.
    Str(usize),
}

impl Ty {
    /// Appends the canonical form (see [`StructLayout::canonical`]).
    fn canonical(&self, out: &mut String) {
        match self {
            Ty::Prim(p) => out.push_str(p.name()),
            Ty::Array(t, n) => {
                out.push('[');
                t.canonical(out);
                let _ = write!(out, ";{n}]");
            }
            Ty::Struct(s) => s.canonical_into(out),
            Ty::Str(n) => {
                let _ = write!(out, "str{n}");
            }
        }
    }

    /// The element type and count of nested arrays, outermost first: `[[f64; 2]; 24]` →
    /// (`f64`, `[24, 2]`).
    pub fn element(&self) -> (&Ty, Vec<usize>) {
        let mut dims = Vec::new();
        let mut t = self;
        while let Ty::Array(inner, n) = t {
            dims.push(*n);
            t = inner;
        }
        (t, dims)
    }
}

/// One field, in layout order; padding is spelled out as `_reserved` fields.
#[derive(Debug, Clone, Copy)]
pub struct Field {
    pub name: &'static str,
    /// Bytes from the start of the struct (`offset_of!`).
    pub offset: usize,
    pub size: usize,
    pub ty: Ty,
    /// SI unit (`m`, `rad`, `ns`, …); empty for counts, codes and flags.
    pub unit: &'static str,
    pub doc: &'static str,
}

impl Field {
    /// Padding: bytes a writer zeroes and a reader ignores.
    pub fn is_reserved(&self) -> bool {
        self.name.starts_with('_')
    }
}

/// A `#[repr(C)]` struct as data.
#[derive(Debug, Clone, Copy)]
pub struct StructLayout {
    /// The versioned name before the fingerprint, `srs::SnakeState/v1`.
    pub base_name: &'static str,
    pub rust_name: &'static str,
    pub doc: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: &'static [Field],
}

impl StructLayout {
    /// `base{size=S;align=A;name@offset:type;…}`, types as `u8`…`f64`, `[T;N]`, `strN` or a
    /// nested struct's own canonical form. The Python module recomputes it from its ctypes classes.
    pub fn canonical(&self) -> String {
        let mut s = String::new();
        self.canonical_into(&mut s);
        s
    }

    fn canonical_into(&self, out: &mut String) {
        let _ = write!(
            out,
            "{}{{size={};align={};",
            self.base_name, self.size, self.align
        );
        for f in self.fields {
            let _ = write!(out, "{}@{}:", f.name, f.offset);
            f.ty.canonical(out);
            out.push(';');
        }
        out.push('}');
    }

    /// FNV-1a 64 of the canonical form.
    pub fn fingerprint(&self) -> u64 {
        let mut h = fnv::FnvHasher::default();
        h.write(self.canonical().as_bytes());
        h.finish()
    }

    /// The type name iceoryx2 compares: `base-<16 lowercase hex digits>`.
    pub fn type_name(&self) -> String {
        format!("{}-{:016x}", self.base_name, self.fingerprint())
    }

    /// Every struct this one contains (transitively, each once), innermost first, then itself:
    /// the order a C header or Python module must declare them in.
    pub fn with_dependencies(&'static self) -> Vec<&'static StructLayout> {
        fn visit(s: &'static StructLayout, out: &mut Vec<&'static StructLayout>) {
            for f in s.fields {
                if let (Ty::Struct(inner), _) = f.ty.element()
                    && !out.iter().any(|o| core::ptr::eq(*o, *inner))
                {
                    visit(inner, out);
                }
            }
            if !out.iter().any(|o| o.rust_name == s.rust_name) {
                out.push(s);
            }
        }
        let mut out = Vec::new();
        visit(self, &mut out);
        out
    }
}

/// A type that can be a payload field: primitives, arrays of them, `FixedStr<N>` and structs with
/// `#[derive(Layout)]`.
pub trait FieldType {
    const TY: Ty;
}

/// A struct described by `#[derive(Layout)]`.
pub trait Layout: FieldType {
    const LAYOUT: StructLayout;
}

/// The layout of `T` as a `'static` reference.
pub fn layout_of<T: Layout>() -> &'static StructLayout {
    match <T as FieldType>::TY {
        Ty::Struct(s) => s,
        // `derive(Layout)` always sets `TY = Ty::Struct(&LAYOUT)`.
        _ => unreachable!("derive(Layout) gives a struct type"),
    }
}

macro_rules! prim {
    ($($t:ty => $p:ident),*) => {
        $(impl FieldType for $t {
            const TY: Ty = Ty::Prim(Prim::$p);
        })*
    };
}
prim!(u8 => U8, u16 => U16, u32 => U32, u64 => U64, i8 => I8, i16 => I16, i32 => I32,
      i64 => I64, f32 => F32, f64 => F64);

impl<T: FieldType, const N: usize> FieldType for [T; N] {
    const TY: Ty = Ty::Array(&T::TY, N);
}

impl<const N: usize> FieldType for crate::FixedStr<N> {
    const TY: Ty = Ty::Str(N);
}

/// One code of a [`WireEnum`].
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub value: u8,
    pub doc: &'static str,
}

/// The codes a `u8` field carries (e.g. `Path::status` is a `PathStatus`).
#[derive(Debug, Clone, Copy)]
pub struct EnumLayout {
    pub name: &'static str,
    pub doc: &'static str,
    pub variants: &'static [Variant],
}

/// An enum stored as its `u8` code, by `#[derive(WireEnum)]`.
pub trait WireEnum {
    const ENUM: EnumLayout;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FixedStr;

    #[test]
    fn fixed_str_matches_its_declared_layout() {
        // Ty::Str promises `len: u16` at 0 and the bytes at 2, with no tail padding past N + 2
        // rounded to the u16 alignment.
        assert_eq!(core::mem::size_of::<FixedStr<30>>(), 32);
        assert_eq!(core::mem::size_of::<FixedStr<126>>(), 128);
        assert_eq!(core::mem::align_of::<FixedStr<30>>(), 2);
        let s = FixedStr::<30>::new("ab").unwrap();
        // SAFETY: reading the bytes of a plain repr(C) value.
        let bytes: [u8; 32] = unsafe { core::mem::transmute(s) };
        assert_eq!(&bytes[..4], &[2, 0, b'a', b'b']);
    }

    #[test]
    fn fnv1a_is_the_standard_one() {
        // The published FNV-1a 64 test vectors: the Python and C mirrors use the same function.
        let mut h = fnv::FnvHasher::default();
        h.write(b"a");
        assert_eq!(h.finish(), 0xaf63dc4c8601ec8c);
        let mut h = fnv::FnvHasher::default();
        h.write(b"foobar");
        assert_eq!(h.finish(), 0x85944171f73967e8);
    }
}
