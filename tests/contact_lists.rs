//! The contact set the forces see equals brute force after every step of a moving, colliding
//! set of particles: polydisperse spheres with random velocities in a box, contacts forming and
//! ending all the time. The solver keeps skin lists, rebuilt only when a particle has moved
//! about half the skin: the pairs in contact must still be exactly brute force's in every step
//! between rebuilds, and the lists must really stand for several steps (else this tests a
//! search every step). With a skin of 0 the lists are rebuilt every step, as before skin lists.

mod common;

use common::{Cloud, Rng, brute_force_pairs};
use dem::runtime::{
    Device, HashFunction, Material, Particle, ParticleStates, Precision, Scene, SearchOptions,
    Simulation, SimulationOptions, TableSize, TimeStepPolicy, Wall,
};

/// 343 spheres of radius 4.5 to 5.5 mm on a jittered lattice of 12 mm in a 9 cm box, moving at
/// up to 1.5 m/s in random directions, without gravity.
fn scene(rng: &mut Rng) -> Scene {
    common::colliding_cloud(rng, 7, 0.09)
}

/// The two runs' states are the same bit for bit: positions, velocities, angular velocities.
fn assert_same_state(got: &ParticleStates, expected: &ParticleStates, what: &str) {
    assert_eq!(got.positions, expected.positions, "{what}");
    assert_eq!(got.velocities, expected.velocities, "{what}");
    assert_eq!(
        got.angular_velocities, expected.angular_velocities,
        "{what}"
    );
}

/// The cloud of `scene` contracting: every particle moving towards the centre (0.9 m/s at the
/// faces), so that the lists hold more pairs step by step.
fn contracting_cloud() -> Scene {
    let mut rng = Rng::new(0xC011_A95E);
    let mut scene = scene(&mut rng);
    for p in &mut scene.particles {
        p.velocity = p.position.map(|x| 20.0 * (0.045 - x));
    }
    scene
}

fn check(search: SearchOptions, precision: Precision, steps: u64) {
    check_at(search, precision, steps, 0.0);
}

/// [`check`] with the scene moved by `offset` along every axis.
fn check_at(search: SearchOptions, precision: Precision, steps: u64, offset: f64) {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let mut rng = Rng::new(0x05EE_D0F1_1575);
    let scene = common::shifted(&scene(&mut rng), [offset; 3]);
    let mut options = SimulationOptions::new(search.with_precision(precision), 7e-5);
    options.time_step_policy = TimeStepPolicy::Warn;
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let mut seen = 0;
    let mut changes = 0;
    let mut last = Vec::new();
    for step in 0..steps {
        sim.step().unwrap();
        let state = sim.state().unwrap();
        let cloud = Cloud {
            centres: state.positions,
            radii: state.radii,
        };
        let expected = brute_force_pairs(&cloud, precision);
        let got = sim.contact_pairs().unwrap();
        assert_eq!(
            got, expected,
            "step {step}: the forces' contacts are not brute force's"
        );
        // What a run's outputs count: the same pairs, counted without collecting them, all of
        // them or those whose lower id is even.
        assert_eq!(sim.contact_count().unwrap(), expected.len() as u64);
        let even = expected.iter().filter(|p| p.0 % 2 == 0).count() as u64;
        assert_eq!(sim.contact_count_where(|id| id % 2 == 0).unwrap(), even);
        seen += got.len();
        if got != last {
            changes += 1;
        }
        last = got;
    }
    // The set really moved: contacts formed and ended in most steps.
    assert!(
        seen > 0 && changes > steps as usize / 4,
        "{seen} contacts, {changes} changes"
    );
    // Rebuilds: the one at time 0 and one whenever a particle has moved about half the skin
    // (these move up to 1.5 m/s · 7e-5 s = 0.1 mm per step against a trigger of 0.44 mm), so
    // the lists stood for several steps between rebuilds; a skin of 0 rebuilds every step.
    let rebuilds = sim.rebuilds().unwrap();
    if sim.skin() > 0.0 {
        assert!(
            rebuilds > 5 && rebuilds < steps / 2,
            "{rebuilds} rebuilds in {steps} steps with a skin of {} m",
            sim.skin()
        );
        // The lists hold more pairs than touch.
        assert!(sim.listed_pairs().unwrap().len() > last.len());
    } else {
        assert_eq!(rebuilds, steps + 1);
    }
}

