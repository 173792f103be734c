//! The simulation's device buffers, allocated from its plan ([`SimulationPlan::allocate`]):
//! names, sizes and categories from the plan, contents from the scene.

use dem_codegen::Precision;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::real::{Real3Buffer, Real4Buffer, RealBuffer};
use crate::error::{DemError, Result};
use crate::model::scene::Scene;
use crate::model::walls::WallElements;
use crate::search::lists::ContactListBuffers;
use crate::search::plan::REBUILD_START;
use crate::search::positions::Positions;
use crate::solver::plan::SimulationPlan;
use crate::solver::reorder::ReorderBuffers;
use crate::solver::springs::SpringBuffers;

/// The spatial grids of the mesh walls.
pub(crate) struct MeshBuffers {
    pub(crate) count: usize,
    pub(crate) origin_cell: Real4Buffer,
    pub(crate) dims: DeviceBuffer<[u32; 4]>,
    pub(crate) body: DeviceBuffer<u32>,
    pub(crate) cell_start: DeviceBuffer<u32>,
    pub(crate) cell_items: DeviceBuffer<u32>,
}

/// The walls on the device.
pub(crate) struct WallBuffers {
    /// Planes and polygons: tested by every particle.
    pub(crate) loose: usize,
    pub(crate) meshes: Option<MeshBuffers>,
    pub(crate) bodies: usize,
    pub(crate) geometry: Real4Buffer,
    pub(crate) info: DeviceBuffer<[u32; 4]>,
    pub(crate) offsets: Real4Buffer,
    pub(crate) velocities: Real4Buffer,
    pub(crate) host_velocities: Vec<[f64; 4]>,
    pub(crate) pair_table: RealBuffer<1>,
    pub(crate) materials: usize,
    /// The wall candidates (compact, as the contact lists).
    pub(crate) lists: ContactListBuffers,
    /// The lists before the last rebuild and their springs (with friction, for the remap).
    pub(crate) previous_lists: Option<ContactListBuffers>,
    pub(crate) history_prev: Option<Real3Buffer>,
    /// Tangential history of each list entry (with friction).
    pub(crate) history: Option<Real3Buffer>,
    /// The offsets the wall lists were built from.
    pub(crate) reference: Real4Buffer,
}

/// The solver's state on the device, as the plan allocates it from a scene.
pub(crate) struct SolverBuffers {
    pub(crate) masses: Vec<f64>,
    pub(crate) inertias: Vec<f64>,
    pub(crate) positions: Positions,
    pub(crate) velocities: Real4Buffer,
    pub(crate) omegas: Option<Real4Buffer>,
    /// Forces (and torques) at the current positions, three packed reals each; the `_next`
    /// buffers receive the next ones, whose kernel reads these to estimate full-step velocities
    /// for the dampers.
    pub(crate) forces: Real3Buffer,
    pub(crate) forces_next: Real3Buffer,
    pub(crate) torques: Option<Real3Buffer>,
    pub(crate) torques_next: Option<Real3Buffer>,
    pub(crate) material: DeviceBuffer<u32>,
    pub(crate) pair_table: RealBuffer<1>,
    /// The tangential springs, each pair's once (with friction).
    pub(crate) springs: Option<SpringBuffers>,
    /// Per particle, two bits for each of its first 16 owned springs: the spring in buffer a or
    /// b may be non-zero (with friction; all set at a rebuild).
    pub(crate) touched: Option<DeviceBuffer<u32>>,
    /// The positions the skin lists were built from (three packed reals each).
    pub(crate) reference: Real3Buffer,
    /// Word 0: the skin lists are rebuilt in this step; word 1: rebuilds since the start.
    pub(crate) skin_state: DeviceBuffer<u32>,
    pub(crate) walls: Option<WallBuffers>,
    /// The renumbering into cell order (a reorder interval above 0).
    pub(crate) reorder: Option<ReorderBuffers>,
    /// The particle id of each slot (the scene's order until a renumbering).
    pub(crate) particle_id: DeviceBuffer<u32>,
}

impl SimulationPlan {
    /// A planned buffer of `T` elements, allocated with the plan's name, size and category.
    fn alloc<T: bytemuck::Pod>(&self, device: &Device, name: &str) -> Result<DeviceBuffer<T>> {
        device.alloc_planned(&self.memory, name)
    }

