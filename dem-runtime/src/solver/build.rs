//! Building a simulation: the plan, the time-step check, the programs, the allocation, and the
//! forces at time 0 with the initial overlaps measured.

use dem_codegen::kernels::{
    DEM_COUNT_CONTACTS, DEM_COUNT_SPRINGS, DEM_COUNT_WALL_CONTACTS, DEM_END_REBUILD,
    DEM_FILL_WALL_CONTACTS, DEM_FORCES, DEM_FORCES_OF_SET, DEM_KICK, DEM_KICK_DRIFT,
    DEM_KICK_KICK_DRIFT, DEM_MARK_BUILT, DEM_MOVE_WALLS, DEM_REMAP_HISTORY, DEM_REMAP_SPRINGS,
    DEM_SAVE_CONTACTS, DEM_SAVE_LIST, DEM_SCATTER_STATES, DEM_SELECT_STATES, DEM_SET_MOTION,
    DEM_WALL_FORCES, DEM_WALL_FORCES_OF_SET, KernelDecl,
};
use dem_codegen::{Guard, UnstableKind, render_solver};

use crate::cl::device::Device;
use crate::cl::launch::{DeclaredKernel, KernelTimes, Launcher};
use crate::cl::programs::ProgramKey;
use crate::error::{DemError, Result};
use crate::model::host_memory::HostMemory;
use crate::model::scene::Scene;
use crate::model::time_step::{TimeStepPolicy, TimeStepReport};
use crate::search::ContactSearch;
use crate::search::guards::GuardWords;
use crate::solver::options::{SimulationOptions, default_speed_bound};
use crate::solver::plan::SimulationPlan;
use crate::solver::reorder::ReorderKernels;
use crate::solver::{Kernels, Simulation};

impl Simulation {
    /// Validates the scene, checks the time step, renders and builds the programs for the
    /// scene's physics, uploads the state and computes the forces at time 0.
    ///
    /// # Errors
    /// Invalid scene or options, a time step refused by the policy ([`DemError::TimeStep`]),
    /// device, build or allocation failures, or an overflow in the first contact search;
    /// [`DemError::InitialOverlap`] when particles start overlapping each other or a wall beyond
    /// [`SimulationOptions::max_initial_overlap`]; [`DemError::InvalidInput`] for particles
    /// farther from the origin than the precision resolves ([`Scene::check_precision`]);
    /// [`DemError::HostMemory`] when the host cannot hold the simulation's upload and checkpoints
    /// ([`SimulationPlan::host_bytes`]).
    pub fn new(device: &Device, scene: &Scene, options: &SimulationOptions) -> Result<Simulation> {
        let mut sim = Simulation::build(device, scene, options, true)?;
        sim.prescribe_wall_velocities()?;
        // Forces at time 0, so that the first half-kick has them, with the largest initial
        // overlap measured.
        let tolerance = options.max_initial_overlap;
        let (initial, g) = sim.evaluate_measuring_overlaps()?;
        if initial > tolerance {
            // Again with the tolerance as the limit, to name the lowest particle beyond it.
            sim.max_overlap = tolerance;
            sim.contacts_and_forces(false)?;
            let g = sim.search.guard_words()?;
            if g.raised(Guard::UnstableParticle) {
                // The particle is the lowest beyond the tolerance; the overlap and what it is
                // with are the scene's largest (the guard words keep one maximum and the kinds
                // seen), which need not be that particle's.
                let kind = g.unstable_kind();
                return Err(DemError::InitialOverlap {
                    particle: g.get(Guard::UnstableParticle) as u32,
                    overlap: f64::from(g.get(Guard::UnstableOverlapPermille)) / 1000.0,
                    with: match (
                        UnstableKind::ParticleOverlap.is_in(kind),
                        UnstableKind::WallOverlap.is_in(kind),
                    ) {
                        (true, true) => "other particles and walls",
                        (false, true) => "walls",
                        _ => "other particles",
                    },
                    limit: tolerance,
                });
            }
        }
        sim.finish_measurement(g)?;
        sim.max_overlap = options.max_overlap;
        sim.set_speed_bound(default_speed_bound(options, || scene.speed_bound(initial)));
        Ok(sim)
    }

