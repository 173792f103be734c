//! The DEM time step on the device.
//!
//! Velocity Verlet (the form LIGGGHTS calls `nve/sphere`): with the forces `F(t)` of the last step,
//! `v += dt/2 F/m; x += dt v` (and `ω += dt/2 T/I`), then contact search and forces at the new
//! positions with the half-step velocities, then `v += dt/2 F/m`. It is second order for the
//! conservative (Hertz) part. Nothing is read back inside a step.

use dem_codegen::dsl::DeviceFunction;
use dem_codegen::{Features, Precision, Spec, render_solver};
use opencl3::kernel::Kernel;

use crate::checkpoint::{Checkpoint, RawState};
use crate::contact_search::{ContactListBuffers, ContactSearch, KernelTimes, SearchOptions, guard};
use crate::device::{Device, ProgramKind};
use crate::error::{DemError, Result};
use crate::launch::{Arg, DeviceBuffer, Launcher};
use crate::materials;
use crate::memory::Category;
use crate::plan::{SimulationPlan, simulation_features};
use crate::positions::Positions;
use crate::real::{Real4Buffer, RealBuffer, real_arg};
use crate::scene::{Particle, Scene, TimeStepPolicy, TimeStepReport};
use crate::walls::wall_elements;

/// How a simulation is built, besides its scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulationOptions {
    /// Contact search, precision, capacities and work-group size.
    pub search: SearchOptions,
    /// Time step in s.
    pub dt: f64,
    /// Refuse or warn when `dt` breaks the limits below.
    pub time_step_policy: TimeStepPolicy,
    /// Largest `dt` as a fraction of the Rayleigh time (practice: 0.1 – 0.4).
    pub max_rayleigh_fraction: f64,
    /// Fewest steps per Hertz contact duration.
    pub min_steps_per_contact: f64,
    /// Characteristic impact speed for the contact duration (default: from the scene).
    pub impact_speed: Option<f64>,
    /// Largest overlap, as a fraction of the smaller radius of a contact, before the run is
    /// stopped as unstable ([`DemError::Unstable`]). The default, 1.0, catches runs that have
    /// blown up; physical overlaps of very soft materials can pass 0.5 (the paper's avalanche
    /// material, E = 9.33 MPa, reaches about 0.52 where the flow hits the dam).
    pub max_overlap: f64,
    /// A `#[dem::body_force]` function added to every particle's force, besides gravity and
    /// contacts (default: none, and no code for it). The DSL functions belong to the options, not
    /// the scene: they are code, and a restart takes them from its options.
    pub body_force: Option<&'static DeviceFunction>,
    /// A `#[dem::wall_motion]` function giving each wall body's velocity over time (default:
    /// none: the walls' constant velocities, changed by [`Simulation::set_wall_velocity`]).
    /// Needs walls.
    pub wall_motion: Option<&'static DeviceFunction>,
    /// Largest particle speed in m/s before the run is stopped as unstable (the energy guard,
    /// [`DemError::Unstable`]); `None`: [`Scene::speed_bound`] of the scene with the measured
    /// initial overlaps, or no bound when a DSL body force or wall motion is set (the scene's
    /// energy says nothing of the speeds they give: set a bound yourself there);
    /// `Some(f64::INFINITY)` turns the guard off.
    pub max_speed: Option<f64>,
    /// Largest overlap at time 0 (particle–particle, as a fraction of the smaller radius, and
    /// particle–wall, of the radius) that [`Simulation::new`] accepts; beyond it the scene is
    /// refused with [`DemError::InitialOverlap`] (default 0.05). A restart from a checkpoint is
    /// not checked: its overlaps belong to the state.
    pub max_initial_overlap: f64,
    /// Largest `|coordinate| / radius` of a particle at time 0; `None`: the precision's limit,
    /// [`crate::max_coordinate_over_radius`] (docs/stability.md). Farther out the precision
    /// cannot resolve the contacts and the scene is refused.
    pub max_coordinate_over_radius: Option<f64>,
}

impl SimulationOptions {
    /// Options with time step `dt`, refusing more than 40 % of the Rayleigh time or fewer than
    /// 10 steps per contact.
    pub fn new(search: SearchOptions, dt: f64) -> Self {
        SimulationOptions {
            search,
            dt,
            time_step_policy: TimeStepPolicy::Refuse,
            max_rayleigh_fraction: 0.4,
            min_steps_per_contact: 10.0,
            impact_speed: None,
            max_overlap: 1.0,
            body_force: None,
            wall_motion: None,
            max_speed: None,
            max_initial_overlap: 0.05,
            max_coordinate_over_radius: None,
        }
    }
}

/// Particle state read back from the device.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleStates {
    /// Centres.
    pub positions: Vec<[f64; 3]>,
    /// Radii.
    pub radii: Vec<f64>,
    /// Velocities.
    pub velocities: Vec<[f64; 3]>,
    /// Angular velocities (zero when the scene has no rotation).
    pub angular_velocities: Vec<[f64; 3]>,
}

struct Kernels {
    forces: Kernel,
    kick_drift: Kernel,
    kick: Kernel,
    remap: Option<Kernel>,
    find_walls: Option<Kernel>,
    move_walls: Option<Kernel>,
}

