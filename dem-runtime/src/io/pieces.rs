//! A checkpoint taken apart into one piece per particle and put together again, in any order
//! and with pieces of other checkpoints of the same run: what the ranks of a distributed run
//! exchange when particles move between them (`dem::distributed`).
//!
//! A piece holds its particle's exact device state (centre and radius, velocity and inverse
//! mass, angular velocity and inverse inertia, the last step's force and torque, in the run's
//! precision), its contact list entries with their tangential springs (in its own orientation),
//! and its wall contacts with theirs. A checkpoint assembled from pieces restores to the state
//! the pieces came from, bit for bit ([`Simulation::from_checkpoint`]).
//!
//! [`Simulation::from_checkpoint`]: crate::Simulation::from_checkpoint

use std::path::Path;

use crate::error::{DemError, Result};
use crate::io::checkpoint::{Checkpoint, RawState};
use crate::io::lists::offsets;
use crate::model::particles::Particle;

/// One contact list entry of a piece: the partner (an index into the pieces, or any id the
/// caller maps to one before [`Checkpoint::assemble`]) and the entry's tangential spring as
/// the device stores it (one `real4` of the run's precision; empty without friction).
#[derive(Debug, Clone, PartialEq)]
pub struct PieceContact {
    /// The partner particle, or wall.
    pub partner: u64,
    /// The spring's bytes in this particle's orientation (the partner's is the negation).
    pub spring: Vec<u8>,
}

/// One particle of a checkpoint with everything that moves with it ([`Checkpoint::pieces`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ParticlePiece {
    /// The particle (its state rounded to f64, exact in every precision: f32 values widen
    /// exactly).
    pub particle: Particle,
    /// Its contact list entries, by partner.
    pub contacts: Vec<PieceContact>,
    /// Its wall contacts: partners are the run's wall elements (a mesh has one per triangle).
    pub wall_contacts: Vec<PieceContact>,
    /// The device bytes of its slot in the five state arrays (positions, velocities, angular
    /// velocities, forces, torques; the last two and the angular one empty without rotation).
    state: [Vec<u8>; 5],
}

impl ParticlePiece {
    /// The piece as bytes ([`ParticlePiece::decode`] reads them back): for moving it between
    /// processes.
    pub fn encode(&self, out: &mut Vec<u8>) {
        let p = &self.particle;
        let mut put = |x: f64| out.extend_from_slice(&x.to_le_bytes());
        for v in [p.position, p.velocity, p.angular_velocity] {
            v.into_iter().for_each(&mut put);
        }
        put(p.radius);
        out.extend_from_slice(&(p.material as u64).to_le_bytes());
        for bytes in &self.state {
            push_bytes(out, bytes);
        }
        for list in [&self.contacts, &self.wall_contacts] {
            out.extend_from_slice(&(list.len() as u64).to_le_bytes());
            for c in list {
                out.extend_from_slice(&c.partner.to_le_bytes());
                push_bytes(out, &c.spring);
            }
        }
    }

    /// The piece [`ParticlePiece::encode`] wrote at the start of `bytes`, and the bytes after it.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for bytes that end early.
    pub fn decode(bytes: &[u8]) -> Result<(ParticlePiece, &[u8])> {
        let mut r = Reader { bytes, at: 0 };
        let vector = |r: &mut Reader| -> Result<[f64; 3]> { Ok([r.f64()?, r.f64()?, r.f64()?]) };
        let (position, velocity, angular_velocity) =
            (vector(&mut r)?, vector(&mut r)?, vector(&mut r)?);
        let radius = r.f64()?;
        let material = r.u64()? as usize;
        let state = [r.bytes()?, r.bytes()?, r.bytes()?, r.bytes()?, r.bytes()?];
        let list = |r: &mut Reader| -> Result<Vec<PieceContact>> {
            let len = r.u64()?;
            (0..len)
                .map(|_| {
                    Ok(PieceContact {
                        partner: r.u64()?,
                        spring: r.bytes()?,
                    })
                })
                .collect()
        };
        let (contacts, wall_contacts) = (list(&mut r)?, list(&mut r)?);
        let piece = ParticlePiece {
            particle: Particle {
                position,
                velocity,
                angular_velocity,
                radius,
                material,
            },
            contacts,
            wall_contacts,
            state,
        };
        Ok((piece, &bytes[r.at..]))
    }
}

