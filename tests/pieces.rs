//! A checkpoint taken apart into particle pieces and put together again (what the ranks of a
//! distributed run send each other when particles migrate): the assembled checkpoint restores
//! to a run that continues bit for bit, pieces survive their bytes, one-sided contact lists are
//! mirrored exactly, and bad pieces are typed errors. And the particle sets a rank reads and
//! writes after every step: their rows move their particles' states exactly, and measure how far
//! they moved; and the split step that evaluates a rank's boundary forces first is a step bit
//! for bit.

use dem::runtime::{
    Checkpoint, DemError, Device, ForceSplit, HashFunction, Material, Particle, ParticleForces,
    ParticleOverwrite, ParticlePiece, PieceContact, Precision, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize, Wall,
};

/// 80 frictional spheres of 4.63–4.73 mm pressed together in a box of five planes and jostled:
/// contacts with springs between particles and with walls from the first steps.
fn scene() -> Scene {
    let grain = Material {
        friction: 0.5,
        restitution: 0.6,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let spacing = 0.0093;
    let mut particles = Vec::new();
    for k in 0..5 {
        for j in 0..4 {
            for i in 0..4 {
                let n = particles.len() as f64;
                let frac = |a: f64| (n * a) % 1.0 - 0.5;
                particles.push(
                    Particle::at(
                        [
                            f64::from(i) * spacing,
                            f64::from(j) * spacing,
                            f64::from(k) * spacing,
                        ],
                        0.00468 + 0.0001 * frac(0.618_034),
                        0,
                    )
                    .with_velocity([
                        0.1 * frac(0.754_878),
                        0.1 * frac(0.569_840),
                        0.0,
                    ]),
                );
            }
        }
    }
    let (lo, hi) = (-0.0046, 3.0 * spacing + 0.0046);
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles,
        walls: vec![
            Wall::plane([0.0, 0.0, lo], [0.0, 0.0, 1.0], 0),
            Wall::plane([lo, 0.0, 0.0], [1.0, 0.0, 0.0], 0),
            Wall::plane([hi, 0.0, 0.0], [-1.0, 0.0, 0.0], 0),
            Wall::plane([0.0, lo, 0.0], [0.0, 1.0, 0.0], 0),
            Wall::plane([0.0, hi, 0.0], [0.0, -1.0, 0.0], 0),
        ],
        gravity: [0.0, 0.0, -9.81],
    }
}

fn options(precision: Precision) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        4e-5,
    );
    o.reorder_interval = 0;
    o
}

/// A run of `steps` steps and its checkpoint.
fn checkpoint_after(device: &Device, precision: Precision, steps: u64) -> Checkpoint {
    let mut sim = Simulation::new(device, &scene(), &options(precision)).unwrap();
    sim.run(steps).unwrap();
    sim.checkpoint().unwrap()
}

/// The contact entries (with particles and walls) whose spring is not zero.
fn nonzero_springs(pieces: &[ParticlePiece]) -> usize {
    pieces
        .iter()
        .flat_map(|p| p.contacts.iter().chain(&p.wall_contacts))
        .filter(|c| c.spring.iter().any(|&b| b != 0))
        .count()
}

#[test]
fn assembled_pieces_continue_bit_for_bit() {
    let device = Device::from_env().unwrap();
    let n = 150;
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        let expected = checkpoint_after(&device, precision, 2 * n);
        let half = checkpoint_after(&device, precision, n);
        let pieces = half.pieces();
        assert_eq!(pieces.len(), scene().particles.len());
        // A real test: contacts with springs, between particles and with walls.
        assert!(nonzero_springs(&pieces) > 50, "{precision:?}");
        assert!(pieces.iter().any(|p| !p.wall_contacts.is_empty()));
        let assembled = half.assemble(&pieces).unwrap();
        assert!(assembled == half, "{precision:?}: the assembly differs");
        let mut restored =
            Simulation::from_checkpoint(&device, &assembled, &options(precision)).unwrap();
        restored.run(n).unwrap();
        let got = restored.checkpoint().unwrap();
        assert!(got == expected, "{precision:?}: the assembled run differs");
    }
}

