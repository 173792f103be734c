//! A simulation over ranks: each rank steps the particles of its region and its ghosts, and
//! in every step overwrites its ghosts' forces and torques with their owners' before the last
//! half kick, so that the ghosts' kicks and drifts repeat their owners' arithmetic bit for bit
//! (docs/design-distributed.md; the whole states are overwritten after an evaluation of its own).
//!
//! The local particles are kept in the order of their global ids, owned and ghosts interleaved,
//! so that every particle sums its contacts in the order the single-rank run does: a run over
//! ranks is the single-rank run without renumbering, bit for bit.
//!
//! The ghost layer chosen at a migration holds every particle within the contact reach (largest
//! diameter plus the skin) of the rank's region; it stays complete while no particle has moved
//! half the skin since. At the end of each step the ranks reduce the largest displacement since the
//! last migration and the largest speed; when the next step could pass half the skin, every
//! rank migrates (`src/distributed/migration.rs`): particles go to the owners of their
//! positions with their springs and wall contacts, the ghosts are chosen again, and the regions
//! are rebalanced by count when the largest rank holds more than the mean by
//! [`RankSimulation::max_imbalance`]. A step that did pass half the skin (faster than the margin
//! foresaw) ends the run with [`DistributedError::GhostLayerOutrun`], its state unused.

use dem_runtime::{
    AllForces, DemError, Device, ForceSplit, Particle, ParticleForces, ParticleSet, Scene,
    Simulation, SimulationOptions,
};

use crate::distributed::collective::Collective;
use crate::distributed::decomposition::Decomposition;
use crate::distributed::exchange::{Record, ghosts, migrate};
use crate::distributed::migration::Distributed;

/// The default bound on the imbalance ([`RankSimulation::max_imbalance`]).
pub const DEFAULT_MAX_IMBALANCE: f64 = 0.1;

/// Errors of a simulation over ranks.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DistributedError {
    /// This rank's simulation failed.
    #[error(transparent)]
    Dem(#[from] DemError),
    /// Another rank's step failed (its own error is reported there); every rank stops.
    #[error(
        "step {step}: another rank failed (its error is reported on that rank); every rank stopped"
    )]
    OtherRankFailed {
        /// The step that failed.
        step: u64,
    },
    /// A particle moved half the skin or more since the last migration within one step, faster
    /// than the margin the ranks keep foresaw: the ghost layers may have missed a contact, so
    /// this step's state is not the run's. A larger skin (`SearchOptions::skin`) keeps more margin.
    #[error(
        "step {step}: a particle moved {displacement:.3e} m since the last migration, not below \
         half the skin ({limit:.3e} m): the ghost layers may have missed a contact; set a larger \
         skin"
    )]
    GhostLayerOutrun {
        /// The step.
        step: u64,
        /// The largest displacement since the last migration, m.
        displacement: f64,
        /// Half the skin, m.
        limit: f64,
    },
}

/// One rank's part of a simulation over ranks.
pub struct RankSimulation {
    pub(crate) device: Device,
    pub(crate) sim: Simulation,
    /// The local simulations' options: the skin fixed, no renumbering, the speed bound of all
    /// ranks.
    pub(crate) options: SimulationOptions,
    pub(crate) decomposition: Decomposition,
    /// The ghosts' reach: the largest diameter plus the skin, m.
    pub(crate) reach: f64,
    pub(crate) skin: f64,
    /// The magnitude of gravity, m/s² (for the margin of the next step).
    pub(crate) gravity: f64,
    /// Global ids of the local particles, ascending.
    pub(crate) ids: Vec<u64>,
    /// Local ids of the owned particles, ascending.
    pub(crate) owned: Vec<usize>,
    /// Local ids of the ghosts, ascending.
    pub(crate) ghosts: Vec<usize>,
    /// For each rank: the rows of `sets.boundary` of the particles that are its ghosts.
    pub(crate) send: Vec<Vec<usize>>,
    /// The device rows of the exchange in every step.
    pub(crate) sets: ExchangeSets,
    pub(crate) max_imbalance: f64,
    pub(crate) migrations: u64,
    pub(crate) rebalances: u64,
}

impl std::fmt::Debug for RankSimulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RankSimulation")
            .field("owned", &self.owned.len())
            .field("ghosts", &self.ghosts.len())
            .field("migrations", &self.migrations)
            .finish()
    }
}

/// Every rank's outcome of a collective phase whose `result` is this rank's: this rank's error,
/// [`DistributedError::OtherRankFailed`] where only another rank failed, or the value. Collective.
pub(crate) fn agree<T>(
    comm: &impl Collective,
    step: u64,
    result: Result<T, DemError>,
) -> Result<T, DistributedError> {
    if comm.any(result.is_err()) {
        return Err(match result {
            Err(e) => e.into(),
            Ok(_) => DistributedError::OtherRankFailed { step },
        });
    }
    result.map_err(Into::into)
}