/// Tangential history of one contact list, current and previous.
struct History {
    current: Real4Buffer,
    previous: Real4Buffer,
}

/// The spatial grids of the mesh walls.
struct MeshBuffers {
    count: usize,
    origin_cell: Real4Buffer,
    dims: DeviceBuffer<[u32; 4]>,
    body: DeviceBuffer<u32>,
    cell_start: DeviceBuffer<u32>,
    cell_items: DeviceBuffer<u32>,
}

struct WallState {
    /// Planes and polygons: tested by every particle.
    loose: usize,
    meshes: Option<MeshBuffers>,
    bodies: usize,
    geometry: Real4Buffer,
    info: DeviceBuffer<[u32; 4]>,
    offsets: Real4Buffer,
    velocities: Real4Buffer,
    host_velocities: Vec<[f64; 4]>,
    pair_table: RealBuffer<1>,
    materials: usize,
    lists: ContactListBuffers,
    previous_lists: ContactListBuffers,
    history: Option<History>,
}

/// A scene on the device, advanced step by step.
pub struct Simulation {
    /// The scene without its particles: materials, walls, gravity (for checkpoints).
    frame: Scene,
    /// Time and step count the run (re)started from.
    time_origin: (f64, u64),
    device: Device,
    spec: Spec,
    n: u32,
    dt: f64,
    max_overlap: f64,
    /// The speed guard's bound (m/s).
    max_speed: f64,
    time: f64,
    steps: u64,
    gravity: [f64; 3],
    materials: usize,
    masses: Vec<f64>,
    inertias: Vec<f64>,
    positions: Positions,
    velocities: Real4Buffer,
    omegas: Option<Real4Buffer>,
    /// Forces (and torques) at the current positions; the `_next` buffers receive the next ones,
    /// whose kernel reads these to estimate full-step velocities for the dampers.
    forces: Real4Buffer,
    forces_next: Real4Buffer,
    torques: Option<Real4Buffer>,
    torques_next: Option<Real4Buffer>,
    material: DeviceBuffer<u32>,
    pair_table: RealBuffer<1>,
    search: ContactSearch,
    previous_lists: ContactListBuffers,
    history: Option<History>,
    walls: Option<WallState>,
    kernels: Kernels,
    time_step: TimeStepReport,
    launcher: Launcher,
    kernel_times: KernelTimes,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("spec", &self.spec)
            .field("particles", &self.n)
            .field("time", &self.time)
            .field("steps", &self.steps)
            .finish()
    }
}

/// The speed guard's bound: the options' own, else none with DSL forces or wall motions (whose
/// speeds the scene cannot bound), else the scene's (`scene_bound`).
fn default_speed_bound(options: &SimulationOptions, scene_bound: impl FnOnce() -> f64) -> f64 {
    match options.max_speed {
        Some(bound) => bound,
        None if options.body_force.is_some() || options.wall_motion.is_some() => f64::INFINITY,
        None => scene_bound(),
    }
}

/// Zeroes the slots past each particle's count (stale data of earlier steps), so that equal
/// states give equal checkpoints.
fn clear_unused_slots(
    counts: &mut [u32],
    ids: &mut [u32],
    history: &mut [u8],
    capacity: usize,
    slot_bytes: usize,
) {
    for (i, &count) in counts.iter().enumerate() {
        let used = (count as usize).min(capacity);
        ids[i * capacity + used..(i + 1) * capacity].fill(0);
        if !history.is_empty() {
            history[(i * capacity + used) * slot_bytes..(i + 1) * capacity * slot_bytes].fill(0);
        }
    }
}

/// Checks restored contact lists: `n` particles of `capacity` slots, counts within the
/// capacity, ids below `id_limit` and ascending (the history remap relies on it).
fn check_lists(
    what: &str,
    counts: &[u32],
    ids: &[u32],
    capacity: usize,
    n: usize,
    id_limit: usize,
) -> Result<()> {
    let bad = |problem: String| DemError::Checkpoint {
        path: "<restored state>".into(),
        problem: format!("{what} lists: {problem}"),
    };
    if counts.len() != n || ids.len() != n * capacity {
        return Err(bad(format!(
            "{} counts and {} ids for {n} particles of {capacity} slots",
            counts.len(),
            ids.len()
        )));
    }
    for (i, &c) in counts.iter().enumerate() {
        let c = c as usize;
        if c > capacity {
            return Err(bad(format!(
                "particle {i} has {c} entries, more than {capacity}"
            )));
        }
        let list = &ids[i * capacity..i * capacity + c];
        if list.iter().any(|&id| id as usize >= id_limit) || list.windows(2).any(|w| w[0] >= w[1]) {
            return Err(bad(format!(
                "particle {i}: ids {list:?} must be ascending and below {id_limit}"
            )));
        }
    }
    Ok(())
}

