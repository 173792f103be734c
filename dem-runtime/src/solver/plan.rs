//! The plan of a whole simulation: built once from a scene and options, without a device.
//!
//! [`SimulationPlan::new`] validates the scene and the options (all but the time step, which
//! [`Simulation::new`](crate::Simulation::new) checks with its policy), lays the walls out for
//! the device, plans the contact search, and lists every buffer the simulation allocates: the
//! search's ([`SearchPlan`]) and the solver's. The memory benchmark reports it for cases too
//! large to allocate; the simulation checks it against the device and then allocates exactly
//! its buffers ([`SimulationPlan::allocate`]), sizes and categories from the plan. A test builds
//! simulations of several scenes and compares their live buffers with the plan, name by name and
//! byte by byte.

use dem_codegen::{Features, Spec};

use crate::cl::memory::{Category, MemoryPlan};
use crate::error::{DemError, Limit, Result};
use crate::model::materials;
use crate::model::particles::{MAX_PARTICLES, Particle};
use crate::model::scene::Scene;
use crate::model::walls::WallElements;
use crate::search::options::SearchOptions;
use crate::search::plan::{REBUILD_WORDS, SearchPlan, check_list_entries};
use crate::search::positions::POSITIONS_BUFFER;
use crate::solver::options::SimulationOptions;
use crate::solver::reorder::plan_reorder;
use crate::solver::springs::plan_springs;

/// Every buffer a simulation of a scene allocates, and its spec.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationPlan {
    /// The contact search's part (positions included).
    pub search: SearchPlan,
    /// All buffers: the search's, then the solver's.
    pub memory: MemoryPlan,
    /// The skin of the contact lists (m): the options' or the scene's default.
    skin: f64,
    /// The solver's spec: the search's with the scene's physics and the options' DSL functions.
    pub(crate) spec: Spec,
    /// The walls laid out for the device (`None` without walls).
    pub(crate) walls: Option<WallElements>,
    /// The contact constants of every particle-material pair, and of every particle-wall
    /// material pair (empty without walls).
    pub(crate) pairs: Vec<f64>,
    pub(crate) wall_pairs: Vec<f64>,
    /// Particles planned for.
    particles: u64,
    /// Steps between renumberings (0: none, and no buffers for them).
    pub(crate) reorder_interval: u64,
}

/// The buffers [`Simulation::checkpoint`](crate::Simulation::checkpoint) reads back that hold
/// particle state: kept in the checkpoint as read.
const STATE_BUFFERS: [&str; 5] = [
    POSITIONS_BUFFER,
    "vel_inv_mass",
    "omega_inv_inertia",
    "force",
    "torque",
];

/// The buffers a checkpoint reads back that hold lists and springs: packed into the
/// checkpoint's lists, and dropped.
const LIST_BUFFERS: [&str; 7] = [
    "contact_start",
    "contact_ids",
    "spring_start",
    "springs_a",
    "wall_contact_start",
    "wall_contact_ids",
    "wall_history",
];

/// Host bytes per particle of a checkpoint besides its raw device state: the state read back
/// (three `[f64; 4]` arrays and the [`ParticleStates`](crate::ParticleStates) made from them),
/// the checkpoint's particles, and their materials.
const CHECKPOINT_BYTES_PER_PARTICLE: u64 =
    3 * 32 + 3 * 24 + 8 + std::mem::size_of::<Particle>() as u64 + 4;

/// Host bytes per particle of the upload when a simulation is built: centres and radii, the
/// positions converted, velocities and inverse masses, angular velocities and inverse inertias,
/// materials and the empty contact counts.
const BUILD_BYTES_PER_PARTICLE: u64 = 24 + 8 + 32 + 32 + 32 + 4 + 2 * 4;

/// Host bytes per particle that a simulation keeps: its masses and inertias.
const KEPT_BYTES_PER_PARTICLE: u64 = 2 * 8;

/// The planned entries of `n` particles' lists: `per_particle` each (at most the capacity), at
/// least 64.
pub(crate) fn planned_entries(n: u64, capacity: u32, per_particle: f64) -> u64 {
    ((n as f64 * per_particle.min(f64::from(capacity))).ceil() as u64).max(64)
}

impl SimulationPlan {
    /// Plans the simulation of `scene` with `options`. Validates the scene and the options but
    /// not the time step, and needs no device.
    ///
    /// # Errors
    /// An invalid scene or options ([`DemError::InvalidInput`] naming the field), a UGM grid too
    /// large to address, or walls that cannot be converted to device elements.
    pub fn new(scene: &Scene, options: &SimulationOptions) -> Result<SimulationPlan> {
        let n = scene.particles.len();
        SimulationPlan::checked(scene, n, options, || Ok(()), || Ok(()))
    }

