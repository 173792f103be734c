//! The OpenCL runtime of dem.
//!
//! The crate is layered; each layer uses only those above it in this list (`error` and
//! `model::time_step`, the time-step report a refused time step carries, use nothing of the
//! crate but each other):
//!
//! * `error`: [`DemError`] and [`Limit`], the typed errors of every layer.
//! * `model` (host only): [`Particle`], [`Material`], [`Wall`], [`Scene`] and its time-step
//!   report: what is simulated, validated, with the physics it needs.
//! * `cl`: the OpenCL layer: [`Device`] (choice, queue, program cache), tracked buffers
//!   ([`MemoryTracker`], [`MemoryPlan`]) and the launch layer, the only `unsafe` code, which
//!   creates kernels from their declarations in dem-codegen and checks every argument list.
//! * `search`: the contact search, [`ContactSearch`]: IGM (hash and count, prefix sum into
//!   bucket starts, scatter, narrow phase) or the UGM baseline, producing per-particle contact
//!   lists with overflow detection; its plan ([`SearchPlan`]), lists and guards.
//! * `io`: checkpoints ([`Checkpoint`]) and ParaView output ([`VtkSeries`]).
//! * `solver`: [`Simulation`], the DEM time step: options, the plan every buffer is allocated
//!   from ([`SimulationPlan`]), building, stepping, restoring and reading back.
//! * [`probe`]: test and probe helpers (device runs of hashes and DSL functions, impacts).
//!
//! Scenario code needs little more than [`prelude`].

mod cl;
mod error;
mod io;
mod model;
pub mod probe;
mod search;
mod solver;

/// What a scenario writer uses: the scene, the options, the simulation and its output.
pub mod prelude {
    pub use crate::{
        Checkpoint, DemError, Device, HashFunction, Material, Particle, Precision, Result, Scene,
        SearchOptions, Simulation, SimulationOptions, TableSize, TimeStepPolicy, VtkSeries, Wall,
    };
}

/// Fault injection for tests: failing allocations and launches, poisoned fresh buffers (cargo
/// feature `fault-injection`, off by default).
#[cfg(feature = "fault-injection")]
pub mod fault {
    pub use crate::cl::fault::{
        CL_MEM_OBJECT_ALLOCATION_FAILURE, CL_OUT_OF_RESOURCES, allocations, clear, fail_allocation,
        fail_launch, launches, poison_fresh_buffers,
    };
}

pub use cl::buffer::DeviceBuffer;
pub use cl::device::{DEVICE_ENV, Device, DeviceInfo, list_devices};
pub use cl::launch::{KernelTime, KernelTimes, SYNC_LAUNCH_ENV};
pub use cl::memory::{BufferRecord, Category, MemoryPlan, MemoryReport, MemoryTracker};
pub use dem_codegen::{Features, HashFunction, MAX_CONTACT_CAPACITY, Precision, Spec, TableSize};
pub use error::{DemError, Limit, Result};
pub use io::atomic::write_atomically;
pub use io::checkpoint::{CHECKPOINT_MAGIC, CHECKPOINT_VERSION, Checkpoint, SearchRecord};
pub use io::pieces::{ParticlePiece, PieceContact};
pub use io::vtk::{
    VtkSeries, farthest_and_smallest, points_need_float64, write_particles_piece,
    write_particles_vtp, write_walls_vtp,
};
pub use model::host_memory::{HostMemory, MEMINFO_PATH};
pub use model::materials::{
    HertzImpact, Material, PairConstants, damping_for_restitution, hertz_contact_time,
    rayleigh_time,
};
pub use model::particles::{MAX_PARTICLES, Particle, ParticleStates, validate_particles};
pub use model::scene::{
    DEFAULT_SKIN_OVER_RADIUS, MIN_SKIN_OVER_RADIUS, MIN_SPEED_BOUND, SPEED_BOUND_SAFETY, Scene,
    max_coordinate_over_radius,
};
pub use model::time_step::{TimeStepPolicy, TimeStepReport};
pub use model::walls::{MAX_POLYGON_VERTICES, Wall, WallShape};
pub use search::ContactSearch;
pub use search::igm::IgmTables;
pub use search::lists::{ContactLists, SearchStats};
pub use search::options::{
    DEFAULT_BUCKET_CAPACITY, DEFAULT_CONTACT_CAPACITY, DEFAULT_WORK_GROUP_SIZE, Method,
    SearchOptions, uniform_wrap_for_box,
};
pub use search::plan::{MAX_LIST_ENTRIES, SearchPlan};
pub use search::positions::Positions;
pub use solver::Simulation;
pub use solver::options::{
    AdaptiveSkin, DEFAULT_REBUILD_INTERVAL, DEFAULT_REORDER_INTERVAL, PLANNED_ENTRIES_PER_PARTICLE,
    PLANNED_WALL_ENTRIES_PER_PARTICLE, SKIN_CAPACITY_SHARE, SKIN_DEAD_BAND, SimulationOptions,
    skin_room,
};
pub use solver::overwrite::ParticleOverwrite;
pub use solver::particle_set::{ParticleForces, ParticleSet, ParticleSlots};
pub use solver::plan::SimulationPlan;
pub use solver::readback::ContactCounts;
pub use solver::split_step::{AllForces, FirstForces, ForceSplit};