#[test]
fn pieces_survive_their_bytes() {
    let device = Device::from_env().unwrap();
    let checkpoint = checkpoint_after(&device, Precision::Mixed, 100);
    // A whole checkpoint as the bytes of its file, and back.
    let bytes = checkpoint.to_bytes();
    let path = std::path::Path::new("<bytes>");
    assert!(Checkpoint::decode(&bytes, path).unwrap() == checkpoint);
    assert!(Checkpoint::decode(&bytes[..bytes.len() - 1], path).is_err());
    let pieces = checkpoint.pieces();
    let mut bytes = Vec::new();
    for p in &pieces {
        p.encode(&mut bytes);
    }
    let mut rest = bytes.as_slice();
    let mut decoded = Vec::new();
    while !rest.is_empty() {
        let (piece, after) = ParticlePiece::decode(rest).unwrap();
        decoded.push(piece);
        rest = after;
    }
    assert_eq!(decoded, pieces);
    // Cut anywhere inside a piece: an error, never a panic.
    let mut one = Vec::new();
    pieces[7].encode(&mut one);
    for cut in 0..one.len() {
        let result = ParticlePiece::decode(&one[..cut]);
        assert!(
            matches!(result, Err(DemError::InvalidInput { .. })),
            "cut at {cut}"
        );
    }
}

#[test]
fn one_sided_lists_are_mirrored_exactly() {
    let device = Device::from_env().unwrap();
    let half = checkpoint_after(&device, Precision::F64, 100);
    let pieces = half.pieces();
    // Only the lower side lists each pair, then only the higher side.
    for keep_lower in [true, false] {
        let one_sided: Vec<ParticlePiece> = pieces
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let mut p = p.clone();
                p.contacts.retain(|c| (c.partner > k as u64) == keep_lower);
                p
            })
            .collect();
        let dropped: usize = pieces
            .iter()
            .zip(&one_sided)
            .map(|(a, b)| a.contacts.len() - b.contacts.len())
            .sum();
        assert!(dropped > 20, "nothing mirrored");
        let assembled = half.assemble(&one_sided).unwrap();
        assert!(assembled == half, "keep_lower {keep_lower}: mirrors differ");
    }
}

#[test]
fn bad_pieces_are_typed_errors() {
    let device = Device::from_env().unwrap();
    let half = checkpoint_after(&device, Precision::F64, 50);
    let pieces = half.pieces();
    let n = pieces.len() as u64;
    let spring = pieces
        .iter()
        .flat_map(|p| &p.contacts)
        .next()
        .unwrap()
        .spring
        .clone();
    let with = |change: &dyn Fn(&mut Vec<ParticlePiece>)| {
        let mut bad = pieces.clone();
        change(&mut bad);
        match half.assemble(&bad) {
            Err(DemError::Checkpoint { problem, .. }) => problem,
            other => panic!("accepted: {:?}", other.map(|c| c.steps)),
        }
    };
    let entry = |partner: u64, spring: &[u8]| PieceContact {
        partner,
        spring: spring.to_vec(),
    };
    let problem = with(&|b| b[3].contacts.push(entry(n, &spring)));
    assert!(
        problem.contains("piece 3") && problem.contains("partner"),
        "{problem}"
    );
    let problem = with(&|b| b[4].contacts.push(entry(4, &spring)));
    assert!(problem.contains("piece 4"), "{problem}");
    let problem = with(&|b| {
        b[5].contacts.clear();
        b[5].contacts.push(entry(6, &spring[..8]))
    });
    assert!(problem.contains("spring of 8 bytes"), "{problem}");
    let capacity = half.contact_capacity as u64;
    let problem = with(&|b| {
        b[0].contacts = (1..=capacity + 1).map(|j| entry(j, &spring)).collect();
    });
    assert!(problem.contains("more than the run's"), "{problem}");
    let problem = with(&|b| b[2].wall_contacts = vec![entry(0, &[]); 1]);
    assert!(problem.contains("wall spring"), "{problem}");
}

