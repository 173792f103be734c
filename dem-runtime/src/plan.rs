//! The allocation plan of a whole simulation, computed without a device.
//!
//! [`SimulationPlan`] lists every buffer [`Simulation::new`](crate::Simulation::new) allocates
//! for a scene: the contact search's ([`SearchPlan`]) and the solver's. It is what the memory
//! benchmark reports for cases too large to allocate, and what the simulation checks against the
//! device before allocating anything. A test builds simulations of several scenes and compares
//! their live buffers with the plan, name by name and byte by byte.

use dem_codegen::{Features, Spec};

use crate::contact_search::SearchPlan;
use crate::error::Result;
use crate::materials;
use crate::memory::{Category, MemoryPlan};
use crate::scene::Scene;
use crate::solver::SimulationOptions;
use crate::walls::wall_elements;

/// Every buffer a simulation of a scene allocates, and its spec.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationPlan {
    /// The contact search's part (positions included).
    pub search: SearchPlan,
    /// All buffers: the search's, then the solver's.
    pub memory: MemoryPlan,
}

impl SimulationPlan {
    /// Plans the simulation of `scene` with `options`. Validates the scene and the search options
    /// but not the time step, and needs no device.
    ///
    /// # Errors
    /// An invalid scene or search options, a UGM grid too large to address, or walls that cannot
    /// be converted to device elements.
    pub fn new(scene: &Scene, options: &SimulationOptions) -> Result<SimulationPlan> {
        scene.validate()?;
        let features = simulation_features(scene, options);
        let mut search_options = options.search;
        search_options.features = features;
        let n = scene.particles.len() as u64;
        let search = SearchPlan::new(&search_options, scene.particles.len(), scene.max_radius())?;
        let spec: Spec = search.spec;
        let real4 = 4 * spec.precision.bytes();
        let real = spec.precision.bytes();
        let capacity = u64::from(spec.contact_capacity);

        let mut memory = search.memory.clone();
        let ps = Category::ParticleState;
        memory.add("vel_inv_mass", ps, n, real4);
        if features.rotation {
            memory.add("omega_inv_inertia", ps, n, real4);
        }
        memory.add("force", ps, n, real4);
        memory.add("force_next", ps, n, real4);
        if features.rotation {
            memory.add("torque", ps, n, real4);
            memory.add("torque_next", ps, n, real4);
        }
        memory.add("material", ps, n, 4);
        let pairs = materials::pair_table(&scene.materials, &scene.materials).len() as u64;
        memory.add("pair_table", Category::Other, pairs, real);
        memory.add("contact_prev_n", Category::Contacts, n, 4);
        memory.add("contact_prev_ids", Category::Contacts, n * capacity, 4);
        if features.friction {
            memory.add("history", Category::Contacts, n * capacity, real4);
            memory.add("history_prev", Category::Contacts, n * capacity, real4);
        }
        if features.walls {
            let e = wall_elements(&scene.walls, scene.wall_materials.len(), scene.max_radius())?;
            let wc = Category::Walls;
            let wcap = u64::from(spec.wall_contact_capacity);
            memory.add("wall_contact_prev_n", Category::Contacts, n, 4);
            memory.add("wall_contact_prev_ids", Category::Contacts, n * wcap, 4);
            if features.meshes {
                let grids = e.grids.len() as u64;
                memory.add("mesh_grid_origin", wc, grids, real4);
                memory.add("mesh_grid_dims", wc, grids, 16);
                memory.add("mesh_body", wc, grids, 4);
                memory.add("mesh_cell_start", wc, e.cell_start.len() as u64, 4);
                memory.add("mesh_cell_items", wc, e.cell_items.len() as u64, 4);
            }
            let bodies = e.velocities.len() as u64;
            memory.add("wall_geometry", wc, e.geometry.len() as u64, real4);
            memory.add("wall_info", wc, e.info.len() as u64, 16);
            memory.add("wall_offsets", wc, bodies, real4);
            memory.add("wall_velocities", wc, bodies, real4);
            let wall_pairs =
                materials::pair_table(&scene.materials, &scene.wall_materials).len() as u64;
            memory.add("wall_pair_table", wc, wall_pairs, real);
            memory.add("wall_contact_n", Category::Contacts, n, 4);
            memory.add("wall_contact_ids", Category::Contacts, n * wcap, 4);
            if features.friction {
                memory.add("wall_history", wc, n * wcap, real4);
                memory.add("wall_history_prev", wc, n * wcap, real4);
            }
        }
        Ok(SimulationPlan { search, memory })
    }

    /// The program's spec.
    pub fn spec(&self) -> &Spec {
        &self.search.spec
    }

    /// Bytes of all buffers.
    pub fn total_bytes(&self) -> u64 {
        self.memory.total_bytes()
    }
}

/// The physics a simulation of `scene` renders: the scene's, plus the DSL functions of `options`.
pub(crate) fn simulation_features(scene: &Scene, options: &SimulationOptions) -> Features {
    Features {
        body_force: options.body_force,
        wall_motion: options.wall_motion,
        ..scene.features()
    }
}
