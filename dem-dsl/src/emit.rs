//! Stage 4: Rust tokens: the host twin (the function as written, `#[spec]` markers removed), its
//! `<NAME>_DEVICE` descriptor, and a compile-time check of every call of another DSL function
//! against the callee's descriptor. The emitted code names this crate's items through the path
//! the caller gives (`crate = path`, by default `::dem::codegen::dsl`).

use proc_macro2::{Span, TokenStream};
use quote::{format_ident, quote, quote_spanned};

use crate::parse::Function;
use crate::types::{DslType, Kind};
use crate::validate::{CallSite, Checked};

/// The descriptor constant's name for function `name`.
pub fn device_const(name: &syn::Ident) -> syn::Ident {
    format_ident!(
        "{}_DEVICE",
        name.to_string().to_uppercase(),
        span = name.span()
    )
}

/// The function as the host compiles it: `#[spec]` attributes removed.
pub fn host_item(item: &syn::ItemFn) -> syn::ItemFn {
    let mut item = item.clone();
    for arg in &mut item.sig.inputs {
        if let syn::FnArg::Typed(pt) = arg {
            pt.attrs.retain(|a| !a.path().is_ident("spec"));
        }
    }
    item
}

/// What stands in for a function the DSL refuses: the same signature with a body that panics,
/// so that callers still compile and the DSL's error is the only one.
pub fn stub_item(item: &syn::ItemFn) -> TokenStream {
    let mut stub = host_item(item);
    *stub.block = syn::parse_quote!({
        ::core::unimplemented!("not valid kernel DSL: see the compile error")
    });
    quote! {
        #[allow(unused_variables, unused_mut, dead_code)]
        #stub
    }
}

/// The name of an enum's variant: its `Debug` form.
fn variant(value: impl std::fmt::Debug) -> syn::Ident {
    syn::Ident::new(&format!("{value:?}"), Span::call_site())
}

/// `path::DslType::U64`.
fn ty_tokens(dsl: &syn::Path, t: DslType) -> TokenStream {
    let v = variant(t);
    quote!(#dsl::DslType::#v)
}

/// The callee's descriptor path: the call's path with its last segment `foo` → `FOO_DEVICE`.
fn callee_const(path: &syn::Path) -> syn::Path {
    let mut p = path.clone();
    if let Some(last) = p.segments.last_mut() {
        last.ident = device_const(&last.ident);
    }
    p
}

/// Everything the macro outputs for a valid function.
pub fn emit(
    item: &syn::ItemFn,
    f: &Function,
    c: &Checked,
    source: &str,
    dsl: &syn::Path,
) -> TokenStream {
    let host = host_item(item);
    let vis = &item.vis;
    let ident = &f.ident;
    let rust_name = ident.to_string();
    let c_name = crate::lower::c_function_name(&rust_name);
    let konst = device_const(ident);
    let kind = variant(f.kind);
    let mut spec_params = Vec::new();
    let mut params = Vec::new();
    for (p, c_param) in f.params.iter().zip(&c.param_names) {
        let name = p.ident.to_string();
        let ty = ty_tokens(dsl, p.ty);
        if p.spec {
            spec_params
                .push(quote!(#dsl::SpecParam { name: #name, ty: #ty, macro_name: #c_param }));
        } else {
            params.push(quote!(#dsl::Param { name: #name, ty: #ty }));
        }
    }
    let ret = ty_tokens(dsl, f.ret);
    let mut deps: Vec<syn::Path> = Vec::new();
    let mut seen = Vec::new();
    for call in &c.calls {
        let p = callee_const(&call.path);
        let key = quote!(#p).to_string();
        if !seen.contains(&key) {
            seen.push(key);
            deps.push(p);
        }
    }
    let checks: Vec<TokenStream> = c.calls.iter().map(|call| call_check(dsl, call)).collect();
    let has_spec = !spec_params.is_empty();
    let host_fn = match f.kind {
        Kind::Hash if !has_spec => quote!(#dsl::HostFn::Hash(#ident)),
        Kind::BodyForce => quote!(#dsl::HostFn::BodyForce(#ident)),
        Kind::WallMotion => quote!(#dsl::HostFn::WallMotion(#ident)),
        _ => quote!(#dsl::HostFn::Other),
    };
    let doc = format!(
        "Device descriptor of the kernel-DSL function [`{rust_name}`] (`#[dem::{}]`): its \
         OpenCL C source, signature and callees.",
        f.kind.attribute()
    );
    quote! {
        // Lints whose suggestions leave the DSL (`contains` on a range, `rem_euclid`, dropping
        // the `let` a call's type needs) are off for host twins.
        #[allow(
            clippy::manual_range_contains,
            clippy::manual_rem_euclid,
            clippy::let_and_return,
            clippy::needless_return
        )]
        #host

        #[doc = #doc]
        #vis const #konst: &#dsl::DeviceFunction = &{
            #(#checks)*
            #dsl::DeviceFunction {
                name: #c_name,
                rust_name: #rust_name,
                kind: #dsl::Kind::#kind,
                spec_params: &[#(#spec_params),*],
                params: &[#(#params),*],
                ret: #ret,
                source: #source,
                dependencies: &[#(#deps),*],
                host: #host_fn,
            }
        };
    }
}

fn call_check(dsl: &syn::Path, call: &CallSite) -> TokenStream {
    let callee = callee_const(&call.path);
    let span = call
        .path
        .segments
        .last()
        .map_or_else(Span::call_site, |s| s.ident.span());
    let args: Vec<TokenStream> = call.args.iter().map(|t| ty_tokens(dsl, t.dsl())).collect();
    let ret = match call.ret {
        Some(t) => {
            let t = ty_tokens(dsl, t.dsl());
            quote!(::core::option::Option::Some(#t))
        }
        None => quote!(::core::option::Option::None),
    };
    let name = call
        .path
        .segments
        .last()
        .map(|s| s.ident.to_string())
        .unwrap_or_default();
    let arg_text: Vec<&str> = call.args.iter().map(|t| t.rust()).collect();
    let message = format!(
        "this call of the DSL function `{name}` does not match its signature: the caller passes \
         ({}){}",
        arg_text.join(", "),
        call.ret
            .map(|t| format!(" and expects {}", t.rust()))
            .unwrap_or_default()
    );
    quote_spanned! {span=>
        const {
            ::core::assert!(#dsl::call_matches(#callee, &[#(#args),*], #ret), #message);
        };
    }
}
