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

/// Steps between rebuilds an adaptive skin aims for by default
/// ([`AdaptiveSkin::target_interval`]): a rebuild (contact search and spring remap) costs about
/// as much as three steps of forces on an H100 at the paper's sizes (docs/benchmarks.md), so at
/// ten steps between rebuilds they take a quarter of the time or less.
pub const DEFAULT_REBUILD_INTERVAL: u32 = 10;

/// A skin that follows the flow ([`SimulationOptions::adaptive_skin`]). A fast flow rebuilds
/// its lists every step or two with the default skin; this widens the skin (up to
/// [`AdaptiveSkin::max_skin`]) until the lists stand for about
/// [`AdaptiveSkin::target_interval`] steps, and narrows it again (down to the starting skin,
/// `search.skin` or the scene's default) when they stand much longer.
///
/// The skin is reconsidered at every [`Simulation::check`] (the end of every
/// [`Simulation::run`]) once `4 × target_interval` steps have passed since it was last
/// reconsidered, from the rebuilds counted since then: with `s` steps and `r` rebuilds, the interval `s / r`
/// below half the target widens the skin by `target / interval` (at most fourfold), beyond four
/// times the target narrows it by that ratio (at most by half). Either way the skin stays
/// within the room the contact capacity leaves ([`skin_room`], from the most partners one
/// particle listed at the window's rebuilds), and a skin past it narrows to it; never below the
/// starting skin. A changed skin takes effect at once: the next step rebuilds the lists with it.
///
/// The forces do not depend on which pairs beyond contact a list holds (each particle sums its
/// touching pairs in slot order; a listed pair apart carries no force and keeps no spring), so a
/// run with an adaptive skin is the run with a fixed one, bit for bit; only the rebuilds, the
/// listed pairs and the list storage differ. With the IGM the search's cells follow the current
/// skin (the largest diameter plus it); the UGM's grid is laid out for the largest skin, so each
/// of its rebuilds tests more candidates than with the starting skin alone, and so are the wall
/// elements' reach. A wider skin lists more pairs, and each costs the forces a gather: on an
/// H100 the f64 4.24 M avalanche ran 2.5 % slower with `up_to(2 × smallest radius)`, while
/// mixed precision and the 3.24 M avalanche ran faster (docs/benchmarks.md, session 16).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveSkin {
    /// The largest skin, m: at least the starting skin.
    pub max_skin: f64,
    /// The steps between rebuilds aimed for (at least 1; default
    /// [`DEFAULT_REBUILD_INTERVAL`]).
    pub target_interval: u32,
}

impl AdaptiveSkin {
    /// A skin of at most `max_skin` m aiming for [`DEFAULT_REBUILD_INTERVAL`] steps between
    /// rebuilds.
    pub fn up_to(max_skin: f64) -> AdaptiveSkin {
        AdaptiveSkin {
            max_skin,
            target_interval: DEFAULT_REBUILD_INTERVAL,
        }
    }

    /// The fewest steps a decision looks back on: `4 × target_interval`.
    pub fn window(&self) -> u64 {
        4 * u64::from(self.target_interval.max(1))
    }

    /// The skin for the next window after a window of `steps` steps with `rebuilds` rebuilds
    /// at `skin`, kept between `min_skin` and the largest (see [`AdaptiveSkin`]) and at most
    /// `room`, the widest skin the contact capacity holds (see [`skin_room`]; infinite when not
    /// known), unless `min_skin` itself is wider, and kept where it would change by at most
    /// [`SKIN_DEAD_BAND`]: `None` while the window is shorter than [`AdaptiveSkin::window`], else
    /// the skin, changed or not.
    pub fn next_skin(
        &self,
        skin: f64,
        min_skin: f64,
        steps: u64,
        rebuilds: u64,
        room: f64,
    ) -> Option<f64> {
        if steps < self.window() {
            return None;
        }
        let target = f64::from(self.target_interval.max(1));
        let interval = steps as f64 / rebuilds.max(1) as f64;
        let proposed = if interval < 0.5 * target {
            (skin * (target / interval).min(4.0)).min(self.max_skin)
        } else if interval > 4.0 * target {
            skin * (target / interval).max(0.5)
        } else {
            skin
        };
        let next = proposed.min(room).max(min_skin);
        // A change within SKIN_DEAD_BAND (the room moves a little with every window's most
        // crowded list) is not worth the rebuild it forces.
        Some(if (next - skin).abs() <= SKIN_DEAD_BAND * skin {
            skin
        } else {
            next
        })
    }
}

/// The relative change of the skin below which an adaptive skin keeps it (see
/// [`AdaptiveSkin::next_skin`]).
pub const SKIN_DEAD_BAND: f64 = 0.05;

/// The share of the contact capacity ([`SearchOptions::contact_capacity`](crate::SearchOptions))
/// that an adaptive skin lets the most crowded particle's list fill, leaving the rest for the
/// flow to pack closer before the lists are rebuilt with a narrower skin.
pub const SKIN_CAPACITY_SHARE: f64 = 0.75;

