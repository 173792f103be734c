//! The state read back from the device, and the walls' velocities set from the host.

use dem_codegen::Precision;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::launch::Arg;
use crate::error::{DemError, Limit, Result};
use crate::model::particles::ParticleStates;
use crate::search::plan::rebuild_word;
use crate::solver::Simulation;
use crate::solver::reorder::by_id;

/// Contact totals of a state ([`Simulation::contact_counts`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ContactCounts {
    /// Particle contacts the forces see, counted from both sides (twice the pairs).
    pub particle_entries: u64,
    /// Particle–wall contacts the forces see, decided as they decide them: a contact at a seam
    /// of a flat or concave surface, or at an edge or vertex shared by elements, counts once
    /// (before session 7 this counted every element a sphere overlapped).
    pub wall_contacts: u64,
    /// Entries of the skin lists (pairs within the skin, both sides).
    pub listed_entries: u64,
    /// Wall candidates of the skin lists.
    pub wall_candidates: u64,
}

impl Simulation {
    /// Sets the translation velocity of wall `wall` (takes effect from the next step).
    ///
    /// # Errors
    /// An unknown wall, a non-finite velocity, a simulation whose wall velocities come from a
    /// [`SimulationOptions::wall_motion`](crate::SimulationOptions::wall_motion), or a transfer failure.
    pub fn set_wall_velocity(&mut self, wall: usize, velocity: [f64; 3]) -> Result<()> {
        // Steps waiting for the lists' storage run with the velocity they were enqueued with.
        self.settle_frozen_steps()?;
        let Some(w) = &mut self.state.walls else {
            return Err(DemError::InvalidInput {
                field: "wall".into(),
                value: wall.to_string(),
                limit: "the scene has no walls".into(),
            });
        };
        if let Some(f) = self.spec.features.wall_motion {
            return Err(DemError::InvalidInput {
                field: format!("walls[{wall}].velocity"),
                value: format!("{velocity:?}"),
                limit: format!(
                    "the wall motion {} prescribes the wall velocities",
                    f.rust_name
                )
                .into(),
            });
        }
        if wall >= w.bodies {
            return Err(DemError::InvalidInput {
                field: "wall".into(),
                value: wall.to_string(),
                limit: Limit::Index {
                    count: w.bodies,
                    of: "walls",
                },
            });
        }
        if velocity.iter().any(|v| !v.is_finite()) {
            return Err(DemError::InvalidInput {
                field: format!("walls[{wall}].velocity"),
                value: format!("{velocity:?}"),
                limit: Limit::Finite,
            });
        }
        w.host_velocities[wall] = [velocity[0], velocity[1], velocity[2], 0.0];
        w.velocities.write(&self.device, &w.host_velocities)
    }

    /// The particle pairs in contact at the last step's forces, `(i, j)` with `i < j`, sorted
    /// (read back: a diagnostic, and the tests' check against brute force): the pairs of the
    /// skin lists that pass the search's exact contact test (closer than the sum of the radii,
    /// computed in the simulation's precision as the device computes it), as the forces kernel
    /// selects them. Checks the guards first.
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn contact_pairs(&self) -> Result<Vec<(u32, u32)>> {
        let mut pairs = Vec::new();
        self.for_each_contact(|i, j| pairs.push((i, j)))?;
        self.pairs_by_id(pairs)
    }

    /// The number of pairs [`Simulation::contact_pairs`] returns, counted without collecting,
    /// renaming or sorting them (what a run's outputs report). Checks the guards first.
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn contact_count(&self) -> Result<u64> {
        let mut count = 0;
        self.for_each_contact(|_, _| count += 1)?;
        Ok(count)
    }

    /// The number of those pairs whose lower particle id `counted` accepts (a rank's own pairs,
    /// say), as [`Simulation::contact_count`] counts them.
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn contact_count_where(&self, counted: impl Fn(u32) -> bool) -> Result<u64> {
        let ids = self.particle_ids()?;
        let mut count = 0;
        self.for_each_contact(|i, j| {
            let (a, b) = (ids[i as usize], ids[j as usize]);
            if counted(a.min(b)) {
                count += 1;
            }
        })?;
        Ok(count)
    }