#[test]
fn a_restart_s_changed_walls_travel_with_the_frame() {
    let device = Device::from_env().unwrap();
    let saved = checkpoint_after(&device, Precision::F64, 60);
    // As a discharge changes its fill's walls: one removed, two added.
    let mut changed = saved.clone();
    let removed = changed.scene.walls.remove(1);
    let Wall { material, .. } = removed;
    changed
        .scene
        .walls
        .push(Wall::plane([0.0, 0.0, 0.5], [0.0, 0.0, -1.0], material));
    changed
        .scene
        .walls
        .push(Wall::plane([0.5, 0.0, 0.0], [-1.0, 0.0, 0.0], material));
    // Its file decodes (the added walls start from their shapes).
    let file = Checkpoint::decode(&changed.to_bytes(), "<bytes>".as_ref()).unwrap();
    assert_eq!(file.scene.walls, changed.scene.walls);
    // The frame keeps both: restored with the changed walls, the run goes on as from the
    // checkpoint itself (wall contacts afresh, not the saved walls' read as the new ones').
    let frame =
        Checkpoint::frame_from_bytes(&changed.frame_to_bytes().unwrap(), "<frame>".as_ref())
            .unwrap();
    assert_eq!(frame.scene.walls, changed.scene.walls);
    let assembled = frame.assemble(&changed.pieces()).unwrap();
    let run = |c: &Checkpoint| {
        let mut sim = Simulation::from_checkpoint(&device, c, &options(Precision::F64)).unwrap();
        sim.run(40).unwrap();
        sim.checkpoint().unwrap()
    };
    let (expected, got) = (run(&changed), run(&assembled));
    assert!(
        got == expected,
        "the frame's run differs from the checkpoint's"
    );
    // Without the saved walls (the file's bytes) the run is another one.
    let lost = Checkpoint::decode(&changed.to_bytes(), "<bytes>".as_ref())
        .unwrap()
        .assemble(&changed.pieces())
        .unwrap();
    assert!(run(&lost) != expected, "the saved walls made no difference");
    assert!(
        Checkpoint::frame_from_bytes(&[1, 2, 3], "<frame>".as_ref()).is_err(),
        "a short frame is an error"
    );
}

/// The scene without friction: no springs, no rotation (the sets' rows without spins).
fn frictionless() -> Scene {
    let mut s = scene();
    for m in s.materials.iter_mut().chain(&mut s.wall_materials) {
        m.friction = 0.0;
    }
    s
}

#[test]
fn particle_sets_move_exactly_the_states_of_their_particles() {
    let device = Device::from_env().unwrap();
    let ids: Vec<usize> = vec![17, 3, 42, 0, 79, 55];
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        for scene in [scene(), frictionless()] {
            let mut sim = Simulation::new(&device, &scene, &options(precision)).unwrap();
            let mut twin = Simulation::new(&device, &scene, &options(precision)).unwrap();
            sim.run(30).unwrap();
            twin.run(30).unwrap();
            let mut set = sim.particle_set(&ids).unwrap();
            assert_eq!(set.ids(), &ids[..]);
            // Read: the rows are the particles' states, bit for bit.
            let read = sim.read_set(&set).unwrap();
            assert_eq!(
                read,
                sim.particle_overwrites(&ids).unwrap(),
                "{precision:?}"
            );
            // Write: as overwrite_particles writes (the particles nudged, slowed and spun),
            // and the runs go on alike.
            let states: Vec<ParticleOverwrite> = read
                .iter()
                .map(|s| ParticleOverwrite {
                    position: s.position.map(|x| x + 1e-5),
                    velocity: s.velocity.map(|v| 0.5 * v),
                    angular_velocity: [3.0, -2.0, 1.0],
                    force: s.force.map(|f| 0.9 * f),
                    torque: [1e-6, 0.0, -1e-6],
                })
                .collect();
            sim.write_set(&mut set, &states).unwrap();
            twin.overwrite_particles(&ids, &states).unwrap();
            assert_eq!(
                sim.particle_overwrites(&ids).unwrap(),
                twin.particle_overwrites(&ids).unwrap()
            );
            sim.run(20).unwrap();
            twin.run(20).unwrap();
            let all: Vec<usize> = (0..80).collect();
            assert_eq!(
                sim.particle_overwrites(&all).unwrap(),
                twin.particle_overwrites(&all).unwrap(),
                "{precision:?}: the runs differ after the write"
            );
            assert!(
                sim.write_set(&mut set, &states[..2]).is_err(),
                "too few states"
            );
        }
    }
}

