//! Checkpoints: the complete state read back ([`Simulation::checkpoint`]) and a run continued
//! from it bit for bit ([`Simulation::from_checkpoint`]).

use dem_codegen::Features;

use crate::cl::device::Device;
use crate::cl::real::Real4Buffer;
use crate::cl::real::{narrow, widen};
use crate::error::{DemError, Result};
use crate::io::checkpoint::{Checkpoint, RawState, SearchRecord};
use crate::io::lists::{check_packed, offsets};
use crate::model::particles::Particle;
use crate::search::plan::{REBUILD_START, check_list_entries, rebuild_word};
use crate::solver::Simulation;
use crate::solver::options::{SimulationOptions, default_speed_bound};
use crate::solver::reorder::{by_id, by_slot};
use crate::solver::springs::{entry_springs, owned_springs};

/// The device's compact lists (`starts`: n + 1 entries, `ids` and `history` bytes of
/// `slot_bytes` per entry, or none; both as long as their storage) as a checkpoint's packed
/// lists: the counts, and the entries' ids and history, cut at the last list's end. The
/// device's count pass keeps every list within its capacity (a longer one raises the overflow
/// guard), so no list is cut.
fn packed(
    starts: &[u32],
    mut ids: Vec<u32>,
    mut history: Vec<u8>,
    slot_bytes: usize,
) -> (Vec<u32>, Vec<u32>, Vec<u8>) {
    let counts = starts
        .windows(2)
        .map(|w| w[1].saturating_sub(w[0]))
        .collect();
    let first = starts.first().map_or(0, |&s| s as usize);
    let end = starts.last().map_or(0, |&s| s as usize);
    ids.truncate(end);
    ids.drain(..first.min(end));
    ids.shrink_to_fit();
    if !history.is_empty() {
        history.truncate(end * slot_bytes);
        history.drain(..first.min(end) * slot_bytes);
        history.shrink_to_fit();
    }
    (counts, ids, history)
}

/// A checkpoint's packed lists as the device's compact ones: each particle's first entry
/// (n + 1, the last the total; the ids and histories are the packed ones as they are).
fn starts_of(counts: &[u32]) -> Vec<u32> {
    offsets(counts).into_iter().map(|s| s as u32).collect()
}

/// Checks restored packed lists: `n` particles, counts within the capacity, ids (and history
/// of `slot_bytes` per entry, if any) one per entry, ids below `id_limit` and ascending (the
/// history remap relies on it).
fn check_lists(
    what: &str,
    (counts, ids, history): (&[u32], &[u32], &[u8]),
    slot_bytes: usize,
    capacity: usize,
    n: usize,
    id_limit: usize,
) -> Result<()> {
    let bad = |problem: String| DemError::Checkpoint {
        path: "<restored state>".into(),
        problem: format!("{what} lists: {problem}"),
    };
    if counts.len() != n {
        return Err(bad(format!("{} counts for {n} particles", counts.len())));
    }
    check_packed(counts, ids, history, slot_bytes).map_err(bad)?;
    let at = offsets(counts);
    for (i, &c) in counts.iter().enumerate() {
        let c = c as usize;
        if c > capacity {
            return Err(bad(format!(
                "particle {i} has {c} entries, more than {capacity}"
            )));
        }
        let list = &ids[at[i]..at[i + 1]];
        if list.iter().any(|&id| id as usize >= id_limit) || list.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(format!(
                "particle {i}: ids {list:?} must be ascending and below {id_limit}"
            )));
        }
    }
    Ok(())
}

/// Checks that restored packed lists (checked by [`check_lists`]) are symmetric: `j` in `i`'s
/// list exactly when `i` is in `j`'s, as the search writes them (each pair's spring is stored
/// once, for its lower id).
fn check_symmetric(counts: &[u32], ids: &[u32]) -> Result<()> {
    let at = offsets(counts);
    let list = |i: usize| &ids[at[i]..at[i + 1]];
    for i in 0..counts.len() {
        if let Some(&j) = list(i)
            .iter()
            .find(|&&j| list(j as usize).binary_search(&(i as u32)).is_err())
        {
            return Err(DemError::Checkpoint {
                path: "<restored state>".into(),
                problem: format!(
                    "contact lists: particle {i} lists {j}, but {j} does not list {i}"
                ),
            });
        }
    }
    Ok(())
}

