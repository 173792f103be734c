//! Code generation for dem: the [`Spec`] of a program and its rendering to OpenCL C, and the
//! runtime side of the kernel DSL ([`dsl`]: crate `dem-dsl`, re-exported, what `#[dem::hash]` and
//! the other macros emit).
//!
//! The built-in cell hashes are written in the kernel DSL (`src/builtin_hashes.dsl.rs`). This
//! crate does not depend on the macros of `dem-macros`: its build script translates that file
//! with `dem_dsl::expand_file` (as the macros would, with `crate = crate::dsl`) into `$OUT_DIR`,
//! and `hash.rs` includes the host twins and the `*_DEVICE` descriptors. The unit tests' DSL
//! functions (`src/test_functions.dsl.rs`) are translated the same way.
//!
//! The host ↔ device contract is declared here once: [`kernels`] lists every pipeline kernel
//! with its parameters (the templates render the signatures from it, the runtime builds and
//! checks each launch's arguments from it), and [`Guard`] / [`UnstableKind`] the guard words and
//! the stability guard's kind bits (rendered as the `GUARD_*` and `UNSTABLE_*` defines, decoded
//! by the runtime into its typed errors).
//!
//! This crate has no OpenCL dependency. It renders the askama templates in the workspace's
//! `templates/` folder; every compile-time choice (hash function, table size, precision,
//! work-group size, capacities) becomes a literal or a typedef in the source, so the device code
//! has no run-time branch on any of them.
//!
//! ```
//! use dem_codegen::{HashFunction, Precision, SearchMethod, Spec, Features, render_contact_search};
//! let spec = Spec {
//!     method: SearchMethod::Igm { hash: HashFunction::Morton, table_size: 4096 },
//!     precision: Precision::F64,
//!     features: Features::default(),
//!     work_group_size: 64,
//!     contact_capacity: 16,
//!     wall_contact_capacity: 8,
//! };
//! let source = render_contact_search(&spec).unwrap();
//! assert!(source.contains("& 4095UL")); // power-of-two table: a mask, not a modulo
//! ```

pub mod dsl;
mod error;
mod guards;
mod hash;
pub mod kernels;
pub mod rebuild_word;
mod render;
mod spec;

pub use error::SpecError;
pub use guards::{GUARD_WORDS, Guard, UnstableKind, cleared_guards};
pub use hash::{
    AXIS_BITS, CARTER_WEGMAN_A, CARTER_WEGMAN_B, CARTER_WEGMAN_P, HashFunction, MAX_UNIFORM_WRAP,
    MOD_MERSENNE61_DEVICE, MORTON_DEVICE, MORTON_SPREAD_DEVICE, PACKED_CELL_KEY_DEVICE,
    TESCHNER_PRIMES, UNIFORM_DEVICE, UNIVERSAL_CARTER_WEGMAN_DEVICE, UNIVERSAL_TESCHNER_DEVICE,
    cell_coord, cell_coord_f32, mod_mersenne61, morton, morton_spread, packed_cell_key, packed_key,
    uniform, universal_carter_wegman, universal_teschner,
};
pub use render::{
    SCAN_ITEMS, render_contact_search, render_dsl_probe, render_hash_probe, render_solver,
    scan_local_memory_bytes,
};
pub use spec::{
    Features, MAX_BUCKET_CAPACITY, MAX_CONTACT_CAPACITY, MAX_TABLE_SIZE, MAX_WORK_GROUP_SIZE,
    MIN_WORK_GROUP_SIZE, Precision, SearchMethod, SolverSpec, Spec, TableSize,
};

/// The unit tests' DSL functions (`test_functions.dsl.rs`, translated by the build script).
#[cfg(test)]
mod test_functions {
    use crate::dsl::{Real, Real3};
    include!(concat!(env!("OUT_DIR"), "/test_functions.rs"));
}
