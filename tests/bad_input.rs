//! Bad input is refused with a typed error naming the field and the limit, never a panic:
//! materials, radii, time steps, initial overlaps (particle–particle and particle–wall), table
//! size 0, contact capacity, STL files (property tests on random, damaged and binary files with
//! any coordinates), checkpoints (property tests on random, truncated and
//! bit-flipped bytes), scene validation (property tests) and device memory.

use std::path::Path;
use std::sync::OnceLock;

use dem::runtime::{
    Category, Checkpoint, DemError, Device, HashFunction, Material, Particle, Precision, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, TimeStepReport, Wall,
};
use proptest::prelude::*;

fn grain() -> Material {
    Material {
        friction: 0.3,
        restitution: 0.5,
        ..Material::elastic(1e7, 0.3, 2000.0)
    }
}

/// Two spheres of 1 cm, `gap` apart (negative: overlapping), above a floor `floor_gap` below
/// the lower one.
fn pair(gap: f64, floor_gap: f64) -> Scene {
    let r = 0.01;
    Scene {
        materials: vec![grain()],
        wall_materials: vec![grain()],
        particles: vec![
            Particle::at([0.0, 0.0, r + floor_gap], r, 0),
            Particle::at([2.0 * r + gap, 0.0, r + floor_gap], r, 0),
        ],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        gravity: [0.0, 0.0, -9.81],
    }
}

fn options() -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(Precision::F64),
        1e-6,
    );
    o.impact_speed = Some(1.0);
    o
}

fn expect_invalid(result: Result<Simulation, DemError>, field: &str, limit: &str) {
    match result {
        Err(DemError::InvalidInput {
            field: f, limit: l, ..
        }) => {
            assert!(f.contains(field), "field {f:?}, expected {field:?}");
            assert!(l.contains(limit), "limit {l:?}, expected {limit:?}");
        }
        other => panic!("expected InvalidInput for {field}, got {other:?}"),
    }
}

#[test]
fn bad_materials_radii_and_time_steps_are_typed_errors() {
    let device = Device::from_env().unwrap();
    type Spoil = fn(&mut Material);
    let cases: [(&str, Spoil, &str); 8] = [
        ("youngs_modulus", |m| m.youngs_modulus = 0.0, "> 0"),
        ("youngs_modulus", |m| m.youngs_modulus = -1.0, "> 0"),
        ("poisson_ratio", |m| m.poisson_ratio = 0.5, "(-1, 0.5)"),
        ("poisson_ratio", |m| m.poisson_ratio = -1.0, "(-1, 0.5)"),
        ("restitution", |m| m.restitution = 0.0, "(0, 1]"),
        ("restitution", |m| m.restitution = 1.1, "(0, 1]"),
        ("friction", |m| m.friction = -0.1, ">= 0"),
        ("density", |m| m.density = f64::NAN, "> 0"),
    ];
    for (field, spoil, limit) in cases {
        let mut scene = pair(1e-3, 1e-3);
        spoil(&mut scene.materials[0]);
        expect_invalid(
            Simulation::new(&device, &scene, &options()),
            &format!("materials[0].{field}"),
            limit,
        );
        let mut scene = pair(1e-3, 1e-3);
        spoil(&mut scene.wall_materials[0]);
        if field != "density" {
            expect_invalid(
                Simulation::new(&device, &scene, &options()),
                &format!("wall_materials[0].{field}"),
                limit,
            );
        }
    }
    for radius in [0.0, -0.01, f64::NAN, f64::INFINITY] {
        let mut scene = pair(1e-3, 1e-3);
        scene.particles[1].radius = radius;
        expect_invalid(
            Simulation::new(&device, &scene, &options()),
            "radii[1]",
            "finite and > 0",
        );
    }
    for dt in [0.0, -1e-6, f64::NAN, f64::INFINITY] {
        let mut o = options();
        o.dt = dt;
        expect_invalid(
            Simulation::new(&device, &pair(1e-3, 1e-3), &o),
            "dt",
            "finite and > 0",
        );
    }
    let mut scene = pair(1e-3, 1e-3);
    scene.particles[0].position[2] = f64::NAN;
    expect_invalid(
        Simulation::new(&device, &scene, &options()),
        "positions[0][2]",
        "finite",
    );
}

