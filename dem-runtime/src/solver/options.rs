//! How a simulation is built, besides its scene.

use dem_codegen::dsl::DeviceFunction;

use crate::error::{DemError, Limit, Result};
use crate::model::time_step::TimeStepPolicy;
use crate::search::options::SearchOptions;
#[cfg(doc)]
use crate::{model::scene::Scene, solver::Simulation};

/// List entries per particle a simulation's compact lists start with by default
/// ([`SimulationOptions::list_entries_per_particle`]): about what a settled bed lists with the
/// default skin (6 to 7 measured, docs/benchmarks.md) and a quarter more. The storage grows when
/// the lists need more ([`Simulation::list_storage`]).
pub const PLANNED_ENTRIES_PER_PARTICLE: f64 = 8.0;

/// Wall candidates per particle a simulation's compact wall lists start with by default
/// ([`SimulationOptions::wall_entries_per_particle`]): a settled hopper fill has 0.02 to 0.4
/// wall contacts per particle (docs/benchmarks.md); the storage grows when a rebuild needs more.
pub const PLANNED_WALL_ENTRIES_PER_PARTICLE: f64 = 1.0;

/// Steps between two renumberings of the particles into cell order by default
/// ([`SimulationOptions::reorder_interval`]). A renumbering costs about a step with a rebuild
/// (a counting sort and a gather of every per-particle array), so every 1000 steps it adds about
/// 0.1 % while the order it makes lasts: in that time the fastest paper scene, the avalanche,
/// moves its grains a few diameters.
pub const DEFAULT_REORDER_INTERVAL: u64 = 1000;

/// How a simulation is built, besides its scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationOptions {
    /// Contact search, precision, capacities and work-group size.
    pub search: SearchOptions,
    /// Time step in s.
    pub dt: f64,
    /// Refuse or warn when `dt` breaks the limits below.
    pub time_step_policy: TimeStepPolicy,
    /// Largest `dt` as a fraction of the Rayleigh time (practice: 0.1 – 0.4).
    pub max_rayleigh_fraction: f64,
    /// Fewest steps per Hertz contact duration.
    pub min_steps_per_contact: f64,
    /// Characteristic impact speed for the contact duration (default: from the scene).
    pub impact_speed: Option<f64>,
    /// Largest overlap, as a fraction of the smaller radius of a contact, before the run is
    /// stopped as unstable ([`DemError::Unstable`]). The default, 1.0, catches runs that have
    /// blown up; physical overlaps of very soft materials can pass 0.5 (the paper's avalanche
    /// material, E = 9.33 MPa, reaches about 0.52 where the flow hits the dam).
    pub max_overlap: f64,
    /// A `#[dem::body_force]` function added to every particle's force, besides gravity and
    /// contacts (default: none, and no code for it). The DSL functions belong to the options, not
    /// the scene: they are code, and a restart takes them from its options.
    pub body_force: Option<&'static DeviceFunction>,
    /// A `#[dem::wall_motion]` function giving each wall body's velocity over time (default:
    /// none: the walls' constant velocities, changed by [`Simulation::set_wall_velocity`]).
    /// Needs walls.
    pub wall_motion: Option<&'static DeviceFunction>,
    /// Largest particle speed in m/s before the run is stopped as unstable (the energy guard,
    /// [`DemError::Unstable`]); `None`: [`Scene::speed_bound`] of the scene with the measured
    /// initial overlaps (after a restart, those of the restored state, measured the same way),
    /// or no bound when a DSL body force or wall motion is set (the scene's
    /// energy says nothing of the speeds they give: set a bound yourself there);
    /// `Some(f64::INFINITY)` turns the guard off.
    pub max_speed: Option<f64>,
    /// Largest overlap at time 0 (particle–particle, as a fraction of the smaller radius, and
    /// particle–wall, of the radius) that [`Simulation::new`] accepts; beyond it the scene is
    /// refused with [`DemError::InitialOverlap`] (default 0.05). A restart from a checkpoint is
    /// not checked: its overlaps belong to the state. It does not enter the speed bound either,
    /// which takes the measured overlaps, so `f64::INFINITY` (no check) keeps the speed guard.
    pub max_initial_overlap: f64,
    /// Largest `|coordinate| / radius` of a particle at time 0; `None`: the precision's limit,
    /// [`crate::max_coordinate_over_radius`] (docs/stability.md). Farther out the precision
    /// cannot resolve the contacts and the scene is refused.
    pub max_coordinate_over_radius: Option<f64>,
    /// List entries per particle the compact contact lists' storage starts with (default
    /// [`PLANNED_ENTRIES_PER_PARTICLE`], about what a settled bed lists with the default skin,
    /// with headroom). The storage grows when a rebuild needs more, so this only sets the
    /// starting size (and the plan's estimate, [`crate::SimulationPlan::bytes_per_particle`]).
    pub list_entries_per_particle: f64,
    /// Wall candidates per particle the compact wall lists' storage starts with (default
    /// [`PLANNED_WALL_ENTRIES_PER_PARTICLE`]); grown as the contact lists' is.
    pub wall_entries_per_particle: f64,
    /// Renumber the particles into cell order (spatial order, for coalesced gathers of the
    /// partners' state on a GPU) at every step whose number is a multiple of this (default
    /// [`DEFAULT_REORDER_INTERVAL`]); 0: never, and no buffers for it (about 17.5 bytes per
    /// particle; each slot's particle id, 4 bytes, stays).
    /// The ids users see stay those of the scene; sums over a particle's contacts run in the
    /// order of the slots, so runs with different intervals agree to rounding, not bit for bit.
    pub reorder_interval: u64,
}

