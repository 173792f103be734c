//! The kernel DSL of dem: Rust functions, annotated, compiled to OpenCL C 1.2.
//!
//! This is the DSL reference. The macros are re-exported by the facade, so scenarios write
//! `#[dem::hash]`, `#[dem::body_force]`, `#[dem::wall_motion]` and `#[dem::kernel]`, and import
//! the types with `use dem::codegen::dsl::{Real, Real3};`.
//!
//! # What a macro makes
//!
//! An annotated function `foo` stays an ordinary Rust function: its *host twin*, callable on the
//! host and the reference of the device code in tests. Beside it the macro emits
//! `FOO_DEVICE: &'static dem::codegen::dsl::DeviceFunction` (same visibility; the path is
//! `crate = path`'s, see [Paths](#paths)), which holds the
//! OpenCL C source of `foo` (named `dsl_foo` on the device), its kind, its signature and the DSL
//! functions it calls. The code generator renders the source of the function and of its callees
//! (callees first) into the program, and the pipeline calls it directly: which function runs is
//! decided when the program is rendered, never by a branch on the device. The descriptor is
//! `Copy + Eq + Hash` (by name and source) and lives in the [`Spec`], the program-cache key.
//!
//! [`Spec`]: https://docs.rs/dem-codegen
//!
//! # Kinds
//!
//! | attribute | signature | where it runs |
//! |---|---|---|
//! | `#[dem::hash]` | `fn(x: i64, y: i64, z: i64) -> u64` | the IGM cell hash; the table-size reduction (`& mask` or `% size`) is the template's. Use it with `HashFunction::Custom(FOO_DEVICE)` |
//! | `#[dem::body_force]` | `fn(position: Real3, velocity: Real3, mass: Real, radius: Real, time: Real) -> Real3` | added to every particle's force (gravity and pair contacts) in `dem_forces`, before `dem_wall_forces` adds its wall contacts; set `SimulationOptions::body_force` |
//! | `#[dem::wall_motion]` | `fn(body: u32, time: Real) -> Real3` | the velocity of wall body `body` (a wall's index in the scene); set `SimulationOptions::wall_motion` |
//! | `#[dem::kernel]` | any DSL types, any (or no) return type | a helper the others call |
//!
//! Parameter names are free; the types are fixed per kind and a wrong signature is a compile
//! error. A hash function may have leading compile-time parameters, `#[spec] nx: i64`: on the
//! host they are ordinary arguments; on the device they are literals (`#define`s around the
//! function, values from the spec). The built-in uniform and Carter–Wegman hashes use them for
//! their wrap dimensions and constants; a custom hash for the pipeline has none.
//!
//! *Body force.* `velocity` is the full-step velocity estimate the dampers use
//! (`v + dt/2 · F_prev / m`), `time` the time of the positions (end of the step). *Wall motion.*
//! In each step the wall moves by `dt · v(t + dt/2)` and its contacts see that same velocity
//! `v(t + dt/2)`; at the start (and a restart) the velocity is `v(t)`. With a wall motion, all
//! wall velocities come from the function (`Simulation::set_wall_velocity` is refused).
//!
//! # Types
//!
//! | DSL (host) | OpenCL C |
//! |---|---|
//! | `f32`, `f64` | `float`, `double` (`f64` needs an f64 spec) |
//! | `Real` (host: `f64`) | `real`: `float` or `double` per the spec's precision |
//! | `i32`, `u32`, `i64`, `u64`, `bool` | `int`, `uint`, `long`, `ulong`, `bool` |
//! | `Vec3`, `DVec3` (glam) | `float3`, `double3` |
//! | `Real3` (host: glam `DVec3`) | `real3` |
//!
//! The host twin computes `Real` in f64 in both precisions: in f32 programs the device agrees with
//! it to f32 rounding. The DSL keeps `Real`, `f32` and `f64` apart although the host would accept
//! `f64` for `Real`: mixing them is a compile error (convert with `as`).
//!
//! # The subset
//!
//! * `let x = e;`, `let mut x: T = e;`, `let x: T;`; shadowing is fine (renamed on the device).
//! * assignment `=` and compound assignment (`+=`, `-=`, `*=`, `/=`, `%=`, `&=`, `|=`, `^=`,
//!   `<<=`, `>>=`) to mutable variables and their vector components (`v.x = ..`).
//! * literals: integers (decimal, hex, binary, octal, suffixes `i32 u32 i64 u64`), floats
//!   (suffixes `f32 f64`), `true`/`false`. An unsuffixed literal takes the type its context
//!   expects (the `let` type, the other operand, the parameter), else `i32` or `Real` (on the
//!   host both are Rust's own fallbacks, `Real` being `f64`).
//! * operators: `+ - * / %` (numbers; vectors: `+ -` and `* /` elementwise or by their scalar,
//!   `scalar * vector`), `& | ^ << >> !` (integers; `!` on an integer is bitwise not), `== != <
//!   <= > >=` (scalars), `&& || !` (bool), unary `-`. Both operands have the same type (shift
//!   amounts: any integer type).
//! * casts `as` between the number types (and from `bool`). Float → integer saturates and maps
//!   NaN to 0, exactly like Rust (`convert_T_sat_rtz`).
//! * `if`/`else` (and `else if`) as a statement, as a `let` value and as the function's result,
//!   with statements in the branches; inside a larger expression only when the branches are plain
//!   expressions (a C `?:`).
//! * `for i in a..b` and `for i in a..=b` over integers (the type of `a`/`b`), `break`,
//!   `continue`, `return`; blocks `{ .. }`.
//! * vectors: `Real3::new(x, y, z)`, `Real3::splat(v)`, `Real3::ZERO`, `Real3::ONE` (also `Vec3`,
//!   `DVec3`), fields `.x .y .z`, methods `dot cross length length_squared normalize distance abs
//!   min max`.
//! * float methods: `sqrt sin cos tan asin acos atan exp exp2 ln log2 log10 abs floor ceil round
//!   trunc cbrt sinh cosh tanh recip min max powf atan2 hypot copysign powi(i32) mul_add(a, b)
//!   clamp(lo, hi)` (OpenCL's built-ins: correctly rounded where OpenCL says so, else within
//!   its ulp bounds); constants `f64::consts::{PI, TAU, E, FRAC_PI_2, SQRT_2, LN_2}` (and `f32`).
//! * integer methods: `wrapping_add wrapping_sub wrapping_mul` (plain C operators on unsigned
//!   types, computed unsigned for signed ones), `min max abs unsigned_abs count_ones
//!   leading_zeros`; the
//!   built-in `mul_hi(a: u64, b: u64) -> u64` (`dem::codegen::dsl::mul_hi`, the high half of
//!   the 128-bit product).
//! * calls of other DSL functions (`foo(a, b)` or `path::foo(a, b)`, found as `FOO_DEVICE` beside
//!   them). The macro cannot see the callee, so its result needs a type from the context
//!   (`let h: u64 = foo(x);`) and a literal argument needs a suffix or a cast; every call is
//!   checked at compile time against the callee's descriptor. No recursion.
//!
//! A DSL function sees its parameters, its own `let`s and literals only: a Rust `const` is not
//! visible to the device code, so write the value as a `let` (or, in a hash, a `#[spec]`
//! parameter).
//!
//! Everything else is a compile error with a span on the offending tokens: closures, `while`,
//! `loop`, `match`, references, pointers, macros, structs, tuples, arrays, indexing, strings,
//! items inside the function, generics, `self`, unknown methods and functions, type mismatches
//! the DSL can see, and signatures that do not fit the kind.
//!
//! Host twins get `#[allow]`s for the clippy lints whose suggestions leave the DSL
//! (`manual_range_contains`, `manual_rem_euclid`, `let_and_return`, `needless_return`). A refused
//! function is replaced by a stub with its signature (so callers still compile) and the error.
//!
//! Host and device may differ in these places only:
//! - arithmetic that overflows: the host panics in a debug build (write `wrapping_*` where
//!   wrapping is meant), the device wraps (unsigned) or is undefined (signed). Shifts by the
//!   type's width or more are likewise undefined on both;
//! - `normalize()` of a zero vector: NaN on the host (glam), zero on the device (OpenCL);
//! - `clamp` of a NaN: NaN on the host, the lower bound on the device (`fmin(fmax(..))`).
//!
//! Loops evaluate the end of their range once, as Rust does, and `a..=b` stops at `b` even when
//! `b` is the type's maximum. Local names that C would read as a macro (all capitals, such as
//! `INFINITY` or `M_PI`) or that contain `__` are renamed in the generated source.
//!
//! # Examples
//!
//! (Sketches, not doc tests: the compiled and tested versions are the built-in hashes in
//! `dem-codegen/src/builtin_hashes.dsl.rs` and the scenario `examples/custom_kernels.rs`, which
//! `tests/custom_kernels.rs` runs and compares with the device.)
//!
//! A hash, with a helper:
//!
//! ```ignore
//! use dem::codegen::dsl::{Real, Real3};
//!
//! #[dem::kernel]
//! fn spread(v: u64) -> u64 {
//!     let mut v = v & 0x3FF;
//!     v = (v | (v << 16)) & 0x030000FF;
//!     v = (v | (v << 8)) & 0x0300F00F;
//!     v = (v | (v << 4)) & 0x030C30C3;
//!     (v | (v << 2)) & 0x09249249
//! }
//!
//! #[dem::hash]
//! fn morton10(x: i64, y: i64, z: i64) -> u64 {
//!     let sx: u64 = spread(x as u64);
//!     let sy: u64 = spread(y as u64);
//!     let sz: u64 = spread(z as u64);
//!     sx | (sy << 1) | (sz << 2)
//! }
//! // SearchOptions::igm(HashFunction::Custom(MORTON10_DEVICE), TableSize::S2)
//! ```
//!
//! A body force (Stokes drag and buoyancy in a liquid):
//!
//! ```ignore
//! #[dem::body_force]
//! fn drag(position: Real3, velocity: Real3, mass: Real, radius: Real, time: Real) -> Real3 {
//!     let viscosity: Real = 1.0;
//!     let volume = 4.0 / 3.0 * std::f64::consts::PI as Real * radius * radius * radius;
//!     let buoyancy = Real3::new(0.0, 0.0, 1000.0 * volume * 9.81);
//!     buoyancy - velocity * (6.0 * std::f64::consts::PI as Real * viscosity * radius)
//! }
//! // SimulationOptions { body_force: Some(DRAG_DEVICE), .. }
//! ```
//!
//! A wall motion (wall 1 is a gate that slides up at 0.2 m/s from t = 0.1 s):
//!
//! ```ignore
//! #[dem::wall_motion]
//! fn gate(body: u32, time: Real) -> Real3 {
//!     if body == 1 && time > 0.1 {
//!         Real3::new(0.0, 0.0, 0.2)
//!     } else {
//!         Real3::ZERO
//!     }
//! }
//! // SimulationOptions { wall_motion: Some(GATE_DEVICE), .. }
//! ```
//!
//! # Paths
//!
//! The emitted code names the DSL's types and descriptors (crate `dem-dsl`) through a path,
//! `::dem::codegen::dsl` by default: the facade `dem`, which a scenario depends on. The one
//! argument every attribute takes, `crate = path`, sets another, as serde's `crate` attribute
//! does:
//!
//! ```ignore
//! #[dem_macros::hash(crate = ::dem_dsl)] // a crate that depends on dem-dsl, not on dem
//! fn plain(x: i64, y: i64, z: i64) -> u64 {
//!     (x as u64) ^ ((y as u64) << 1) ^ ((z as u64) << 2)
//! }
//! ```
//!
//! `::dem_codegen::dsl` names the same items (dem-codegen re-exports dem-dsl as its `dsl`).
//! dem-codegen itself does not depend on these macros: its build script translates its built-in
//! hashes with `dem_dsl::expand_file` and `crate = crate::dsl`.
//!
//! # The translator
//!
//! This crate is a thin wrapper: each attribute calls `dem_dsl::expand` and turns a refusal into
//! `compile_error!` beside a stub of the function. The translator lives in `dem-dsl`: parse
//! (`syn` → the DSL's syntax tree, refusing what is outside the subset) → validate (the kind's
//! signature, types, names) → lower (OpenCL C) → emit (host twin, descriptor, call checks). Each
//! stage works on `proc_macro2` tokens and is unit-tested there without the compiler; the
//! compile-fail tests (`tests/ui/`) are here.