#[test]
fn initial_overlaps_beyond_the_tolerance_are_refused() {
    let device = Device::from_env().unwrap();
    // 1 % of the radius between the particles and with the floor: accepted (default 5 %).
    assert!(Simulation::new(&device, &pair(-1e-4, -1e-4), &options()).is_ok());
    // 10 % between the particles.
    match Simulation::new(&device, &pair(-1e-3, 1e-3), &options()) {
        Err(DemError::InitialOverlap {
            particle,
            overlap,
            with,
            limit,
        }) => {
            assert_eq!((particle, with, limit), (0, "other particles", 0.05));
            assert!((overlap - 0.1).abs() < 2e-3, "{overlap}");
        }
        other => panic!("{other:?}"),
    }
    // Particle 1 starting 30 % inside the floor.
    let mut scene = pair(1e-3, 1e-3);
    scene.particles[1].position[2] = 0.007;
    match Simulation::new(&device, &scene, &options()) {
        Err(DemError::InitialOverlap { particle, with, .. }) => {
            assert_eq!((particle, with), (1, "walls"))
        }
        other => panic!("{other:?}"),
    }
    // Particle 0 6 % into the floor, particles 1 and 2 overlapping by 40 %: the first particle
    // beyond the tolerance is named, with the scene's largest overlap and both kinds.
    let mut scene3 = pair(1e-2, 1e-3);
    scene3.particles[0].position[2] = 0.0094;
    let p1 = scene3.particles[1].position;
    scene3
        .particles
        .push(Particle::at([p1[0] + 0.016, p1[1], p1[2]], 0.01, 0));
    match Simulation::new(&device, &scene3, &options()) {
        Err(e @ DemError::InitialOverlap { .. }) => {
            let DemError::InitialOverlap {
                particle,
                overlap,
                with,
                ..
            } = e
            else {
                unreachable!()
            };
            assert_eq!((particle, with), (0, "other particles and walls"), "{e}");
            assert!((overlap - 0.4).abs() < 2e-3, "{overlap}");
        }
        other => panic!("{other:?}"),
    }
    // A tolerance of its own.
    let mut o = options();
    o.max_initial_overlap = 0.5;
    assert!(Simulation::new(&device, &scene, &o).is_ok());
    o.max_initial_overlap = -1.0;
    expect_invalid(
        Simulation::new(&device, &scene, &o),
        "max_initial_overlap",
        ">= 0",
    );
}

#[test]
fn table_size_zero_and_contact_overflow_are_typed_errors() {
    let device = Device::from_env().unwrap();
    let mut o = options();
    o.search = SearchOptions::igm(HashFunction::Morton, TableSize::Explicit(0));
    match Simulation::new(&device, &pair(1e-3, 1e-3), &o) {
        Err(DemError::Spec(e)) => assert!(e.to_string().contains("table"), "{e}"),
        other => panic!("{other:?}"),
    }
    // Three touching spheres in a row, capacity 1: the middle one has two contacts.
    let scene = row_of_three(1.99, |_| {});
    expect_middle_overflow(Simulation::new(&device, &scene, &capacity_one()));
}

/// Three spheres of 1 cm in a row along x, `spacing` radii between centres, the middle one at
/// the origin; `set` adjusts them.
fn row_of_three(spacing: f64, set: impl FnOnce(&mut [Particle])) -> Scene {
    let r = 0.01;
    let mut particles: Vec<Particle> = [-1.0, 0.0, 1.0]
        .iter()
        .map(|&k| Particle::at([k * spacing * r, 0.0, 0.0], r, 0))
        .collect();
    set(&mut particles);
    Scene {
        materials: vec![grain()],
        particles,
        ..Scene::default()
    }
}

/// The options with `contact_capacity` 1.
fn capacity_one() -> SimulationOptions {
    let mut o = options();
    o.search.contact_capacity = 1;
    o
}

