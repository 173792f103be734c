//! The translator on token streams, without the compiler: lowered C for each construct, the
//! refusals with their messages, and [`crate::expand`]'s arguments.

use quote::quote;

use crate::parse::parse_function;
use crate::types::{DslType, Kind};
use crate::validate::Ty;
use crate::{lower, validate};

fn c_source(kind: Kind, item: proc_macro2::TokenStream) -> syn::Result<String> {
    let item: syn::ItemFn = syn::parse2(item)?;
    let f = parse_function(kind, &item)?;
    let checked = validate::validate(&f)?;
    lower::lower(&f, &checked)
}

fn error(kind: Kind, item: proc_macro2::TokenStream) -> String {
    match c_source(kind, item) {
        Ok(src) => panic!("expected an error, got:\n{src}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn hash_with_spec_parameters_and_shadowing() {
    let src = c_source(
        Kind::Hash,
        quote! {
            fn wrap(#[spec] nx: i64, x: i64, y: i64, z: i64) -> u64 {
                let mut w = x % nx;
                if w < 0 { w += nx; }
                let w = w as u64;
                w ^ (y as u64).wrapping_mul(3) ^ z as u64
            }
        },
    )
    .unwrap();
    assert_eq!(
        src,
        "inline ulong dsl_wrap(const long x, const long y, const long z) {\n    \
         long w = x % DSL_WRAP_NX;\n    if (w < 0L) {\n        w += DSL_WRAP_NX;\n    }\n    \
         const ulong w_1 = (ulong)w;\n    return (w_1 ^ ((ulong)y * 3UL)) ^ (ulong)z;\n}\n"
    );
}

#[test]
fn value_if_becomes_statements_or_a_ternary() {
    let src = c_source(
        Kind::Kernel,
        quote! {
            fn pick(a: Real, b: Real) -> Real {
                let m = if a > b { a } else { b };
                let k = if a > 0.0 { let t = a * 2.0; t } else { 0.5 };
                m + k
            }
        },
    )
    .unwrap();
    assert!(src.contains("const real m = (a > b) ? a : b;"), "{src}");
    assert!(src.contains("real k;\n    if (a > (real)0.0) {\n        const real t = a * (real)2.0;\n        k = t;\n    } else {\n        k = (real)0.5;\n    }"), "{src}");
}

#[test]
fn vectors_methods_casts_and_loops() {
    let src = c_source(
        Kind::BodyForce,
        quote! {
            fn f(p: Real3, v: Real3, m: Real, r: Real, t: Real) -> Real3 {
                let mut acc = Real3::ZERO;
                for i in 0..3u32 {
                    acc += p.cross(v) * (i as Real);
                    if acc.length() > r { break; }
                }
                let n: i64 = (t * 10.0) as i64;
                acc.x = m.sqrt().max(n as Real);
                -acc.normalize() * v.dot(p)
            }
        },
    )
    .unwrap();
    for want in [
        "real3 acc = (real3)((real)0.0);",
        "for (uint i = 0u, i__end = 3u; i < i__end; ++i) {",
        "acc += cross(p, v) * (real)i;",
        "if (length(acc) > r) {\n            break;",
        "const long n = convert_long_sat_rtz(t * (real)10.0);",
        "acc.x = fmax(sqrt(m), (real)n);",
        "return (-normalize(acc)) * dot(v, p);",
    ] {
        assert!(src.contains(want), "missing {want:?} in\n{src}");
    }
}

#[test]
fn refusals_name_what_is_allowed() {
    let closure = error(
        Kind::Kernel,
        quote! { fn f(a: u32) -> u32 { let g = |x: u32| x; a } },
    );
    assert!(closure.contains("closures are not in the DSL"), "{closure}");
    let wrong = error(
        Kind::WallMotion,
        quote! { fn g(body: u32, time: f64) -> Real3 { Real3::ZERO } },
    );
    assert!(
        wrong.contains("parameter `time` is f64, Real expected"),
        "{wrong}"
    );
    assert!(
        wrong.contains("fn(body: u32, time: Real) -> Real3"),
        "{wrong}"
    );
    let mismatch = error(
        Kind::Kernel,
        quote! { fn h(a: Real, b: f32) -> Real { a + b } },
    );
    assert!(
        mismatch.contains("mismatched types: Real + f32"),
        "{mismatch}"
    );
    let method = error(
        Kind::Kernel,
        quote! { fn k(a: f32) -> f32 { a.frobnicate() } },
    );
    assert!(
        method.contains("unknown method `frobnicate` on f32"),
        "{method}"
    );
    let int_lit = error(Kind::Kernel, quote! { fn k(a: f32) -> f32 { a * 2 } });
    assert!(
        int_lit.contains("write it with a decimal point"),
        "{int_lit}"
    );
    let while_loop = error(Kind::Kernel, quote! { fn k(a: u32) { while a > 0 {} } });
    assert!(
        while_loop.contains("the only loop is `for i in a..b`"),
        "{while_loop}"
    );
    let reference = error(Kind::Kernel, quote! { fn k(a: &u32) -> u32 { 0 } });
    assert!(
        reference.contains("references and pointers are not in the DSL"),
        "{reference}"
    );
    let immutable = error(Kind::Kernel, quote! { fn k(a: u32) -> u32 { a = 1; a } });
    assert!(immutable.contains("declare it `let mut a`"), "{immutable}");
    let call = error(
        Kind::Kernel,
        quote! { fn k(a: u32) -> u32 { let b = other(a); b } },
    );
    assert!(call.contains("give the result a type"), "{call}");
    let spec = error(
        Kind::Kernel,
        quote! { fn k(#[spec] n: u32, a: u32) -> u32 { a } },
    );
    assert!(spec.contains("only allowed on #[dem::hash]"), "{spec}");
}

#[test]
fn calls_are_recorded_for_the_descriptor() {
    let item: syn::ItemFn = syn::parse2(quote! {
        fn k(a: u64) -> u64 { let b: u64 = helpers::spread(a); b + spread(b) }
    })
    .unwrap();
    let f = parse_function(Kind::Kernel, &item).unwrap();
    let c = validate::validate(&f).unwrap();
    assert_eq!(c.calls.len(), 2);
    assert_eq!(c.calls[0].args, vec![Ty::Value(DslType::U64)]);
    assert_eq!(c.calls[1].ret, Some(Ty::Value(DslType::U64)));
    let src = lower::lower(&f, &c).unwrap();
    assert!(
        src.contains("const ulong b = dsl_spread(a);\n    return b + dsl_spread(b);"),
        "{src}"
    );
}

#[test]
fn signed_left_shifts_are_computed_unsigned() {
    let src = c_source(
        Kind::Kernel,
        quote! {
            fn k(x: i64, n: u32) -> i64 { let mut y = x << 2; y <<= n + 1; y }
        },
    )
    .unwrap();
    assert!(src.contains("long y = (long)((ulong)x << 2u);"), "{src}");
    assert!(src.contains("y = (long)((ulong)y << (n + 1u));"), "{src}");
}

#[test]
fn literals_without_context_are_i32_and_real() {
    let src = c_source(
        Kind::Kernel,
        quote! {
            fn k() -> Real { let h = 0.5; let n = 3; h * (n as Real) }
        },
    )
    .unwrap();
    assert!(src.contains("const real h = (real)0.5;"), "{src}");
    assert!(src.contains("const int n = 3;"), "{src}");
    assert!(src.starts_with("inline real dsl_k(void) {"), "{src}");
}

#[test]
fn bindings_spelled_like_c_macros_are_renamed() {
    let src = c_source(
        Kind::Kernel,
        quote! {
            #[allow(non_snake_case)]
            fn f(x: Real) -> Real {
                let INFINITY: Real = x * 2.0;
                let a__b: Real = INFINITY + 1.0;
                let mut n: u32 = 3;
                let mut c: u32 = 0;
                for _i in 0..n {
                    n += 1;
                    c += 1;
                }
                for _j in 0u32..=4_294_967_295u32 {
                    c += 1;
                    if c > 10 { break; }
                }
                a__b + (c as Real)
            }
        },
    )
    .unwrap();
    assert!(!src.contains(" INFINITY ="), "{src}");
    assert!(!src.contains("a__b"), "{src}");
    assert!(src.contains("v_infinity_1"), "{src}");
    // The end of a range is evaluated once; an inclusive range ends at its end.
    assert!(
        src.contains("n__end = n;") || src.contains("__end = n;"),
        "{src}"
    );
    assert!(src.contains("__go"), "{src}");
}

/// The tokens' text without the spaces `to_string` puts between tokens.
fn squeezed(tokens: &proc_macro2::TokenStream) -> String {
    tokens.to_string().replace(' ', "")
}

#[test]
fn emitted_code_names_the_crate_path() {
    let item = quote! {
        fn spread(v: u64) -> u64 { v }
    };
    let default = crate::expand(Kind::Kernel, quote!(), item.clone()).unwrap();
    let text = squeezed(&default);
    assert!(
        text.contains("SPREAD_DEVICE:&::dem::codegen::dsl::DeviceFunction"),
        "{text}"
    );
    assert!(
        text.contains("kind:::dem::codegen::dsl::Kind::Kernel"),
        "{text}"
    );
    let own = crate::expand(Kind::Kernel, quote!(crate = ::dem_dsl), item.clone()).unwrap();
    let text = squeezed(&own);
    assert!(text.contains("ret:::dem_dsl::DslType::U64"), "{text}");
    assert!(!text.contains("codegen"), "{text}");
    let inside = crate::expand(Kind::Kernel, quote!(crate = crate::dsl), item).unwrap();
    assert!(squeezed(&inside).contains("host:crate::dsl::HostFn::Other"));
}

#[test]
fn arguments_other_than_the_crate_path_are_refused() {
    let item = quote! { fn f(x: i64, y: i64, z: i64) -> u64 { x as u64 } };
    for attr in [
        quote!(krate = ::dem_dsl),
        quote!(crate),
        quote!(crate = ::dem_dsl, crate = ::dem_dsl),
        quote!("::dem_dsl"),
    ] {
        let e = crate::expand(Kind::Hash, attr.clone(), item.clone())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(!e.is_empty(), "{attr} accepted");
    }
    let e = crate::expand(Kind::Hash, quote!(krate = x), item.clone()).unwrap_err();
    assert!(
        e.to_string()
            .contains("#[dem::hash] takes one optional argument, `crate = path`"),
        "{e}"
    );
    let e = crate::expand(
        Kind::Kernel,
        quote!(),
        quote!(
            struct S;
        ),
    )
    .unwrap_err();
    assert!(
        e.to_string()
            .contains("#[dem::kernel] goes on a free function")
    );
}

#[test]
fn a_refused_function_leaves_a_stub() {
    let item = quote! { fn f(#[spec] n: u64, a: u32) -> u32 { while a > 0 {} a } };
    assert!(crate::expand(Kind::Kernel, quote!(), item.clone()).is_err());
    let text = squeezed(&crate::stub(item));
    assert!(text.contains("fnf(n:u64,a:u32)->u32"), "{text}");
    assert!(text.contains("unimplemented!"), "{text}");
    assert!(
        crate::stub(quote!(
            struct S;
        ))
        .is_empty()
    );
}

#[test]
fn files_expand_their_annotated_functions() {
    let source = r#"
        /// Kept as it is.
        pub const K: u64 = 3;

        /// A helper.
        #[kernel]
        pub fn twice(v: u64) -> u64 { v * 2 }

        #[dem::hash(crate = ::elsewhere)]
        pub fn h(x: i64, y: i64, z: i64) -> u64 {
            let t: u64 = twice(x as u64);
            t ^ (y as u64) ^ (z as u64)
        }

        fn plain() {}
    "#;
    let text = squeezed(&crate::expand_file(source, quote!(crate = crate::dsl)).unwrap());
    assert!(text.contains("pubconstK:u64=3;"), "{text}");
    assert!(
        text.contains("pubconstTWICE_DEVICE:&crate::dsl::DeviceFunction"),
        "{text}"
    );
    assert!(
        text.contains("pubconstH_DEVICE:&::elsewhere::DeviceFunction"),
        "{text}"
    );
    assert!(text.contains("#[doc=\"Ahelper.\"]pubfntwice"), "{text}");
    assert!(text.contains("fnplain(){}"), "{text}");
    assert!(
        !text.contains("#[kernel]pubfn") && !text.contains("#[dem::hash(crate"),
        "{text}"
    );
    let refused = crate::expand_file("#[kernel] fn bad(a: u32) { loop {} }", quote!()).unwrap_err();
    assert!(
        refused
            .to_string()
            .starts_with("`fn bad`: `loop` is not in the DSL"),
        "{refused}"
    );
}
