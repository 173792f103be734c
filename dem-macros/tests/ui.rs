//! Misuse of the kernel DSL is a compile error with a span on the offending tokens and a message
//! that says what is allowed: each `tests/ui/*.rs` must fail to compile with its `.stderr`.
//! (The messages are pinned by `rust-toolchain.toml`; update with `TRYBUILD=overwrite`.) The
//! cases name the types as `crate = ::dem_dsl`, so that trybuild builds only dem-dsl's few
//! dependencies; the macros and messages are the same as `#[dem::kernel]`'s.

#[test]
fn dsl_misuse_is_a_compile_error() {
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}