/// The overflow of the middle sphere of [`row_of_three`]: two contacts, capacity 1.
fn expect_middle_overflow<T: std::fmt::Debug>(result: Result<T, DemError>) {
    match result {
        Err(DemError::ContactOverflow {
            particle,
            count,
            capacity,
        }) => assert_eq!((particle, count, capacity), (1, 2, 1)),
        other => panic!("{other:?}"),
    }
}

/// A contact overflow that arises during steps: two spheres with spin and sideways speed close
/// in on a third, whose list (capacity 1) then holds one of them while both list it. The steps
/// up to the next check run on these truncated, asymmetric lists (an entry whose owner does not
/// list it back has no spring: `DEM_NO_SPRING` in templates/solver.cl), and the check names the
/// particle.
#[test]
fn a_contact_overflow_during_steps_is_a_typed_error() {
    let device = Device::from_env().unwrap();
    let scene = row_of_three(2.3, |p| {
        p[0].velocity = [1.0, 0.2, 0.0];
        p[0].angular_velocity = [0.0, 0.0, 50.0];
        p[2].velocity = [-1.0, -0.2, 0.0];
    });
    let mut sim = Simulation::new(&device, &scene, &capacity_one()).expect("no overflow at time 0");
    expect_middle_overflow(sim.run(4000));
}