#[test]
fn a_skin_of_zero_rebuilds_every_step() {
    let mut search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    search.skin = Some(0.0);
    check(search, Precision::F64, 40);
}

#[test]
fn igm_contacts_equal_brute_force_every_step_f64() {
    check(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        Precision::F64,
        150,
    );
}

#[test]
fn igm_contacts_equal_brute_force_every_step_f32() {
    check(
        SearchOptions::igm(HashFunction::UniversalTeschner, TableSize::S1),
        Precision::F32,
        150,
    );
}

/// Mixed precision 10⁶ radii from the origin (5 km along every axis): the search and the
/// forces' contact test run on the f64 positions, so the contacts are still brute force's.
#[test]
fn igm_contacts_equal_brute_force_every_step_mixed_far_from_the_origin() {
    check_at(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        Precision::Mixed,
        150,
        5e3,
    );
}

#[test]
fn ugm_contacts_equal_brute_force_every_step() {
    check(SearchOptions::ugm([0.0; 3], [0.09; 3]), Precision::F64, 150);
}

/// Skin lists change nothing but the work: the same run with the default skin and with a skin of
/// 0 (a search every step) ends in the same state bit for bit, in f64, f32 and mixed, with friction
/// histories carried across rebuilds and a wall moving into the particles (its travel must
/// trigger rebuilds of the wall candidates too: the particles near it barely move before it
/// reaches them).
#[test]
fn skin_lists_give_the_same_run_bit_for_bit() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        let mut rng = Rng::new(0x5EED_0F5C_1A55);
        let mut scene = scene(&mut rng);
        // Slow particles, and the far z wall closing in at 2 m/s.
        for p in &mut scene.particles {
            p.velocity = p.velocity.map(|v| 0.05 * v);
        }
        let lid = scene.walls.len() - 1;
        scene.walls[lid] = scene.walls[lid].clone().moving([0.0, 0.0, -2.0]);
        let run = |skin: Option<f64>| {
            let mut search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
            search.skin = skin;
            let mut options = SimulationOptions::new(search.with_precision(precision), 7e-5);
            options.time_step_policy = TimeStepPolicy::Warn;
            let mut sim = Simulation::new(&device, &scene, &options).unwrap();
            sim.run(120).unwrap();
            let rebuilds = sim.rebuilds().unwrap();
            (sim.state().unwrap(), rebuilds)
        };
        let (every_step, rebuilt_every_step) = run(Some(0.0));
        let (skin, rebuilt) = run(None);
        assert_eq!(rebuilt_every_step, 121);
        assert!(
            rebuilt < 60,
            "{rebuilt} rebuilds: the lists must stand between them"
        );
        // The wall moved 17 mm: it pushed the particles next to it.
        let pushed = every_step.velocities.iter().filter(|v| v[2] < -0.2).count();
        assert!(pushed > 10, "{pushed} particles pushed by the wall");
        assert_same_state(&skin, &every_step, &format!("{precision:?}"));
    }
}

/// `run` enqueues the last half kick of a step and the half kick and drift of the next as one
/// kernel; its states equal those of single steps bit for bit (every buffer of the checkpoint:
/// positions, velocities, spins, forces, lists and springs), in f64, f32 and mixed, with
/// friction, rotation, rebuilds and a wall moving into the particles.
#[test]
fn run_fuses_the_kicks_and_equals_single_steps_bit_for_bit() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        let mut rng = Rng::new(0x00F0_5ED0_C1C5);
        let mut scene = scene(&mut rng);
        let lid = scene.walls.len() - 1;
        scene.walls[lid] = scene.walls[lid].clone().moving([0.0, 0.0, -2.0]);
        let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
        let mut options = SimulationOptions::new(search.with_precision(precision), 7e-5);
        options.time_step_policy = TimeStepPolicy::Warn;
        let mut fused = Simulation::new(&device, &scene, &options).unwrap();
        let mut single = Simulation::new(&device, &scene, &options).unwrap();
        for _ in 0..3 {
            fused.run(40).unwrap();
            for _ in 0..40 {
                single.step().unwrap();
            }
            single.check().unwrap();
            let (a, b) = (fused.checkpoint().unwrap(), single.checkpoint().unwrap());
            assert_eq!(a.steps, b.steps);
            assert!(
                a == b,
                "{precision:?}: run and single steps differ at step {}",
                a.steps
            );
        }
        assert!(fused.rebuilds().unwrap() > 3, "the lists were rebuilt");
        let moved = fused.state().unwrap().positions
            != scene
                .particles
                .iter()
                .map(|p| p.position)
                .collect::<Vec<_>>();
        assert!(moved);
    }
}

