//! The kernel DSL of dem: its types, its kinds, the descriptors of translated functions, and the
//! translator from annotated Rust functions to OpenCL C 1.2.
//!
//! The DSL reference (the subset of Rust, the types, the kinds, examples) is the documentation
//! of `dem-macros`, whose attribute macros (`#[dem::hash]`, `#[dem::body_force]`,
//! `#[dem::wall_motion]`, `#[dem::kernel]`) each call [`expand`] and nothing else.
//!
//! # What is here
//!
//! * The runtime side, everything that emitted code and the code generator name: the types
//!   ([`DslType`], the host aliases [`Real`] and [`Real3`], the built-in [`mul_hi`]), the
//!   [`Kind`]s and the [`Signature`] each requires ([`Kind::signature`]), and the
//!   [`DeviceFunction`] descriptor with its rendering ([`DeviceFunction::render`]). dem-codegen
//!   re-exports all of it as `dem_codegen::dsl` (the facade's `dem::codegen::dsl`).
//! * The translator, on `proc_macro2` tokens, so that it runs in a proc macro, in a build script
//!   and in unit tests alike: parse (`syn` → the DSL's syntax tree, refusing what is outside the
//!   subset) → validate (the kind's signature, types, names) → lower (OpenCL C) → emit (host
//!   twin, descriptor, call checks), one module each. Every refusal is a [`syn::Error`] with a
//!   span on the offending tokens.
//!
//! Each type, kind and signature is defined once, here: the translator checks functions against
//! [`Kind::signature`] and spells types with [`DslType::rust_name`] and
//! [`DslType::c_name`]. (Only the checker has one type more, Rust's `!` for `return`, `break`
//! and `continue`, as a private wrapper around [`DslType`].)
//!
//! # Paths
//!
//! Emitted code names this crate's items through a path: by default `::dem::codegen::dsl`, what
//! a scenario using the facade `dem` sees. The argument `crate = path` sets another, as serde's
//! `#[serde(crate = "..")]` does: `#[dem_macros::hash(crate = ::dem_dsl)]` in a crate that depends
//! on dem-dsl itself (dem-macros' tests), `crate = crate::dsl` for dem-codegen's built-in hashes,
//! which its build script expands with [`expand_file`] (dem-codegen does not depend on the macros).
//!
//! ```
//! use quote::quote;
//!
//! let tokens = dem_dsl::expand(
//!     dem_dsl::Kind::Hash,
//!     quote!(crate = ::dem_dsl),
//!     quote! {
//!         fn sum(x: i64, y: i64, z: i64) -> u64 {
//!             (x + y + z) as u64
//!         }
//!     },
//! )
//! .unwrap();
//! let text = tokens.to_string();
//! assert!(text.contains("const SUM_DEVICE"));
//! assert!(text.contains("inline ulong dsl_sum(const long x, const long y, const long z)"));
//! ```

mod device;
mod emit;
mod lower;
mod parse;
mod types;
mod validate;

pub use device::{DeviceFunction, DslError, HostFn, SpecParam, call_matches};
pub use types::{DVec3, DslType, Kind, Param, Real, Real3, Signature, Vec3, mul_hi};

use proc_macro2::TokenStream;
use quote::ToTokens;
use syn::Error;

/// The path emitted code uses without a `crate = path` argument: the facade's re-export.
fn default_path() -> syn::Path {
    syn::parse_quote!(::dem::codegen::dsl)
}

/// The arguments of a DSL attribute: nothing, or `crate = path`.
fn dsl_path(kind: Kind, attr: TokenStream) -> syn::Result<syn::Path> {
    let mut path = None;
    let parser = syn::meta::parser(|meta| {
        if meta.path.is_ident("crate") && path.is_none() {
            path = Some(meta.value()?.parse::<syn::Path>()?);
            Ok(())
        } else {
            Err(meta.error(format!(
                "#[dem::{}] takes one optional argument, `crate = path`: the path of the DSL's \
                 types in emitted code (default `::dem::codegen::dsl`)",
                kind.attribute()
            )))
        }
    });
    syn::parse::Parser::parse2(parser, attr)?;
    Ok(path.unwrap_or_else(default_path))
}

