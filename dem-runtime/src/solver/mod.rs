//! The DEM time step on the device.
//!
//! Velocity Verlet (the form LIGGGHTS calls `nve/sphere`): with the forces `F(t)` of the last step,
//! `v += dt/2 F/m; x += dt v` (and `ω += dt/2 T/I`), then contact search and forces at the new
//! positions with the half-step velocities, then `v += dt/2 F/m`. It is second order for the
//! conservative (Hertz) part. Nothing is read back inside a step.
//!
//! [`options`]: what a simulation is built from; [`plan`]: its buffers, planned once and
//! allocated from the plan; [`build`]: [`Simulation::new`]; [`step`]: the time step;
//! [`restore`]: checkpoints; [`readback`]: the state read back.

pub(crate) mod buffers;
pub(crate) mod build;
pub(crate) mod options;
pub(crate) mod overwrite;
pub(crate) mod particle_set;
pub(crate) mod plan;
pub(crate) mod readback;
pub(crate) mod renumber;
pub(crate) mod reorder;
pub(crate) mod restore;
pub(crate) mod skin;
pub(crate) mod split_step;
pub(crate) mod springs;
pub(crate) mod step;
pub(crate) mod storage;

use dem_codegen::{Features, Precision, Spec};

use crate::cl::device::Device;
use crate::cl::launch::{DeclaredKernel, KernelTimes, Launcher};
use crate::cl::memory::MemoryReport;
use crate::error::Result;
use crate::model::scene::Scene;
use crate::model::time_step::TimeStepReport;
use crate::search::ContactSearch;
use crate::search::lists::SearchStats;
use crate::search::positions::Positions;
use buffers::SolverBuffers;

/// The solver's kernels (those of absent physics are not in the program).
struct Kernels {
    forces: DeclaredKernel,
    /// The forces of a set's particles (a split step: solver::split_step).
    forces_of_set: DeclaredKernel,
    /// The wall contacts added to the forces (walls).
    wall_forces: Option<DeclaredKernel>,
    /// The same for a set's particles (a split step).
    wall_forces_of_set: Option<DeclaredKernel>,
    kick_drift: DeclaredKernel,
    /// The last half kick of a step and the first half kick and drift of the next, fused.
    kick_kick_drift: DeclaredKernel,
    kick: DeclaredKernel,
    /// The wall lists' save and spring remap (walls with friction).
    remap_walls: Option<DeclaredKernel>,
    save_walls: Option<DeclaredKernel>,
    /// The contact lists' save, springs counted and remap (friction; solver::springs).
    save_contacts: Option<DeclaredKernel>,
    count_springs: Option<DeclaredKernel>,
    remap_springs: Option<DeclaredKernel>,
    mark_built: DeclaredKernel,
    end_rebuild: DeclaredKernel,
    count_contacts: DeclaredKernel,
    /// A particle set's rows (solver::particle_set).
    select_states: DeclaredKernel,
    scatter_states: DeclaredKernel,
    set_motion: DeclaredKernel,
    count_walls: Option<DeclaredKernel>,
    fill_walls: Option<DeclaredKernel>,
    move_walls: Option<DeclaredKernel>,
    /// The renumbering into cell order (a reorder interval above 0).
    reorder: Option<reorder::ReorderKernels>,
}

/// A scene on the device, advanced step by step.
pub struct Simulation {
    /// The scene without its particles: materials, walls, gravity (for checkpoints).
    frame: Scene,
    /// Time and step count the run (re)started from.
    time_origin: (f64, u64),
    device: Device,
    spec: Spec,
    n: u32,
    dt: f64,
    /// An adaptive skin's rule and window ([`options::AdaptiveSkin`]).
    adaptive_skin: Option<skin::SkinAdaptation>,
    /// The cell edge of the renumbering's order: the search's for the starting skin.
    order_cell: f64,
    max_overlap: f64,
    /// The speed guard's bound (m/s).
    max_speed: f64,
    time: f64,
    steps: u64,
    /// The step count at which the device's step counter (rebuild word 4) was zero.
    step_base: u64,
    /// The step that failed part-way, if one did ([`crate::DemError::IncompleteStep`]).
    incomplete: Option<u64>,
    /// The split step in progress ([`split_step`]), begun and not finished.
    split: Option<u64>,
    /// A number no other simulation of this process has: the particle sets and split steps
    /// made for this one are refused by the others.
    identity: u64,
    /// The state on the device (and the masses and inertias on the host).
    state: SolverBuffers,
    search: ContactSearch,
    kernels: Kernels,
    time_step: TimeStepReport,
    launcher: Launcher,
    kernel_times: KernelTimes,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("spec", &self.spec)
            .field("particles", &self.n)
            .field("time", &self.time)
            .field("steps", &self.steps)
            .finish()
    }
}