/// The skin of every rank's lists (`options.search.skin`, or the scene's default for the
/// smallest radius of all ranks) and the ghosts' reach (the largest diameter plus the skin), from
/// this rank's particles' `radii`. Collective.
pub(crate) fn skin_and_reach(
    radii: impl Iterator<Item = f64> + Clone,
    options: &SimulationOptions,
    comm: &impl Collective,
) -> (f64, f64) {
    let mut extremes = [
        radii.clone().fold(0.0, f64::max),
        -radii.fold(f64::INFINITY, f64::min),
    ];
    comm.max_f64(&mut extremes);
    let (max_radius, min_radius) = (extremes[0], -extremes[1]);
    let skin = options
        .search
        .skin
        .unwrap_or(dem_runtime::DEFAULT_SKIN_OVER_RADIUS * min_radius);
    (skin, 2.0 * max_radius + skin)
}

/// The local simulations' options over ranks: `options` with the skin fixed (no adaptive skin:
/// the ghost layers' margin is half of it) and no renumbering (the speed bound is set once the
/// ranks' simulations exist).
pub(crate) fn local_options(options: &SimulationOptions, skin: f64) -> SimulationOptions {
    let mut local = *options;
    local.search.skin = Some(skin);
    local.adaptive_skin = None;
    local.reorder_interval = 0;
    local
}