/// Translates one annotated function of kind `kind`: `attr` is the attribute's arguments (empty,
/// or `crate = path`), `item` the function. The result is the host twin (the function as
/// written, `#[spec]` markers removed) and its `<NAME>_DEVICE` descriptor, with a compile-time
/// check of every call of another DSL function.
///
/// # Errors
/// A [`syn::Error`] spanning the offending tokens: `item` is not a free function, `attr` is not
/// `crate = path`, or the function is outside the DSL or does not fit its kind. A proc macro
/// emits it with [`syn::Error::to_compile_error`] and, so that the function's callers still
/// compile, the function's [`stub`].
pub fn expand(kind: Kind, attr: TokenStream, item: TokenStream) -> syn::Result<TokenStream> {
    let parsed: syn::ItemFn = syn::parse2(item.clone()).map_err(|_| {
        Error::new_spanned(
            &item,
            format!(
                "#[dem::{}] goes on a free function (`fn name(..) -> T {{ .. }}`)",
                kind.attribute()
            ),
        )
    })?;
    let dsl = dsl_path(kind, attr)?;
    let function = parse::parse_function(kind, &parsed)?;
    let checked = validate::validate(&function)?;
    let source = lower::lower(&function, &checked)?;
    Ok(emit::emit(&parsed, &function, &checked, &source, &dsl))
}

/// What stands in for a function that [`expand`] refuses: the same signature with a body that
/// panics, so that its callers still compile and the DSL's error is the only one. Empty when
/// `item` is not a function.
pub fn stub(item: TokenStream) -> TokenStream {
    match syn::parse2::<syn::ItemFn>(item) {
        Ok(f) => emit::stub_item(&f),
        Err(_) => TokenStream::new(),
    }
}

/// Expands every annotated function of a Rust source file, for build scripts: a function whose
/// attribute names a kind (`#[hash]`, `#[kernel]`, or with a path, `#[dem::hash]`) is replaced
/// by its [`expand`]ion, with the attribute's own arguments or, where it has none, `attr`
/// (`crate = crate::dsl` for dem-codegen's built-in hashes). Everything else is kept as it is.
///
/// # Errors
/// The source does not parse, or [`expand`] refuses a function (the message names it).
pub fn expand_file(source: &str, attr: TokenStream) -> syn::Result<TokenStream> {
    let file = syn::parse_file(source)?;
    let mut out = TokenStream::new();
    for attribute in &file.attrs {
        attribute.to_tokens(&mut out);
    }
    for item in file.items {
        let syn::Item::Fn(mut function) = item else {
            item.to_tokens(&mut out);
            continue;
        };
        let found = function.attrs.iter().enumerate().find_map(|(k, a)| {
            let last = a.path().segments.last()?;
            Kind::from_attribute(&last.ident.to_string()).map(|kind| (k, kind))
        });
        let Some((position, kind)) = found else {
            function.to_tokens(&mut out);
            continue;
        };
        let attribute = function.attrs.remove(position);
        let own = match &attribute.meta {
            syn::Meta::Path(_) => TokenStream::new(),
            syn::Meta::List(list) => list.tokens.clone(),
            syn::Meta::NameValue(nv) => {
                return Err(Error::new_spanned(nv, "write `#[kind(crate = path)]`"));
            }
        };
        let args = if own.is_empty() { attr.clone() } else { own };
        let ident = function.sig.ident.clone();
        let tokens = expand(kind, args, function.into_token_stream())
            .map_err(|e| Error::new(e.span(), format!("`fn {ident}`: {e}")))?;
        out.extend(tokens);
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