    /// Calls `f(i, j)` for every pair of slots `i < j` in contact, as
    /// [`Simulation::contact_pairs`] selects them, in list order.
    fn for_each_contact(&self, mut f: impl FnMut(u32, u32)) -> Result<()> {
        self.require_settled()?;
        let lists = self.search.contacts()?;
        let p = self.state.positions.read(&self.device)?;
        let precision = self.precision();
        for i in 0..lists.len() {
            for &j in lists.of(i) {
                if (i as u32) < j && touching(p[i], p[j as usize], precision) {
                    f(i as u32, j);
                }
            }
        }
        Ok(())
    }

    /// Pairs of slots as pairs of particle ids, `(i, j)` with `i < j`, sorted.
    fn pairs_by_id(&self, pairs: Vec<(u32, u32)>) -> Result<Vec<(u32, u32)>> {
        let ids = self.particle_ids()?;
        let mut out: Vec<(u32, u32)> = pairs
            .into_iter()
            .map(|(a, b)| {
                let (a, b) = (ids[a as usize], ids[b as usize]);
                (a.min(b), a.max(b))
            })
            .collect();
        out.sort_unstable();
        Ok(out)
    }

    /// The pairs of the skin lists, `(i, j)` with `i < j`, sorted: those closer than the sum of
    /// the radii plus the skin when the lists were last built (read back: a diagnostic).
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn listed_pairs(&self) -> Result<Vec<(u32, u32)>> {
        self.require_settled()?;
        self.pairs_by_id(self.search.contacts()?.pairs())
    }

    /// The contacts the forces see at the current state, and the lists' entries, counted on the
    /// device (read back: a diagnostic; two transient buffers of one word per particle).
    ///
    /// # Errors
    /// A raised guard, an allocation or a transfer failure.
    pub fn contact_counts(&self) -> Result<ContactCounts> {
        self.require_settled()?;
        self.check_guards()?;
        let d = &self.device;
        let n = self.n as usize;
        let category = crate::cl::memory::Category::Other;
        let particles: DeviceBuffer<u32> = d.alloc("particle_contacts", category, n)?;
        let walls: Option<DeviceBuffer<u32>> = match &self.state.walls {
            Some(_) => Some(d.alloc("wall_contacts", category, n)?),
            None => None,
        };
        let k = &self.kernels.count_contacts;
        let args = k.args(|name| match name {
            "particle_contacts" => Some(Arg::buf(&particles)),
            "wall_contacts" => walls.as_ref().map(Arg::buf),
            _ => self.solver_arg(name, false),
        })?;
        self.launcher.launch(k, &args, n as u64)?;
        let sum = |b: &DeviceBuffer<u32>| -> Result<u64> {
            Ok(d.read(b)?.iter().map(|&c| u64::from(c)).sum())
        };
        let listed = self.search.stats()?;
        Ok(ContactCounts {
            particle_entries: sum(&particles)?,
            wall_contacts: walls.as_ref().map_or(Ok(0), sum)?,
            listed_entries: listed.contact_entries,
            wall_candidates: self.wall_contact_entries()?,
        })
    }

    /// Rebuilds of the skin lists since the simulation was built or restored (the evaluation
    /// at time 0 or at the restart included; read back).
    ///
    /// # Errors
    /// A transfer failure.
    pub fn rebuilds(&self) -> Result<u64> {
        Ok(u64::from(
            self.device.read(&self.state.skin_state)?[rebuild_word::REBUILDS],
        ))
    }

    /// The skin of the contact lists in m (0: rebuilt every step).
    pub fn skin(&self) -> f64 {
        self.search.skin()
    }