#[test]
fn a_particle_set_measures_its_motion_from_its_origins() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        let mut sim = Simulation::new(&device, &scene(), &options(precision)).unwrap();
        let ids: Vec<usize> = (0..80).step_by(3).collect();
        let mut set = sim.particle_set(&ids).unwrap();
        let start = sim.particle_overwrites(&ids).unwrap();
        assert_eq!(sim.set_motion(&mut set).unwrap().0, 0.0, "at the origins");
        sim.run(60).unwrap();
        let now = sim.particle_overwrites(&ids).unwrap();
        let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let farthest = now
            .iter()
            .zip(&start)
            .map(|(a, b)| norm(std::array::from_fn(|k| a.position[k] - b.position[k])))
            .fold(0.0, f64::max);
        let fastest = now.iter().map(|s| norm(s.velocity)).fold(0.0, f64::max);
        let (d, v) = sim.set_motion(&mut set).unwrap();
        assert!(farthest > 1e-5 && fastest > 1e-3, "the particles moved");
        // Never below the exact values, and within f32's rounding above them.
        for (got, exact) in [(d, farthest), (v, fastest)] {
            assert!(
                got >= exact * (1.0 - 1e-7) && got <= exact * (1.0 + 1e-6),
                "{precision:?}: {got} against {exact}"
            );
        }
        sim.mark_set_origins(&mut set).unwrap();
        let (d, _) = sim.set_motion(&mut set).unwrap();
        assert_eq!(d, 0.0, "{precision:?}: measured from the new origins");
    }
    // A simulation that renumbers is refused: its slots move.
    let mut renumbering = options(Precision::F64);
    renumbering.reorder_interval = 50;
    let sim = Simulation::new(&device, &scene(), &renumbering).unwrap();
    assert!(matches!(
        sim.particle_set(&[1, 2]),
        Err(DemError::InvalidInput { field, .. }) if field == "reorder_interval"
    ));
    // So is a particle given twice (its rows would race), and an id out of range.
    let sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    assert!(matches!(
        sim.particle_set(&[3, 1, 3]),
        Err(DemError::InvalidInput { field, value, .. }) if field == "ids" && value == "3"
    ));
    let n = sim.particle_count();
    assert!(matches!(
        sim.particle_set(&[0, n]),
        Err(DemError::InvalidInput { field, .. }) if field == "ids"
    ));
}

/// One split step of `sim` over `split`, checked.
fn split_step(sim: &mut Simulation, split: &ForceSplit) {
    let begun = sim.begin_split_step(split).unwrap();
    let forces = sim.continue_split_step(begun, split).unwrap();
    sim.finish_split_step(forces).unwrap();
    sim.check().unwrap();
}