    /// A planned buffer of `T` elements, allocated and filled with `data` (all of it).
    fn upload<T: bytemuck::Pod>(
        &self,
        device: &Device,
        name: &str,
        data: &[T],
    ) -> Result<DeviceBuffer<T>> {
        let mut buffer = self.alloc(device, name)?;
        self.check_len(name, buffer.len(), data.len())?;
        device.write(&mut buffer, data)?;
        Ok(buffer)
    }

    /// A planned buffer of reals (`N` per element) in the spec's precision, filled with `data`
    /// or zeroed.
    fn reals<const N: usize>(
        &self,
        device: &Device,
        name: &str,
        data: Option<&[[f64; N]]>,
    ) -> Result<RealBuffer<N>>
    where
        [f32; N]: bytemuck::Pod,
        [f64; N]: bytemuck::Pod,
    {
        self.reals_in(self.spec.precision, device, name, data)
    }

    /// As [`SimulationPlan::reals`] for positions and wall geometry (`pos` on the device).
    fn positions<const N: usize>(
        &self,
        device: &Device,
        name: &str,
        data: Option<&[[f64; N]]>,
    ) -> Result<RealBuffer<N>>
    where
        [f32; N]: bytemuck::Pod,
        [f64; N]: bytemuck::Pod,
    {
        self.reals_in(self.spec.precision.position(), device, name, data)
    }

    fn reals_in<const N: usize>(
        &self,
        p: Precision,
        device: &Device,
        name: &str,
        data: Option<&[[f64; N]]>,
    ) -> Result<RealBuffer<N>>
    where
        [f32; N]: bytemuck::Pod,
        [f64; N]: bytemuck::Pod,
    {
        let (len, category) = self.memory.planned(name, N as u64 * p.bytes())?;
        match data {
            Some(d) => {
                self.check_len(name, len, d.len())?;
                RealBuffer::upload(device, p, name, category, d)
            }
            None => RealBuffer::zeros(device, p, name, category, len),
        }
    }

    /// With friction, the planned previous lists `<prefix>_start` and `<prefix>_ids`, empty.
    fn previous_lists(&self, device: &Device, prefix: &str) -> Result<Option<ContactListBuffers>> {
        if !self.spec.features.friction {
            return Ok(None);
        }
        ContactListBuffers::planned(device, &self.memory, prefix).map(Some)
    }

    fn history(&self, device: &Device, name: &str) -> Result<Option<Real3Buffer>> {
        if !self.spec.features.friction {
            return Ok(None);
        }
        self.reals(device, name, None).map(Some)
    }

    fn check_len(&self, name: &str, planned: usize, given: usize) -> Result<()> {
        if planned == given {
            return Ok(());
        }
        Err(DemError::InvalidInput {
            field: format!("buffer {name:?}"),
            value: format!("{given} elements"),
            limit: format!("must be the {planned} elements planned").into(),
        })
    }

    /// The positions and radii of `scene` on the device (the first buffer of the plan).
    pub(crate) fn allocate_positions(&self, device: &Device, scene: &Scene) -> Result<Positions> {
        let centres: Vec<[f64; 3]> = scene.particles.iter().map(|p| p.position).collect();
        let radii: Vec<f64> = scene.particles.iter().map(|p| p.radius).collect();
        // The plan validated the particles (Scene::validate).
        Positions::upload_planned(
            device,
            &self.memory,
            self.spec.precision,
            &centres,
            &radii,
            scene.max_radius(),
        )
    }

