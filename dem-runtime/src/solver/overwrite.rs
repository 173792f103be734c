//! Particle states written from the host between steps: what a rank of a distributed run does
//! to its ghosts after every step (`dem::distributed`), so that their next kick and drift repeat
//! their owners' arithmetic.

use crate::error::{DemError, Limit, Result};
use crate::solver::Simulation;
use crate::solver::reorder::by_id;

/// A particle's state between two steps, as the next step reads it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ParticleOverwrite {
    /// Centre in m.
    pub position: [f64; 3],
    /// Velocity in m/s.
    pub velocity: [f64; 3],
    /// Angular velocity in rad/s (ignored without rotation).
    pub angular_velocity: [f64; 3],
    /// Force of the last step in N, which the next kick reads.
    pub force: [f64; 3],
    /// Torque of the last step in N·m (ignored without rotation).
    pub torque: [f64; 3],
}

/// [`DemError::InvalidInput`] naming `field[k].name` (say `states[3].velocity`) for the first
/// vector of the items (each item's named vectors) with a component that is not finite.
pub(crate) fn check_finite<T, const N: usize>(
    field: &str,
    items: &[T],
    vectors: impl Fn(&T) -> [(&'static str, [f64; 3]); N],
) -> Result<()> {
    for (k, item) in items.iter().enumerate() {
        for (name, v) in vectors(item) {
            if !v.iter().all(|c| c.is_finite()) {
                return Err(DemError::InvalidInput {
                    field: format!("{field}[{k}].{name}"),
                    value: format!("{v:?}"),
                    limit: Limit::Finite,
                });
            }
        }
    }
    Ok(())
}

/// [`check_finite`] of every vector of `states`.
pub(crate) fn check_finite_states(field: &str, states: &[ParticleOverwrite]) -> Result<()> {
    check_finite(field, states, |s| {
        [
            ("position", s.position),
            ("velocity", s.velocity),
            ("angular_velocity", s.angular_velocity),
            ("force", s.force),
            ("torque", s.torque),
        ]
    })
}

impl Simulation {
    /// The torque on each particle of the last step, in id order (zero without rotation).
    ///
    /// # Errors
    /// A transfer failure.
    pub fn torques(&self) -> Result<Vec<[f64; 3]>> {
        self.require_settled()?;
        let Some(torques) = &self.state.torques else {
            return Ok(vec![[0.0; 3]; self.n as usize]);
        };
        let torques = torques.read(&self.device)?;
        Ok(by_id(torques, &self.particle_ids()?))
    }

    /// The states [`Simulation::overwrite_particles`] writes, of particles `ids`, read back:
    /// position, velocity, angular velocity, and the last step's force and torque.
    ///
    /// # Errors
    /// An id out of range ([`DemError::InvalidInput`]), a transfer failure.
    pub fn particle_overwrites(&self, ids: &[usize]) -> Result<Vec<ParticleOverwrite>> {
        self.check_ids("ids", ids.iter().copied())?;
        self.require_settled()?;
        // Every array read once and put in id order through one read of the slots' ids.
        let slots = self.particle_ids()?;
        let d = &self.device;
        let s = &self.state;
        let in_id_order = |values: Vec<[f64; 4]>| by_id(values, &slots);
        let positions = in_id_order(s.positions.read(d)?);
        let velocities = in_id_order(s.velocities.read(d)?);
        let forces = by_id(s.forces.read(d)?, &slots);
        let omegas = in_id_order(
            s.omegas
                .as_ref()
                .map_or_else(|| Ok(vec![[0.0; 4]; self.n as usize]), |b| b.read(d))?,
        );
        let torques = by_id(
            s.torques
                .as_ref()
                .map_or_else(|| Ok(vec![[0.0; 3]; self.n as usize]), |b| b.read(d))?,
            &slots,
        );
        let xyz = |a: &[f64; 4]| [a[0], a[1], a[2]];
        Ok(ids
            .iter()
            .map(|&i| ParticleOverwrite {
                position: xyz(&positions[i]),
                velocity: xyz(&velocities[i]),
                angular_velocity: xyz(&omegas[i]),
                force: forces[i],
                torque: torques[i],
            })
            .collect())
    }

    /// Overwrites particles `ids` with `states` (one each, in order): their positions,
    /// velocities, angular velocities, and the forces and torques the next step's kick reads.
    /// Radii, masses, materials and springs stay. Values that came from
    /// [`Simulation::particle_overwrites`] of a simulation in the same precision are written
    /// exactly. Reads and writes every particle's arrays (host staging).
    ///
    /// # Errors
    /// An id past the particles, not as many ids as states or a value that is not finite
    /// ([`DemError::InvalidInput`], naming it: `states[k].velocity`), a position the precision
    /// cannot hold, a transfer failure; nothing is written then.
    pub fn overwrite_particles(
        &mut self,
        ids: &[usize],
        states: &[ParticleOverwrite],
    ) -> Result<()> {
        self.check_ids("ids", ids.iter().copied())?;
        if ids.len() != states.len() {
            return Err(DemError::InvalidInput {
                field: "states".into(),
                value: states.len().to_string(),
                limit: format!("one state for each of the {} ids", ids.len()).into(),
            });
        }
        check_finite_states("states", states)?;
        self.require_settled()?;
        let slot_of = self.slots_by_id()?;
        let d = &self.device;
        let s = &mut self.state;
        let mut positions = s.positions.read(d)?;
        let mut velocities = s.velocities.read(d)?;
        let mut forces = s.forces.read(d)?;
        let mut omegas = s.omegas.as_ref().map(|b| b.read(d)).transpose()?;
        let mut torques = s.torques.as_ref().map(|b| b.read(d)).transpose()?;
        let set = |a: &mut [f64; 4], v: [f64; 3]| a[..3].copy_from_slice(&v);
        for (&id, o) in ids.iter().zip(states) {
            let slot = slot_of[id] as usize;
            set(&mut positions[slot], o.position);
            set(&mut velocities[slot], o.velocity);
            forces[slot] = o.force;
            if let Some(w) = &mut omegas {
                set(&mut w[slot], o.angular_velocity);
            }
            if let Some(t) = &mut torques {
                t[slot] = o.torque;
            }
        }
        let centres: Vec<[f64; 3]> = positions.iter().map(|p| [p[0], p[1], p[2]]).collect();
        let radii: Vec<f64> = positions.iter().map(|p| p[3]).collect();
        s.positions.update(d, &centres, &radii)?;
        s.velocities.write(d, &velocities)?;
        s.forces.write(d, &forces)?;
        if let (Some(b), Some(w)) = (&mut s.omegas, &omegas) {
            b.write(d, w)?;
        }
        if let (Some(b), Some(t)) = (&mut s.torques, &torques) {
            b.write(d, t)?;
        }
        Ok(())
    }

    /// [`DemError::InvalidInput`] (naming `field`) unless every id is below the particle count.
    /// Each particle id's device slot (the inverse of [`Simulation::particle_ids`]).
    ///
    /// # Errors
    /// A transfer failure.
    pub(crate) fn slots_by_id(&self) -> Result<Vec<u32>> {
        let slot_ids = self.particle_ids()?;
        let mut slot_of = vec![0u32; slot_ids.len()];
        for (slot, &id) in slot_ids.iter().enumerate() {
            slot_of[id as usize] = slot as u32;
        }
        Ok(slot_of)
    }

    pub(crate) fn check_ids(
        &self,
        field: &str,
        mut ids: impl Iterator<Item = usize>,
    ) -> Result<()> {
        let n = self.n as usize;
        match ids.find(|&i| i >= n) {
            Some(bad) => Err(DemError::InvalidInput {
                field: field.into(),
                value: bad.to_string(),
                limit: format!("particle ids must be below the particle count, {n}").into(),
            }),
            None => Ok(()),
        }
    }
}
