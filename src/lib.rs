//! dem: a GPU discrete element method with memory-saving contact search by the infinite grid
//! method (IGM), in OpenCL.
//!
//! This facade re-exports the workspace crates:
//! * [`codegen`] (`dem-codegen`): the [`Spec`](codegen::Spec) of a program and its rendering to OpenCL C;
//! * [`runtime`] (`dem-runtime`): device choice, tracked buffers, the program cache and the
//!   contact-search pipeline;
//! * [`macros`] (`dem-macros`): procedural macros of the kernel DSL, also at the crate root:
//!   [`hash`], [`body_force`], [`wall_motion`], [`kernel`] (`#[dem::hash]`, ...; the DSL
//!   reference is in their crate's docs, the host types in [`codegen::dsl`]);
//! * [`scenarios`]: the paper's hopper fill, hopper discharge and avalanche, their run loop, and
//!   the command line of their examples;
//! * [`render`]: a small headless renderer of particles and walls to PNG;
//! * [`cli`]: how the scenario programs end (errors as messages, not backtraces);
//! * [`distributed`]: one simulation over many ranks (domain decomposition, migration, ghosts;
//!   MPI with the cargo feature `mpi`).

pub mod cli;
pub mod distributed;
pub mod render;
pub mod scenarios;

// The DSL macros name `::dem::codegen::dsl` in what they emit: that path works here too.
extern crate self as dem;

pub use dem_codegen as codegen;
pub use dem_macros as macros;
pub use dem_macros::{body_force, hash, kernel, wall_motion};
pub use dem_runtime as runtime;
