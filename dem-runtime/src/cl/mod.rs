//! The OpenCL layer: device choice ([`device`]), typed buffers registered in the memory tracker
//! ([`buffer`], [`memory`], [`real`]), the program cache ([`programs`]) and the launch layer
//! ([`launch`]). The only `unsafe` code of the crate is in `buffer` and `launch`.

pub(crate) mod buffer;
pub(crate) mod device;
pub(crate) mod launch;
pub(crate) mod memory;
pub(crate) mod programs;
pub(crate) mod real;