/// The widest skin at which a list of `most` partners at `skin` stays within
/// [`SKIN_CAPACITY_SHARE`] of `capacity`, if the partners listed grow as the volume within reach
/// of the particle does: `most · ((reach + s) / (reach + skin))³` for a skin `s`, where `reach`
/// is the shortest sum of two radii (twice the smallest radius), the closest a listed pair's
/// centres are, whose lists grow fastest with the skin. Infinite for `most` 0 (nothing
/// measured). At rest the lists are what they are; a fast flow, whose lists are rebuilt every few
/// steps, is measured at every rebuild.
pub fn skin_room(capacity: u32, most: u32, skin: f64, reach: f64) -> f64 {
    if most == 0 {
        return f64::INFINITY;
    }
    let share = SKIN_CAPACITY_SHARE * f64::from(capacity) / f64::from(most);
    (reach + skin) * share.cbrt() - reach
}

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
    /// A skin that follows the flow, widened where the lists are rebuilt every few steps
    /// ([`AdaptiveSkin`]); `None` (the default): the skin stays `search.skin` (or the scene's
    /// default). Needs a skin above 0. Runs over ranks keep a fixed skin.
    pub adaptive_skin: Option<AdaptiveSkin>,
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
            adaptive_skin: None,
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
        if let Some(a) = options.adaptive_skin
            && a.target_interval == 0
        {
            return Err(DemError::InvalidInput {
                field: "adaptive_skin.target_interval".into(),
                value: "0".into(),
                limit: "must be at least 1 step".into(),
            });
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

#[cfg(test)]
mod tests {
    use super::{AdaptiveSkin, SKIN_CAPACITY_SHARE, skin_room};

    const ANY: f64 = f64::INFINITY;

    #[test]
    fn an_adaptive_skin_follows_the_rebuild_interval() {
        let rule = AdaptiveSkin {
            max_skin: 8.0,
            target_interval: 10,
        };
        // Too short a window: no decision.
        assert_eq!(rule.next_skin(1.0, 1.0, 39, 20, ANY), None);
        // A rebuild every 4 steps: 2.5 times wider.
        assert_eq!(rule.next_skin(1.0, 1.0, 40, 10, ANY), Some(2.5));
        // Every step: at most fourfold, and never past the largest skin.
        assert_eq!(rule.next_skin(1.0, 1.0, 40, 40, ANY), Some(4.0));
        assert_eq!(rule.next_skin(4.0, 1.0, 40, 40, ANY), Some(8.0));
        // Within half to four times the target: unchanged.
        assert_eq!(rule.next_skin(2.0, 1.0, 60, 12, ANY), Some(2.0));
        assert_eq!(rule.next_skin(2.0, 1.0, 400, 10, ANY), Some(2.0));
        // Far longer (or no rebuild at all): narrowed, at most by half, not below the start.
        assert_eq!(rule.next_skin(4.0, 1.0, 500, 10, ANY), Some(2.0));
        assert_eq!(rule.next_skin(1.5, 1.0, 500, 0, ANY), Some(1.0));
    }

    #[test]
    fn an_adaptive_skin_leaves_room_in_the_contact_capacity() {
        let rule = AdaptiveSkin {
            max_skin: 8.0,
            target_interval: 10,
        };
        // Widening stops at the room; a skin past the room narrows to it even in the band; the
        // starting skin stays the narrowest.
        assert_eq!(rule.next_skin(1.0, 1.0, 40, 40, 2.5), Some(2.5));
        assert_eq!(rule.next_skin(3.0, 1.0, 60, 12, 2.5), Some(2.5));
        assert_eq!(rule.next_skin(3.0, 1.0, 60, 12, 0.5), Some(1.0));
        // 12 partners at a skin of 1 with reach 2 in a capacity of 32: the volume within reach
        // may grow by 0.75 · 32 / 12 = 2, so reach + skin by 2^(1/3).
        let room = skin_room(32, 12, 1.0, 2.0);
        assert!((room - (3.0 * 2f64.cbrt() - 2.0)).abs() < 1e-12, "{room}");
        // At the room, the partners scaled with the volume fill the share exactly.
        let scaled = 12.0 * ((2.0 + room) / 3.0f64).powi(3);
        assert!(
            (scaled - SKIN_CAPACITY_SHARE * 32.0).abs() < 1e-9,
            "{scaled}"
        );
        // A change of 5 % or less is not made.
        assert_eq!(rule.next_skin(3.0, 1.0, 60, 12, 2.9), Some(3.0));
        assert_eq!(rule.next_skin(3.0, 1.0, 60, 12, 2.8), Some(2.8));
        // Crowded already: the room is below the skin.
        assert!(skin_room(32, 30, 1.0, 2.0) < 1.0);
        assert_eq!(skin_room(32, 0, 1.0, 2.0), f64::INFINITY);
    }
}