use dem_dsl::Kind;
use proc_macro::TokenStream;

/// Translates one annotated function with [`dem_dsl::expand`]: the host twin and its descriptor,
/// or the error and a stub of the function (its signature, a panicking body: the rest of the
/// crate still compiles and the DSL's message is the only error).
fn expand(kind: Kind, attr: TokenStream, item: TokenStream) -> TokenStream {
    let item = proc_macro2::TokenStream::from(item);
    match dem_dsl::expand(kind, attr.into(), item.clone()) {
        Ok(tokens) => tokens.into(),
        Err(e) => {
            let mut tokens = e.to_compile_error();
            tokens.extend(dem_dsl::stub(item));
            tokens.into()
        }
    }
}

/// A cell hash of the infinite grid method: `fn(x: i64, y: i64, z: i64) -> u64`, with optional
/// leading `#[spec]` integer parameters. Takes `crate = path` (see the crate docs).
#[proc_macro_attribute]
pub fn hash(attr: TokenStream, item: TokenStream) -> TokenStream {
    expand(Kind::Hash, attr, item)
}

/// An external force per particle:
/// `fn(position: Real3, velocity: Real3, mass: Real, radius: Real, time: Real) -> Real3`.
/// Takes `crate = path` (see the crate docs).
#[proc_macro_attribute]
pub fn body_force(attr: TokenStream, item: TokenStream) -> TokenStream {
    expand(Kind::BodyForce, attr, item)
}

/// Prescribed wall velocity: `fn(body: u32, time: Real) -> Real3`. Takes `crate = path` (see
/// the crate docs).
#[proc_macro_attribute]
pub fn wall_motion(attr: TokenStream, item: TokenStream) -> TokenStream {
    expand(Kind::WallMotion, attr, item)
}

/// A device helper function that other DSL functions call. Takes `crate = path` (see the crate
/// docs).
#[proc_macro_attribute]
pub fn kernel(attr: TokenStream, item: TokenStream) -> TokenStream {
    expand(Kind::Kernel, attr, item)
}