/// One speed bound on every rank: the user's, or the largest of the ranks' defaults.
/// Collective.
fn speed_bound(sim: &Simulation, options: &SimulationOptions, comm: &impl Collective) -> f64 {
    let mut bound = [sim.speed_bound()];
    comm.max_f64(&mut bound);
    options.max_speed.unwrap_or(bound[0])
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The particle sets a rank's exchange moves in every step, on the device.
pub(crate) struct ExchangeSets {
    /// The owned particles: their motion since the last migration (the set's origins).
    pub(crate) owned: ParticleSet,
    /// The owned particles that are some rank's ghosts: their states, read.
    pub(crate) boundary: ParticleSet,
    /// The ghosts: their owners' states, written.
    pub(crate) ghosts: ParticleSet,
    /// The boundary's forces first, then the others' (a step's split).
    pub(crate) split: ForceSplit,
}

/// Where a rank's local particles stand after a migration: owned or ghosts, which ranks hold
/// which owned particle as a ghost, and the exchange's sets.
pub(crate) struct Layout {
    owned: Vec<usize>,
    ghosts: Vec<usize>,
    send: Vec<Vec<usize>>,
    sets: ExchangeSets,
}

impl Layout {
    /// The layout of `part` (each local particle's role and centre, the simulation just made
    /// from them): the owned and ghost lists, the boundary particles and the ranks they are
    /// ghosts of, the sets (the owned particles' origins their centres now).
    ///
    /// # Errors
    /// A set's allocation or transfer failure.
    pub(crate) fn new(
        part: &Distributed,
        decomposition: &Decomposition,
        reach: f64,
        me: usize,
    ) -> Result<Layout, DemError> {
        let roles = &part.roles;
        let owned: Vec<usize> = (0..roles.len()).filter(|&i| roles[i]).collect();
        let ghosts: Vec<usize> = (0..roles.len()).filter(|&i| !roles[i]).collect();
        let mut send = vec![Vec::new(); decomposition.ranks()];
        let mut boundary = Vec::new();
        for &i in &owned {
            let ranks = decomposition.within_reach(part.centres[i], reach, me);
            if !ranks.is_empty() {
                for q in ranks {
                    send[q].push(boundary.len());
                }
                boundary.push(i);
            }
        }
        let sets = ExchangeSets {
            owned: part.sim.particle_set(&owned)?,
            boundary: part.sim.particle_set(&boundary)?,
            ghosts: part.sim.particle_set(&ghosts)?,
            split: part.sim.force_split(&boundary)?,
        };
        Ok(Layout {
            owned,
            ghosts,
            send,
            sets,
        })
    }
}

impl RankSimulation {
    /// This rank's part of the simulation of `scene` with `options`. Every rank passes the same
    /// materials, walls and gravity; `scene.particles` are this rank's share of the particles
    /// (any split: all on rank 0 and none elsewhere is the usual), numbered after those of the
    /// lower ranks. The particles are decomposed over the ranks by count, migrated to their
    /// owners, and given ghosts within the contact reach (largest diameter plus the skin, which
    /// is the same on every rank: `options.search.skin`, or the scene's default for the
    /// smallest radius of all ranks). The local simulations do not renumber (the run over ranks
    /// is the single-rank run with `reorder_interval` 0, bit for bit). Collective.
    ///
    /// # Errors
    /// This rank's scene or simulation ([`DistributedError::Dem`]), or another rank's.
    pub fn new(
        device: &Device,
        scene: &Scene,
        options: &SimulationOptions,
        comm: &impl Collective,
    ) -> Result<RankSimulation, DistributedError> {
        let me = comm.rank();
        // Global ids: after the particles of the lower ranks.
        let count = (scene.particles.len() as u64).to_le_bytes().to_vec();
        let counts = comm.all_to_all(vec![count; comm.size()]);
        let first: u64 = counts[..me]
            .iter()
            .map(|b| {
                b.get(..8)
                    .map_or(0, |w| u64::from_le_bytes(w.try_into().unwrap_or([0; 8])))
            })
            .sum();
        let records: Vec<Record> = scene
            .particles
            .iter()
            .enumerate()
            .map(|(k, p)| Record {
                id: first + k as u64,
                material: p.material as u64,
                position: p.position,
                radius: p.radius,
                velocity: p.velocity,
                angular_velocity: p.angular_velocity,
            })
            .collect();
        let (skin, reach) = skin_and_reach(records.iter().map(|r| r.radius), options, comm);
        let positions: Vec<[f64; 3]> = records.iter().map(|r| r.position).collect();
        let decomposition = Decomposition::bisect(&positions, comm);
        let owned = migrate(&records, &decomposition, comm);
        let ghost_layer = ghosts(&owned, &decomposition, reach, comm);
        // The local particles in global order, owned and ghosts interleaved.
        let mut local: Vec<(Record, bool)> = owned
            .iter()
            .map(|r| (*r, true))
            .chain(ghost_layer.iter().map(|r| (*r, false)))
            .collect();
        local.sort_by_key(|(r, _)| r.id);
        let local_scene = Scene {
            particles: local
                .iter()
                .map(|(r, _)| Particle {
                    position: r.position,
                    velocity: r.velocity,
                    angular_velocity: r.angular_velocity,
                    radius: r.radius,
                    material: r.material as usize,
                })
                .collect(),
            ..scene.clone()
        };
        let sim = agree(
            comm,
            0,
            Simulation::new(device, &local_scene, &local_options(options, skin)),
        )?;
        let part = Distributed {
            sim,
            ids: local.iter().map(|(r, _)| r.id).collect(),
            roles: local.iter().map(|(_, owned)| *owned).collect(),
            centres: local.iter().map(|(r, _)| r.position).collect(),
        };
        let mut ranked = RankSimulation::from_part(
            comm,
            device,
            part,
            options,
            decomposition,
            (skin, reach),
            scene.gravity,
        )?;
        // The first evaluation's forces on the ghosts miss their contacts beyond the layer: the
        // owners' replace them before the first kick reads them. Every rank takes part in the
        // exchange whatever failed before it, and then all learn of it.
        ranked.sync_ghosts(comm, 0)?;
        Ok(ranked)
    }

    /// This rank's part of the run from its local simulation and particles (`part`), the
    /// user's `options`, the decomposition, the skin and reach, and gravity: the local options
    /// with one speed bound for all ranks, the layout of its particles. Collective.
    ///
    /// # Errors
    /// A rank's layout ([`Layout::new`]), or another rank's.
    pub(crate) fn from_part(
        comm: &impl Collective,
        device: &Device,
        part: Distributed,
        options: &SimulationOptions,
        decomposition: Decomposition,
        (skin, reach): (f64, f64),
        gravity: [f64; 3],
    ) -> Result<RankSimulation, DistributedError> {
        let mut local = local_options(options, skin);
        local.max_speed = Some(speed_bound(&part.sim, options, comm));
        let layout = Layout::new(&part, &decomposition, reach, comm.rank());
        let layout = agree(comm, part.sim.steps(), layout)?;
        Ok(RankSimulation {
            device: device.clone(),
            sim: part.sim,
            options: local,
            decomposition,
            reach,
            skin,
            gravity: norm(gravity),
            ids: part.ids,
            owned: layout.owned,
            ghosts: layout.ghosts,
            send: layout.send,
            sets: layout.sets,
            max_imbalance: DEFAULT_MAX_IMBALANCE,
            migrations: 0,
            rebalances: 0,
        })
    }

    /// Takes `layout` as this rank's (after a migration, with the simulation it was made for).
    pub(crate) fn apply(&mut self, layout: Layout) {
        self.owned = layout.owned;
        self.ghosts = layout.ghosts;
        self.send = layout.send;
        self.sets = layout.sets;
    }

    /// This rank's simulation: its local particles are the owned ones and the ghosts, in the
    /// order of their global ids ([`RankSimulation::global_ids`]).
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// The local ids of the particles this rank owns, ascending.
    pub fn owned(&self) -> &[usize] {
        &self.owned
    }

    /// The number of particles this rank owns.
    pub fn owned_count(&self) -> usize {
        self.owned.len()
    }

    /// The number of ghosts this rank holds.
    pub fn ghost_count(&self) -> usize {
        self.ghosts.len()
    }

    /// The global id of each local particle, ascending.
    pub fn global_ids(&self) -> &[u64] {
        &self.ids
    }

    /// How many migrations the ranks have made (the same on every rank).
    pub fn migrations(&self) -> u64 {
        self.migrations
    }

    /// How many of them rebalanced the regions (the same on every rank).
    pub fn rebalances(&self) -> u64 {
        self.rebalances
    }

    /// The regions now (the same on every rank).
    pub fn decomposition(&self) -> &Decomposition {
        &self.decomposition
    }

    /// The bound on the imbalance: at a migration the regions are bisected again by count when
    /// the largest rank owns more than `1 + bound` times the mean ([`DEFAULT_MAX_IMBALANCE`]).
    pub fn max_imbalance(&self) -> f64 {
        self.max_imbalance
    }

    /// Sets [`RankSimulation::max_imbalance`] (the same on every rank; `f64::INFINITY`: never
    /// rebalance).
    pub fn set_max_imbalance(&mut self, bound: f64) {
        self.max_imbalance = bound;
    }

    /// One step on every rank, the ghosts' forces from their owners inside it, and a migration
    /// when the next step could take a particle half the skin from where the last one left it.
    /// The step is split ([`Simulation::begin_split_step`]): the forces of the boundary
    /// particles (owned ones some rank holds as ghosts) first; their forces and torques are
    /// sent while the device computes the other particles'; the ghosts' forces that arrive are
    /// written before the step's last half kick, which then advances every ghost as its
    /// owner's kick does. Only forces travel: a ghost's position and velocities are its
    /// owner's already, since its kicks and drifts repeat the owner's arithmetic. Collective.
    ///
    /// # Errors
    /// This rank's step, guards or migration ([`DistributedError::Dem`]), another rank's
    /// ([`DistributedError::OtherRankFailed`]), or a step that outran the ghost layers
    /// ([`DistributedError::GhostLayerOutrun`]).
    pub fn step(&mut self, comm: &impl Collective) -> Result<(), DistributedError> {
        let step = self.sim.steps() + 1;
        let split = &self.sets.split;
        let begun = self.sim.begin_split_step(split).and_then(|begun| {
            let boundary = self.sim.read_set_forces(&self.sets.boundary)?;
            // The interior's forces, submitted before the boundary's travel.
            let forces = self.sim.continue_split_step(begun, split)?;
            Ok((boundary, forces))
        });
        let finished = match self.exchange(comm, begun) {
            Ok(Some((ghosts, forces))) => self.finish_step(&ghosts, forces).map(Some),
            other => other.map(|_| None),
        };
        let motion = agree(comm, step, finished.map_err(|e| self.named_globally(e)))?;
        // A rank failed before the exchange: its error is its own.
        let motion = motion.ok_or(DistributedError::OtherRankFailed { step })?;
        let mut largest = [motion.0, motion.1];
        comm.max_f64(&mut largest);
        let [displacement, speed] = largest;
        let limit = 0.5 * self.skin;
        if displacement >= limit {
            return Err(DistributedError::GhostLayerOutrun {
                step,
                displacement,
                limit,
            });
        }
        // The next drift moves a particle by about its speed times dt; twice that, and gravity's
        // gain, is the margin.
        let dt = self.sim.dt();
        if displacement + 2.0 * (speed + self.gravity * dt) * dt >= limit {
            self.migrate(comm, step)?;
        }
        Ok(())
    }

    /// The end of a step after the exchange: the ghosts' forces written, the last half kick,
    /// then the owned particles' motion since the last migration (the largest displacement and
    /// speed, measured on the device) and the guards.
    fn finish_step(
        &mut self,
        ghosts: &[ParticleForces],
        forces: AllForces,
    ) -> Result<(f64, f64), DemError> {
        self.sim.write_set_forces(&mut self.sets.ghosts, ghosts)?;
        self.sim.finish_split_step(forces)?;
        let motion = self.sim.set_motion(&mut self.sets.owned)?;
        self.sim.check()?;
        Ok(motion)
    }

    /// `error` with the particle it names (a local id) named by its global id.
    pub(crate) fn named_globally(&self, error: DemError) -> DemError {
        error.with_particle_renamed(|local| {
            self.ids
                .get(local as usize)
                .map_or(local, |&id| u32::try_from(id).unwrap_or(u32::MAX))
        })
    }
}
