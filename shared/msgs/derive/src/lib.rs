//! `#[derive(Layout)]` and `#[derive(WireEnum)]` for `srs-msgs` (docs/schema.md).
//!
//! The layout of a payload is read off the struct itself — field names, types, `offset_of!`,
//! `size_of`, units from `#[unit("…")]`, docs from `///` — so the schema `srs schema` prints and
//! the type name iceoryx2 compares cannot drift from the code. `Layout` also implements
//! iceoryx2's `ZeroCopySend` with the fingerprinted type name (`srs::SnakeState/v1-<16 hex>`):
//! a same-size struct with a field moved gets another name, so iceoryx2 refuses to connect it.

use proc_macro::TokenStream;
use quote::quote;
use syn::{Attribute, Data, DeriveInput, Expr, Fields, Lit, LitStr, Meta, parse_macro_input};

/// The text of the `///` lines, joined by spaces and trimmed.
fn doc_of(attrs: &[Attribute]) -> String {
    let mut lines = Vec::new();
    for a in attrs {
        if let Meta::NameValue(nv) = &a.meta
            && nv.path.is_ident("doc")
            && let Expr::Lit(l) = &nv.value
            && let Lit::Str(s) = &l.lit
        {
            lines.push(s.value().trim().to_owned());
        }
    }
    lines.join(" ").trim().to_owned()
}

fn string_attr(attrs: &[Attribute], name: &str) -> syn::Result<Option<LitStr>> {
    let mut found = None;
    for a in attrs.iter().filter(|a| a.path().is_ident(name)) {
        if found.is_some() {
            return Err(syn::Error::new_spanned(
                a,
                format!("more than one #[{name}]"),
            ));
        }
        found = Some(a.parse_args::<LitStr>()?);
    }
    Ok(found)
}

fn has_repr(attrs: &[Attribute], what: &str) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("repr")
            && a.parse_args::<syn::Ident>()
                .map(|i| i == what)
                .unwrap_or(false)
    })
}

/// `#[derive(Layout)] #[layout("srs::Name/vN")] #[repr(C)] struct …` with named fields, each
/// optionally `#[unit("m")]`.
#[proc_macro_derive(Layout, attributes(layout, unit))]
pub fn derive_layout(input: TokenStream) -> TokenStream {
    let ast = parse_macro_input!(input as DeriveInput);
    layout(ast)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

fn layout(ast: DeriveInput) -> syn::Result<proc_macro2::TokenStream> {
    let ident = &ast.ident;
    if !ast.generics.params.is_empty() {
        return Err(syn::Error::new_spanned(
            &ast.generics,
            "Layout: generic types are not supported",
        ));
    }
    if !has_repr(&ast.attrs, "C") {
        return Err(syn::Error::new_spanned(ident, "Layout requires #[repr(C)]"));
    }
    let base = string_attr(&ast.attrs, "layout")?.ok_or_else(|| {
        syn::Error::new_spanned(ident, "Layout needs #[layout(\"srs::Name/vN\")]")
    })?;
    let Data::Struct(data) = &ast.data else {
        return Err(syn::Error::new_spanned(ident, "Layout: only structs"));
    };
    let Fields::Named(named) = &data.fields else {
        return Err(syn::Error::new_spanned(ident, "Layout: only named fields"));
    };
    let doc = doc_of(&ast.attrs);
    let rust_name = ident.to_string();
    let mut fields = Vec::new();
    let mut checks = Vec::new();
    for f in &named.named {
        let name = f.ident.as_ref().expect("named field");
        let ty = &f.ty;
        let fname = name.to_string();
        let fdoc = doc_of(&f.attrs);
        let unit = string_attr(&f.attrs, "unit")?
            .map(|l| l.value())
            .unwrap_or_default();
        fields.push(quote! {
            srs_msgs::layout::Field {
                name: #fname,
                offset: ::core::mem::offset_of!(#ident, #name),
                size: ::core::mem::size_of::<#ty>(),
                ty: <#ty as srs_msgs::layout::FieldType>::TY,
                unit: #unit,
                doc: #fdoc,
            }
        });
        checks.push(quote! {
            srs_msgs::ZeroCopySend::__is_zero_copy_send(&self.#name);
        });
    }
    Ok(quote! {
        impl srs_msgs::layout::Layout for #ident {
            const LAYOUT: srs_msgs::layout::StructLayout = srs_msgs::layout::StructLayout {
                base_name: #base,
                rust_name: #rust_name,
                doc: #doc,
                size: ::core::mem::size_of::<#ident>(),
                align: ::core::mem::align_of::<#ident>(),
                fields: &[#(#fields),*],
            };
        }
        impl srs_msgs::layout::FieldType for #ident {
            const TY: srs_msgs::layout::Ty =
                srs_msgs::layout::Ty::Struct(&<#ident as srs_msgs::layout::Layout>::LAYOUT);
        }
        // SAFETY: #[repr(C)] (checked above) and every field is ZeroCopySend (checked below);
        // the type name is derived from the layout itself, so another layout gets another name.
        unsafe impl srs_msgs::ZeroCopySend for #ident {
            fn __is_zero_copy_send(&self) {
                #(#checks)*
            }
            unsafe fn type_name() -> &'static str {
                static NAME: ::std::sync::OnceLock<::std::string::String> =
                    ::std::sync::OnceLock::new();
                NAME.get_or_init(|| {
                    <#ident as srs_msgs::layout::Layout>::LAYOUT.type_name()
                })
            }
        }
    })
}

/// `#[derive(WireEnum)] #[repr(u8)] enum …` whose variants all have explicit discriminants:
/// the codes a `u8` field of a payload carries (`Path::status` is a `PathStatus`).
#[proc_macro_derive(WireEnum)]
pub fn derive_wire_enum(input: TokenStream) -> TokenStream {
    let ast = parse_macro_input!(input as DeriveInput);
    wire_enum(ast)
        .unwrap_or_else(syn::Error::into_compile_error)
        .into()
}

fn wire_enum(ast: DeriveInput) -> syn::Result<proc_macro2::TokenStream> {
    let ident = &ast.ident;
    if !has_repr(&ast.attrs, "u8") {
        return Err(syn::Error::new_spanned(
            ident,
            "WireEnum requires #[repr(u8)]",
        ));
    }
    let Data::Enum(data) = &ast.data else {
        return Err(syn::Error::new_spanned(ident, "WireEnum: only enums"));
    };
    let mut variants = Vec::new();
    for v in &data.variants {
        if !matches!(v.fields, Fields::Unit) {
            return Err(syn::Error::new_spanned(v, "WireEnum: unit variants only"));
        }
        let Some((_, value)) = &v.discriminant else {
            return Err(syn::Error::new_spanned(
                v,
                "WireEnum: give every variant its code (`= 0`)",
            ));
        };
        let vname = v.ident.to_string();
        let vdoc = doc_of(&v.attrs);
        variants.push(quote! {
            srs_msgs::layout::Variant { name: #vname, value: #value, doc: #vdoc }
        });
    }
    let name = ident.to_string();
    let doc = doc_of(&ast.attrs);
    Ok(quote! {
        impl srs_msgs::layout::WireEnum for #ident {
            const ENUM: srs_msgs::layout::EnumLayout = srs_msgs::layout::EnumLayout {
                name: #name,
                doc: #doc,
                variants: &[#(#variants),*],
            };
        }
    })
}