/// The compact lists' storage grows when a rebuild needs more than it holds, and the run is the
/// same bit for bit as one whose storage was large enough from the start: a cloud that contracts
/// (every particle moving towards the centre) lists more pairs step by step. Started with
/// storage for 0.2 entries per particle, its rebuilds outgrow it during the steps (the run
/// freezes on the device, `check` grows the storage and runs the steps again); with a skin wider
/// than the gaps, already the evaluation at time 0 outgrows it (grown at once). Half-way, both
/// runs continue from a checkpoint, whose lists the restart's planned storage cannot hold.
#[test]
fn the_list_storage_grows_and_changes_nothing() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    for (precision, skin) in [
        (Precision::F64, None),
        (Precision::F32, None),
        (Precision::F64, Some(3e-3)),
    ] {
        let scene = contracting_cloud();
        let run = |entries: f64| {
            let mut search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
            search.skin = skin;
            let mut options = SimulationOptions::new(search.with_precision(precision), 7e-5);
            options.time_step_policy = TimeStepPolicy::Warn;
            options.list_entries_per_particle = entries;
            let mut sim = Simulation::new(&device, &scene, &options).unwrap();
            let at_start = sim.list_storage();
            for _ in 0..6 {
                sim.run(20).unwrap();
            }
            // Continued from a checkpoint into the storage the options plan (which the restored
            // lists outgrow with 0.2 entries per particle: grown when they are uploaded).
            let checkpoint = sim.checkpoint().unwrap();
            let mut sim = Simulation::from_checkpoint(&device, &checkpoint, &options).unwrap();
            for _ in 0..2 {
                sim.run(20).unwrap();
            }
            let state = sim.state().unwrap();
            let pairs = sim.contact_pairs().unwrap();
            (state, sim.steps(), at_start, sim.list_storage(), pairs)
        };
        let (roomy, steps, roomy_start, roomy_end, roomy_pairs) = run(32.0);
        assert_eq!(
            roomy_start, roomy_end,
            "a storage of the capacity never grows"
        );
        let (grown, grown_steps, start, end, pairs) = run(0.2);
        assert_eq!((steps, grown_steps), (160, 160));
        let planned = (0.2f64 * scene.particles.len() as f64).ceil() as usize;
        if skin.is_some() {
            assert!(
                start > planned,
                "{precision:?}: grown at time 0 ({start} entries)"
            );
        } else {
            assert_eq!(start, planned);
            assert!(
                end > start,
                "{precision:?}: grown in the steps ({start} -> {end})"
            );
        }
        assert_eq!(pairs, roomy_pairs, "{precision:?}");
        assert_same_state(&grown, &roomy, &format!("{precision:?}"));
    }
}

/// A split step (a run over ranks' step, its boundary's forces first) whose rebuild outgrows the
/// lists' storage grows it at once and is still a step bit for bit: the contracting cloud from
/// storage for 0.2 entries per particle against a roomy run.
#[test]
fn a_split_step_grows_the_lists_it_outgrows() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = contracting_cloud();
    let options = |entries: f64| {
        let mut options = SimulationOptions::new(
            SearchOptions::igm(HashFunction::Morton, TableSize::S2),
            7e-5,
        );
        options.time_step_policy = TimeStepPolicy::Warn;
        options.list_entries_per_particle = entries;
        options.reorder_interval = 0;
        options
    };
    let mut roomy = Simulation::new(&device, &scene, &options(32.0)).unwrap();
    let mut split = Simulation::new(&device, &scene, &options(0.2)).unwrap();
    let start = split.list_storage();
    let first: Vec<usize> = (0..scene.particles.len()).step_by(3).collect();
    let halves = split.force_split(&first).unwrap();
    let probe = split.particle_set(&[0]).unwrap();
    for _ in 0..120 {
        roomy.step().unwrap();
        roomy.check().unwrap();
        let begun = split.begin_split_step(&halves).unwrap();
        // Grown by the split step itself: its rows are readable (not `ListsOutgrown`).
        split.read_set(&probe).unwrap();
        let forces = split.continue_split_step(begun, &halves).unwrap();
        split.finish_split_step(forces).unwrap();
        split.check().unwrap();
    }
    assert!(split.list_storage() > start, "grown in the split steps");
    assert_same_state(&split.state().unwrap(), &roomy.state().unwrap(), "split");
    assert_eq!(
        split.contact_pairs().unwrap(),
        roomy.contact_pairs().unwrap()
    );
}

