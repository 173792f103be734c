//! Sets of particles whose states move between the device and the host by themselves, rows of
//! compact buffers gathered and scattered on the device: what a run over ranks reads of its
//! boundary particles and writes to its ghosts in every step (their forces and torques alone:
//! [`Simulation::read_set_forces`], [`Simulation::write_set_forces`]), and how far its owned
//! particles have moved (`dem::distributed`). A step of such a run then moves the set's rows,
//! not every particle's arrays. Sets are tied to the simulation that made them: another refuses
//! them (their slots could index past its particles).

use crate::cl::buffer::DeviceBuffer;
use crate::cl::launch::Arg;
use crate::cl::memory::Category;
use crate::cl::real::Real4Buffer;
use crate::error::{DemError, Result};
use crate::solver::Simulation;
use crate::solver::overwrite::{ParticleOverwrite, check_finite, check_finite_states};

/// A particle's force and torque (zero without rotation), as a set's rows move them:
/// [`Simulation::read_set_forces`], [`Simulation::write_set_forces`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleForces {
    /// Force in N, which the next kick reads.
    pub force: [f64; 3],
    /// Torque in N·m (ignored without rotation).
    pub torque: [f64; 3],
}

/// Particles of one [`Simulation`] by id, with their slots on the device: what the kernels of
/// a set run over (the forces of a split step: [`Simulation::force_split`]). Made by
/// [`Simulation::particle_slots`], for a simulation that does not renumber.
#[derive(Debug)]
pub struct ParticleSlots {
    ids: Vec<usize>,
    slots: DeviceBuffer<u32>,
    /// The identity of the simulation they are slots of.
    simulation: u64,
}

impl ParticleSlots {
    /// The particles' ids, in the order of the slots.
    pub fn ids(&self) -> &[usize] {
        &self.ids
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there is no particle.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// The kernel arguments of the slots, by parameter name: `count` and `slots`.
    pub(crate) fn arg(&self, name: &str) -> Option<Arg<'_>> {
        match name {
            "count" => Some(Arg::U32(self.ids.len() as u32)),
            "slots" => Some(Arg::buf(&self.slots)),
            _ => None,
        }
    }
}

/// A set of particles of one [`Simulation`] (by id) with device rows for their states:
/// [`Simulation::read_set`], [`Simulation::write_set`], [`Simulation::set_motion`]. Made by
/// [`Simulation::particle_set`], for a simulation that does not renumber.
#[derive(Debug)]
pub struct ParticleSet {
    slots: ParticleSlots,
    positions: Real4Buffer,
    velocities: Real4Buffer,
    forces: Real4Buffer,
    omegas: Option<Real4Buffer>,
    torques: Option<Real4Buffer>,
    /// The positions [`Simulation::set_motion`] measures from.
    origins: Real4Buffer,
    motion: DeviceBuffer<u32>,
}

impl ParticleSet {
    /// The particles' ids, in the order of the rows.
    pub fn ids(&self) -> &[usize] {
        self.slots.ids()
    }

    /// The number of particles.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether the set has no particle.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// The particles' slots.
    pub fn slots(&self) -> &ParticleSlots {
        &self.slots
    }
}

impl Simulation {
    /// The slots of particles `ids` (any order, each at most once).
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for an id out of range or given twice, or a simulation that
    /// renumbers (a `reorder_interval` above 0: the slots would move); an allocation or
    /// transfer failure.
    pub fn particle_slots(&self, ids: &[usize]) -> Result<ParticleSlots> {
        self.members(
            "ids",
            ids,
            "each particle at most once in a set (its rows would race)",
        )?;
        let slot_of = self.slots_by_id()?;
        self.upload_slots(ids.to_vec(), ids.iter().map(|&id| slot_of[id]).collect())
    }

