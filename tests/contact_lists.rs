//! The contact set the forces see equals brute force after every step of a moving, colliding
//! set of particles: polydisperse spheres with random velocities in a box, contacts forming and
//! ending all the time. This is the check the solver's lists must pass however they are kept
//! (today a full search every step; with skin lists, only at rebuilds).

mod common;

use common::{Cloud, Rng, brute_force_pairs};
use dem::runtime::{
    Device, HashFunction, Material, Particle, Precision, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize, TimeStepPolicy, Wall,
};

/// 343 spheres of radius 4.5 to 5.5 mm on a jittered lattice of 12 mm in a 9 cm box, moving at
/// up to 1.5 m/s in random directions, without gravity.
fn scene(rng: &mut Rng) -> Scene {
    let side = 7;
    let mut particles = Vec::new();
    for k in 0..side * side * side {
        let c = [k % side, (k / side) % side, k / (side * side)];
        let jitter = |rng: &mut Rng| (rng.unit() - 0.5) * 0.4e-3;
        let position = c.map(|i| 0.007 + 0.012 * i as f64 + jitter(rng));
        let radius = 0.0045 + 0.001 * rng.unit();
        let velocity = [0; 3].map(|_| (rng.unit() - 0.5) * 3.0);
        particles.push(Particle::at(position, radius, 0).with_velocity(velocity));
    }
    let grain = Material {
        friction: 0.4,
        restitution: 0.9,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let walls = (0..3)
        .flat_map(|a| {
            let mut n = [0.0; 3];
            n[a] = 1.0;
            let mut far = [0.0; 3];
            far[a] = 0.09;
            [
                Wall::plane([0.0; 3], n, 0),
                Wall::plane(far, n.map(|x: f64| -x), 0),
            ]
        })
        .collect();
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles,
        walls,
        gravity: [0.0; 3],
    }
}

fn check(search: SearchOptions, precision: Precision, steps: u64) {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let mut rng = Rng::new(0x05EE_D0F1_1575);
    let scene = scene(&mut rng);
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

#[test]
fn ugm_contacts_equal_brute_force_every_step() {
    check(SearchOptions::ugm([0.0; 3], [0.09; 3]), Precision::F64, 150);
}