fn push_bytes(out: &mut Vec<u8>, bytes: &[u8]) {
    out.extend_from_slice(&(bytes.len() as u64).to_le_bytes());
    out.extend_from_slice(bytes);
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take(&mut self, len: usize) -> Result<&[u8]> {
        let end = self.at.checked_add(len).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(DemError::InvalidInput {
                field: "particle piece".into(),
                value: format!("{} bytes", self.bytes.len()),
                limit: format!("the piece needs {len} bytes at byte {}", self.at).into(),
            });
        };
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn u64(&mut self) -> Result<u64> {
        let mut w = [0u8; 8];
        w.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(w))
    }

    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_bits(self.u64()?))
    }

    fn bytes(&mut self) -> Result<Vec<u8>> {
        let len = self.u64()? as usize;
        Ok(self.take(len)?.to_vec())
    }
}

/// The spring's negation: the sign bit of each of its first three reals of `real` bytes (the
/// fourth lane is padding).
fn negated(spring: &[u8], real: usize) -> Vec<u8> {
    let mut out = spring.to_vec();
    for value in out.chunks_exact_mut(real).take(3) {
        value[real - 1] ^= 0x80;
    }
    out
}

/// The error of an assembly that cannot be restored.
fn unfit(problem: String) -> DemError {
    DemError::Checkpoint {
        path: "<assembled pieces>".into(),
        problem,
    }
}

impl Checkpoint {
    /// The checkpoint's particles as pieces, in id order; each contact's partner is the
    /// partner's id (its index in the result).
    pub fn pieces(&self) -> Vec<ParticlePiece> {
        let raw = &self.raw;
        let n = self.scene.particles.len();
        let slots: Vec<usize> = match raw.particle_ids.is_empty() {
            true => (0..n).collect(),
            false => raw.particle_ids.iter().map(|&id| id as usize).collect(),
        };
        let mut slot_of = vec![0usize; n];
        for (slot, &id) in slots.iter().enumerate() {
            slot_of[id] = slot;
        }
        let real4 = 4 * self.precision.bytes() as usize;
        let pos4 = 4 * self.precision.position().bytes() as usize;
        let lane = |bytes: &[u8], width: usize, slot: usize| -> Vec<u8> {
            bytes
                .get(slot * width..(slot + 1) * width)
                .map_or_else(Vec::new, <[u8]>::to_vec)
        };
        // Each slot's entries in the packed lists, at the prefix sums of the counts (a list
        // short of its count reads as fewer entries, never out of bounds).
        let (contacts_at, walls_at) = (offsets(&raw.contact_counts), offsets(&raw.wall_counts));
        let entries = |at: &[usize], ids: &[u32], history: &[u8], slot: usize| {
            let first = at.get(slot).copied().unwrap_or(0);
            let end = at.get(slot + 1).copied().unwrap_or(first).min(ids.len());
            (first..end)
                .map(|k| PieceContact {
                    partner: u64::from(ids[k]),
                    spring: lane(history, real4, k),
                })
                .collect::<Vec<_>>()
        };
        (0..n)
            .map(|id| {
                let slot = slot_of[id];
                let mut contacts = entries(&contacts_at, &raw.contact_ids, &raw.history, slot);
                for c in &mut contacts {
                    c.partner = slots[c.partner as usize] as u64;
                }
                contacts.sort_by_key(|c| c.partner);
                ParticlePiece {
                    particle: self.scene.particles[id],
                    contacts,
                    wall_contacts: entries(&walls_at, &raw.wall_ids, &raw.wall_history, slot),
                    state: [
                        lane(&raw.pos_radius, pos4, slot),
                        lane(&raw.velocities, real4, slot),
                        lane(&raw.omegas, real4, slot),
                        lane(&raw.forces, real4, slot),
                        lane(&raw.torques, real4, slot),
                    ],
                }
            })
            .collect()
    }