    /// Which particles `ids` (`field`) names, each at most once (`once` says why), for slots:
    /// the ids in range and the simulation one that does not renumber.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] as for [`Simulation::particle_slots`].
    pub(crate) fn members(&self, field: &str, ids: &[usize], once: &str) -> Result<Vec<bool>> {
        self.check_ids(field, ids.iter().copied())?;
        if self.kernels.reorder.is_some() {
            return Err(DemError::InvalidInput {
                field: "reorder_interval".into(),
                value: "above 0".into(),
                limit: "a particle set needs a simulation that does not renumber (its slots \
                        would move)"
                    .into(),
            });
        }
        let mut member = vec![false; self.n as usize];
        if let Some(&twice) = ids
            .iter()
            .find(|&&id| std::mem::replace(&mut member[id], true))
        {
            return Err(DemError::InvalidInput {
                field: field.into(),
                value: twice.to_string(),
                limit: once.to_string().into(),
            });
        }
        Ok(member)
    }

    /// The slots `slots` of particles `ids` (one each), on the device.
    ///
    /// # Errors
    /// An allocation or transfer failure.
    pub(crate) fn upload_slots(
        &self,
        ids: Vec<usize>,
        mut slots: Vec<u32>,
    ) -> Result<ParticleSlots> {
        let d = &self.device;
        // OpenCL has no empty buffers: one row at least.
        let rows = ids.len().max(1);
        slots.resize(rows, 0);
        let mut slot_buffer = d.alloc("set_slots", Category::Other, rows)?;
        d.write(&mut slot_buffer, &slots)?;
        Ok(ParticleSlots {
            ids,
            slots: slot_buffer,
            simulation: self.identity,
        })
    }

    /// [`DemError::InvalidInput`] (naming `field`) unless `slots` were made for this simulation
    /// (another's could index past its particles on the device).
    pub(crate) fn require_own(&self, field: &str, slots: &ParticleSlots) -> Result<()> {
        if slots.simulation == self.identity {
            return Ok(());
        }
        Err(DemError::InvalidInput {
            field: field.into(),
            value: "made for another simulation".into(),
            limit: "sets and splits of this simulation (`particle_set`, `force_split`)".into(),
        })
    }

    /// The set of particles `ids` (any order, each at most once), its origins their positions
    /// now ([`Simulation::set_motion`]).
    ///
    /// # Errors
    /// As [`Simulation::particle_slots`].
    pub fn particle_set(&self, ids: &[usize]) -> Result<ParticleSet> {
        let slots = self.particle_slots(ids)?;
        let d = &self.device;
        let rows = ids.len().max(1);
        let precision = self.precision();
        let real4 = |name: &str| Real4Buffer::alloc(d, precision, name, Category::Other, rows);
        let pos4 =
            |name: &str| Real4Buffer::alloc(d, precision.position(), name, Category::Other, rows);
        let rotation = self.state.omegas.is_some();
        let mut set = ParticleSet {
            slots,
            positions: pos4("set_pos")?,
            velocities: real4("set_vel")?,
            forces: real4("set_force")?,
            omegas: rotation.then(|| real4("set_omega")).transpose()?,
            torques: rotation.then(|| real4("set_torque")).transpose()?,
            origins: pos4("set_origins")?,
            motion: d.alloc("set_motion", Category::Other, 2)?,
        };
        self.mark_set_origins(&mut set)?;
        Ok(set)
    }

    /// The kernel arguments of `set`'s rows, by parameter name.
    fn set_arg<'a>(&'a self, set: &'a ParticleSet, name: &str) -> Option<Arg<'a>> {
        Some(match name {
            "count" | "slots" => set.slots.arg(name)?,
            "set_pos" => set.positions.arg(),
            "set_vel" => set.velocities.arg(),
            "set_force" => set.forces.arg(),
            "set_omega" => set.omegas.as_ref()?.arg(),
            "set_torque" => set.torques.as_ref()?.arg(),
            "origins" => set.origins.arg(),
            "motion" => Arg::buf(&set.motion),
            _ => return self.solver_arg(name, false),
        })
    }

    /// The set's particles' states copied into its rows.
    fn select(&self, set: &ParticleSet) -> Result<()> {
        let k = &self.kernels.select_states;
        let args = k.args(|name| self.set_arg(set, name))?;
        self.launcher.launch(k, &args, set.len() as u64)
    }