impl SimulationOptions {
    /// Options with time step `dt`, refusing more than 40 % of the Rayleigh time or fewer than
    /// 10 steps per contact.
    pub fn new(search: SearchOptions, dt: f64) -> Self {
        SimulationOptions {
            search,
            dt,
            time_step_policy: TimeStepPolicy::Refuse,
            max_rayleigh_fraction: 0.4,
            min_steps_per_contact: 10.0,
            impact_speed: None,
            max_overlap: 1.0,
            body_force: None,
            wall_motion: None,
            max_speed: None,
            max_initial_overlap: 0.05,
            max_coordinate_over_radius: None,
            list_entries_per_particle: PLANNED_ENTRIES_PER_PARTICLE,
            wall_entries_per_particle: PLANNED_WALL_ENTRIES_PER_PARTICLE,
            reorder_interval: DEFAULT_REORDER_INTERVAL,
        }
    }
}

impl SimulationOptions {
    /// The options' own limits (the time step's against the scene are checked by the simulation).
    pub(crate) fn check_limits(&self) -> Result<()> {
        let options = self;
        for (field, value) in [
            ("max_initial_overlap", options.max_initial_overlap),
            ("max_speed", options.max_speed.unwrap_or(1.0)),
        ] {
            if value.is_nan() || value < 0.0 {
                return Err(DemError::InvalidInput {
                    field: field.into(),
                    value: value.to_string(),
                    limit: "must be >= 0 (infinite turns the guard off)".into(),
                });
            }
        }
        if !(options.max_overlap > 0.0 && options.max_overlap.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "max_overlap".into(),
                value: options.max_overlap.to_string(),
                // A fraction of the radius.
                limit: Limit::Positive,
            });
        }
        for (field, value) in [
            (
                "list_entries_per_particle",
                options.list_entries_per_particle,
            ),
            (
                "wall_entries_per_particle",
                options.wall_entries_per_particle,
            ),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(DemError::InvalidInput {
                    field: field.into(),
                    value: value.to_string(),
                    limit: Limit::Positive,
                });
            }
        }
        if !(options.dt > 0.0 && options.dt.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "dt".into(),
                value: options.dt.to_string(),
                limit: Limit::Positive,
            });
        }
        Ok(())
    }
}

/// The speed guard's bound: the options' own, else none with DSL forces or wall motions (whose
/// speeds the scene cannot bound), else the scene's (`scene_bound`).
pub(crate) fn default_speed_bound(
    options: &SimulationOptions,
    scene_bound: impl FnOnce() -> f64,
) -> f64 {
    match options.max_speed {
        Some(bound) => bound,
        None if options.body_force.is_some() || options.wall_motion.is_some() => f64::INFINITY,
        None => scene_bound(),
    }
}