    /// Plans the simulation of a scene like `scene` with `particles` particles, without building
    /// that scene: its materials and walls, and particles whose physics and largest radius are
    /// those of `scene`'s (a few representatives, e.g. the corners of a lattice). Memory grows
    /// with the particle count alone, so this is the plan of the full scene: what a scenario
    /// checks against the host ([`SimulationPlan::host_bytes`]) and the device before it builds
    /// a large scene.
    ///
    /// # Errors
    /// Those of [`SimulationPlan::new`]; [`DemError::InvalidInput`] for `particles` outside
    /// 1 ..= [`MAX_PARTICLES`].
    pub fn for_particle_count(
        scene: &Scene,
        particles: usize,
        options: &SimulationOptions,
    ) -> Result<SimulationPlan> {
        if particles == 0 || particles > MAX_PARTICLES {
            return Err(DemError::InvalidInput {
                field: "particles".into(),
                value: particles.to_string(),
                limit: Limit::closed(1.0, MAX_PARTICLES as f64),
            });
        }
        SimulationPlan::checked(scene, particles, options, || Ok(()), || Ok(()))
    }

    /// Host memory a simulation of this plan needs at its peak, in bytes, besides the scene it is
    /// built from: what it keeps (masses and inertias), and the larger of the upload when it is
    /// built and a checkpoint taken and written (the device buffers it reads back and the
    /// springs made of them, its raw state with the packed lists and the file's bytes encoded
    /// in place: two copies, and the particle state read back). The lists are planned at their planned
    /// storage: a run whose lists grew needs more. Output written by a run loop (frames, CSV
    /// rows) comes on top.
    pub fn host_bytes(&self) -> u64 {
        let n = self.particles;
        let real = self.spec.precision.bytes();
        let f = self.spec.features;
        let entries = |name: &str| {
            self.memory
                .buffers
                .iter()
                .find(|b| b.name == name)
                .map_or(0, |b| b.bytes / 4)
        };
        // The packed lists: a count per particle, an id per entry and, with friction, a `real4`
        // spring per entry; at most the storage's entries.
        let history = if f.friction { 4 * real } else { 0 };
        let lists = |entries: u64| {
            n.saturating_mul(4)
                .saturating_add(entries.saturating_mul(4 + history))
        };
        let walls = if f.walls {
            lists(entries("wall_contact_ids"))
        } else {
            0
        };
        let packed = lists(entries("contact_ids")).saturating_add(walls);
        let read_back = |names: &[&str]| {
            self.memory
                .buffers
                .iter()
                .filter(|b| names.contains(&b.name.as_str()))
                .fold(0u64, |sum, b| sum.saturating_add(b.bytes))
        };
        // With friction, the owned springs read back become a spring per list entry (three
        // reals) before they are widened into the packed history.
        let entry_springs = if f.friction {
            entries("contact_ids").saturating_mul(3 * real)
        } else {
            0
        };
        // The particle state read back stays in the checkpoint, with the packed lists: the
        // checkpoint and its file. The forces and torques (three reals on the device) are kept
        // widened to four: their read-back copies are dropped, as are the list buffers read back
        // and the springs made of them once the lists are packed; counted once.
        let forces = read_back(&["force", "torque"]);
        let raw = read_back(&STATE_BUFFERS)
            .saturating_add(forces / 3)
            .saturating_add(packed);
        let checkpoint = raw
            .saturating_mul(2)
            .saturating_add(forces)
            .saturating_add(read_back(&LIST_BUFFERS))
            .saturating_add(entry_springs)
            .saturating_add(n.saturating_mul(CHECKPOINT_BYTES_PER_PARTICLE));
        let build = n.saturating_mul(BUILD_BYTES_PER_PARTICLE);
        n.saturating_mul(KEPT_BYTES_PER_PARTICLE)
            .saturating_add(checkpoint.max(build))
    }