/// A split step, whatever particles it evaluates first (none, some in any order, all), is a
/// step bit for bit: states, forces, springs and lists, with walls and without friction, in
/// every precision.
#[test]
fn a_split_step_is_a_step_bit_for_bit() {
    let device = Device::from_env().unwrap();
    let firsts: [Vec<usize>; 3] = [
        (0..80).step_by(7).rev().collect(),
        Vec::new(),
        (0..80).collect(),
    ];
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        for scene in [scene(), frictionless()] {
            let mut whole = Simulation::new(&device, &scene, &options(precision)).unwrap();
            let mut split = Simulation::new(&device, &scene, &options(precision)).unwrap();
            let splits: Vec<ForceSplit> = firsts
                .iter()
                .map(|f| split.force_split(f).unwrap())
                .collect();
            assert_eq!(splits[0].rest().len(), 80 - splits[0].first().len());
            for s in &splits {
                for _ in 0..15 {
                    whole.step().unwrap();
                    whole.check().unwrap();
                    split_step(&mut split, s);
                }
                assert_eq!(
                    split.checkpoint().unwrap(),
                    whole.checkpoint().unwrap(),
                    "{precision:?}, first {:?}",
                    s.first()
                );
            }
            assert!(
                nonzero_springs(&whole.checkpoint().unwrap().pieces()) > 0
                    || scene.materials[0].friction == 0.0,
                "springs were carried"
            );
        }
    }
}

