//! What a run over ranks reports: the particles each rank owns, the contacts counted once over
//! the ranks, and the whole state gathered on rank 0 (for a picture).

use dem_runtime::{DemError, ParticleStates};

use crate::distributed::collective::Collective;
use crate::distributed::simulation::{DistributedError, RankSimulation, agree};

/// The particles a rank owns, in global id order.
#[derive(Debug, Clone, PartialEq)]
pub struct OwnedParticles {
    /// Their global ids, ascending.
    pub ids: Vec<u64>,
    /// Their states.
    pub state: ParticleStates,
    /// Their masses, kg.
    pub masses: Vec<f64>,
}

/// Bytes of one particle in a gathered state: its id, position, radius, velocity, spin.
const GATHERED_BYTES: usize = 8 + 10 * 8;

impl RankSimulation {
    /// The particles this rank owns: ids, states and masses.
    ///
    /// # Errors
    /// A transfer failure, or lists that outgrew their storage ([`dem_runtime::Simulation::state`]).
    pub fn owned_particles(&self) -> Result<OwnedParticles, DemError> {
        let local = self.sim.state()?;
        let masses = self.sim.masses();
        let pick = |values: &[[f64; 3]]| self.owned.iter().map(|&i| values[i]).collect();
        Ok(OwnedParticles {
            ids: self.owned.iter().map(|&i| self.ids[i]).collect(),
            state: ParticleStates {
                positions: pick(&local.positions),
                radii: self.owned.iter().map(|&i| local.radii[i]).collect(),
                velocities: pick(&local.velocities),
                angular_velocities: pick(&local.angular_velocities),
            },
            masses: self.owned.iter().map(|&i| masses[i]).collect(),
        })
    }

    /// The guards of every rank's simulation ([`dem_runtime::Simulation::check`]). Collective.
    ///
    /// # Errors
    /// A rank's raised guard (the particle it names by global id), or another rank's.
    pub fn check(&mut self, comm: &impl Collective) -> Result<(), DistributedError> {
        let checked = self.sim.check().map_err(|e| self.named_globally(e));
        agree(comm, self.sim.steps(), checked)
    }

    /// The pairs in contact over every rank, each once: a rank counts the pairs whose lower
    /// global id it owns (it holds the partner too, within the contact reach), as
    /// [`crate::distributed::contact_pairs`] keeps them. Collective.
    ///
    /// # Errors
    /// A rank's guard or transfer failure, or another rank's.
    pub fn contact_count(&self, comm: &impl Collective) -> Result<u64, DistributedError> {
        let step = self.sim.steps();
        let mut owned = vec![false; self.ids.len()];
        for &i in &self.owned {
            owned[i] = true;
        }
        // Local ids follow the global order: a pair's lower local id is its lower global id.
        let counted = self
            .sim
            .contact_count_where(|id| owned.get(id as usize).copied().unwrap_or(false));
        let mut count = [agree(comm, step, counted)?];
        comm.sum_u64(&mut count);
        Ok(count[0])
    }

    /// Every rank's owned particles' states on rank 0, in global id order (`None` on the other
    /// ranks): the whole run's state, as one rank would read it. Rank 0 holds the whole system
    /// while it gathers. Collective.
    ///
    /// # Errors
    /// A rank's transfer failure, or another rank's.
    pub fn gathered_state(
        &self,
        comm: &impl Collective,
    ) -> Result<Option<ParticleStates>, DistributedError> {
        let step = self.sim.steps();
        let owned = agree(comm, step, self.owned_particles())?;
        let mut bytes = Vec::with_capacity(owned.ids.len() * GATHERED_BYTES);
        for (k, id) in owned.ids.iter().enumerate() {
            bytes.extend_from_slice(&id.to_le_bytes());
            let s = &owned.state;
            let position = s.positions[k];
            let velocity = s.velocities[k];
            let spin = s.angular_velocities[k];
            for x in position
                .iter()
                .chain([s.radii[k]].iter())
                .chain(velocity.iter())
                .chain(spin.iter())
            {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
        }
        let gathered = comm.gather_to(0, bytes);
        if comm.rank() != 0 {
            return Ok(None);
        }
        let mut particles: Vec<(u64, [f64; 10])> = gathered
            .iter()
            .flat_map(|b| b.chunks_exact(GATHERED_BYTES))
            .map(|chunk| {
                let word = |k: usize| {
                    let mut w = [0u8; 8];
                    w.copy_from_slice(&chunk[8 * k..8 * k + 8]);
                    w
                };
                let values = std::array::from_fn(|a| f64::from_le_bytes(word(1 + a)));
                (u64::from_le_bytes(word(0)), values)
            })
            .collect();
        particles.sort_by_key(|(id, _)| *id);
        Ok(Some(ParticleStates {
            positions: particles.iter().map(|(_, v)| [v[0], v[1], v[2]]).collect(),
            radii: particles.iter().map(|(_, v)| v[3]).collect(),
            velocities: particles.iter().map(|(_, v)| [v[4], v[5], v[6]]).collect(),
            angular_velocities: particles.iter().map(|(_, v)| [v[7], v[8], v[9]]).collect(),
        }))
    }
}
