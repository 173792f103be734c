//! Checkpoints: the full state of a simulation in a versioned binary file with a CRC-32.
//!
//! Layout (little-endian): the magic `DEMCKPT\0`, the format version (`u32`), the body length
//! (`u64`), the body, and the CRC-32 of the body (`u32`). The body holds the spec's precision,
//! features and capacities, time step, step count, gravity, materials, walls (with their current
//! velocities and displacements), particle materials, and the raw device bytes of positions,
//! velocities, angular velocities, forces, torques, contact lists, tangential histories and wall
//! contacts, so a restored run continues bit for bit; from version 2 on, it ends with the run's
//! contact search ([`SearchRecord`]), and from version 3 on with each device slot's particle id
//! (the solver renumbers its particles into cell order: the raw buffers and the lists are in the
//! order of the slots, the scene's particles in id order). From version 4 on the lists are
//! packed ([`RawState`]: each particle's count, then only the entries); versions 1 to 3 kept
//! them in fixed slots of the capacities (zeros past each count) and are still read, converted
//! to packed lists (versions 1 and 2 with their slots in id order). From version 5 on the body
//! ends with the origin the simulated time counts from (`f64` time, `u64` step: time = t0 +
//! (steps − s0) · dt): a run continued with another time step is no longer at `steps · dt`, and
//! restored again with its time step it counts on from the same origin, bit for bit; older files
//! count from (0, 0). Files are
//! written to a temporary name and renamed, so a crash never leaves a half-written checkpoint
//! under the final name.

use std::path::Path;

use dem_codegen::{Features, Precision};

use crate::error::{DemError, Result};
use crate::io::codec::{Reader, Writer, corrupt};
use crate::model::materials::Material;
use crate::model::particles::Particle;
use crate::model::scene::Scene;
use crate::model::walls::{Wall, WallShape};

pub use crate::io::search_record::SearchRecord;

/// The file's first bytes.
pub const CHECKPOINT_MAGIC: &[u8; 8] = b"DEMCKPT\0";
/// The format version this build writes; it reads this one and versions 1 to 4.
pub const CHECKPOINT_VERSION: u32 = 5;

/// Raw device bytes of every state buffer (in the spec's precision), by device slot.
///
/// The contact and wall lists are packed (CSR-like): a count per slot, then the entries of all
/// slots one after the other, slot `i`'s at the prefix sum of the counts before it
/// ([`crate::io::lists::offsets`]); no entry is kept past a count.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RawState {
    pub(crate) pos_radius: Vec<u8>,
    pub(crate) velocities: Vec<u8>,
    pub(crate) omegas: Vec<u8>,
    pub(crate) forces: Vec<u8>,
    pub(crate) torques: Vec<u8>,
    /// Each slot's contact list entries (n, each at most the contact capacity).
    pub(crate) contact_counts: Vec<u32>,
    /// The partners' slots of all entries (the sum of the counts), ascending in each list.
    pub(crate) contact_ids: Vec<u32>,
    /// Each entry's tangential spring, a `real4` (the fourth lane zero): the sum of the counts
    /// × 4 reals, or empty without friction.
    pub(crate) history: Vec<u8>,
    /// Each slot's wall contacts (n, or empty without walls).
    pub(crate) wall_counts: Vec<u32>,
    /// The wall elements of all wall entries (the sum of the wall counts).
    pub(crate) wall_ids: Vec<u32>,
    /// Each wall entry's spring, a `real4`: the sum of the wall counts × 4 reals, or empty.
    pub(crate) wall_history: Vec<u8>,
    /// The particle id of each slot (format 3; empty: the slots are in id order).
    pub(crate) particle_ids: Vec<u32>,
}