    /// The run without its particles (`self.assemble(&[])`) as bytes for another process,
    /// with the scene a restart changed (the discharge's walls, say) and the walls and materials
    /// it was saved with, which [`Checkpoint::to_bytes`] does not keep apart (a file holds the
    /// scene as saved): [`Checkpoint::frame_from_bytes`] reads it back as this frame.
    ///
    /// # Errors
    /// Those of [`Checkpoint::assemble`].
    pub fn frame_to_bytes(&self) -> Result<Vec<u8>> {
        let frame = self.assemble(&[])?;
        let mut saved = frame.clone();
        saved.scene.walls.clone_from(&self.saved_walls);
        saved.scene.materials.clone_from(&self.saved_materials);
        let mut changed = frame;
        changed
            .wall_offsets
            .resize(changed.scene.walls.len(), [0.0; 3]);
        let (saved, changed) = (saved.to_bytes(), changed.to_bytes());
        let mut bytes = (saved.len() as u64).to_le_bytes().to_vec();
        bytes.extend(saved);
        bytes.extend(changed);
        Ok(bytes)
    }

    /// The frame of [`Checkpoint::frame_to_bytes`] (`path` names the source in errors).
    ///
    /// # Errors
    /// [`DemError::Checkpoint`] for bytes that are not such a frame.
    pub fn frame_from_bytes(bytes: &[u8], path: &Path) -> Result<Checkpoint> {
        let saved_len = bytes
            .get(..8)
            .and_then(|w| w.try_into().ok())
            .map(u64::from_le_bytes)
            .and_then(|n| usize::try_from(n).ok())
            .filter(|&n| n <= bytes.len() - 8)
            .ok_or_else(|| DemError::Checkpoint {
                path: path.display().to_string(),
                problem: "not a frame: its first part's length is missing or too long".into(),
            })?;
        let (saved, changed) = bytes[8..].split_at(saved_len);
        let mut frame = Checkpoint::decode(saved, path)?;
        let changed = Checkpoint::decode(changed, path)?;
        frame.scene = crate::Scene {
            particles: std::mem::take(&mut frame.scene.particles),
            ..changed.scene
        };
        Ok(frame)
    }

