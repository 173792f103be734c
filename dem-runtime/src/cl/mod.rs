//! The OpenCL layer: device choice ([`device`]), typed buffers registered in the memory tracker
//! ([`buffer`], [`memory`], [`real`]), the program cache ([`programs`]) and the launch layer
//! ([`launch`]). The only `unsafe` code of the crate is in `buffer` and `launch`. With the
//! `fault-injection` feature, `fault` makes them fail allocations and launches on demand.

pub(crate) mod buffer;
pub(crate) mod device;
#[cfg(feature = "fault-injection")]
pub(crate) mod fault;
pub(crate) mod launch;
pub(crate) mod memory;
pub(crate) mod programs;
pub(crate) mod real;