    /// Allocates the solver's buffers of the plan (after the positions and the contact
    /// search's), filled from `scene`, the scene the plan was made for.
    pub(crate) fn allocate(
        &self,
        device: &Device,
        scene: &Scene,
        positions: Positions,
    ) -> Result<SolverBuffers> {
        let features = self.spec.features;
        let masses: Vec<f64> = scene
            .particles
            .iter()
            .map(|p| p.mass(scene.materials[p.material].density))
            .collect();
        let inertias: Vec<f64> = scene
            .particles
            .iter()
            .zip(&masses)
            .map(|(p, m)| 0.4 * m * p.radius * p.radius)
            .collect();
        let vel_inv_mass: Vec<[f64; 4]> = scene
            .particles
            .iter()
            .zip(&masses)
            .map(|(p, m)| [p.velocity[0], p.velocity[1], p.velocity[2], 1.0 / m])
            .collect();
        let velocities = self.reals(device, "vel_inv_mass", Some(&vel_inv_mass))?;
        let omegas = if features.rotation {
            let data: Vec<[f64; 4]> = scene
                .particles
                .iter()
                .zip(&inertias)
                .map(|(p, i)| {
                    let w = p.angular_velocity;
                    [w[0], w[1], w[2], 1.0 / i]
                })
                .collect();
            Some(self.reals(device, "omega_inv_inertia", Some(&data))?)
        } else {
            None
        };
        let forces = self.reals(device, "force", None)?;
        let forces_next = self.reals(device, "force_next", None)?;
        let (torques, torques_next) = if features.rotation {
            (
                Some(self.reals(device, "torque", None)?),
                Some(self.reals(device, "torque_next", None)?),
            )
        } else {
            (None, None)
        };
        let material: Vec<u32> = scene.particles.iter().map(|p| p.material as u32).collect();
        let material = self.upload(device, "material", &material)?;
        let pairs: Vec<[f64; 1]> = self.pairs.iter().map(|&v| [v]).collect();
        let pair_table = self.reals(device, "pair_table", Some(&pairs))?;
        let springs = match features.friction {
            true => Some(SpringBuffers::planned(
                device,
                &self.memory,
                self.spec.precision,
            )?),
            false => None,
        };
        let reference = self.positions(device, "reference", None)?;
        let touched = match features.friction {
            true => Some(self.alloc(device, "touched")?),
            false => None,
        };
        let mut skin_state = self.alloc(device, "skin_state")?;
        // The first evaluation builds the lists.
        device.write(&mut skin_state, &REBUILD_START)?;
        let walls = match &self.walls {
            Some(e) => Some(self.allocate_walls(device, scene, e)?),
            None => None,
        };
        let ids: Vec<u32> = (0..scene.particles.len() as u32).collect();
        let particle_id = self.upload(device, "particle_id", &ids)?;
        let reorder = ReorderBuffers::planned(device, &self.memory, self.reorder_interval)?;
        Ok(SolverBuffers {
            masses,
            inertias,
            positions,
            velocities,
            omegas,
            forces,
            forces_next,
            torques,
            torques_next,
            material,
            pair_table,
            springs,
            touched,
            reference,
            skin_state,
            walls,
            reorder,
            particle_id,
        })
    }

    fn allocate_walls(
        &self,
        device: &Device,
        scene: &Scene,
        e: &WallElements,
    ) -> Result<WallBuffers> {
        let previous_lists = self.previous_lists(device, "wall_contact_prev")?;
        let meshes = if self.spec.features.meshes {
            let origin_cell: Vec<[f64; 4]> = e
                .grids
                .iter()
                .map(|g| [g.origin[0], g.origin[1], g.origin[2], g.cell])
                .collect();
            let dims: Vec<[u32; 4]> = e
                .grids
                .iter()
                .map(|g| [g.dims[0], g.dims[1], g.dims[2], g.cell_offset])
                .collect();
            let body: Vec<u32> = e.grids.iter().map(|g| g.body).collect();
            Some(MeshBuffers {
                count: e.grids.len(),
                origin_cell: self.positions(device, "mesh_grid_origin", Some(&origin_cell))?,
                dims: self.upload(device, "mesh_grid_dims", &dims)?,
                body: self.upload(device, "mesh_body", &body)?,
                cell_start: self.upload(device, "mesh_cell_start", &e.cell_start)?,
                cell_items: self.upload(device, "mesh_cell_items", &e.cell_items)?,
            })
        } else {
            None
        };
        let wall_pairs: Vec<[f64; 1]> = self.wall_pairs.iter().map(|&v| [v]).collect();
        Ok(WallBuffers {
            loose: e.loose,
            meshes,
            bodies: e.velocities.len(),
            geometry: self.positions(device, "wall_geometry", Some(&e.geometry))?,
            info: self.upload(device, "wall_info", &e.info)?,
            offsets: self.positions(device, "wall_offsets", None)?,
            velocities: self.reals(device, "wall_velocities", Some(&e.velocities))?,
            host_velocities: e.velocities.clone(),
            pair_table: self.reals(device, "wall_pair_table", Some(&wall_pairs))?,
            materials: scene.wall_materials.len(),
            lists: ContactListBuffers::planned(device, &self.memory, "wall_contact")?,
            previous_lists,
            history_prev: self.history(device, "wall_history_prev")?,
            history: self.history(device, "wall_history")?,
            reference: self.positions(device, "wall_reference", None)?,
        })
    }
}