    /// A checkpoint of this one's run (its materials, walls, gravity, precision, physics,
    /// capacities, time step, step count and wall displacements) whose particles are `pieces`,
    /// piece `k` particle `k`, each contact's partner an index into `pieces`. The contact lists
    /// are made symmetric: a pair listed by one side only is listed by both, the other side's
    /// spring the exact negation. Where both list it, the lower index's spring is the pair's.
    ///
    /// # Errors
    /// [`DemError::Checkpoint`] for pieces of another precision or physics, a partner out of
    /// range or the particle itself, or more entries than the capacities (wall element ids are
    /// checked by [`crate::Simulation::from_checkpoint`]).
    pub fn assemble(&self, pieces: &[ParticlePiece]) -> Result<Checkpoint> {
        let n = pieces.len();
        let real = self.precision.bytes() as usize;
        let real4 = 4 * real;
        let pos4 = 4 * self.precision.position().bytes() as usize;
        let (friction, rotation) = (self.features.friction, self.features.rotation);
        let (walls, wall_friction) = (self.features.walls, self.features.walls && friction);
        let widths = [
            pos4,
            real4,
            if rotation { real4 } else { 0 },
            real4,
            if rotation { real4 } else { 0 },
        ];
        let spring_width = if friction { real4 } else { 0 };
        let mut raw = RawState::default();
        let mut lists: Vec<Vec<PieceContact>> = Vec::with_capacity(n);
        for (k, piece) in pieces.iter().enumerate() {
            for (bytes, &width) in piece.state.iter().zip(&widths) {
                if bytes.len() != width {
                    return Err(unfit(format!(
                        "piece {k}: state of {} bytes where this run's precision and physics have {width}",
                        bytes.len()
                    )));
                }
            }
            let [p, v, w, f, t] = &piece.state;
            raw.pos_radius.extend_from_slice(p);
            raw.velocities.extend_from_slice(v);
            raw.omegas.extend_from_slice(w);
            raw.forces.extend_from_slice(f);
            raw.torques.extend_from_slice(t);
            let mut list = Vec::with_capacity(piece.contacts.len());
            for c in &piece.contacts {
                if c.partner >= n as u64 || c.partner == k as u64 {
                    return Err(unfit(format!(
                        "piece {k} lists partner {} of {n} pieces",
                        c.partner
                    )));
                }
                if c.spring.len() != spring_width {
                    return Err(unfit(format!(
                        "piece {k}: a spring of {} bytes where this run has {spring_width}",
                        c.spring.len()
                    )));
                }
                list.push(c.clone());
            }
            lists.push(list);
        }
        // Symmetric lists: each entry's mirror added where its partner lacks it.
        let mut mirrors: Vec<Vec<PieceContact>> = vec![Vec::new(); n];
        for (k, list) in lists.iter().enumerate() {
            for c in list {
                let j = c.partner as usize;
                if lists[j].iter().all(|m| m.partner != k as u64) {
                    mirrors[j].push(PieceContact {
                        partner: k as u64,
                        spring: negated(&c.spring, real),
                    });
                }
            }
        }
        for (list, more) in lists.iter_mut().zip(mirrors) {
            list.extend(more);
            list.sort_by_key(|c| c.partner);
            list.dedup_by_key(|c| c.partner);
        }
        // The pair's spring is its lower index's: the higher side's becomes its negation.
        for k in 0..n {
            for e in 0..lists[k].len() {
                let j = lists[k][e].partner as usize;
                if j < k {
                    let owner = lists[j].iter().find(|m| m.partner == k as u64);
                    if let Some(owner) = owner {
                        lists[k][e].spring = negated(&owner.spring, real);
                    }
                }
            }
        }
        let capacity = self.contact_capacity as usize;
        let wall_capacity = self.wall_contact_capacity as usize;
        // The lists packed: each particle's count, then its entries after the ones before.
        for (k, (list, piece)) in lists.iter().zip(pieces).enumerate() {
            if list.len() > capacity {
                return Err(unfit(format!(
                    "piece {k} has {} contacts, more than the run's {capacity}",
                    list.len()
                )));
            }
            raw.contact_counts.push(list.len() as u32);
            for c in list {
                raw.contact_ids.push(c.partner as u32);
                if friction {
                    raw.history.extend_from_slice(&c.spring);
                }
            }
            let walled = &piece.wall_contacts;
            if !walls {
                if !walled.is_empty() {
                    return Err(unfit(format!(
                        "piece {k} has wall contacts in a run without walls"
                    )));
                }
                continue;
            }
            if walled.len() > wall_capacity {
                return Err(unfit(format!(
                    "piece {k} has {} wall contacts, more than the run's {wall_capacity}",
                    walled.len()
                )));
            }
            raw.wall_counts.push(walled.len() as u32);
            // The wall element ids are checked by the restore (it knows the elements).
            for c in walled {
                raw.wall_ids.push(c.partner as u32);
                if wall_friction {
                    if c.spring.len() != real4 {
                        return Err(unfit(format!(
                            "piece {k}: a wall spring of {} bytes where this run has {real4}",
                            c.spring.len()
                        )));
                    }
                    raw.wall_history.extend_from_slice(&c.spring);
                }
            }
        }
        let mut assembled = self.clone_without_particles();
        assembled.scene.particles = pieces.iter().map(|p| p.particle).collect();
        assembled.raw = raw;
        Ok(assembled)
    }

    /// This checkpoint without its particles' state (the frame an assembly fills).
    fn clone_without_particles(&self) -> Checkpoint {
        Checkpoint {
            scene: crate::Scene {
                particles: Vec::new(),
                ..self.scene.clone()
            },
            precision: self.precision,
            features: self.features,
            contact_capacity: self.contact_capacity,
            wall_contact_capacity: self.wall_contact_capacity,
            dt: self.dt,
            steps: self.steps,
            time_origin: self.time_origin,
            wall_offsets: self.wall_offsets.clone(),
            search: self.search.clone(),
            saved_walls: self.saved_walls.clone(),
            saved_materials: self.saved_materials.clone(),
            raw: RawState::default(),
        }
    }
}