/// A checkpoint in memory: the scene as it is at the checkpoint's time (particles at their
/// positions and velocities, walls with their current velocities) and the exact device state.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// The scene now; its particles carry the state rounded to f64.
    pub scene: Scene,
    /// Precision of the run.
    pub precision: Precision,
    /// Physics of the run.
    pub features: Features,
    /// Contacts per particle of the run.
    pub contact_capacity: u32,
    /// Wall contacts per particle of the run.
    pub wall_contact_capacity: u32,
    /// Time step.
    pub dt: f64,
    /// Steps taken.
    pub steps: u64,
    /// Where the simulated time counts from, (s, step): (0, 0) for a run at one time step, and
    /// the time and step at which a continued run took another time step ([`Checkpoint::time`];
    /// files before version 5: (0, 0)).
    pub time_origin: (f64, u64),
    /// Wall displacements since time 0.
    pub wall_offsets: Vec<[f64; 3]>,
    /// The run's contact search (`None` in version 1 files, which did not record it).
    pub search: Option<SearchRecord>,
    /// The walls as saved: wall contact state is restored only while `scene.walls` equals them.
    pub(crate) saved_walls: Vec<Wall>,
    /// The particle materials as saved: the device state holds masses from their densities.
    pub(crate) saved_materials: Vec<Material>,
    pub(crate) raw: RawState,
}

/// A file of `version` around `body`: magic, version, length, body and CRC-32.
#[cfg(test)]
pub(crate) fn framed(version: u32, body: &[u8]) -> Vec<u8> {
    let mut file = Vec::with_capacity(body.len() + 24);
    file.extend_from_slice(CHECKPOINT_MAGIC);
    file.extend_from_slice(&version.to_le_bytes());
    file.extend_from_slice(&(body.len() as u64).to_le_bytes());
    file.extend_from_slice(body);
    file.extend_from_slice(&crc32fast::hash(body).to_le_bytes());
    file
}

impl Checkpoint {
    /// The simulated time in s: t0 + (steps − s0) · dt from [`Checkpoint::time_origin`], as the
    /// run computed it.
    pub fn time(&self) -> f64 {
        let (t0, s0) = self.time_origin;
        t0 + (self.steps as f64 - s0 as f64) * self.dt
    }

    /// The body of the file (the lists as [`RawState`] holds them).
    #[cfg(test)]
    pub(crate) fn encode(&self) -> Vec<u8> {
        let mut w = Writer(Vec::new());
        self.encode_into(&mut w);
        w.0
    }

    /// The file's bytes, the body encoded in place between the header and the checksum: one
    /// copy of the state beside the checkpoint, not a body and then a framed copy of it.
    fn encode_framed(&self) -> Vec<u8> {
        // Sized for the raw state, so that the file never doubles (a host memory peak of up to
        // twice its size): the walls and materials come on top.
        let mut w = Writer(Vec::with_capacity(self.raw.file_bytes() + 4096 + 24));
        w.0.extend_from_slice(CHECKPOINT_MAGIC);
        w.u32(CHECKPOINT_VERSION);
        // The body's length, known once it is written.
        w.u64(0);
        let start = w.0.len();
        self.encode_into(&mut w);
        let body_len = (w.0.len() - start) as u64;
        w.0[start - 8..start].copy_from_slice(&body_len.to_le_bytes());
        let checksum = crc32fast::hash(&w.0[start..]);
        w.u32(checksum);
        w.0
    }