#[test]
fn buffers_beyond_the_device_are_refused_with_the_bytes_needed() {
    let device = Device::from_env().unwrap();
    let info = device.info().clone();
    let too_big = usize::try_from(info.max_alloc_bytes + 1).unwrap();
    match device.alloc::<u8>("huge", Category::Other, too_big) {
        Err(DemError::DeviceMemory {
            name,
            bytes,
            limit,
            limit_kind,
            ..
        }) => {
            assert_eq!((name.as_str(), bytes), ("huge", too_big as u64));
            assert_eq!(
                (limit, limit_kind),
                (info.max_alloc_bytes, "CL_DEVICE_MAX_MEM_ALLOC_SIZE")
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(device.memory_report().total_bytes(), 0, "nothing allocated");
}

#[test]
fn malformed_stl_files_are_typed_errors() {
    let dir = std::env::temp_dir().join(format!("dem-bad-stl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let ascii = "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
    let ok = dir.join("ok.stl");
    std::fs::write(&ok, ascii).unwrap();
    assert!(Wall::from_stl(&ok, 1.0, [0.0; 3], 0).is_ok());
    let mut binary = vec![0u8; 80];
    binary.extend(5u32.to_le_bytes());
    binary.extend([0u8; 50]); // one triangle of the five promised
    for (name, bytes) in [
        ("truncated_ascii.stl", ascii.as_bytes()[..60].to_vec()),
        ("garbage.stl", b"solid x\nfacet normal a b c\n".to_vec()),
        ("truncated_binary.stl", binary),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, &bytes).unwrap();
        match Wall::from_stl(&path, 1.0, [0.0; 3], 0) {
            Err(DemError::Stl { file, .. }) => assert!(file.contains(name), "{file}"),
            other => panic!("{name}: {other:?}"),
        }
    }
    match Wall::from_stl(&dir.join("missing.stl"), 1.0, [0.0; 3], 0) {
        Err(DemError::Io { .. }) => {}
        other => panic!("{other:?}"),
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The bytes of a real checkpoint (a frictional pair with a wall, after 20 steps).
fn checkpoint_bytes() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let device = Device::from_env().unwrap();
        let mut sim = Simulation::new(&device, &pair(1e-4, 1e-4), &options()).unwrap();
        sim.run(20).unwrap();
        let path = std::env::temp_dir().join(format!("dem-bad-{}.ckpt", std::process::id()));
        sim.checkpoint().unwrap().write(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        bytes
    })
}

fn decode(bytes: &[u8]) -> Result<Checkpoint, DemError> {
    Checkpoint::decode(bytes, Path::new("<proptest>"))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Random bytes, with or without the magic in front: a typed error, never a panic.
    #[test]
    fn random_bytes_are_not_a_checkpoint(
        body in proptest::collection::vec(any::<u8>(), 0..2000),
        magic in any::<bool>(),
    ) {
        let mut bytes = if magic { checkpoint_bytes()[..16].to_vec() } else { Vec::new() };
        bytes.extend(body);
        let result = decode(&bytes);
        let typed = matches!(result, Err(DemError::Checkpoint { .. }));
        prop_assert!(typed, "{:?}", result.err());
    }

    /// Every truncation of a real checkpoint is a typed error.
    #[test]
    fn truncated_checkpoints_are_typed_errors(fraction in 0.0f64..1.0) {
        let good = checkpoint_bytes();
        let cut = (fraction * good.len() as f64) as usize;
        let result = decode(&good[..cut]);
        let typed = matches!(result, Err(DemError::Checkpoint { .. }));
        prop_assert!(typed, "{:?}", result.err());
    }

    /// Any flipped bit of a real checkpoint is a typed error (the CRC-32 catches it).
    #[test]
    fn bit_flips_are_typed_errors(at in 0.0f64..1.0, bit in 0u8..8) {
        let mut bytes = checkpoint_bytes().to_vec();
        let k = ((at * bytes.len() as f64) as usize).min(bytes.len() - 1);
        bytes[k] ^= 1 << bit;
        let result = decode(&bytes);
        let typed = matches!(result, Err(DemError::Checkpoint { .. }));
        prop_assert!(typed, "{:?}", result.err());
    }

    /// Random scenes (values from all over the range, bad ones included): validation, the time
    /// step report, the speed bound and the precision check either pass or give a typed error
    /// naming a field; none panics.
    #[test]
    fn scene_validation_never_panics(
        materials in proptest::collection::vec(
            (prop_oneof![Just(-1.0), Just(0.0), Just(f64::NAN), Just(f64::INFINITY), 1e3f64..1e12],
             -1.5f64..1.0, prop_oneof![Just(0.0), Just(f64::NAN), 1.0f64..1e4],
             -0.5f64..1.0, -0.5f64..1.5, prop_oneof![Just(-1.0), 0.0f64..0.1]),
            0..3),
        particles in proptest::collection::vec(
            (proptest::array::uniform3(prop_oneof![Just(f64::NAN), Just(1e300), -1e6f64..1e6]),
             prop_oneof![Just(0.0), Just(-1.0), Just(f64::NAN), 1e-6f64..1.0],
             0usize..4,
             proptest::array::uniform3(-100.0f64..100.0)),
            0..20),
        dt in prop_oneof![Just(0.0), Just(f64::NAN), 1e-9f64..1.0],
    ) {
        let scene = Scene {
            materials: materials
                .iter()
                .map(|&(e, nu, rho, mu, rest, roll)| Material {
                    youngs_modulus: e,
                    poisson_ratio: nu,
                    density: rho,
                    friction: mu,
                    restitution: rest,
                    rolling_friction: roll,
                })
                .collect(),
            wall_materials: vec![grain()],
            particles: particles
                .iter()
                .map(|&(p, r, m, v)| Particle::at(p, r, m).with_velocity(v))
                .collect(),
            walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
            gravity: [0.0, 0.0, -9.81],
        };
        match scene.validate() {
            Ok(()) => {
                let report = TimeStepReport::new(&scene, dt, None);
                let _ = report.violation(0.4, 10.0);
                prop_assert!(scene.speed_bound(0.05) > 0.0);
                for precision in [Precision::F32, Precision::F64] {
                    if let Err(e) = scene.check_precision(precision, None) {
                        let typed = matches!(e, DemError::InvalidInput { .. });
                        prop_assert!(typed, "{:?}", e);
                    }
                }
            }
            Err(DemError::InvalidInput { field, limit, .. }) => {
                prop_assert!(!field.is_empty() && !limit.is_empty());
            }
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }
}

/// Writes `bytes` to a fresh file and reads it as an STL wall.
fn read_stl_bytes(bytes: &[u8], case: u64) -> Result<Wall, DemError> {
    let path = std::env::temp_dir().join(format!("dem-prop-{}-{case}.stl", std::process::id()));
    std::fs::write(&path, bytes).unwrap();
    let wall = Wall::from_stl(&path, 1.0, [0.0; 3], 0);
    std::fs::remove_file(&path).unwrap();
    wall
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Random bytes, and truncated or bit-flipped ASCII STL: a typed `Stl` error or a wall,
    /// never a panic.
    #[test]
    fn random_and_damaged_stl_files_are_typed_errors(
        bytes in proptest::collection::vec(any::<u8>(), 0..400),
        cut in 0.0f64..1.0,
        flip in 0.0f64..1.0,
        bit in 0u8..8,
        case in any::<u64>(),
    ) {
        let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let mut flipped = ascii.to_vec();
        let at = ((flip * flipped.len() as f64) as usize).min(flipped.len() - 1);
        flipped[at] ^= 1 << bit;
        let truncated = ascii[..(cut * ascii.len() as f64) as usize].to_vec();
        for candidate in [bytes, flipped, truncated] {
            match read_stl_bytes(&candidate, case) {
                Ok(_) | Err(DemError::Stl { .. }) => {}
                Err(e) => prop_assert!(false, "unexpected error {e:?}"),
            }
        }
    }

    /// Well-formed binary STL with arbitrary coordinates (NaN and infinities included): the
    /// reader gives a wall or a typed error, and a scene holding that wall validates or gives a
    /// typed error naming a field; none panics.
    #[test]
    fn binary_stl_with_any_coordinates_is_validated(
        triangles in proptest::collection::vec(proptest::array::uniform9(any::<u32>()), 1..4),
        case in any::<u64>(),
    ) {
        let mut bytes = vec![0u8; 80];
        bytes.extend((triangles.len() as u32).to_le_bytes());
        for t in &triangles {
            bytes.extend([0u8; 12]); // normal
            for v in t {
                bytes.extend(v.to_le_bytes());
            }
            bytes.extend([0u8; 2]);
        }
        let wall = match read_stl_bytes(&bytes, case) {
            Ok(wall) => wall,
            Err(DemError::Stl { .. }) => return Ok(()),
            Err(e) => return Err(TestCaseError::fail(format!("unexpected error {e:?}"))),
        };
        let scene = Scene {
            materials: vec![grain()],
            wall_materials: vec![grain()],
            particles: vec![Particle::at([0.0, 0.0, 5.0], 0.1, 0)],
            walls: vec![wall],
            gravity: [0.0, 0.0, -9.81],
        };
        match dem::runtime::SimulationPlan::new(&scene, &options()) {
            Ok(_) => {}
            Err(DemError::InvalidInput { field, limit, .. }) => {
                prop_assert!(!field.is_empty() && !limit.is_empty());
            }
            Err(e) => prop_assert!(false, "unexpected error {e:?}"),
        }
    }
}

/// A simulation's skin is 0 (rebuild every step) or a finite length of at least
/// MIN_SKIN_OVER_RADIUS × the smallest radius (thinner skins drown in the rounding of the
/// positions); anything else is refused naming `search.skin` and the bound. The default and a
/// valid skin build.
#[test]
fn a_simulation_checks_its_skin() {
    let device = Device::from_env().unwrap();
    let r = 0.01;
    let least = dem::runtime::MIN_SKIN_OVER_RADIUS * r;
    for bad in [-1e-3, f64::NAN, f64::INFINITY, 0.5 * least] {
        let mut o = options();
        o.search.skin = Some(bad);
        expect_invalid(
            Simulation::new(&device, &pair(1e-3, 1e-3), &o),
            "search.skin",
            "at least",
        );
    }
    for good in [None, Some(0.0), Some(least), Some(2.0 * r)] {
        let mut o = options();
        o.search.skin = good;
        let sim = Simulation::new(&device, &pair(1e-3, 1e-3), &o).expect("a valid skin");
        let expected = good.unwrap_or(dem::runtime::DEFAULT_SKIN_OVER_RADIUS * r);
        assert_eq!(sim.skin(), expected);
    }
}