impl Simulation {
    /// The complete state now, for [`Checkpoint::write`] and [`Simulation::from_checkpoint`].
    ///
    /// # Errors
    /// A transfer failure; [`DemError::IncompleteStep`] after a step that failed part-way (its
    /// state is no state of the run); [`DemError::ListsOutgrown`] while the lists wait for their
    /// storage to grow (until [`Simulation::check`]).
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        self.require_whole_step()?;
        self.require_settled()?;
        let d = &self.device;
        let lists = self.search.lists();
        let bytes =
            |b: &Option<Real4Buffer>| b.as_ref().map_or(Ok(Vec::new()), |b| b.read_bytes(d));
        let real = self.spec.precision.bytes() as usize;
        let (starts, ids) = (d.read(&lists.starts)?, d.read(&lists.ids)?);
        // The file keeps a spring per list entry as a `real4` (format 2).
        let history = match &self.state.springs {
            Some(springs) => {
                let word = d.read(&self.state.skin_state)?;
                let current = springs.current(word[rebuild_word::SPRINGS]);
                let per_entry = entry_springs(
                    &starts,
                    &ids,
                    &d.read(&springs.start)?,
                    &current.read_bytes(d)?,
                    real,
                );
                widen(&per_entry, real)
            }
            None => Vec::new(),
        };
        let real4 = 4 * self.spec.precision.bytes() as usize;
        // The file keeps the lists packed (format 4): their entries, not their storage.
        let (contact_counts, contact_ids, history) = packed(&starts, ids, history, real4);
        let (wall_counts, wall_ids, wall_history) = match &self.state.walls {
            Some(w) => packed(
                &d.read(&w.lists.starts)?,
                d.read(&w.lists.ids)?,
                w.history
                    .as_ref()
                    .map(|h| h.read_bytes(d).map(|b| widen(&b, real)))
                    .transpose()?
                    .unwrap_or_default(),
                real4,
            ),
            None => Default::default(),
        };
        let state = self.state()?;
        let particle_ids = self.particle_ids()?;
        let materials = by_id(d.read(&self.state.material)?, &particle_ids);
        let mut scene = self.frame.clone();
        if let Some(w) = &self.state.walls {
            // With a wall motion the device holds the velocities of the last step.
            let velocities = if self.spec.features.wall_motion.is_some() {
                w.velocities.read(d)?
            } else {
                w.host_velocities.clone()
            };
            for (wall, v) in scene.walls.iter_mut().zip(&velocities) {
                wall.velocity = [v[0], v[1], v[2]];
            }
        }
        scene.particles = (0..self.n as usize)
            .map(|i| Particle {
                position: state.positions[i],
                velocity: state.velocities[i],
                angular_velocity: state.angular_velocities[i],
                radius: state.radii[i],
                material: materials[i] as usize,
            })
            .collect();
        Ok(Checkpoint {
            saved_walls: scene.walls.clone(),
            saved_materials: scene.materials.clone(),
            wall_offsets: self.wall_offsets()?,
            search: Some(SearchRecord::of(&self.spec.method)),
            scene,
            precision: self.spec.precision,
            features: Features {
                body_force: None,
                wall_motion: None,
                ..self.spec.features
            },
            contact_capacity: self.spec.contact_capacity,
            wall_contact_capacity: self.spec.wall_contact_capacity,
            dt: self.dt,
            steps: self.steps,
            time_origin: self.time_origin,
            raw: RawState {
                pos_radius: self.state.positions.read_bytes(d)?,
                velocities: self.state.velocities.read_bytes(d)?,
                omegas: bytes(&self.state.omegas)?,
                forces: self.state.forces.read_bytes_as_real4(d)?,
                torques: match &self.state.torques {
                    Some(t) => t.read_bytes_as_real4(d)?,
                    None => Vec::new(),
                },
                contact_counts,
                contact_ids,
                history,
                wall_counts,
                wall_ids,
                wall_history,
                // None recorded while the slots are in id order (as versions 1 and 2 keep them).
                particle_ids: match particle_ids
                    .iter()
                    .enumerate()
                    .all(|(k, &id)| id == k as u32)
                {
                    true => Vec::new(),
                    false => particle_ids,
                },
            },
        })
    }

    /// Continues a run from a checkpoint. With the checkpoint's scene unchanged and the same
    /// options, the run continues bit for bit as if it had never stopped. The scene's walls may
    /// be changed (e.g. a gate removed): wall contacts are then found afresh and the forces
    /// recomputed from the restored particles, contacts and tangential histories. The speed
    /// guard's default bound is [`crate::Scene::speed_bound`] of the restored state with its
    /// overlaps measured as [`Simulation::new`] measures a scene's (one force evaluation whose
    /// results are discarded: the restored state is uploaded again). The options'
    /// `search.contact_capacity` may be larger than the checkpoint's (a run stopped by
    /// [`DemError::ContactOverflow`] continues from its last checkpoint with a larger one); the
    /// forces do not depend on it.
    ///
    /// # Errors
    /// [`DemError::CheckpointMismatch`] when the precision or the physics differ from the options
    /// and scene, or the contact capacity is smaller than the checkpoint's; any error of
    /// [`Simulation::new`].
    pub fn from_checkpoint(
        device: &Device,
        checkpoint: &Checkpoint,
        options: &SimulationOptions,
    ) -> Result<Simulation> {
        let mismatch = |field, found: String, expected: String| DemError::CheckpointMismatch {
            field,
            found,
            expected,
        };
        let o = &options.search;
        if o.precision != checkpoint.precision {
            return Err(mismatch(
                "precision",
                format!("{:?}", checkpoint.precision),
                format!("{:?}", o.precision),
            ));
        }
        // A larger capacity holds the checkpoint's lists too (a run stopped by a contact
        // overflow continues from its last checkpoint with one); a smaller one might not.
        if o.contact_capacity < checkpoint.contact_capacity {
            return Err(mismatch(
                "contact_capacity",
                checkpoint.contact_capacity.to_string(),
                format!("{} (at least the checkpoint's)", o.contact_capacity),
            ));
        }
        let features = checkpoint.scene.features();
        if features != checkpoint.features {
            return Err(mismatch(
                "features",
                format!("{:?}", checkpoint.features),
                format!("{features:?}"),
            ));
        }
        if checkpoint.scene.materials != checkpoint.saved_materials {
            // The device holds 1/m of each particle from the saved densities.
            return Err(mismatch(
                "materials",
                format!("{:?}", checkpoint.saved_materials),
                format!("{:?}", checkpoint.scene.materials),
            ));
        }
        let n = checkpoint.scene.particles.len();
        let raw = &checkpoint.raw;
        check_lists(
            "contact",
            (&raw.contact_counts, &raw.contact_ids, &raw.history),
            4 * checkpoint.precision.bytes() as usize,
            checkpoint.contact_capacity as usize,
            n,
            n,
        )?;
        check_symmetric(&raw.contact_counts, &raw.contact_ids)?;
        // The device indexes the lists with 32-bit words (a checkpoint gathered from ranks may
        // hold more entries than one device can).
        check_list_entries(
            "checkpoint contact list entries",
            raw.contact_ids.len() as u64,
        )?;
        check_list_entries("checkpoint wall list entries", raw.wall_ids.len() as u64)?;
        let mut sim = Simulation::build(
            device,
            &checkpoint.scene,
            options,
            options.dt != checkpoint.dt,
        )?;
        let same_walls = checkpoint.scene.walls == checkpoint.saved_walls
            && o.wall_contact_capacity == checkpoint.wall_contact_capacity;
        sim.upload_state(checkpoint, same_walls)?;
        // The time of the restored state, for the DSL functions of the evaluations below.
        sim.time = checkpoint.time();
        sim.prescribe_wall_velocities()?;
        // The speed bound takes the restored overlaps, measured as Simulation::new measures a
        // scene's: one force evaluation with the overlap guard at 0. It moves the lists,
        // histories and forces, so the restored state is uploaded again after it.
        let (overlap, guards) = sim.evaluate_measuring_overlaps()?;
        sim.finish_measurement(guards)?;
        sim.upload_state(checkpoint, same_walls)?;
        if !same_walls {
            // Wall contacts afresh; the restored forces serve the dampers' velocity estimate and
            // the springs do not move in this evaluation.
            sim.contacts_and_forces(false)?;
            sim.check_guards()?;
        }
        sim.steps = checkpoint.steps;
        if let Some(a) = &mut sim.adaptive_skin {
            // The restored run's window begins here (the device counts rebuilds from the
            // restore's).
            a.begin_window(checkpoint.steps);
        }
        // With the checkpoint's step the time counts on from the checkpoint's origin (as in the
        // run that wrote it, to the last bit: a run restored at every migration keeps its
        // times); with another, from the restored time.
        sim.time_origin = if options.dt == checkpoint.dt {
            checkpoint.time_origin
        } else {
            (sim.time, sim.steps)
        };
        sim.set_speed_bound(default_speed_bound(options, || {
            checkpoint.scene.speed_bound(overlap)
        }));
        Ok(sim)
    }

    /// Writes the checkpoint's device state into the simulation's buffers: particles, contact
    /// lists, tangential histories, wall displacements and, with `same_walls`, wall contacts.
    fn upload_state(&mut self, checkpoint: &Checkpoint, same_walls: bool) -> Result<()> {
        let n = checkpoint.scene.particles.len();
        let raw = &checkpoint.raw;
        let d = self.device.clone();
        // The slots as the run left them (its sums over contacts ran in their order), and the
        // materials by slot.
        let ids: Vec<u32> = match raw.particle_ids.is_empty() {
            true => (0..n as u32).collect(),
            false => raw.particle_ids.clone(),
        };
        let materials: Vec<u32> = checkpoint
            .scene
            .particles
            .iter()
            .map(|p| p.material as u32)
            .collect();
        d.write(&mut self.state.material, &by_slot(&materials, &ids))?;
        d.write(&mut self.state.particle_id, &ids)?;
        self.state.positions.write_bytes(&d, &raw.pos_radius)?;
        self.state
            .velocities
            .write_bytes(&d, "checkpoint velocities", &raw.velocities)?;
        if let Some(o) = &mut self.state.omegas {
            o.write_bytes(&d, "checkpoint angular velocities", &raw.omegas)?;
        }
        // Forces and torques: `real4` in the file, three packed reals on the device.
        self.state
            .forces
            .write_bytes_from_real4(&d, "checkpoint forces", &raw.forces)?;
        if let Some(t) = &mut self.state.torques {
            t.write_bytes_from_real4(&d, "checkpoint torques", &raw.torques)?;
        }
        let real4 = 4 * self.spec.precision.bytes() as usize;
        let real = real4 / 4;
        // The packed lists are the compact ones, given each particle's first entry.
        let (starts, ids, history) = (
            starts_of(&raw.contact_counts),
            &raw.contact_ids,
            &raw.history,
        );
        let (wall_starts, wall_ids, wall_history) = (
            starts_of(&raw.wall_counts),
            &raw.wall_ids,
            &raw.wall_history,
        );
        let wall_needed = if same_walls { wall_ids.len() } else { 0 };
        if ids.len() > self.list_storage() || wall_needed > self.storage_of(true) {
            self.grow_lists([ids.len() as u32, wall_needed as u32])?;
        }
        // The restored lists are rebuilt by the next evaluation (the checkpoint keeps no
        // reference positions); their histories are carried over by the rebuild. The device's
        // step counter starts again from the checkpoint's step.
        d.write(&mut self.state.skin_state, &REBUILD_START)?;
        self.step_base = checkpoint.steps;
        let lists = self.search.lists_mut();
        d.write(&mut lists.starts, &starts)?;
        d.write(&mut lists.ids, ids)?;
        if let Some(springs) = &mut self.state.springs {
            // Each pair's spring once, from its owner's entry (the rebuild word's start names
            // buffer a as the current one).
            let (spring_start, owned) = owned_springs(&starts, ids, &narrow(history, real), real);
            let mut bytes = owned;
            let current = springs.current_mut(REBUILD_START[rebuild_word::SPRINGS]);
            bytes.resize(current.len() * 3 * real, 0);
            current.write_bytes(&d, "checkpoint springs", &bytes)?;
            d.write(&mut springs.start, &spring_start)?;
        }
        if let Some(w) = &mut self.state.walls {
            // A wall kept at its index keeps its displacement; a new wall starts from its shape.
            let offsets: Vec<[f64; 4]> = checkpoint
                .scene
                .walls
                .iter()
                .enumerate()
                .map(|(k, wall)| {
                    match (
                        checkpoint.saved_walls.get(k),
                        checkpoint.wall_offsets.get(k),
                    ) {
                        (Some(saved), Some(o)) if saved.shape == wall.shape => {
                            [o[0], o[1], o[2], 0.0]
                        }
                        _ => [0.0; 4],
                    }
                })
                .collect();
            w.offsets.write(&d, &offsets)?;
            if same_walls {
                check_lists(
                    "wall contact",
                    (&raw.wall_counts, wall_ids, wall_history),
                    real4,
                    checkpoint.wall_contact_capacity as usize,
                    n,
                    w.info.len(),
                )?;
                d.write(&mut w.lists.starts, &wall_starts)?;
                d.write(&mut w.lists.ids, wall_ids)?;
                if let Some(h) = &mut w.history {
                    let mut bytes = narrow(wall_history, real);
                    bytes.resize(h.len() * 3 * real, 0);
                    h.write_bytes(&d, "checkpoint wall history", &bytes)?;
                }
            } else {
                // No wall contacts before the new walls' are found.
                d.write(&mut w.lists.starts, &vec![0u32; n + 1])?;
                if let Some(h) = &mut w.history {
                    let len = h.len();
                    h.write(&d, &vec![[0.0; 3]; len])?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restored_contact_lists_must_be_symmetric() {
        // 0 lists 1, 1 lists 0 and 2, 2 lists 1.
        assert!(check_symmetric(&[1, 2, 1], &[1, 0, 2, 1]).is_ok());
        let err = check_symmetric(&[1, 1, 1], &[1, 0, 1])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("particle 2 lists 1, but 1 does not list 2"),
            "{err}"
        );
    }

    #[test]
    fn restored_lists_are_checked() {
        // Two particles, at most two entries each, one history byte per entry.
        let check = |counts: &[u32], ids: &[u32], history: &[u8]| {
            check_lists("c", (counts, ids, history), 1, 2, 2, 2)
        };
        assert!(check(&[1, 2], &[1, 0, 1], &[]).is_ok());
        assert!(check(&[1, 2], &[1, 0, 1], &[7, 8, 9]).is_ok());
        let err = check(&[3, 0], &[0, 1, 0], &[]).unwrap_err().to_string();
        assert!(err.contains("more than 2"), "{err}");
        assert!(check(&[2, 0], &[1, 0], &[]).is_err(), "descending");
        assert!(check(&[1, 0], &[7], &[]).is_err(), "id out of range");
        assert!(check(&[1], &[0], &[]).is_err(), "wrong count");
        assert!(check(&[1, 1], &[1], &[]).is_err(), "fewer ids than entries");
        assert!(check(&[1, 1], &[1, 0], &[7]).is_err(), "history too short");
    }

    #[test]
    fn compact_lists_pack_to_their_entries() {
        // Storage of 6 entries, 3 used; one history byte per entry.
        let (counts, ids, history) = packed(
            &[0, 1, 1, 3],
            vec![5, 6, 7, 0, 0, 0],
            vec![1, 2, 3, 0, 0, 0],
            1,
        );
        assert_eq!(
            (counts, ids, history),
            (vec![1, 0, 2], vec![5, 6, 7], vec![1, 2, 3])
        );
        assert_eq!(starts_of(&[1, 0, 2]), [0, 1, 1, 3]);
    }
}