impl Simulation {
    fn set_speed_bound(&mut self, bound: f64) {
        self.max_speed = bound;
        self.search.set_speed_bound(bound);
    }

    /// The speed guard's bound in m/s ([`options::SimulationOptions::max_speed`]).
    pub fn speed_bound(&self) -> f64 {
        self.max_speed
    }

    /// The programs' spec (method, precision, features, capacities).
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// The physics present.
    pub fn features(&self) -> Features {
        self.spec.features
    }

    /// Simulated time in s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The time step and the scene's characteristic times.
    pub fn time_step(&self) -> &TimeStepReport {
        &self.time_step
    }

    /// The device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.n as usize
    }

    /// Time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Particle masses (host copy).
    pub fn masses(&self) -> &[f64] {
        &self.state.masses
    }

    /// Memory of every buffer alive on the device.
    pub fn memory_report(&self) -> MemoryReport {
        self.device.memory_report()
    }

    /// Positions and radii on the device (for running other contact searches on the same state),
    /// in the order of the device's slots: the particles are renumbered into cell order every
    /// [`options::SimulationOptions::reorder_interval`] steps ([`Simulation::state`] is in id
    /// order).
    pub fn positions(&self) -> &Positions {
        &self.state.positions
    }

    fn precision(&self) -> Precision {
        self.spec.precision
    }

    /// Records the device time of every kernel of a step from now on: the contact search's and
    /// the solver's (see [`Simulation::kernel_times`]).
    pub fn set_profiling(&mut self, on: bool) {
        self.launcher.set_profiling(on);
        self.search.set_profiling(on);
    }

    /// Device time per kernel of every launch since profiling was switched on, the contact
    /// search's kernels included (waits for the queue). Accumulates across calls.
    ///
    /// # Errors
    /// A queue or profiling-query failure.
    pub fn kernel_times(&mut self) -> Result<KernelTimes> {
        self.launcher.collect(&mut self.kernel_times)?;
        let mut all = self.kernel_times.clone();
        all.extend(self.search.kernel_times()?.iter().map(|(k, v)| (*k, *v)));
        Ok(all)
    }

    /// Reads the guards of the last step: contact, wall-contact and bucket overflows. When the
    /// compact lists outgrew their storage in a rebuild since the last check (the run froze on
    /// the device), grows it and runs the steps from the frozen one again first.
    ///
    /// # Errors
    /// The overflow's typed error; a storage that cannot grow on the device;
    /// [`crate::DemError::InvalidInput`] while a split step is in progress (check after
    /// [`Simulation::finish_split_step`]).
    pub fn check(&mut self) -> Result<()> {
        self.refuse_during_split("check")?;
        self.settle_frozen_steps()?;
        let checked = self.check_guards();
        if checked.is_err() {
            // The guards are raised at rebuilds: the next step rebuilds, so that a run continued
            // after the error meets it again rather than stepping on truncated lists.
            let mut word = self.device.read(&self.state.skin_state)?;
            word[crate::search::plan::rebuild_word::DUE] = 1;
            self.device.write(&mut self.state.skin_state, &word)?;
        }
        checked?;
        self.adapt_skin()
    }

    /// The skin lists' totals of their last rebuild: list entries (pairs within the skin, both
    /// sides) and candidates tested (read back: a diagnostic; the contacts themselves:
    /// [`Simulation::contact_counts`]).
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn search_stats(&self) -> Result<SearchStats> {
        self.require_settled()?;
        self.search.stats()
    }
}