impl Simulation {
    /// Validates the scene, checks the time step, renders and builds the programs for the
    /// scene's physics, uploads the state and computes the forces at time 0.
    ///
    /// # Errors
    /// Invalid scene or options, a time step refused by the policy ([`DemError::TimeStep`]),
    /// device, build or allocation failures, or an overflow in the first contact search;
    /// [`DemError::InitialOverlap`] when particles start overlapping each other or a wall beyond
    /// [`SimulationOptions::max_initial_overlap`]; [`DemError::InvalidInput`] for particles
    /// farther from the origin than the precision resolves ([`Scene::check_precision`]).
    pub fn new(device: &Device, scene: &Scene, options: &SimulationOptions) -> Result<Simulation> {
        let mut sim = Simulation::build(device, scene, options)?;
        sim.prescribe_wall_velocities()?;
        // Forces at time 0, so that the first half-kick has them, with the overlap guard at 0 so
        // that it records the largest initial overlap.
        let tolerance = options.max_initial_overlap;
        sim.max_overlap = 0.0;
        sim.contacts_and_forces(false)?;
        let mut g = sim.search.guard_words()?;
        let initial = if g[guard::UNSTABLE_PARTICLE] != i32::MAX && g[guard::UNSTABLE_KIND] & 1 == 0
        {
            // Per mille, rounded down: one more per mille bounds it from above.
            (f64::from(g[guard::UNSTABLE_OVERLAP_PERMILLE]) + 1.0) / 1000.0
        } else {
            0.0
        };
        if initial > tolerance {
            // Again with the tolerance as the limit, to name the lowest particle beyond it.
            sim.max_overlap = tolerance;
            sim.contacts_and_forces(false)?;
            let g = sim.search.guard_words()?;
            if g[guard::UNSTABLE_PARTICLE] != i32::MAX {
                // The particle is the lowest beyond the tolerance; the overlap and what it is
                // with are the scene's largest (the guard words keep one maximum and the kinds
                // seen), which need not be that particle's.
                let kind = g[guard::UNSTABLE_KIND];
                return Err(DemError::InitialOverlap {
                    particle: g[guard::UNSTABLE_PARTICLE] as u32,
                    overlap: f64::from(g[guard::UNSTABLE_OVERLAP_PERMILLE]) / 1000.0,
                    with: match (kind & 2 != 0, kind & 4 != 0) {
                        (true, true) => "other particles and walls",
                        (false, true) => "walls",
                        _ => "other particles",
                    },
                    limit: tolerance,
                });
            }
        }
        if g[guard::UNSTABLE_KIND] & 1 == 0 {
            // The overlaps were measured, not raised.
            let clear = guard::cleared();
            for k in [
                guard::UNSTABLE_PARTICLE,
                guard::UNSTABLE_STEP,
                guard::UNSTABLE_KIND,
                guard::UNSTABLE_OVERLAP_PERMILLE,
                guard::UNSTABLE_SPEED_BITS,
                guard::UNSTABLE_NON_FINITE_STEP,
                guard::UNSTABLE_OVERLAP_STEP,
                guard::UNSTABLE_SPEED_STEP,
            ] {
                g[k] = clear[k];
            }
        }
        sim.search.raise(&g)?;
        sim.search.clear_guards()?;
        sim.max_overlap = options.max_overlap;
        sim.set_speed_bound(default_speed_bound(options, || scene.speed_bound(initial)));
        Ok(sim)
    }

    fn set_speed_bound(&mut self, bound: f64) {
        self.max_speed = bound;
        self.search.set_speed_bound(bound);
    }

    /// The speed guard's bound in m/s ([`SimulationOptions::max_speed`]).
    pub fn speed_bound(&self) -> f64 {
        self.max_speed
    }

    /// Everything of [`Simulation::new`] but the forces at time 0.
    fn build(device: &Device, scene: &Scene, options: &SimulationOptions) -> Result<Simulation> {
        Simulation::build_checked(device, scene, options, true)
    }