    /// Contacts and forces at the current state with the overlap guard at 0, so that the guard
    /// words record the largest overlap: that overlap as a fraction of the radius (rounded up to
    /// the next thousandth; 0 without contacts or when the state is not finite) and the words.
    pub(crate) fn evaluate_measuring_overlaps(&mut self) -> Result<(f64, GuardWords)> {
        let limit = self.max_overlap;
        self.max_overlap = 0.0;
        let evaluated = self.contacts_and_forces(false);
        self.max_overlap = limit;
        evaluated?;
        let g = self.search.guard_words()?;
        let non_finite = UnstableKind::NonFinite.is_in(g.unstable_kind());
        let overlap = if g.raised(Guard::UnstableParticle) && !non_finite {
            // Per mille, rounded down: one more per mille bounds it from above.
            (f64::from(g.get(Guard::UnstableOverlapPermille)) + 1.0) / 1000.0
        } else {
            0.0
        };
        Ok((overlap, g))
    }

    /// After [`Simulation::evaluate_measuring_overlaps`]: the typed error of what else its guard
    /// words hold (a non-finite state, an overflow), else the guards cleared (the overlaps were
    /// measured, not raised).
    pub(crate) fn finish_measurement(&mut self, mut g: GuardWords) -> Result<()> {
        if !UnstableKind::NonFinite.is_in(g.unstable_kind()) {
            g.clear_unstable();
        }
        self.search.raise(&g).map_err(|e| self.named_by_id(e))?;
        self.search.clear_guards()
    }

    /// Everything of [`Simulation::new`] but the forces at time 0, with the time-step and
    /// precision checks optional (a restart is not checked again: the original run accepted its
    /// time step, and its state is what it is).
    pub(crate) fn build(
        device: &Device,
        scene: &Scene,
        options: &SimulationOptions,
        check_time_step: bool,
    ) -> Result<Simulation> {
        let time_step = TimeStepReport::new(scene, options.dt, options.impact_speed);
        let precision = || {
            if check_time_step {
                // A restart is not refused here: a run may have moved past the limit, and its
                // checkpoint must still resume.
                scene.check_precision(
                    options.search.precision,
                    options.max_coordinate_over_radius,
                )?;
            }
            Ok(())
        };
        let step = || {
            let violation = time_step
                .violation(options.max_rayleigh_fraction, options.min_steps_per_contact)
                .filter(|_| check_time_step);
            match (violation, options.time_step_policy) {
                (Some(problem), TimeStepPolicy::Refuse) => Err(DemError::TimeStep {
                    problem,
                    report: time_step,
                }),
                (Some(problem), TimeStepPolicy::Warn) => {
                    eprintln!("dem: warning: {problem}");
                    Ok(())
                }
                (None, _) => Ok(()),
            }
        };
        let n = scene.particles.len();
        let plan = SimulationPlan::checked(scene, n, options, precision, step)?;
        let spec = *plan.spec();
        let skin = plan.skin();
        device.check_spec(&spec)?;
        device.check_plan(&plan.memory, "simulation")?;
        HostMemory::detect().check(plan.host_bytes(), || {
            format!("a simulation of {n} particles (its upload and checkpoints)")
        })?;
        let positions = plan.allocate_positions(device, scene)?;
        let mut search = ContactSearch::from_plan(device, plan.search.clone(), &positions)?;
        // The search's cells fit an adaptive skin's largest; the lists start with the skin.
        search.set_skin(skin);
        let state = plan.allocate(device, scene, positions)?;
        // The solver program reads the physics and the capacities, not the search method.
        let solver_spec = spec.solver();
        let program = device.program(ProgramKey::Solver(solver_spec), &spec, || {
            Ok(render_solver(&spec)?)
        })?;
        let features = spec.features;
        let kernel = |decl: &'static KernelDecl| {
            decl.needs
                .holds(&features)
                .then(|| DeclaredKernel::new(&program, decl, features, spec.precision))
                .transpose()
        };
        let required = |decl: &'static KernelDecl| {
            DeclaredKernel::new(&program, decl, features, spec.precision)
        };
        let kernels = Kernels {
            forces: required(&DEM_FORCES)?,
            forces_of_set: required(&DEM_FORCES_OF_SET)?,
            wall_forces: kernel(&DEM_WALL_FORCES)?,
            wall_forces_of_set: kernel(&DEM_WALL_FORCES_OF_SET)?,
            kick_drift: required(&DEM_KICK_DRIFT)?,
            kick_kick_drift: required(&DEM_KICK_KICK_DRIFT)?,
            kick: required(&DEM_KICK)?,
            remap_walls: kernel(&DEM_REMAP_HISTORY)?,
            save_walls: kernel(&DEM_SAVE_LIST)?,
            save_contacts: kernel(&DEM_SAVE_CONTACTS)?,
            count_springs: kernel(&DEM_COUNT_SPRINGS)?,
            remap_springs: kernel(&DEM_REMAP_SPRINGS)?,
            mark_built: required(&DEM_MARK_BUILT)?,
            end_rebuild: required(&DEM_END_REBUILD)?,
            count_contacts: required(&DEM_COUNT_CONTACTS)?,
            select_states: required(&DEM_SELECT_STATES)?,
            scatter_states: required(&DEM_SCATTER_STATES)?,
            set_motion: required(&DEM_SET_MOTION)?,
            count_walls: kernel(&DEM_COUNT_WALL_CONTACTS)?,
            fill_walls: kernel(&DEM_FILL_WALL_CONTACTS)?,
            move_walls: kernel(&DEM_MOVE_WALLS)?,
            reorder: match options.reorder_interval {
                0 => None,
                _ => Some(ReorderKernels::new(&program, features, spec.precision)?),
            },
        };
        Ok(Simulation {
            frame: Scene {
                particles: Vec::new(),
                ..scene.clone()
            },
            device: device.clone(),
            spec,
            n: scene.particles.len() as u32,
            dt: options.dt,
            adaptive_skin: options.adaptive_skin.map(|rule| {
                crate::solver::skin::SkinAdaptation::new(rule, skin, scene.min_radius(), 0)
            }),
            order_cell: plan.search.order_cell_size(skin),
            max_overlap: options.max_overlap,
            max_speed: f64::INFINITY,
            time: 0.0,
            steps: 0,
            step_base: 0,
            incomplete: None,
            split: None,
            identity: crate::solver::split_step::new_identity(),
            time_origin: (0.0, 0),
            state,
            search,
            kernels,
            time_step,
            launcher: Launcher::new(device, spec.work_group_size),
            kernel_times: KernelTimes::new(),
        })
    }
}

