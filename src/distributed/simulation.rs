//! A simulation over ranks: each rank steps the particles of its region and its ghosts, and
//! after every step overwrites its ghosts with their owners' states, so that the next step's
//! kick and drift of a ghost repeat its owner's arithmetic bit for bit (docs/design-distributed.md).
//!
//! Built for windows in which the ghost layers stay complete: the lists built at the start hold
//! every pair in reach until a particle has moved about half the skin, and the ghosts chosen
//! with the same reach stay valid as long. A rebuild of the lists on any rank therefore ends
//! the window ([`DistributedError::RebuildNeedsMigration`]) until migration is built. It is
//! found after the step that rebuilt, whose state may already miss a pair with a particle that
//! has come into reach: that step's state is not the single-rank run's. The local simulations
//! do not renumber (a renumbering forces a rebuild).

use dem_runtime::{
    DemError, Device, Particle, ParticleOverwrite, Scene, Simulation, SimulationOptions,
};

use crate::distributed::collective::Collective;
use crate::distributed::decomposition::Decomposition;
use crate::distributed::exchange::{Record, ghosts, migrate};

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
    /// The skin lists were rebuilt on some rank: particles may have entered another rank's
    /// reach, which needs the migration and new ghosts that are not built yet.
    #[error(
        "step {step}: the skin lists were rebuilt on some rank; stepping past a rebuild needs \
         migration over ranks, not built yet (docs/design-distributed.md)"
    )]
    RebuildNeedsMigration {
        /// The step after which the lists were rebuilt.
        step: u64,
    },
}

/// One rank's part of a simulation over ranks.
pub struct RankSimulation {
    sim: Simulation,
    /// Global ids of the local particles: the owned ones (sorted), then the ghosts (sorted).
    ids: Vec<u64>,
    owned: usize,
    /// For each rank: the local ids of the owned particles that are its ghosts.
    send: Vec<Vec<usize>>,
    rebuilds: u64,
}

impl std::fmt::Debug for RankSimulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RankSimulation")
            .field("owned", &self.owned)
            .field("ghosts", &(self.ids.len() - self.owned))
            .finish()
    }
}