    /// Appends the body to `w`.
    fn encode_into(&self, w: &mut Writer) {
        w.u8(match self.precision {
            Precision::F32 => 32,
            Precision::F64 => 64,
            Precision::Mixed => 96,
        });
        let f = self.features;
        for b in [
            f.friction,
            f.rotation,
            f.walls,
            f.rolling_resistance,
            f.meshes,
        ] {
            w.u8(u8::from(b));
        }
        w.u32(self.contact_capacity);
        w.u32(self.wall_contact_capacity);
        w.f64(self.dt);
        w.u64(self.steps);
        w.f64s(&self.scene.gravity);
        for list in [&self.scene.materials, &self.scene.wall_materials] {
            w.u32(list.len() as u32);
            list.iter().for_each(|m| w.material(m));
        }
        w.u32(self.scene.walls.len() as u32);
        for (k, wall) in self.scene.walls.iter().enumerate() {
            // A wall the restart added (beyond the saved ones) starts from its shape.
            let offset = self.wall_offsets.get(k).copied().unwrap_or([0.0; 3]);
            w.u32(wall.material as u32);
            w.f64s(&wall.velocity);
            w.f64s(&offset);
            match &wall.shape {
                WallShape::Plane { point, normal } => {
                    w.u8(0);
                    w.f64s(point);
                    w.f64s(normal);
                }
                WallShape::Polygon { vertices } => {
                    w.u8(1);
                    w.u32(vertices.len() as u32);
                    vertices.iter().for_each(|v| w.f64s(v));
                }
                WallShape::Mesh { triangles } => {
                    w.u8(2);
                    w.u32(triangles.len() as u32);
                    triangles.iter().flatten().for_each(|v| w.f64s(v));
                }
            }
        }
        w.u32s(
            &self
                .scene
                .particles
                .iter()
                .map(|p| p.material as u32)
                .collect::<Vec<_>>(),
        );
        let r = &self.raw;
        for b in [
            &r.pos_radius,
            &r.velocities,
            &r.omegas,
            &r.forces,
            &r.torques,
        ] {
            w.bytes(b);
        }
        w.u32s(&r.contact_counts);
        w.u32s(&r.contact_ids);
        w.bytes(&r.history);
        w.u32s(&r.wall_counts);
        w.u32s(&r.wall_ids);
        w.bytes(&r.wall_history);
        match &self.search {
            None => w.u8(0),
            Some(SearchRecord::Igm { hash, table_size }) => {
                w.u8(1);
                w.bytes(hash.as_bytes());
                w.u32(*table_size);
            }
            Some(SearchRecord::Ugm {
                dims,
                bucket_capacity,
            }) => {
                w.u8(2);
                dims.iter().for_each(|&d| w.u32(d));
                w.u32(*bucket_capacity);
            }
        }
        w.u32s(&r.particle_ids);
        w.f64(self.time_origin.0);
        w.u64(self.time_origin.1);
    }

