//! The OpenCL runtime of dem.
//!
//! * [`Device`]: device choice (first GPU, else the CPU through PoCL; `DEM_DEVICE` overrides),
//!   an in-order profiling queue, the program cache (one build per spec) and the
//!   [`MemoryTracker`] through which every buffer is allocated.
//! * [`Positions`]: particle centres and radii on the device.
//! * [`ContactSearch`]: the IGM pipeline (hash and count, prefix sum into bucket starts,
//!   scatter, narrow phase) or the UGM baseline, producing per-particle contact lists with
//!   overflow detection.
//!
//! All `unsafe` OpenCL calls live in one private module, the launch layer.

mod checkpoint;
mod contact_search;
mod device;
mod dsl_probe;
mod error;
mod hash_probe;
mod impact;
mod io;
mod launch;
mod materials;
mod memory;
mod plan;
mod positions;
mod real;
mod scene;
mod solver;
mod vtk;
mod walls;

pub use checkpoint::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION, Checkpoint};
pub use contact_search::{
    ContactLists, ContactSearch, DEFAULT_BUCKET_CAPACITY, DEFAULT_CONTACT_CAPACITY,
    DEFAULT_WORK_GROUP_SIZE, IgmTables, KernelTime, KernelTimes, Method, SearchOptions, SearchPlan,
    SearchStats, uniform_wrap_for_box,
};
pub use dem_codegen::{Features, HashFunction, Precision, Spec, TableSize};
pub use device::{DEVICE_ENV, Device, DeviceInfo, list_devices};
pub use dsl_probe::{DslColumn, evaluate_dsl};
pub use error::{DemError, Result};
pub use hash_probe::device_buckets;
pub use impact::ImpactRecord;
pub use io::write_atomically;
pub use launch::{DeviceBuffer, SYNC_LAUNCH_ENV};
pub use materials::{
    HertzImpact, Material, PairConstants, damping_for_restitution, hertz_contact_time,
    rayleigh_time,
};
pub use memory::{BufferRecord, Category, MemoryPlan, MemoryReport, MemoryTracker};
pub use plan::SimulationPlan;
pub use positions::{MAX_PARTICLES, Positions, validate_particles};
pub use scene::{
    MIN_SPEED_BOUND, Particle, SPEED_BOUND_SAFETY, Scene, TimeStepPolicy, TimeStepReport,
    max_coordinate_over_radius,
};
pub use solver::{ParticleStates, Simulation, SimulationOptions};
pub use vtk::{VtkSeries, write_particles_vtp, write_walls_vtp};
pub use walls::{MAX_POLYGON_VERTICES, Wall, WallShape};
