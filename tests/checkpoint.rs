//! Checkpoint and restart: 2N steps equal N steps + checkpoint file + restart + N steps, bit for
//! bit; damaged files are typed errors, never panics.

use std::path::PathBuf;

use dem::runtime::{
    Checkpoint, DemError, Device, HashFunction, Material, Particle, Precision, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, Wall,
};

/// 64 frictional spheres falling into a box with a moving polygon gate: every feature is on.
fn scene() -> Scene {
    let grain = Material {
        friction: 0.4,
        restitution: 0.5,
        rolling_friction: 0.02,
        ..Material::elastic(1e7, 0.3, 2000.0)
    };
    let wall = Material {
        friction: 0.3,
        restitution: 0.6,
        ..Material::elastic(1e8, 0.3, 1.0)
    };
    let mut particles = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            for k in 0..4 {
                let p = [
                    -0.03 + 0.02 * f64::from(i) + 1e-3 * f64::from(k),
                    -0.03 + 0.02 * f64::from(j),
                    0.012 + 0.021 * f64::from(k),
                ];
                particles.push(
                    Particle::at(p, 0.008 + 0.001 * f64::from((i + j + k) % 3), 0).with_velocity([
                        0.1 * f64::from(j) - 0.15,
                        0.0,
                        -0.2,
                    ]),
                );
            }
        }
    }
    Scene {
        materials: vec![grain],
        wall_materials: vec![wall],
        particles,
        walls: vec![
            Wall::mesh(floor_mesh(), 0),
            Wall::plane([-0.05, 0.0, 0.0], [1.0, 0.0, 0.0], 0),
            Wall::plane([0.05, 0.0, 0.0], [-1.0, 0.0, 0.0], 0),
            Wall::plane([0.0, -0.05, 0.0], [0.0, 1.0, 0.0], 0),
            Wall::polygon(
                vec![
                    [-0.05, 0.05, 0.0],
                    [0.05, 0.05, 0.0],
                    [0.05, 0.05, 0.2],
                    [-0.05, 0.05, 0.2],
                ],
                0,
            )
            .moving([0.0, -0.01, 0.0]),
        ],
        gravity: [0.0, 0.0, -9.81],
    }
}

/// The floor as a mesh of 8 × 8 squares (128 triangles) over 0.12 m.
fn floor_mesh() -> Vec<[[f64; 3]; 3]> {
    let h = 0.12 / 8.0;
    let p = |a: usize, b: usize| [a as f64 * h - 0.06, b as f64 * h - 0.06, 0.0];
    (0..8)
        .flat_map(|i| (0..8).map(move |j| (i, j)))
        .flat_map(|(i, j)| {
            [
                [p(i, j), p(i + 1, j), p(i + 1, j + 1)],
                [p(i, j), p(i + 1, j + 1), p(i, j + 1)],
            ]
        })
        .collect()
}

fn options(precision: Precision) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        5e-5,
    );
    o.impact_speed = Some(1.0);
    o
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dem-test-{}-{name}", std::process::id()))
}

#[test]
fn restart_continues_bit_for_bit() {
    let device = Device::from_env().unwrap();
    let n = 300;
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        let mut straight = Simulation::new(&device, &scene(), &options(precision)).unwrap();
        assert_eq!(
            (
                straight.features().friction,
                straight.features().meshes,
                straight.features().rolling_resistance
            ),
            (true, true, true)
        );
        straight.run(2 * n).unwrap();
        let expected = straight.checkpoint().unwrap();

        let mut first = Simulation::new(&device, &scene(), &options(precision)).unwrap();
        first.run(n).unwrap();
        let stats = first.search_stats().unwrap();
        let path = temp(&format!("restart-{precision:?}.ckpt"));
        first.checkpoint().unwrap().write(&path).unwrap();
        drop(first);
        let restored = Checkpoint::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let mut second =
            Simulation::from_checkpoint(&device, &restored, &options(precision)).unwrap();
        assert_eq!(second.steps(), n);
        // The restored lists are those of the stopped run (the candidates tested are not: they
        // belong to the last rebuild, which the checkpoint does not record).
        assert!(stats.potential_contacts > 0);
        let restored_stats = second.search_stats().unwrap();
        assert_eq!(
            (
                restored_stats.contact_entries,
                restored_stats.max_contacts_per_particle
            ),
            (stats.contact_entries, stats.max_contacts_per_particle),
            "{precision:?}"
        );
        // The record of the run's contact search.
        let record = dem::runtime::SearchRecord::of(&second.spec().method);
        assert!(
            matches!(&record, dem::runtime::SearchRecord::Igm { hash, .. } if hash == "morton")
        );
        assert_eq!(restored.search, Some(record));
        second.run(n).unwrap();
        let got = second.checkpoint().unwrap();
        assert_eq!(got.steps, 2 * n);
        // Every buffer: positions, velocities, spins, forces, torques, contact lists, tangential
        // histories, wall contacts and wall displacements.
        assert!(got == expected, "{precision:?}: the restarted run differs");
        // It is a real test: the state changed and there are contacts with history.
        let moved = got.scene.particles[0].position != scene().particles[0].position;
        assert!(moved);
        let s = second.state().unwrap();
        assert!(
            s.angular_velocities
                .iter()
                .any(|w| w.iter().any(|&x| x != 0.0))
        );
        assert!(second.wall_offsets().unwrap()[4][1] < -0.01 * 2.0 * n as f64 * 5e-5 * 0.99);
    }
}

