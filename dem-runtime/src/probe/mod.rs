//! Test and probe helpers: device runs of single pieces of the pipeline, compared with their host
//! twins in the tests and the benchmarks. Scenario code does not need them.
//!
//! * [`device_buckets`]: a hash function on the device over given cells.
//! * [`evaluate_dsl`]: a kernel-DSL function on the device over given inputs.
//! * [`record_impact`]: a single impact stepped and measured (the Chung & Ooi tests).

mod dsl;
mod hash;
mod impact;

pub use dsl::{DslColumn, evaluate_dsl};
pub use hash::device_buckets;
pub use impact::{ImpactRecord, record_impact};
