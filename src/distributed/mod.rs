//! One simulation over many ranks (issue 17): spatial domain decomposition, particle
//! migration, ghost layers, the contact search and the stepping over them.
//!
//! Each rank owns the particles of one region of space ([`Decomposition`]: recursive coordinate
//! bisection balanced by particle count; the outer regions reach to infinity, as the infinite
//! grid does) and holds as ghosts the particles of other ranks within the contact reach of its
//! region (largest diameter plus skin). The ranks talk through [`Collective`]: [`Serial`] is one
//! process and needs no MPI; `Mpi` (cargo feature `mpi`, off by default; Open MPI through the
//! `mpi` crate) is one rank per process under `mpirun`. Host staging throughout: OpenCL has no
//! GPU-aware MPI.
//!
//! Built so far: the decomposition, migration of particles to their owners, the ghost layer,
//! the contact pairs of a distributed set ([`contact_pairs`], equal to the single-rank search's:
//! `tests/mpi_contacts.rs`), and stepping over ranks ([`RankSimulation`]): ghosts overwritten
//! with their owners' forces in every step, particles migrating with their springs and wall
//! contacts before any could outrun a ghost layer, the regions rebalanced when the counts drift
//! apart. The run over ranks is the single-rank run with `reorder_interval` 0, bit for bit
//! (`tests/mpi_stepping.rs`; the MPI tests run under `mpirun -n 2` and `-n 4` in CI). Checkpoints:
//! [`RankSimulation::checkpoint`] gathers one ordinary checkpoint on rank 0, which one rank or
//! any number restart from ([`RankSimulation::from_checkpoint`]), bit for bit
//! (`tests/mpi_checkpoints.rs`). What a run reports: the owned particles
//! ([`RankSimulation::owned_particles`]), the contacts counted once over the ranks
//! ([`RankSimulation::contact_count`]) and the state gathered on rank 0
//! ([`RankSimulation::gathered_state`]), which the run loop over ranks
//! (`dem::scenarios::RankedRun`) writes as CSV totals, per-rank ParaView pieces and one
//! checkpoint. Every step is split ([`dem_runtime::ForceSplit`]): the boundary particles'
//! forces first, sent while the device computes the other particles' forces and reduces the
//! owned particles' motion, the ghosts' forces written before the last half kick. The exchange
//! moves only the rows of particle sets ([`dem_runtime::ParticleSet`]: the boundary read, the
//! ghosts written), and in a step only their forces and torques. Not yet built: an incremental migration
//! (docs/design-distributed.md).

mod checkpoint;
pub mod collective;
pub mod decomposition;
pub mod exchange;
mod ghost_exchange;
mod migration;
#[cfg(feature = "mpi")]
pub mod mpi;
mod output;
pub mod simulation;

pub use collective::{Collective, Serial};
pub use decomposition::{Decomposition, Region};
pub use exchange::{Record, contact_pairs, ghosts, migrate};
#[cfg(feature = "mpi")]
pub use mpi::Mpi;
pub use output::OwnedParticles;
pub use simulation::{DEFAULT_MAX_IMBALANCE, DistributedError, RankSimulation};