    /// Writes the checkpoint atomically (temporary file, then rename).
    ///
    /// # Errors
    /// [`DemError::Io`] naming the path.
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::io::atomic::write_atomically(path, &self.to_bytes())
    }

    /// The bytes of the checkpoint's file ([`Checkpoint::decode`] reads them back): for
    /// sending a checkpoint between processes.
    pub fn to_bytes(&self) -> Vec<u8> {
        self.encode_framed()
    }

    /// Reads and verifies a checkpoint.
    ///
    /// # Errors
    /// [`DemError::Io`] when the file cannot be read; [`DemError::Checkpoint`] when it is not a
    /// checkpoint, has another version, is truncated, or fails its checksum.
    pub fn read(path: &Path) -> Result<Checkpoint> {
        let data = std::fs::read(path).map_err(|e| DemError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        Checkpoint::decode(&data, path)
    }

    /// Decodes checkpoint bytes (`path` only names the source in errors).
    ///
    /// # Errors
    /// [`DemError::Checkpoint`] as for [`Checkpoint::read`].
    pub fn decode(data: &[u8], path: &Path) -> Result<Checkpoint> {
        if data.len() < 24 || &data[..8] != CHECKPOINT_MAGIC {
            return Err(corrupt(path, "not a dem checkpoint (bad magic)"));
        }
        let version = u32::from_le_bytes([data[8], data[9], data[10], data[11]]);
        if !(1..=CHECKPOINT_VERSION).contains(&version) {
            return Err(corrupt(
                path,
                format!(
                    "format version {version}; this build reads versions 1 to {CHECKPOINT_VERSION}"
                ),
            ));
        }
        let mut len = [0u8; 8];
        len.copy_from_slice(&data[12..20]);
        let body_len = u64::from_le_bytes(len);
        if body_len != (data.len() - 24) as u64 {
            return Err(corrupt(
                path,
                format!(
                    "truncated or padded: body of {body_len} bytes, file holds {}",
                    data.len() - 24
                ),
            ));
        }
        let body = &data[20..data.len() - 4];
        let stored = u32::from_le_bytes(data[data.len() - 4..].try_into().unwrap_or([0; 4]));
        let computed = crc32fast::hash(body);
        if stored != computed {
            return Err(corrupt(
                path,
                format!("checksum mismatch: stored {stored:08x}, computed {computed:08x}"),
            ));
        }
        let mut r = Reader {
            data: body,
            at: 0,
            path,
        };
        let precision = match r.u8()? {
            32 => Precision::F32,
            64 => Precision::F64,
            96 => Precision::Mixed,
            other => return Err(corrupt(path, format!("unknown precision tag {other}"))),
        };
        let mut flags = [false; 5];
        for f in &mut flags {
            *f = r.u8()? != 0;
        }
        let features = Features {
            friction: flags[0],
            rotation: flags[1],
            walls: flags[2],
            rolling_resistance: flags[3],
            meshes: flags[4],
            // The DSL functions are code, not data: a restart takes them from its options.
            body_force: None,
            wall_motion: None,
        };
        let contact_capacity = r.u32()?;
        let wall_contact_capacity = r.u32()?;
        let dt = r.f64()?;
        let steps = r.u64()?;
        let gravity = r.f64x3()?;
        let limit = body.len() as u64;
        let mut lists = Vec::new();
        for what in ["materials", "wall materials"] {
            let n = r.count(limit / 48, what)?;
            lists.push((0..n).map(|_| r.material()).collect::<Result<Vec<_>>>()?);
        }
        let wall_materials = lists.pop().unwrap_or_default();
        let materials = lists.pop().unwrap_or_default();
        let n_walls = r.count(limit / 49, "walls")?;
        let mut walls = Vec::with_capacity(n_walls);
        let mut wall_offsets = Vec::with_capacity(n_walls);
        for k in 0..n_walls {
            let material = r.u32()? as usize;
            let velocity = r.f64x3()?;
            wall_offsets.push(r.f64x3()?);
            let shape = match r.u8()? {
                0 => WallShape::Plane {
                    point: r.f64x3()?,
                    normal: r.f64x3()?,
                },
                1 => {
                    let nv = r.count(limit / 24, "polygon vertices")?;
                    WallShape::Polygon {
                        vertices: (0..nv).map(|_| r.f64x3()).collect::<Result<_>>()?,
                    }
                }
                2 => {
                    let nt = r.count(limit / 72, "mesh triangles")?;
                    WallShape::Mesh {
                        triangles: (0..nt)
                            .map(|_| Ok([r.f64x3()?, r.f64x3()?, r.f64x3()?]))
                            .collect::<Result<_>>()?,
                    }
                }
                other => {
                    return Err(corrupt(
                        path,
                        format!("walls[{k}]: unknown shape tag {other}"),
                    ));
                }
            };
            walls.push(Wall {
                shape,
                material,
                velocity,
            });
        }
        let particle_materials = r.u32s("particle materials")?;
        let mut raw = RawState {
            pos_radius: r.bytes("positions")?,
            velocities: r.bytes("velocities")?,
            omegas: r.bytes("angular velocities")?,
            forces: r.bytes("forces")?,
            torques: r.bytes("torques")?,
            contact_counts: r.u32s("contact counts")?,
            contact_ids: r.u32s("contact ids")?,
            history: r.bytes("history")?,
            wall_counts: r.u32s("wall contact counts")?,
            wall_ids: r.u32s("wall contact ids")?,
            wall_history: r.bytes("wall history")?,
            particle_ids: Vec::new(),
        };
        let search = if version == 1 {
            None
        } else {
            match r.u8()? {
                0 => None,
                1 => {
                    let name = r.bytes("hash name")?;
                    let hash = String::from_utf8(name)
                        .map_err(|_| corrupt(path, "the hash name is not UTF-8"))?;
                    Some(SearchRecord::Igm {
                        hash,
                        table_size: r.u32()?,
                    })
                }
                2 => Some(SearchRecord::Ugm {
                    dims: [r.u32()?, r.u32()?, r.u32()?],
                    bucket_capacity: r.u32()?,
                }),
                other => return Err(corrupt(path, format!("unknown search tag {other}"))),
            }
        };
        if version >= 3 {
            raw.particle_ids = r.u32s("particle ids")?;
        }
        let time_origin = if version >= 5 {
            (r.f64()?, r.u64()?)
        } else {
            (0.0, 0)
        };
        let (t0, s0) = time_origin;
        if !(t0.is_finite() && t0 >= 0.0 && s0 <= steps) {
            return Err(corrupt(
                path,
                format!("time origin ({t0} s, step {s0}) is not a time before step {steps}"),
            ));
        }
        let capacities = [contact_capacity, wall_contact_capacity].map(|c| c as usize);
        // Versions 1 to 3: the lists in slots of the capacities, packed now.
        raw.check_or_pack(version <= 3, capacities, 4 * precision.bytes() as usize)
            .map_err(|p| corrupt(path, p))?;
        if r.at != body.len() {
            return Err(corrupt(
                path,
                format!("{} unread bytes at the end of the body", body.len() - r.at),
            ));
        }
        let n = particle_materials.len();
        let real = precision.bytes() as usize;
        let pos = precision.position().bytes() as usize;
        if raw.pos_radius.len() != n * 4 * pos || raw.velocities.len() != n * 4 * real {
            return Err(corrupt(
                path,
                "particle buffers do not match the particle count",
            ));
        }
        // Values of `width` bytes each (4: f32, 8: f64).
        let reals = |bytes: &[u8], width: usize| -> Vec<f64> {
            match width {
                4 => bytes
                    .chunks_exact(4)
                    .map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])))
                    .collect(),
                _ => bytes
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
                    .collect(),
            }
        };
        // Each id's slot (the slots in id order without a record of them).
        let mut slot_of: Vec<usize> = (0..n).collect();
        let mut seen = vec![false; n];
        for (slot, &id) in raw.particle_ids.iter().enumerate() {
            let id = id as usize;
            if id >= n || seen[id] || raw.particle_ids.len() != n {
                let problem = format!("particle ids: slot {slot} holds {id} of {n} particles");
                return Err(corrupt(
                    path,
                    format!("{problem}, out of range or repeated"),
                ));
            }
            seen[id] = true;
            slot_of[id] = slot;
        }
        let pr = reals(&raw.pos_radius, pos);
        let vel = reals(&raw.velocities, real);
        let om = reals(&raw.omegas, real);
        let walls_copy = walls.clone();
        let saved_materials = materials.clone();
        let particles = (0..n)
            .map(|id| (id, slot_of[id]))
            .map(|(id, i)| Particle {
                position: [pr[4 * i], pr[4 * i + 1], pr[4 * i + 2]],
                radius: pr[4 * i + 3],
                velocity: [vel[4 * i], vel[4 * i + 1], vel[4 * i + 2]],
                angular_velocity: if om.len() == 4 * n {
                    [om[4 * i], om[4 * i + 1], om[4 * i + 2]]
                } else {
                    [0.0; 3]
                },
                material: particle_materials[id] as usize,
            })
            .collect();
        Ok(Checkpoint {
            scene: Scene {
                materials,
                wall_materials,
                particles,
                walls,
                gravity,
            },
            precision,
            features,
            contact_capacity,
            wall_contact_capacity,
            dt,
            steps,
            time_origin,
            wall_offsets,
            search,
            saved_walls: walls_copy,
            saved_materials,
            raw,
        })
    }
}
