//! The model on the host: particles, materials, walls and the scene, validated, with the physics
//! they need, and the host memory large allocations are checked against. Nothing here touches a
//! device.

pub(crate) mod host_memory;
pub(crate) mod materials;
pub(crate) mod particles;
pub(crate) mod scene;
pub(crate) mod time_step;
pub(crate) mod walls;