#[test]
fn damaged_checkpoints_are_typed_errors() {
    let device = Device::from_env().unwrap();
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.run(10).unwrap();
    let path = temp("damaged.ckpt");
    sim.checkpoint().unwrap().write(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert!(Checkpoint::decode(&good, &path).is_ok());

    let expect = |bytes: &[u8], needle: &str| match Checkpoint::decode(bytes, &path) {
        Err(DemError::Checkpoint { problem, .. }) => {
            assert!(
                problem.contains(needle),
                "{problem:?} should mention {needle:?}"
            )
        }
        other => panic!("expected a checkpoint error mentioning {needle:?}, got {other:?}"),
    };
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x40;
    expect(&flipped, "checksum");
    expect(&good[..good.len() - 100], "truncated");
    expect(&good[..10], "magic");
    let mut version = good.clone();
    version[8] = 99;
    expect(&version, "version");
    let mut magic = good.clone();
    magic[0] = b'X';
    expect(&magic, "magic");
    // Every truncation is an error, none a panic.
    for cut in (0..good.len()).step_by(997) {
        assert!(Checkpoint::decode(&good[..cut], &path).is_err());
    }
    match Checkpoint::read(&temp("does-not-exist.ckpt")) {
        Err(DemError::Io { .. }) => {}
        other => panic!("{other:?}"),
    }
}

/// CRC-32 (IEEE), as the checkpoint's.
fn crc32fast_hash(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Files of versions 1 to 4 are read and continue as their version 5 encoding: `dem-runtime`'s
/// `io::checkpoint_tests`, with a version 3 file of the build before version 4 and test-only
/// writers of the older layouts.
#[test]
fn version_5_files_are_written() {
    let device = Device::from_env().unwrap();
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.run(10).unwrap();
    let good = sim.checkpoint().unwrap().to_bytes();
    assert_eq!(dem::runtime::CHECKPOINT_VERSION, 5);
    assert_eq!(good[8..12], 5u32.to_le_bytes());
    let mut restored = Simulation::from_checkpoint(
        &device,
        &Checkpoint::decode(&good, &temp("v5.ckpt")).unwrap(),
        &options(Precision::F64),
    )
    .unwrap();
    restored.run(10).unwrap();
}

/// A run continued with another time step keeps its time across a second restart: 10 steps at
/// dt, 10 at 2 dt, then a restart at 2 dt is at 30 dt (a checkpoint that kept only the steps and
/// the time step put it at 40 dt), and a restart at the first time step keeps counting on.
#[test]
fn a_run_continued_with_another_time_step_keeps_its_time() {
    let device = Device::from_env().unwrap();
    let (o1, mut o2) = (options(Precision::F64), options(Precision::F64));
    o2.dt = 2.0 * o1.dt;
    let mut sim = Simulation::new(&device, &scene(), &o1).unwrap();
    sim.run(10).unwrap();
    let mut faster = Simulation::from_checkpoint(&device, &sim.checkpoint().unwrap(), &o2).unwrap();
    faster.run(10).unwrap();
    let expected = 10.0 * o1.dt + 10.0 * o2.dt;
    assert!(
        (faster.time() - expected).abs() < 1e-15,
        "{}",
        faster.time()
    );
    let file = temp("dt-change.ckpt");
    faster.checkpoint().unwrap().write(&file).unwrap();
    let saved = Checkpoint::read(&file).unwrap();
    assert_eq!((saved.steps, saved.time()), (20, faster.time()));
    for o in [&o2, &o1] {
        let mut again = Simulation::from_checkpoint(&device, &saved, o).unwrap();
        assert_eq!(again.time(), faster.time());
        again.run(5).unwrap();
        let later = faster.time() + 5.0 * o.dt;
        assert!(
            (again.time() - later).abs() < 1e-15,
            "{} against {later}",
            again.time()
        );
    }
    std::fs::remove_file(&file).unwrap();
    // Restored again and again with its time step (as a run over ranks is at every migration),
    // the continued run keeps the uninterrupted run's times and states bit for bit: each
    // restore counts from the saved origin. (Counting from each restored time instead drifts
    // by rounding, which this many restores show on the host.)
    let mut hopping = Simulation::from_checkpoint(&device, &saved, &o2).unwrap();
    let (hops, each) = (30, 2u64);
    for _ in 0..hops {
        hopping.run(each).unwrap();
        hopping =
            Simulation::from_checkpoint(&device, &hopping.checkpoint().unwrap(), &o2).unwrap();
    }
    faster.run(hops * each).unwrap();
    let drifting = (0..hops).fold(saved.time(), |t, _| t + each as f64 * o2.dt);
    assert_ne!(
        drifting,
        faster.time(),
        "the restores would not show a drift"
    );
    assert_eq!(hopping.time(), faster.time());
    // The particles' states and forces; the wall candidates listed may differ (they are
    // rebuilt at every restore and found within the skin).
    let (h, f) = (hopping.checkpoint().unwrap(), faster.checkpoint().unwrap());
    assert!(h.scene == f.scene, "the states differ");
    assert_eq!(hopping.forces().unwrap(), faster.forces().unwrap());
    assert_eq!(hopping.torques().unwrap(), faster.torques().unwrap());
}

#[test]
fn restoring_with_other_settings_is_refused_and_changed_walls_are_allowed() {
    let device = Device::from_env().unwrap();
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.run(20).unwrap();
    let checkpoint = sim.checkpoint().unwrap();
    match Simulation::from_checkpoint(&device, &checkpoint, &options(Precision::F32)) {
        Err(DemError::CheckpointMismatch { field, .. }) => assert_eq!(field, "precision"),
        other => panic!("{other:?}"),
    }
    // A smaller contact capacity might not hold the lists: refused. A larger one continues
    // bit for bit (the forces do not depend on it).
    let capacity = |c: u32| {
        let mut o = options(Precision::F64);
        o.search.contact_capacity = c;
        o
    };
    let smaller = capacity(checkpoint.contact_capacity - 1);
    match Simulation::from_checkpoint(&device, &checkpoint, &smaller) {
        Err(DemError::CheckpointMismatch { field, .. }) => assert_eq!(field, "contact_capacity"),
        other => panic!("{other:?}"),
    }
    let larger = capacity(checkpoint.contact_capacity + 16);
    let mut roomier = Simulation::from_checkpoint(&device, &checkpoint, &larger).unwrap();
    let mut same =
        Simulation::from_checkpoint(&device, &checkpoint, &options(Precision::F64)).unwrap();
    roomier.run(10).unwrap();
    same.run(10).unwrap();
    let (a, b) = (roomier.state().unwrap(), same.state().unwrap());
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.velocities, b.velocities);
    assert_eq!(
        roomier.contact_pairs().unwrap(),
        same.contact_pairs().unwrap()
    );
    assert_eq!(
        roomier.checkpoint().unwrap().contact_capacity,
        checkpoint.contact_capacity + 16
    );
    // Add a wall: the others keep their displacements (the gate has moved 20 steps).
    let mut added = checkpoint.clone();
    added
        .scene
        .walls
        .push(Wall::plane([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], 0));
    let resumed = Simulation::from_checkpoint(&device, &added, &options(Precision::F64)).unwrap();
    let offsets = resumed.wall_offsets().unwrap();
    assert_eq!(offsets[4], checkpoint.wall_offsets[4]);
    assert!(offsets[4][1] < 0.0);
    assert_eq!(offsets[5], [0.0; 3]);
    // Changed densities would disagree with the masses on the device: refused.
    let mut denser = checkpoint.clone();
    denser.scene.materials[0].density *= 2.0;
    match Simulation::from_checkpoint(&device, &denser, &options(Precision::F64)) {
        Err(DemError::CheckpointMismatch { field, .. }) => assert_eq!(field, "materials"),
        other => panic!("{other:?}"),
    }
    // Open the gate: remove the moving wall and continue; wall contacts are found afresh.
    let mut opened = checkpoint.clone();
    opened.scene.walls.pop();
    let mut continued =
        Simulation::from_checkpoint(&device, &opened, &options(Precision::F64)).unwrap();
    continued.run(20).unwrap();
    assert_eq!(continued.steps(), 40);
    assert!(
        continued
            .state()
            .unwrap()
            .positions
            .iter()
            .flatten()
            .all(|x| x.is_finite())
    );
}

/// Nothing computed depends on what fresh device buffers hold (PoCL hands them out as its heap
/// left them): with every fresh buffer filled with 0x00, 0xA5 or 0xFF (`dem::runtime::fault`),
/// a new run and its restarts, with the walls kept and with the gate removed, end bit for bit
/// where they end with the driver's buffers.
#[test]
fn fresh_buffer_contents_change_nothing() {
    use dem::runtime::fault;
    let device = Device::from_env().unwrap();
    let o = options(Precision::F32);
    let run = |poison: Option<u8>| {
        fault::poison_fresh_buffers(poison);
        let sim = Simulation::new(&device, &scene(), &o);
        fault::clear();
        let mut sim = sim.unwrap();
        sim.run(50).unwrap();
        let middle = sim.checkpoint().unwrap();
        let mut opened = middle.clone();
        opened.scene.walls.pop();
        let mut ends = Vec::new();
        for checkpoint in [&middle, &opened] {
            fault::poison_fresh_buffers(poison);
            let restarted = Simulation::from_checkpoint(&device, checkpoint, &o);
            fault::clear();
            let mut restarted = restarted.unwrap();
            restarted.run(50).unwrap();
            ends.push(restarted.checkpoint().unwrap());
        }
        (middle, ends)
    };
    let reference = run(None);
    for poison in [0x00, 0xA5, 0xFF] {
        assert!(
            run(Some(poison)) == reference,
            "fresh buffers of {poison:#04x} change the results"
        );
    }
}

/// The compact wall lists grow as the contact lists do: the falling spheres of `scene()` land on
/// a meshed floor (several triangles per sphere) with wall storage for 0.05 candidates per
/// particle, and end bit for bit where a run with ample wall storage does, in f64 and f32.
#[test]
fn the_wall_list_storage_grows_and_changes_nothing() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F64, Precision::F32] {
        let run = |wall_entries: f64| {
            let mut o = options(precision);
            o.wall_entries_per_particle = wall_entries;
            let mut sim = Simulation::new(&device, &scene(), &o).unwrap();
            let at_start = sim.wall_list_storage();
            for _ in 0..6 {
                sim.run(50).unwrap();
            }
            let state = sim.state().unwrap();
            let walls = sim.wall_contact_entries().unwrap();
            (
                (
                    state.positions,
                    state.velocities,
                    state.angular_velocities,
                    walls,
                ),
                at_start,
                sim.wall_list_storage(),
            )
        };
        let (roomy, roomy_start, roomy_end) = run(8.0);
        assert_eq!(
            roomy_start, roomy_end,
            "{precision:?}: ample storage never grows"
        );
        let (grown, start, end) = run(0.05);
        assert!(
            end > start,
            "{precision:?}: the wall storage grew ({start} -> {end})"
        );
        assert!(roomy.3 > 64, "{precision:?}: {} wall candidates", roomy.3);
        assert_eq!(grown, roomy, "{precision:?}: the states differ");
    }
}