/// Between a split step's forces and its last half kick a write of forces is what the kick
/// advances the velocities by; a split step's calls out of turn are refused.
#[test]
fn a_split_step_kicks_with_the_forces_written_before_its_end() {
    let device = Device::from_env().unwrap();
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.run(20).unwrap();
    let ids: Vec<usize> = vec![5, 61, 30];
    let mut set = sim.particle_set(&ids).unwrap();
    let split = sim.force_split(&ids).unwrap();
    let begun = sim.begin_split_step(&split).unwrap();
    // The rows read now: the middle of the step and its new forces.
    let middle = sim.read_set(&set).unwrap();
    assert!(
        matches!(sim.step(), Err(DemError::InvalidInput { field, .. }) if field == "step"),
        "no other step while one is split"
    );
    assert!(
        matches!(sim.check(), Err(DemError::InvalidInput { field, .. }) if field == "check"),
        "no check in the middle of a split step"
    );
    let forces = sim.continue_split_step(begun, &split).unwrap();
    let written: Vec<ParticleOverwrite> = middle
        .iter()
        .map(|s| ParticleOverwrite {
            force: [1e-3, -2e-3, 5e-4],
            ..*s
        })
        .collect();
    sim.write_set(&mut set, &written).unwrap();
    sim.finish_split_step(forces).unwrap();
    sim.check().unwrap();
    let after = sim.read_set(&set).unwrap();
    let inverse_mass = |id: usize| {
        let r = scene().particles[id].radius;
        1.0 / (2500.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
    };
    for ((a, m), &id) in after.iter().zip(&written).zip(&ids) {
        assert_eq!(a.position, m.position, "the kick moves no particle");
        assert_eq!(a.force, m.force);
        for k in 0..3 {
            let expected = m.velocity[k] + 0.5 * sim.dt() * inverse_mass(id) * m.force[k];
            assert!(
                (a.velocity[k] - expected).abs() <= 1e-12 * expected.abs().max(1e-3),
                "particle {id}: {} against {expected}",
                a.velocity[k]
            );
        }
    }
    // Another simulation's token, split or set is refused, even at the same step.
    let mut other = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    other.run(21).unwrap();
    let other_split = other.force_split(&ids).unwrap();
    assert!(matches!(
        sim.begin_split_step(&other_split),
        Err(DemError::InvalidInput { field, .. }) if field == "split"
    ));
    let foreign = other.begin_split_step(&other_split).unwrap();
    let begun = sim.begin_split_step(&split).unwrap();
    assert!(matches!(
        sim.continue_split_step(foreign, &split),
        Err(DemError::InvalidInput { field, value, .. })
            if field == "begun" && value.contains("another simulation")
    ));
    assert!(matches!(
        other.read_set_forces(&set),
        Err(DemError::InvalidInput { field, .. }) if field == "set"
    ));
    // A split naming a particle twice is refused, naming it.
    assert!(matches!(
        other.force_split(&[3, 9, 3]),
        Err(DemError::InvalidInput { field, value, .. }) if field == "first" && value == "3"
    ));
    // And a split other than the step's.
    let another = sim.force_split(&[7, 8]).unwrap();
    assert!(matches!(
        sim.continue_split_step(begun, &another),
        Err(DemError::InvalidInput { field, .. }) if field == "split"
    ));
}

/// A set's forces and torques move alone: read, they are the states' forces; written, the rest
/// of each state stays bit for bit and the run goes on as after a whole-state write of them.
#[test]
fn a_particle_set_moves_forces_alone() {
    let device = Device::from_env().unwrap();
    let ids: Vec<usize> = vec![64, 2, 33];
    for precision in [Precision::F64, Precision::Mixed] {
        for scene in [scene(), frictionless()] {
            let mut sim = Simulation::new(&device, &scene, &options(precision)).unwrap();
            let mut twin = Simulation::new(&device, &scene, &options(precision)).unwrap();
            sim.run(25).unwrap();
            twin.run(25).unwrap();
            let mut set = sim.particle_set(&ids).unwrap();
            let states = sim.read_set(&set).unwrap();
            let forces = sim.read_set_forces(&set).unwrap();
            for (f, s) in forces.iter().zip(&states) {
                assert_eq!((f.force, f.torque), (s.force, s.torque), "{precision:?}");
            }
            let written: Vec<ParticleForces> = forces
                .iter()
                .map(|f| ParticleForces {
                    force: f.force.map(|x| -0.5 * x),
                    torque: [2e-7, -1e-7, 0.0],
                })
                .collect();
            sim.write_set_forces(&mut set, &written).unwrap();
            let after = sim.read_set(&set).unwrap();
            for ((a, s), w) in after.iter().zip(&states).zip(&written) {
                assert_eq!(
                    (a.position, a.velocity, a.angular_velocity),
                    (s.position, s.velocity, s.angular_velocity),
                    "{precision:?}: only the forces change"
                );
                assert_eq!(a.force, w.force);
            }
            let whole: Vec<ParticleOverwrite> = states
                .iter()
                .zip(&written)
                .map(|(s, w)| ParticleOverwrite {
                    force: w.force,
                    torque: w.torque,
                    ..*s
                })
                .collect();
            twin.overwrite_particles(&ids, &whole).unwrap();
            sim.run(15).unwrap();
            twin.run(15).unwrap();
            assert_eq!(
                sim.checkpoint().unwrap(),
                twin.checkpoint().unwrap(),
                "{precision:?}"
            );
            assert!(
                sim.write_set_forces(&mut set, &written[..1]).is_err(),
                "too few forces"
            );
        }
    }
}

/// A value that is not finite is refused before anything is written, naming it.
#[test]
fn non_finite_writes_are_refused_naming_the_value() {
    let device = Device::from_env().unwrap();
    let ids: Vec<usize> = vec![5, 9, 40];
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.run(10).unwrap();
    let mut set = sim.particle_set(&ids).unwrap();
    let before = sim.read_set(&set).unwrap();
    let refused = |r: Result<(), DemError>, name: &str| {
        assert!(
            matches!(&r, Err(DemError::InvalidInput { field, .. }) if field == name),
            "{r:?}"
        );
    };
    let mut states = before.clone();
    states[1].velocity[2] = f64::NAN;
    refused(sim.write_set(&mut set, &states), "states[1].velocity");
    states[1] = before[1];
    states[2].force[0] = f64::INFINITY;
    refused(sim.overwrite_particles(&ids, &states), "states[2].force");
    let mut forces = sim.read_set_forces(&set).unwrap();
    forces[0].torque[1] = f64::NEG_INFINITY;
    refused(sim.write_set_forces(&mut set, &forces), "forces[0].torque");
    assert_eq!(sim.read_set(&set).unwrap(), before, "nothing written");
}