    /// Before a read of `set`'s rows: the set is this simulation's and the lists are settled;
    /// then its particles' states gathered into its rows. False for an empty set (nothing to
    /// read).
    fn select_for_read(&self, set: &ParticleSet) -> Result<bool> {
        self.require_own("set", &set.slots)?;
        self.require_settled()?;
        if set.is_empty() {
            return Ok(false);
        }
        self.select(set)?;
        Ok(true)
    }

    /// Before a write of `count` rows (`field`, one `each` per particle) to `set`: as many as it
    /// has particles, the set this simulation's, the lists settled. False for an empty set.
    fn check_write(
        &self,
        set: &ParticleSet,
        field: &str,
        each: &str,
        count: usize,
    ) -> Result<bool> {
        if count != set.len() {
            return Err(DemError::InvalidInput {
                field: field.into(),
                value: count.to_string(),
                limit: format!("{each} for each of the set's {} particles", set.len()).into(),
            });
        }
        self.require_own("set", &set.slots)?;
        self.require_settled()?;
        Ok(!set.is_empty())
    }

    /// The xyz of a set's rows in `rows` (zeros for the rows of rotation without it).
    fn read_xyz(&self, rows: Option<&Real4Buffer>, count: usize) -> Result<Vec<[f64; 3]>> {
        Ok(match rows {
            Some(b) => b
                .read(&self.device)?
                .iter()
                .take(count)
                .map(|a| [a[0], a[1], a[2]])
                .collect(),
            None => vec![[0.0; 3]; count],
        })
    }

    /// Writes `f` of each of `items` as the xyz of a set's rows in `rows` (none: rotation's,
    /// without it).
    fn write_xyz<T>(
        &self,
        rows: Option<&mut Real4Buffer>,
        items: &[T],
        f: impl Fn(&T) -> [f64; 3],
    ) -> Result<()> {
        let Some(b) = rows else {
            return Ok(());
        };
        let data: Vec<[f64; 4]> = items
            .iter()
            .map(|item| {
                let v = f(item);
                [v[0], v[1], v[2], 0.0]
            })
            .collect();
        b.write(&self.device, &data)
    }

    /// The set's rows scattered into its particles' states.
    fn scatter(&self, set: &ParticleSet) -> Result<()> {
        let k = &self.kernels.scatter_states;
        let args = k.args(|name| self.set_arg(set, name))?;
        self.launcher.launch(k, &args, set.len() as u64)
    }

    /// The states of `set`'s particles, in its order, as [`Simulation::particle_overwrites`]
    /// reads them, moving only their rows from the device.
    ///
    /// # Errors
    /// [`DemError::ListsOutgrown`] until [`Simulation::check`] after lists outgrew their
    /// storage; [`DemError::InvalidInput`] for a set of another simulation; a transfer failure.
    pub fn read_set(&self, set: &ParticleSet) -> Result<Vec<ParticleOverwrite>> {
        if !self.select_for_read(set)? {
            return Ok(Vec::new());
        }
        let n = set.len();
        let positions = self.read_xyz(Some(&set.positions), n)?;
        let velocities = self.read_xyz(Some(&set.velocities), n)?;
        let omegas = self.read_xyz(set.omegas.as_ref(), n)?;
        let forces = self.read_xyz(Some(&set.forces), n)?;
        let torques = self.read_xyz(set.torques.as_ref(), n)?;
        Ok((0..n)
            .map(|k| ParticleOverwrite {
                position: positions[k],
                velocity: velocities[k],
                angular_velocity: omegas[k],
                force: forces[k],
                torque: torques[k],
            })
            .collect())
    }