/// A renumbered run's checkpoint records each slot's particle id (format 3); ids that repeat or
/// pass the particle count are a typed error naming the slot, not a scrambled state.
#[test]
fn bad_particle_ids_are_typed_errors() {
    let device = Device::from_env().unwrap();
    let mut sim = Simulation::new(&device, &scene(), &options(Precision::F64)).unwrap();
    sim.renumber().unwrap();
    sim.run(3).unwrap();
    let path = temp("ids.ckpt");
    sim.checkpoint().unwrap().write(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let n = sim.particle_count();
    // The body ends with the ids, their count (u64) then n u32s, and the time origin (f64,
    // u64); the CRC follows the body.
    let body_end = good.len() - 4;
    let ids_at = body_end - 16 - 4 * n;
    let count = u64::from_le_bytes(good[ids_at - 8..ids_at].try_into().unwrap());
    assert_eq!(count as usize, n, "the renumbered slots' ids are recorded");
    let ids: Vec<u32> = good[ids_at..body_end - 16]
        .chunks_exact(4)
        .map(|c| u32::from_le_bytes(c.try_into().unwrap()))
        .collect();
    assert!(
        ids.iter().enumerate().any(|(k, &id)| id != k as u32),
        "renumbered"
    );
    let with = |slot: usize, id: u32| {
        let mut bad = good.clone();
        bad[ids_at + 4 * slot..ids_at + 4 * slot + 4].copy_from_slice(&id.to_le_bytes());
        let crc = crc32fast_hash(&bad[20..body_end]);
        bad[body_end..].copy_from_slice(&crc.to_le_bytes());
        Checkpoint::decode(&bad, &path)
    };
    for (slot, id) in [(3, ids[4]), (5, n as u32)] {
        match with(slot, id) {
            Err(DemError::Checkpoint { problem, .. }) => {
                assert!(problem.contains("particle ids"), "{problem}")
            }
            other => panic!("{other:?}"),
        }
    }
    // Unchanged, the file restores.
    assert!(with(3, ids[3]).is_ok());
}