#[cfg(all(test, feature = "fault-injection"))]
mod tests {
    use super::*;
    use crate::cl::fault;
    use crate::model::materials::Material;
    use crate::model::particles::Particle;
    use crate::model::walls::Wall;
    use crate::search::options::SearchOptions;
    use dem_codegen::{HashFunction, TableSize};

    /// A row of frictional spheres touching each other and a floor: particle and wall contacts
    /// with tangential histories from time 0.
    fn scene() -> Scene {
        let grain = Material {
            friction: 0.4,
            restitution: 0.5,
            ..Material::elastic(1e7, 0.3, 2000.0)
        };
        let r = 0.01;
        Scene {
            materials: vec![grain],
            wall_materials: vec![grain],
            particles: (0..8)
                .map(|i| Particle::at([1.99 * r * f64::from(i), 0.0, 0.999 * r], r, 0))
                .collect(),
            walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
            gravity: [0.0, 0.0, -9.81],
        }
    }

    /// The evaluation at time 0 carries the tangential springs over from the lists the search
    /// held before (the saved first springs and wall lists): they must be empty, not the fresh
    /// buffers' contents (which PoCL leaves as its heap had them; the remap then read ids and
    /// springs past the lists' ends). Fresh buffers are poisoned here, so stale contents would
    /// show.
    #[test]
    fn time_zero_carries_nothing_over_from_fresh_buffers() {
        let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
        let options = SimulationOptions::new(
            SearchOptions::igm(HashFunction::Morton, TableSize::S2),
            1e-5,
        );
        fault::poison_fresh_buffers(Some(0xA5));
        let sim = Simulation::new(&device, &scene(), &options);
        fault::clear();
        let sim = sim.expect("the simulation");
        assert!(sim.search_stats().expect("stats").contact_entries > 0);
        // The first springs the evaluation read as the previous ones: no owned springs.
        let springs = sim.state.springs.as_ref().expect("friction keeps springs");
        let starts = device.read(&springs.prev_start).unwrap();
        assert!(starts.iter().all(|&c| c == 0), "{starts:x?}");
        let walls = sim.state.walls.as_ref().expect("walls");
        let previous = walls.previous_lists.as_ref().expect("previous wall lists");
        let starts = device.read(&previous.starts).unwrap();
        assert!(starts.iter().all(|&c| c == 0), "{starts:x?}");
    }
}