    /// [`SimulationPlan::new`] with the simulation's own checks in their places: `precision`
    /// after the scene's validation, `time_step` after the options' limits (so that a bad input
    /// meets the checks in the order it always did).
    pub(crate) fn checked(
        scene: &Scene,
        particles: usize,
        options: &SimulationOptions,
        precision: impl FnOnce() -> Result<()>,
        time_step: impl FnOnce() -> Result<()>,
    ) -> Result<SimulationPlan> {
        let (elements, skin, max_skin) = scene.validated_wall_elements(
            options.search.skin,
            options.adaptive_skin.map(|a| a.max_skin),
        )?;
        precision()?;
        options.check_limits()?;
        time_step()?;
        let features = simulation_features(scene, options);
        if options.wall_motion.is_some() && !features.walls {
            return Err(DemError::InvalidInput {
                field: "wall_motion".into(),
                value: options.wall_motion.map_or("", |f| f.rust_name).into(),
                limit: "a wall motion needs a scene with walls".into(),
            });
        }
        let n = particles as u64;
        // The search's cells fit the largest skin; its kernels take the current one.
        let search_options = SearchOptions {
            skin: Some(max_skin),
            ..options.search
        };
        let mut search =
            SearchPlan::for_simulation(&search_options, particles, scene.max_radius())?;
        let spec = Spec {
            features,
            ..search.spec
        };
        spec.validate()?;
        let real4 = 4 * spec.precision.bytes();
        // Tangential springs, forces and torques: three packed reals.
        let real3 = 3 * spec.precision.bytes();
        let real = spec.precision.bytes();
        // Positions and wall geometry: f64 in mixed mode.
        let pos4 = 4 * spec.precision.position().bytes();
        let pos3 = 3 * spec.precision.position().bytes();
        // The compact lists' storage: planned for a settled bed, grown when the lists need more.
        let entries = planned_entries(n, spec.contact_capacity, options.list_entries_per_particle);
        // The storage grows to what the lists need, up to MAX_LIST_ENTRIES (the run then stops
        // with an error naming them); the plan starts within it.
        check_list_entries("particles × list_entries_per_particle", entries)?;
        search.memory.resize("contact_ids", entries, 4);
        let mut memory = search.memory.clone();
        let ps = Category::ParticleState;
        memory.add("vel_inv_mass", ps, n, real4);
        if features.rotation {
            memory.add("omega_inv_inertia", ps, n, real4);
        }
        // Forces and torques: three packed reals (no padding lane).
        memory.add("force", ps, n, real3);
        memory.add("force_next", ps, n, real3);
        if features.rotation {
            memory.add("torque", ps, n, real3);
            memory.add("torque_next", ps, n, real3);
        }
        memory.add("material", ps, n, 4);
        memory.add("particle_id", ps, n, 4);
        memory.add("reference", Category::Contacts, n, pos3);
        memory.add("skin_state", Category::Other, REBUILD_WORDS, 4);
        let pairs = materials::pair_table(&scene.materials, &scene.materials);
        memory.add("pair_table", Category::Other, pairs.len() as u64, real);
        plan_reorder(&mut memory, n, options.reorder_interval);
        if features.friction {
            plan_springs(&mut memory, n, entries, real3);
            memory.add("touched", Category::Contacts, n, 4);
        }
        let mut wall_pairs = Vec::new();
        let walls = if features.walls {
            let e = elements;
            let wc = Category::Walls;
            // Compact wall lists, planned for the options' candidates per particle (grown on
            // demand, as the contact lists).
            let wall_entries = planned_entries(
                n,
                spec.contact_capacity.min(spec.wall_contact_capacity),
                options.wall_entries_per_particle,
            );
            check_list_entries("particles × wall_entries_per_particle", wall_entries)?;
            if features.friction {
                memory.add("wall_contact_prev_start", Category::Contacts, n + 1, 4);
                memory.add("wall_contact_prev_ids", Category::Contacts, wall_entries, 4);
            }
            if features.meshes {
                let grids = e.grids.len() as u64;
                memory.add("mesh_grid_origin", wc, grids, pos4);
                memory.add("mesh_grid_dims", wc, grids, 16);
                memory.add("mesh_body", wc, grids, 4);
                memory.add("mesh_cell_start", wc, e.cell_start.len() as u64, 4);
                memory.add("mesh_cell_items", wc, e.cell_items.len() as u64, 4);
            }
            let bodies = e.velocities.len() as u64;
            memory.add("wall_geometry", wc, e.geometry.len() as u64, pos4);
            memory.add("wall_info", wc, e.info.len() as u64, 16);
            memory.add("wall_offsets", wc, bodies, pos4);
            memory.add("wall_velocities", wc, bodies, real4);
            memory.add("wall_reference", wc, bodies, pos4);
            wall_pairs = materials::pair_table(&scene.materials, &scene.wall_materials);
            memory.add("wall_pair_table", wc, wall_pairs.len() as u64, real);
            memory.add("wall_contact_start", Category::Contacts, n + 1, 4);
            memory.add("wall_contact_ids", Category::Contacts, wall_entries, 4);
            if features.friction {
                memory.add("wall_history", wc, wall_entries, real3);
                memory.add("wall_history_prev", wc, wall_entries, real3);
            }
            Some(e)
        } else {
            None
        };
        Ok(SimulationPlan {
            search,
            memory,
            skin,
            spec,
            walls,
            pairs,
            wall_pairs,
            particles: n,
            reorder_interval: options.reorder_interval,
        })
    }

    /// The solver program's spec (the contact search's spec with the physics).
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// The skin of the contact lists in m ([`SearchOptions::skin`], by default
    /// [`Scene::default_skin`]).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// Bytes of all buffers.
    pub fn total_bytes(&self) -> u64 {
        self.memory.total_bytes()
    }

    /// Planned bytes per particle of each category ([`Category::ALL`] order), and in all.
    pub fn bytes_per_particle(&self) -> (Vec<(Category, f64)>, f64) {
        let n = self.search.particles.max(1) as f64;
        let report = self.memory.report();
        let per = Category::ALL
            .iter()
            .map(|&c| (c, report.category_bytes(c) as f64 / n))
            .collect();
        (per, report.total_bytes() as f64 / n)
    }
}

/// The physics a simulation of `scene` renders: the scene's, plus the DSL functions of `options`.
fn simulation_features(scene: &Scene, options: &SimulationOptions) -> Features {
    Features {
        body_force: options.body_force,
        wall_motion: options.wall_motion,
        ..scene.features()
    }
}