/// Steps without a check whose lists outgrew their storage leave the run waiting on the device:
/// reading the state or a checkpoint then is a typed error naming the step, not a state from
/// the middle of one, and `check` grows the storage and finishes the steps.
#[test]
fn outgrown_lists_are_settled_before_the_state_is_read() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = contracting_cloud();
    let mut options = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        7e-5,
    );
    options.time_step_policy = TimeStepPolicy::Warn;
    options.list_entries_per_particle = 0.2;
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let mut waited = None;
    for _ in 0..160 {
        sim.step().unwrap();
        if let Err(e) = sim.state() {
            waited = Some(e);
            break;
        }
    }
    let Some(dem::runtime::DemError::ListsOutgrown { step }) = waited else {
        panic!("the lists never outgrew their storage: {waited:?}");
    };
    assert_eq!(
        step,
        sim.steps(),
        "the frozen step is the one just enqueued"
    );
    let outgrown =
        |e: dem::runtime::DemError| matches!(e, dem::runtime::DemError::ListsOutgrown { .. });
    assert!(sim.checkpoint().map(drop).is_err_and(outgrown));
    assert!(sim.listed_pairs().map(drop).is_err_and(outgrown));
    assert!(sim.contact_pairs().map(drop).is_err_and(outgrown));
    assert!(sim.search_stats().map(drop).is_err_and(outgrown));
    assert!(sim.forces().map(drop).is_err_and(outgrown));
    // Setting a wall's velocity first finishes the waiting steps (with the velocity they were
    // enqueued with), as `check` does.
    sim.set_wall_velocity(0, [0.0; 3]).unwrap();
    assert_eq!(sim.steps(), step);
    sim.state().expect("settled");
    sim.checkpoint().expect("settled");
    sim.check().unwrap();
}

/// A pair that parts and touches again while its lists stand starts with a zero spring, as it
/// does when every step rebuilds (the parted pair is then not listed): a spinning sphere bounces
/// on a sphere resting on the floor, several times between two rebuilds of wide lists. The
/// restitution is 1 (no damper pulling at the end of a touch, which would cap the spring to
/// zero), so the pair parts with a spring: it must not come back at the next touch. The owner
/// zeroes it, in each of its two buffers, while the pair is listed apart (mutation-checked:
/// without the touched marks set, this test fails).
#[test]
fn a_pair_that_parts_between_rebuilds_touches_again_without_its_old_spring() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let grain = Material {
        friction: 0.5,
        restitution: 1.0,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let r = 0.005;
    let mut spinning = Particle::at([0.0005, 0.0, 3.0 * r + 5e-5], r, 0);
    spinning.angular_velocity = [0.0, 40.0, 0.0];
    let scene = Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles: vec![Particle::at([0.0, 0.0, r], r, 0), spinning],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        gravity: [0.0, 0.0, -9.81],
    };
    for precision in [Precision::F64, Precision::F32] {
        let run = |skin: f64| {
            let mut search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
            search.skin = Some(skin);
            let mut options = SimulationOptions::new(search.with_precision(precision), 1e-5);
            // Renumbering rebuilds the lists: here they must stand for the whole run.
            options.reorder_interval = 0;
            let mut sim = Simulation::new(&device, &scene, &options).unwrap();
            let (mut touches, mut touching) = (0, false);
            // Checked every 20 steps: a touch lasts about 180.
            for _ in 0..400 {
                sim.run(20).unwrap();
                let now = !sim.contact_pairs().unwrap().is_empty();
                touches += usize::from(now && !touching);
                touching = now;
            }
            (sim.state().unwrap(), touches, sim.rebuilds().unwrap())
        };
        let (every_step, touches, _) = run(0.0);
        let (wide, wide_touches, rebuilds) = run(2.0 * r);
        assert!(touches >= 3, "{precision:?}: {touches} touches");
        assert_eq!(wide_touches, touches, "{precision:?}");
        // The first rebuild is at time 0: between the others, three touches in a row at least
        // (the rebuilds mark every spring as possibly non-zero, so the second parting after
        // one is what tests the marks).
        assert!(
            touches as u64 > 2 * rebuilds,
            "{precision:?}: {rebuilds} rebuilds for {touches} touches: the lists must stand"
        );
        assert_same_state(&wide, &every_step, &format!("{precision:?}"));
    }
}
