//! The kernel DSL's types and descriptors: crate `dem-dsl`, re-exported whole (the facade's
//! `dem::codegen::dsl`), for what `#[dem::hash]`, `#[dem::body_force]`, `#[dem::wall_motion]`
//! and `#[dem::kernel]` (crate `dem-macros`) emit and hand to the code generator.
//!
//! Each annotated function stays an ordinary Rust function (its *host twin*) and gets a companion
//! constant `<NAME>_DEVICE: &'static DeviceFunction` (the function's name in upper case) holding
//! its OpenCL C source, its OpenCL name, its kind, its signature and the DSL functions it calls.
//! The templates splice the source of a function and of everything it calls (callees first) into
//! the program and call it directly: which function runs is decided when the program is rendered,
//! never by a branch on the device.
//!
//! On the host, [`Real`] is `f64` and [`Real3`] is glam's `DVec3`; on the device they are the
//! prelude's `real` and `real3` (`float`/`double` per [`crate::Precision`]). The host twin is
//! therefore the f64 reference of the device code in both precisions. The DSL reference (the
//! subset of Rust, the types, the kinds, examples) is the documentation of `dem-macros`.

pub use dem_dsl::*;