/// Every rank's outcome of a collective phase whose `result` is this rank's: this rank's error,
/// [`DistributedError::OtherRankFailed`] where only another rank failed, or the value. Collective.
fn agree<T>(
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

/// Bytes of a ghost's state on the wire: its id and five vectors.
const STATE_BYTES: usize = 8 + 15 * 8;

impl RankSimulation {
    /// This rank's part of the simulation of `scene` with `options`. Every rank passes the same
    /// materials, walls and gravity; `scene.particles` are this rank's share of the particles
    /// (any split: all on rank 0 and none elsewhere is the usual), numbered after those of the
    /// lower ranks. The particles are decomposed over the ranks by count, migrated to their
    /// owners, and given ghosts within the contact reach (largest diameter plus the skin, which
    /// is the same on every rank: `options.search.skin`, or the scene's default for the
    /// smallest radius of all ranks). Collective.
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
        let mut radii = [
            records.iter().map(|r| r.radius).fold(0.0, f64::max),
            -records
                .iter()
                .map(|r| r.radius)
                .fold(f64::INFINITY, f64::min),
        ];
        comm.max_f64(&mut radii);
        let (max_radius, min_radius) = (radii[0], -radii[1]);
        let skin = options
            .search
            .skin
            .unwrap_or(dem_runtime::DEFAULT_SKIN_OVER_RADIUS * min_radius);
        let reach = 2.0 * max_radius + skin;
        let positions: Vec<[f64; 3]> = records.iter().map(|r| r.position).collect();
        let decomposition = Decomposition::bisect(&positions, comm);
        let owned = migrate(&records, &decomposition, comm);
        let ghost_layer = ghosts(&owned, &decomposition, reach, comm);
        let mut send = vec![Vec::new(); comm.size()];
        for (i, r) in owned.iter().enumerate() {
            for q in decomposition.within_reach(r.position, reach, me) {
                send[q].push(i);
            }
        }
        let local = Scene {
            particles: owned
                .iter()
                .chain(&ghost_layer)
                .map(|r| Particle {
                    position: r.position,
                    velocity: r.velocity,
                    angular_velocity: r.angular_velocity,
                    radius: r.radius,
                    material: r.material as usize,
                })
                .collect(),
            ..scene.clone()
        };
        let mut local_options = *options;
        local_options.search.skin = Some(skin);
        // A renumbering forces a rebuild, which ends the window: none.
        local_options.reorder_interval = 0;
        let sim = agree(comm, 0, Simulation::new(device, &local, &local_options))?;
        let rebuilds = sim.rebuilds();
        let mut ranked = RankSimulation {
            sim,
            ids: owned.iter().chain(&ghost_layer).map(|r| r.id).collect(),
            owned: owned.len(),
            send,
            rebuilds: *rebuilds.as_ref().unwrap_or(&0),
        };
        // The first evaluation's forces on the ghosts miss their contacts beyond the layer: the
        // owners' replace them before the first kick reads them. Every rank takes part in the
        // exchange whatever failed before it, and then all learn of it.
        let sent = ranked.exchange(comm);
        agree(comm, 0, sent.and(rebuilds.map(drop)))?;
        Ok(ranked)
    }

    /// This rank's simulation: its owned particles are local ids `0..owned_count()`, its ghosts
    /// the rest.
    pub fn simulation(&self) -> &Simulation {
        &self.sim
    }

    /// The number of particles this rank owns.
    pub fn owned_count(&self) -> usize {
        self.owned
    }

    /// The global ids of the local particles (owned, then ghosts; each part sorted).
    pub fn global_ids(&self) -> &[u64] {
        &self.ids
    }

    /// One step on every rank, then the ghosts' states from their owners. Collective.
    ///
    /// # Errors
    /// This rank's step or guards ([`DistributedError::Dem`]), another rank's
    /// ([`DistributedError::OtherRankFailed`]), or a rebuild of the lists on any rank
    /// ([`DistributedError::RebuildNeedsMigration`]).
    pub fn step(&mut self, comm: &impl Collective) -> Result<(), DistributedError> {
        let step = self.sim.steps() + 1;
        let stepped = self.sim.step().and_then(|()| self.sim.check());
        agree(comm, step, stepped)?;
        let sent = self.exchange(comm);
        agree(comm, step, sent)?;
        let rebuilds = agree(comm, step, self.sim.rebuilds())?;
        if comm.any(rebuilds != self.rebuilds) {
            return Err(DistributedError::RebuildNeedsMigration { step });
        }
        Ok(())
    }

    /// Sends the owned particles' states to the ranks holding them as ghosts and overwrites the
    /// ghosts with what arrives. Collective on every path: a rank whose read fails still takes part (sending nothing)
    /// and returns its error after.
    fn exchange(&mut self, comm: &impl Collective) -> Result<(), DemError> {
        let all: Vec<usize> = (0..self.owned).collect();
        let read = self.sim.particle_overwrites(&all);
        let states = read.as_deref().unwrap_or(&[]);
        let outgoing = self
            .send
            .iter()
            .map(|locals| {
                if read.is_err() {
                    return Vec::new();
                }
                let mut bytes = Vec::with_capacity(locals.len() * STATE_BYTES);
                for &i in locals {
                    let s = &states[i];
                    bytes.extend_from_slice(&self.ids[i].to_le_bytes());
                    for v in [
                        s.position,
                        s.velocity,
                        s.angular_velocity,
                        s.force,
                        s.torque,
                    ] {
                        for x in v {
                            bytes.extend_from_slice(&x.to_le_bytes());
                        }
                    }
                }
                bytes
            })
            .collect();
        let ghost_ids = &self.ids[self.owned..];
        let mut ghosts = vec![None; ghost_ids.len()];
        let received = comm.all_to_all(outgoing);
        read?;
        for bytes in received {
            for chunk in bytes.chunks_exact(STATE_BYTES) {
                let word = |k: usize| {
                    let mut w = [0u8; 8];
                    w.copy_from_slice(&chunk[8 * k..8 * k + 8]);
                    w
                };
                let id = u64::from_le_bytes(word(0));
                let v = |k: usize| std::array::from_fn(|a| f64::from_le_bytes(word(1 + 3 * k + a)));
                if let Ok(g) = ghost_ids.binary_search(&id) {
                    ghosts[g] = Some(ParticleOverwrite {
                        position: v(0),
                        velocity: v(1),
                        angular_velocity: v(2),
                        force: v(3),
                        torque: v(4),
                    });
                }
            }
        }
        let ghosts: Option<Vec<ParticleOverwrite>> = ghosts.into_iter().collect();
        let ghosts = ghosts.ok_or_else(|| DemError::InvalidInput {
            field: "ghosts".into(),
            value: "incomplete".into(),
            limit: "every ghost's owner sends its state after every step".into(),
        })?;
        self.sim.overwrite_particles(self.owned, &ghosts)
    }
}