    /// Overwrites `set`'s particles with `states` (one each, in the set's order), as
    /// [`Simulation::overwrite_particles`] does, moving only their rows to the device: values
    /// read from a simulation of the same precision are written exactly.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for another number of states, a value that is not finite
    /// (naming it: `states[k].velocity`) or a set of another simulation (nothing is written
    /// then); a transfer failure. Positions are not checked against the precision's reach as
    /// [`Simulation::overwrite_particles`] checks them (the set's radii are on the device).
    pub fn write_set(&mut self, set: &mut ParticleSet, states: &[ParticleOverwrite]) -> Result<()> {
        if !self.check_write(set, "states", "one state", states.len())? {
            return Ok(());
        }
        check_finite_states("states", states)?;
        self.write_xyz(Some(&mut set.positions), states, |s| s.position)?;
        self.write_xyz(Some(&mut set.velocities), states, |s| s.velocity)?;
        self.write_xyz(Some(&mut set.forces), states, |s| s.force)?;
        self.write_xyz(set.omegas.as_mut(), states, |s| s.angular_velocity)?;
        self.write_xyz(set.torques.as_mut(), states, |s| s.torque)?;
        self.scatter(set)
    }

    /// The forces and torques of `set`'s particles, in its order, moving only those two rows
    /// of each from the device (what [`Simulation::read_set`] reads of them).
    ///
    /// # Errors
    /// As [`Simulation::read_set`].
    pub fn read_set_forces(&self, set: &ParticleSet) -> Result<Vec<ParticleForces>> {
        if !self.select_for_read(set)? {
            return Ok(Vec::new());
        }
        let forces = self.read_xyz(Some(&set.forces), set.len())?;
        let torques = self.read_xyz(set.torques.as_ref(), set.len())?;
        Ok(forces
            .into_iter()
            .zip(torques)
            .map(|(force, torque)| ParticleForces { force, torque })
            .collect())
    }

    /// Overwrites the forces and torques of `set`'s particles with `forces` (one each, in the
    /// set's order), moving only those two rows of each to the device: the rest of their states
    /// stays as it is, bit for bit (gathered into the set's rows on the device first).
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for another number of forces, a value that is not finite
    /// (naming it: `forces[k].torque`) or a set of another simulation (nothing is written then);
    /// a transfer failure.
    pub fn write_set_forces(
        &mut self,
        set: &mut ParticleSet,
        forces: &[ParticleForces],
    ) -> Result<()> {
        if !self.check_write(set, "forces", "one", forces.len())? {
            return Ok(());
        }
        check_finite("forces", forces, |f| {
            [("force", f.force), ("torque", f.torque)]
        })?;
        self.select(set)?;
        self.write_xyz(Some(&mut set.forces), forces, |f| f.force)?;
        self.write_xyz(set.torques.as_mut(), forces, |f| f.torque)?;
        self.scatter(set)
    }

    /// The largest distance of `set`'s particles from their origins (their positions when the
    /// set was made, or at [`Simulation::mark_set_origins`]) and their largest speed, m and m/s,
    /// each rounded up to an `f32` from the value computed in the simulation's precision:
    /// measured on the device, two numbers read.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a set of another simulation; a transfer failure.
    pub fn set_motion(&self, set: &mut ParticleSet) -> Result<(f64, f64)> {
        self.require_own("set", &set.slots)?;
        if set.is_empty() {
            return Ok((0.0, 0.0));
        }
        let d = &self.device;
        d.write(&mut set.motion, &[0, 0])?;
        let k = &self.kernels.set_motion;
        let args = k.args(|name| self.set_arg(set, name))?;
        // A grid-stride kernel: the launcher caps its work items, and so its atomics.
        self.launcher.launch(k, &args, set.len() as u64)?;
        let bits = d.read(&set.motion)?;
        let up = |b: u32| f64::from(f32::from_bits(b));
        Ok((up(bits[0]), up(bits[1])))
    }

    /// Makes the positions of `set`'s particles now its origins ([`Simulation::set_motion`]).
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a set of another simulation; a transfer failure.
    pub fn mark_set_origins(&self, set: &mut ParticleSet) -> Result<()> {
        self.require_own("set", &set.slots)?;
        self.select(set)?;
        let rows = set.len().max(1);
        set.positions.copy_to(&self.device, &mut set.origins, rows)
    }
}