    /// Wall candidates of the lists (the elements within each particle's radius plus the skin
    /// when the lists were built), summed over the particles (0 without walls; read back: a
    /// diagnostic). The wall contacts themselves: [`Simulation::contact_counts`].
    ///
    /// # Errors
    /// [`DemError::ListsOutgrown`] while a rebuild waits for its storage to grow (the total
    /// may then be a saturated 2³² − 1), a transfer failure.
    pub fn wall_contact_entries(&self) -> Result<u64> {
        self.require_settled()?;
        match &self.state.walls {
            Some(w) => Ok(self
                .device
                .read(&w.lists.starts)?
                .last()
                .map_or(0, |&t| u64::from(t))),
            None => Ok(0),
        }
    }

    /// Displacement of each wall since time 0.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn wall_offsets(&self) -> Result<Vec<[f64; 3]>> {
        self.require_settled()?;
        match &self.state.walls {
            Some(w) => Ok(w
                .offsets
                .read(&self.device)?
                .into_iter()
                .map(|o| [o[0], o[1], o[2]])
                .collect()),
            None => Ok(Vec::new()),
        }
    }

    /// Reads positions, radii, velocities and angular velocities back, in particle id order
    /// (the scene's, whatever the slots the particles were renumbered into).
    ///
    /// # Errors
    /// A transfer failure; [`crate::DemError::ListsOutgrown`] after [`Simulation::step`]s whose
    /// lists outgrew their storage, until [`Simulation::check`].
    pub fn state(&self) -> Result<ParticleStates> {
        self.require_settled()?;
        let pr = self.state.positions.read(&self.device)?;
        let v = self.state.velocities.read(&self.device)?;
        let w = match &self.state.omegas {
            Some(o) => o.read(&self.device)?,
            None => vec![[0.0; 4]; pr.len()],
        };
        let xyz = |a: &[f64; 4]| [a[0], a[1], a[2]];
        let ids = self.particle_ids()?;
        let (pr, v, w) = (by_id(pr, &ids), by_id(v, &ids), by_id(w, &ids));
        Ok(ParticleStates {
            positions: pr.iter().map(xyz).collect(),
            radii: pr.iter().map(|a| a[3]).collect(),
            velocities: v.iter().map(xyz).collect(),
            angular_velocities: w.iter().map(xyz).collect(),
        })
    }

    /// The total force on each particle (gravity included) of the last step, in id order.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn forces(&self) -> Result<Vec<[f64; 3]>> {
        self.require_settled()?;
        let forces = self.state.forces.read(&self.device)?;
        Ok(by_id(forces, &self.particle_ids()?))
    }

    /// Translational plus rotational kinetic energy in J.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn kinetic_energy(&self) -> Result<f64> {
        let s = self.state()?;
        let sq = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        Ok(s.velocities
            .iter()
            .zip(&self.state.masses)
            .map(|(v, m)| 0.5 * m * sq(v))
            .chain(
                s.angular_velocities
                    .iter()
                    .zip(&self.state.inertias)
                    .map(|(w, i)| 0.5 * i * sq(w)),
            )
            .sum())
    }

    /// Total linear momentum in kg·m/s.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn momentum(&self) -> Result<[f64; 3]> {
        let s = self.state()?;
        let mut p = [0.0; 3];
        for (v, m) in s.velocities.iter().zip(&self.state.masses) {
            for a in 0..3 {
                p[a] += m * v[a];
            }
        }
        Ok(p)
    }
}

/// The device's contact test (`dem_within` with no skin in templates/prelude.cl) in `precision`:
/// the squared distance below the squared sum of the radii, each step rounded as there.
fn touching(a: [f64; 4], b: [f64; 4], precision: Precision) -> bool {
    match precision.position() {
        Precision::F32 => {
            let d = |k: usize| b[k] as f32 - a[k] as f32;
            let reach = a[3] as f32 + b[3] as f32;
            d(0) * d(0) + d(1) * d(1) + d(2) * d(2) < reach * reach
        }
        _ => {
            let d = |k: usize| b[k] - a[k];
            let reach = a[3] + b[3];
            d(0) * d(0) + d(1) * d(1) + d(2) * d(2) < reach * reach
        }
    }
}