    /// [`Simulation::build`], with the time-step and precision checks optional (a restart is not
    /// checked again: the original run accepted its time step, and its state is what it is).
    fn build_checked(
        device: &Device,
        scene: &Scene,
        options: &SimulationOptions,
        check_time_step: bool,
    ) -> Result<Simulation> {
        scene.validate()?;
        if check_time_step {
            // A restart is not refused here: a run may have moved past the limit, and its
            // checkpoint must still resume.
            scene.check_precision(options.search.precision, options.max_coordinate_over_radius)?;
        }
        for (field, value) in [
            ("max_initial_overlap", options.max_initial_overlap),
            ("max_speed", options.max_speed.unwrap_or(1.0)),
        ] {
            if value.is_nan() || value < 0.0 {
                return Err(DemError::InvalidInput {
                    field: field.into(),
                    value: value.to_string(),
                    limit: "must be >= 0 (infinite turns the guard off)".into(),
                });
            }
        }
        if !(options.max_overlap > 0.0 && options.max_overlap.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "max_overlap".into(),
                value: options.max_overlap.to_string(),
                limit: "must be finite and > 0 (a fraction of the radius)".into(),
            });
        }
        if !(options.dt > 0.0 && options.dt.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "dt".into(),
                value: options.dt.to_string(),
                limit: "must be finite and > 0".into(),
            });
        }
        let time_step = TimeStepReport::new(scene, options.dt, options.impact_speed);
        if let Some(problem) = time_step
            .violation(options.max_rayleigh_fraction, options.min_steps_per_contact)
            .filter(|_| check_time_step)
        {
            match options.time_step_policy {
                TimeStepPolicy::Refuse => {
                    return Err(DemError::TimeStep {
                        problem,
                        report: time_step,
                    });
                }
                TimeStepPolicy::Warn => eprintln!("dem: warning: {problem}"),
            }
        }
        let features = simulation_features(scene, options);
        if options.wall_motion.is_some() && !features.walls {
            return Err(DemError::InvalidInput {
                field: "wall_motion".into(),
                value: options.wall_motion.map_or("", |f| f.rust_name).into(),
                limit: "a wall motion needs a scene with walls".into(),
            });
        }
        let plan = SimulationPlan::new(scene, options)?;
        device.check_spec(plan.spec())?;
        device.check_plan(&plan.memory, "simulation")?;
        let mut search_options = options.search;
        search_options.features = features;
        let precision = search_options.precision;
        let n = scene.particles.len();

        let centres: Vec<[f64; 3]> = scene.particles.iter().map(|p| p.position).collect();
        let radii: Vec<f64> = scene.particles.iter().map(|p| p.radius).collect();
        let positions = Positions::upload(device, precision, &centres, &radii)?;
        let search = ContactSearch::new(device, &search_options, &positions)?;
        let spec = *search.spec();
        let program = device.program(ProgramKind::Solver, &spec, |s| Ok(render_solver(s)?))?;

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
        let ps = Category::ParticleState;
        let velocities = Real4Buffer::upload(
            device,
            precision,
            "vel_inv_mass",
            ps,
            &scene
                .particles
                .iter()
                .zip(&masses)
                .map(|(p, m)| [p.velocity[0], p.velocity[1], p.velocity[2], 1.0 / m])
                .collect::<Vec<_>>(),
        )?;
        let omegas = if features.rotation {
            Some(Real4Buffer::upload(
                device,
                precision,
                "omega_inv_inertia",
                ps,
                &scene
                    .particles
                    .iter()
                    .zip(&inertias)
                    .map(|(p, i)| {
                        let w = p.angular_velocity;
                        [w[0], w[1], w[2], 1.0 / i]
                    })
                    .collect::<Vec<_>>(),
            )?)
        } else {
            None
        };
        let forces = Real4Buffer::zeros(device, precision, "force", ps, n)?;
        let forces_next = Real4Buffer::zeros(device, precision, "force_next", ps, n)?;
        let (torques, torques_next) = if features.rotation {
            (
                Some(Real4Buffer::zeros(device, precision, "torque", ps, n)?),
                Some(Real4Buffer::zeros(device, precision, "torque_next", ps, n)?),
            )
        } else {
            (None, None)
        };
        let material = device.upload(
            "material",
            ps,
            &scene
                .particles
                .iter()
                .map(|p| p.material as u32)
                .collect::<Vec<_>>(),
        )?;
        let pairs = materials::pair_table(&scene.materials, &scene.materials);
        let pair_table = RealBuffer::upload(
            device,
            precision,
            "pair_table",
            Category::Other,
            &pairs.iter().map(|&v| [v]).collect::<Vec<_>>(),
        )?;
        let capacity = spec.contact_capacity as usize;
        let mut previous_lists = ContactListBuffers::new(device, "contact_prev", n, capacity)?;
        device.write(&mut previous_lists.counts, &vec![0u32; n])?;
        let history = if features.friction {
            let c = Category::Contacts;
            Some(History {
                current: Real4Buffer::zeros(device, precision, "history", c, n * capacity)?,
                previous: Real4Buffer::zeros(device, precision, "history_prev", c, n * capacity)?,
            })
        } else {
            None
        };
        let walls = if features.walls {
            let e = wall_elements(&scene.walls, scene.wall_materials.len(), scene.max_radius())?;
            let wc = Category::Walls;
            let wcap = spec.wall_contact_capacity as usize;
            let wall_pairs = materials::pair_table(&scene.materials, &scene.wall_materials);
            let mut previous_lists = ContactListBuffers::new(device, "wall_contact_prev", n, wcap)?;
            device.write(&mut previous_lists.counts, &vec![0u32; n])?;
            let meshes = if features.meshes {
                Some(MeshBuffers {
                    count: e.grids.len(),
                    origin_cell: Real4Buffer::upload(
                        device,
                        precision,
                        "mesh_grid_origin",
                        wc,
                        &e.grids
                            .iter()
                            .map(|g| [g.origin[0], g.origin[1], g.origin[2], g.cell])
                            .collect::<Vec<_>>(),
                    )?,
                    dims: device.upload(
                        "mesh_grid_dims",
                        wc,
                        &e.grids
                            .iter()
                            .map(|g| [g.dims[0], g.dims[1], g.dims[2], g.cell_offset])
                            .collect::<Vec<_>>(),
                    )?,
                    body: device.upload(
                        "mesh_body",
                        wc,
                        &e.grids.iter().map(|g| g.body).collect::<Vec<_>>(),
                    )?,
                    cell_start: device.upload("mesh_cell_start", wc, &e.cell_start)?,
                    cell_items: device.upload("mesh_cell_items", wc, &e.cell_items)?,
                })
            } else {
                None
            };
            Some(WallState {
                loose: e.loose,
                meshes,
                bodies: e.velocities.len(),
                geometry: Real4Buffer::upload(device, precision, "wall_geometry", wc, &e.geometry)?,
                info: device.upload("wall_info", wc, &e.info)?,
                offsets: Real4Buffer::zeros(
                    device,
                    precision,
                    "wall_offsets",
                    wc,
                    e.velocities.len(),
                )?,
                velocities: Real4Buffer::upload(
                    device,
                    precision,
                    "wall_velocities",
                    wc,
                    &e.velocities,
                )?,
                host_velocities: e.velocities,
                pair_table: RealBuffer::upload(
                    device,
                    precision,
                    "wall_pair_table",
                    wc,
                    &wall_pairs.iter().map(|&v| [v]).collect::<Vec<_>>(),
                )?,
                materials: scene.wall_materials.len(),
                lists: ContactListBuffers::new(device, "wall_contact", n, wcap)?,
                previous_lists,
                history: if features.friction {
                    Some(History {
                        current: Real4Buffer::zeros(
                            device,
                            precision,
                            "wall_history",
                            wc,
                            n * wcap,
                        )?,
                        previous: Real4Buffer::zeros(
                            device,
                            precision,
                            "wall_history_prev",
                            wc,
                            n * wcap,
                        )?,
                    })
                } else {
                    None
                },
            })
        } else {
            None
        };
        let kernel = |name: &str| Device::kernel(&program, name);
        let kernels = Kernels {
            forces: kernel("dem_forces")?,
            kick_drift: kernel("dem_kick_drift")?,
            kick: kernel("dem_kick")?,
            remap: features
                .friction
                .then(|| kernel("dem_remap_history"))
                .transpose()?,
            find_walls: features
                .walls
                .then(|| kernel("dem_find_wall_contacts"))
                .transpose()?,
            move_walls: features
                .walls
                .then(|| kernel("dem_move_walls"))
                .transpose()?,
        };
        Ok(Simulation {
            frame: Scene {
                particles: Vec::new(),
                ..scene.clone()
            },
            device: device.clone(),
            spec,
            n: n as u32,
            dt: options.dt,
            max_overlap: options.max_overlap,
            max_speed: f64::INFINITY,
            time: 0.0,
            steps: 0,
            time_origin: (0.0, 0),
            gravity: scene.gravity,
            materials: scene.materials.len(),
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
            search,
            previous_lists,
            history,
            walls,
            kernels,
            time_step,
            launcher: Launcher::new(device, spec.work_group_size),
            kernel_times: KernelTimes::new(),
        })
    }

    /// The complete state now, for [`Checkpoint::write`] and [`Simulation::from_checkpoint`].
    ///
    /// # Errors
    /// A transfer failure.
    pub fn checkpoint(&self) -> Result<Checkpoint> {
        let d = &self.device;
        let lists = self.search.lists();
        let bytes =
            |b: &Option<Real4Buffer>| b.as_ref().map_or(Ok(Vec::new()), |b| b.read_bytes(d));
        let history = self
            .history
            .as_ref()
            .map(|h| h.current.read_bytes(d))
            .transpose()?;
        let (wall_counts, wall_ids, wall_history) = match &self.walls {
            Some(w) => (
                d.read(&w.lists.counts)?,
                d.read(&w.lists.ids)?,
                w.history
                    .as_ref()
                    .map(|h| h.current.read_bytes(d))
                    .transpose()?
                    .unwrap_or_default(),
            ),
            None => Default::default(),
        };
        let real4 = 4 * self.spec.precision.bytes() as usize;
        let mut contact_counts = d.read(&lists.counts)?;
        let mut contact_ids = d.read(&lists.ids)?;
        let mut history = history.unwrap_or_default();
        clear_unused_slots(
            &mut contact_counts,
            &mut contact_ids,
            &mut history,
            self.spec.contact_capacity as usize,
            real4,
        );
        let (mut wall_counts, mut wall_ids, mut wall_history) =
            (wall_counts, wall_ids, wall_history);
        clear_unused_slots(
            &mut wall_counts,
            &mut wall_ids,
            &mut wall_history,
            self.spec.wall_contact_capacity as usize,
            real4,
        );
        let state = self.state()?;
        let materials = d.read(&self.material)?;
        let mut scene = self.frame.clone();
        if let Some(w) = &self.walls {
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
            raw: RawState {
                pos_radius: self.positions.read_bytes(d)?,
                velocities: self.velocities.read_bytes(d)?,
                omegas: bytes(&self.omegas)?,
                forces: self.forces.read_bytes(d)?,
                torques: bytes(&self.torques)?,
                contact_counts,
                contact_ids,
                history,
                wall_counts,
                wall_ids,
                wall_history,
            },
        })
    }

    /// Continues a run from a checkpoint. With the checkpoint's scene unchanged and the same
    /// options, the run continues bit for bit as if it had never stopped. The scene's walls may
    /// be changed (e.g. a gate removed): wall contacts are then found afresh and the forces
    /// recomputed from the restored particles, contacts and tangential histories.
    ///
    /// # Errors
    /// [`DemError::CheckpointMismatch`] when precision, physics or capacities differ from the
    /// options and scene; any error of [`Simulation::new`].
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
        if o.contact_capacity != checkpoint.contact_capacity {
            return Err(mismatch(
                "contact_capacity",
                checkpoint.contact_capacity.to_string(),
                o.contact_capacity.to_string(),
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
            &raw.contact_counts,
            &raw.contact_ids,
            checkpoint.contact_capacity as usize,
            n,
            n,
        )?;
        let mut sim = Simulation::build_checked(
            device,
            &checkpoint.scene,
            options,
            options.dt != checkpoint.dt,
        )?;
        let d = device.clone();
        sim.positions.write_bytes(&d, &raw.pos_radius)?;
        sim.velocities
            .write_bytes(&d, "checkpoint velocities", &raw.velocities)?;
        if let Some(o) = &mut sim.omegas {
            o.write_bytes(&d, "checkpoint angular velocities", &raw.omegas)?;
        }
        sim.forces
            .write_bytes(&d, "checkpoint forces", &raw.forces)?;
        if let Some(t) = &mut sim.torques {
            t.write_bytes(&d, "checkpoint torques", &raw.torques)?;
        }
        let lists = sim.search.lists_mut();
        d.write(&mut lists.counts, &raw.contact_counts)?;
        d.write(&mut lists.ids, &raw.contact_ids)?;
        if let Some(h) = &mut sim.history {
            h.current
                .write_bytes(&d, "checkpoint history", &raw.history)?;
        }
        let same_walls = checkpoint.scene.walls == checkpoint.saved_walls
            && o.wall_contact_capacity == checkpoint.wall_contact_capacity;
        if let Some(w) = &mut sim.walls {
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
                    &raw.wall_counts,
                    &raw.wall_ids,
                    checkpoint.wall_contact_capacity as usize,
                    n,
                    w.info.len(),
                )?;
                d.write(&mut w.lists.counts, &raw.wall_counts)?;
                d.write(&mut w.lists.ids, &raw.wall_ids)?;
                if let Some(h) = &mut w.history {
                    h.current
                        .write_bytes(&d, "checkpoint wall history", &raw.wall_history)?;
                }
            }
        }
        // The time of the restored state, for the DSL functions of the evaluations below.
        sim.time = checkpoint.steps as f64 * checkpoint.dt;
        sim.prescribe_wall_velocities()?;
        if !same_walls {
            // Wall contacts afresh; the restored forces serve the dampers' velocity estimate and
            // the springs do not move in this evaluation.
            sim.contacts_and_forces(false)?;
            sim.search.check()?;
        }
        sim.steps = checkpoint.steps;
        sim.time_origin = (sim.time, sim.steps);
        // The restored overlaps are not measured (that would need a force evaluation): the
        // bound takes the tolerance of a new scene as theirs.
        sim.set_speed_bound(default_speed_bound(options, || {
            checkpoint.scene.speed_bound(options.max_initial_overlap)
        }));
        Ok(sim)
    }

    /// The programs' spec (method, precision, features, capacities).
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// The physics present.
    pub fn features(&self) -> Features {
        self.spec.features
    }

    /// Simulated time in s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The time step and the scene's characteristic times.
    pub fn time_step(&self) -> &TimeStepReport {
        &self.time_step
    }

    /// The device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    fn launch(
        &self,
        name: &'static str,
        kernel: &Kernel,
        args: &[Arg],
        global: usize,
    ) -> Result<()> {
        self.launcher.launch(name, kernel, args, global as u64)
    }

    /// Records the device time of every kernel of a step from now on: the contact search's and
    /// the solver's (see [`Simulation::kernel_times`]).
    pub fn set_profiling(&mut self, on: bool) {
        self.launcher.set_profiling(on);
        self.search.set_profiling(on);
    }

    /// Device time per kernel of every launch since profiling was switched on, the contact
    /// search's kernels included (waits for the queue). Accumulates across calls.
    ///
    /// # Errors
    /// A queue or profiling-query failure.
    pub fn kernel_times(&mut self) -> Result<KernelTimes> {
        self.launcher.collect(&mut self.kernel_times)?;
        let mut all = self.kernel_times.clone();
        all.extend(self.search.kernel_times()?.iter().map(|(k, v)| (*k, *v)));
        Ok(all)
    }

    /// Positions and radii on the device (for running other contact searches on the same state).
    pub fn positions(&self) -> &Positions {
        &self.positions
    }

    fn precision(&self) -> Precision {
        self.spec.precision
    }

    /// Contact search, wall contacts, history carried over, and forces at the current positions.
    /// `spring`: whether this evaluation belongs to a step (the tangential springs move by
    /// dt × the half-step sliding velocity) or stands alone (time 0, restart: they do not move).
    fn contacts_and_forces(&mut self, spring: bool) -> Result<()> {
        let n = self.n as usize;
        let p = self.precision();
        self.search.swap_lists(&mut self.previous_lists);
        self.search.run(&self.positions)?;
        if let Some(h) = &mut self.history {
            std::mem::swap(&mut h.current, &mut h.previous);
        }
        if let Some(w) = &mut self.walls {
            std::mem::swap(&mut w.lists, &mut w.previous_lists);
            if let Some(h) = &mut w.history {
                std::mem::swap(&mut h.current, &mut h.previous);
            }
        }
        if let (Some(w), Some(k)) = (&self.walls, &self.kernels.find_walls) {
            let mut args = vec![
                self.positions.arg(),
                Arg::U32(self.n),
                w.geometry.arg(),
                Arg::buf(&w.info),
                Arg::U32(w.loose as u32),
                w.offsets.arg(),
            ];
            if let Some(m) = &w.meshes {
                args.extend([
                    m.origin_cell.arg(),
                    Arg::buf(&m.dims),
                    Arg::buf(&m.body),
                    Arg::U32(m.count as u32),
                    Arg::buf(&m.cell_start),
                    Arg::buf(&m.cell_items),
                ]);
            }
            args.extend([
                Arg::buf(&w.lists.counts),
                Arg::buf(&w.lists.ids),
                Arg::buf(self.search.guards()),
            ]);
            self.launch("dem_find_wall_contacts", k, &args, n)?;
        }
        if let Some(remap) = &self.kernels.remap {
            if let Some(h) = &self.history {
                let lists = self.search.lists();
                self.launch(
                    "dem_remap_history",
                    remap,
                    &[
                        Arg::U32(self.n),
                        Arg::U32(self.spec.contact_capacity),
                        Arg::buf(&self.previous_lists.counts),
                        Arg::buf(&self.previous_lists.ids),
                        h.previous.arg(),
                        Arg::buf(&lists.counts),
                        Arg::buf(&lists.ids),
                        h.current.arg(),
                    ],
                    n,
                )?;
            }
            if let Some(w) = &self.walls
                && let Some(h) = &w.history
            {
                self.launch(
                    "dem_remap_history",
                    remap,
                    &[
                        Arg::U32(self.n),
                        Arg::U32(self.spec.wall_contact_capacity),
                        Arg::buf(&w.previous_lists.counts),
                        Arg::buf(&w.previous_lists.ids),
                        h.previous.arg(),
                        Arg::buf(&w.lists.counts),
                        Arg::buf(&w.lists.ids),
                        h.current.arg(),
                    ],
                    n,
                )?;
            }
        }
        let lists = self.search.lists();
        let [gx, gy, gz] = self.gravity.map(|g| real_arg(p, g));
        let mut args = vec![self.positions.arg(), self.velocities.arg()];
        if let (Some(o), Some(t), Some(tn)) = (&self.omegas, &self.torques, &self.torques_next) {
            args.extend([o.arg(), t.arg(), tn.arg()]);
        }
        args.extend([
            self.forces.arg(),
            self.forces_next.arg(),
            Arg::buf(&self.material),
            Arg::U32(self.n),
            Arg::U32(self.materials as u32),
            self.pair_table.arg(),
            gx,
            gy,
            gz,
            real_arg(p, self.dt),
            real_arg(p, if spring { self.dt } else { 0.0 }),
            Arg::U32(u32::try_from(self.steps + u64::from(spring)).unwrap_or(u32::MAX)),
            real_arg(p, self.max_overlap),
            real_arg(p, self.max_speed),
            Arg::buf(self.search.guards()),
            Arg::buf(&lists.counts),
            Arg::buf(&lists.ids),
        ]);
        if let Some(h) = &self.history {
            args.push(h.current.arg());
        }
        if let Some(w) = &self.walls {
            args.extend([
                w.geometry.arg(),
                Arg::buf(&w.info),
                w.offsets.arg(),
                w.velocities.arg(),
                Arg::U32(w.materials as u32),
                w.pair_table.arg(),
                Arg::buf(&w.lists.counts),
                Arg::buf(&w.lists.ids),
            ]);
            if let Some(h) = &w.history {
                args.push(h.current.arg());
            }
        }
        if self.spec.features.body_force.is_some() {
            // The time of the positions these forces belong to.
            let time = if spring {
                self.time + self.dt
            } else {
                self.time
            };
            args.push(real_arg(p, time));
        }
        self.launch("dem_forces", &self.kernels.forces, &args, n)?;
        std::mem::swap(&mut self.forces, &mut self.forces_next);
        std::mem::swap(&mut self.torques, &mut self.torques_next);
        Ok(())
    }

    /// With a wall motion: the bodies' velocities at the current time, without moving them (the
    /// move kernel with dt = 0), for the force evaluation at the start or at a restart.
    fn prescribe_wall_velocities(&mut self) -> Result<()> {
        if self.spec.features.wall_motion.is_none() {
            return Ok(());
        }
        if let (Some(w), Some(k)) = (&self.walls, &self.kernels.move_walls) {
            let p = self.precision();
            let args = [
                w.offsets.arg(),
                w.velocities.arg(),
                Arg::U32(w.bodies as u32),
                real_arg(p, 0.0),
                real_arg(p, self.time),
            ];
            self.launch("dem_move_walls", k, &args, w.bodies)?;
        }
        Ok(())
    }

    fn rotation_args(&self) -> Vec<Arg> {
        match (&self.omegas, &self.torques) {
            (Some(o), Some(t)) => vec![o.arg(), t.arg()],
            _ => Vec::new(),
        }
    }

    /// Advances one time step (kernels only; no transfer).
    ///
    /// # Errors
    /// An enqueue failure. Overflows are found by [`Simulation::check`].
    pub fn step(&mut self) -> Result<()> {
        let n = self.n as usize;
        let dt = real_arg(self.precision(), self.dt);
        let mut args = vec![
            self.positions.arg(),
            self.velocities.arg(),
            self.forces.arg(),
        ];
        args.extend(self.rotation_args());
        args.extend([Arg::U32(self.n), dt]);
        self.launch("dem_kick_drift", &self.kernels.kick_drift, &args, n)?;
        if let (Some(w), Some(k)) = (&self.walls, &self.kernels.move_walls) {
            let mut args = vec![
                w.offsets.arg(),
                w.velocities.arg(),
                Arg::U32(w.bodies as u32),
                dt,
            ];
            if self.spec.features.wall_motion.is_some() {
                // Velocity at the middle of the step: the offset advances by the midpoint rule.
                args.push(real_arg(self.precision(), self.time + 0.5 * self.dt));
            }
            self.launch("dem_move_walls", k, &args, w.bodies)?;
        }
        self.contacts_and_forces(true)?;
        let mut args = vec![self.velocities.arg(), self.forces.arg()];
        args.extend(self.rotation_args());
        args.extend([Arg::U32(self.n), dt]);
        self.launch("dem_kick", &self.kernels.kick, &args, n)?;
        self.steps += 1;
        let (t0, s0) = self.time_origin;
        self.time = t0 + (self.steps - s0) as f64 * self.dt;
        Ok(())
    }

    /// Advances `count` steps, then checks the guards.
    ///
    /// # Errors
    /// As [`Simulation::step`] and [`Simulation::check`].
    pub fn run(&mut self, count: u64) -> Result<()> {
        for _ in 0..count {
            self.step()?;
        }
        self.check()
    }

    /// Reads the guards of the last step: contact, wall-contact and bucket overflows.
    ///
    /// # Errors
    /// The overflow's typed error.
    pub fn check(&self) -> Result<()> {
        self.search.check()
    }

    /// Contact totals of the last step (read back: a diagnostic).
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn search_stats(&self) -> Result<crate::contact_search::SearchStats> {
        self.search.stats()
    }

    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.n as usize
    }

    /// Time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Sets the translation velocity of wall `wall` (takes effect from the next step).
    ///
    /// # Errors
    /// An unknown wall, a non-finite velocity, a simulation whose wall velocities come from a
    /// [`SimulationOptions::wall_motion`], or a transfer failure.
    pub fn set_wall_velocity(&mut self, wall: usize, velocity: [f64; 3]) -> Result<()> {
        let Some(w) = &mut self.walls else {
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
                ),
            });
        }
        if wall >= w.bodies || velocity.iter().any(|v| !v.is_finite()) {
            return Err(DemError::InvalidInput {
                field: format!("walls[{wall}].velocity"),
                value: format!("{velocity:?}"),
                limit: format!(
                    "the wall must be one of {} and the velocity finite",
                    w.bodies
                ),
            });
        }
        w.host_velocities[wall] = [velocity[0], velocity[1], velocity[2], 0.0];
        w.velocities.write(&self.device, &w.host_velocities)
    }

    /// Displacement of each wall since time 0.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn wall_offsets(&self) -> Result<Vec<[f64; 3]>> {
        match &self.walls {
            Some(w) => Ok(w
                .offsets
                .read(&self.device)?
                .into_iter()
                .map(|o| [o[0], o[1], o[2]])
                .collect()),
            None => Ok(Vec::new()),
        }
    }

    /// Reads positions, radii, velocities and angular velocities back.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn state(&self) -> Result<ParticleStates> {
        let pr = self.positions.read(&self.device)?;
        let v = self.velocities.read(&self.device)?;
        let w = match &self.omegas {
            Some(o) => o.read(&self.device)?,
            None => vec![[0.0; 4]; pr.len()],
        };
        let xyz = |a: &[f64; 4]| [a[0], a[1], a[2]];
        Ok(ParticleStates {
            positions: pr.iter().map(xyz).collect(),
            radii: pr.iter().map(|a| a[3]).collect(),
            velocities: v.iter().map(xyz).collect(),
            angular_velocities: w.iter().map(xyz).collect(),
        })
    }

    /// The total force on each particle (gravity included) of the last step.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn forces(&self) -> Result<Vec<[f64; 3]>> {
        Ok(self
            .forces
            .read(&self.device)?
            .into_iter()
            .map(|f| [f[0], f[1], f[2]])
            .collect())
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
            .zip(&self.masses)
            .map(|(v, m)| 0.5 * m * sq(v))
            .chain(
                s.angular_velocities
                    .iter()
                    .zip(&self.inertias)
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
        for (v, m) in s.velocities.iter().zip(&self.masses) {
            for a in 0..3 {
                p[a] += m * v[a];
            }
        }
        Ok(p)
    }

    /// Particle masses (host copy).
    pub fn masses(&self) -> &[f64] {
        &self.masses
    }

    /// Memory of every buffer alive on the device.
    pub fn memory_report(&self) -> crate::memory::MemoryReport {
        self.device.memory_report()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restored_lists_are_checked() {
        // Two particles, two slots each.
        assert!(check_lists("c", &[1, 2], &[1, 0, 0, 1], 2, 2, 2).is_ok());
        let err = check_lists("c", &[3, 0], &[0, 1, 0, 0], 2, 2, 2)
            .unwrap_err()
            .to_string();
        assert!(err.contains("more than 2"), "{err}");
        assert!(
            check_lists("c", &[2, 0], &[1, 0, 0, 0], 2, 2, 2).is_err(),
            "descending"
        );
        assert!(
            check_lists("c", &[1, 0], &[7, 0, 0, 0], 2, 2, 2).is_err(),
            "id out of range"
        );
        assert!(
            check_lists("c", &[1], &[0, 0], 2, 2, 2).is_err(),
            "wrong length"
        );
    }
}
