//! Stepping over MPI ranks (issue 17): a packed bed in a box with walls, friction and rotation,
//! stepped by every rank over its region and its ghosts (the ghosts overwritten with their
//! owners' states after every step), equals the single-rank run to rounding, and reruns on the
//! same ranks are bit for bit the same; a bad particle on one rank stops every rank with one
//! error. The window is one in which no rank rebuilds its lists: past a rebuild the ranks need
//! migration, which is not built yet.
//!
//! A program of its own, like `mpi_contacts.rs`, run by `cargo xtask test` on 1, 2 and 4 ranks.

use dem::distributed::{Collective, DistributedError, Mpi, RankSimulation};
use dem::runtime::{
    DemError, Device, HashFunction, Material, Particle, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize, TimeStepPolicy, Wall,
};

/// Steps of the window.
const STEPS: u64 = 30;

/// A 12 × 12 × 8 lattice of spheres of 4.9–5 mm at a spacing of 9.8 mm (every neighbour
/// pressed, by up to 4 % of a radius), jostled with velocities of up to 5 cm/s, on a floor and
/// between four side walls, under gravity: every ghost has contacts of its own beyond the ghost
/// layer, which its rank does not see.
fn bed() -> Scene {
    let grain = Material {
        friction: 0.4,
        restitution: 0.7,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let spacing = 0.00985;
    let mut particles = Vec::new();
    for k in 0..8 {
        for j in 0..12 {
            for i in 0..12 {
                let n = particles.len() as f64;
                let frac = |a: f64| (n * a) % 1.0;
                let radius = 0.0049 + 0.0001 * frac(0.618_033_988_7);
                let v = [
                    frac(0.754_877_666) - 0.5,
                    frac(0.569_840_290) - 0.5,
                    frac(0.438_579_2) - 0.5,
                ];
                particles.push(
                    Particle::at(
                        [i as f64 * spacing, j as f64 * spacing, k as f64 * spacing],
                        radius,
                        0,
                    )
                    .with_velocity(v.map(|c| 0.04 * c)),
                );
            }
        }
    }
    let (lo, hi) = (-0.00495, 11.0 * spacing + 0.00495);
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

fn options(scene: &Scene) -> SimulationOptions {
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    let mut options = SimulationOptions::new(search, 7e-5);
    options.time_step_policy = TimeStepPolicy::Warn;
    options.search.skin = Some(scene.default_skin());
    options
}

/// Each owned particle's id and state after the window: position, velocity, angular velocity.
fn run_ranks(comm: &Mpi, device: &Device, scene: &Scene) -> Vec<(u64, [f64; 9])> {
    let share = if comm.rank() == 0 {
        scene.clone()
    } else {
        Scene {
            particles: Vec::new(),
            ..scene.clone()
        }
    };
    let mut ranked =
        RankSimulation::new(device, &share, &options(scene), comm).expect("ranks built");
    for _ in 0..STEPS {
        ranked.step(comm).expect("step over ranks");
    }
    let state = ranked.simulation().state().expect("state");
    (0..ranked.owned_count())
        .map(|i| {
            let (x, v, w) = (
                state.positions[i],
                state.velocities[i],
                state.angular_velocities[i],
            );
            (
                ranked.global_ids()[i],
                [x[0], x[1], x[2], v[0], v[1], v[2], w[0], w[1], w[2]],
            )
        })
        .collect()
}

fn to_bytes(states: &[(u64, [f64; 9])]) -> Vec<u8> {
    let mut bytes = Vec::new();
    for (id, s) in states {
        bytes.extend_from_slice(&id.to_le_bytes());
        for x in s {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    bytes
}

fn from_bytes(bytes: &[u8]) -> Vec<(u64, [f64; 9])> {
    bytes
        .chunks_exact(80)
        .map(|c| {
            let word = |k: usize| c[8 * k..8 * k + 8].try_into().expect("8 bytes");
            (
                u64::from_le_bytes(word(0)),
                std::array::from_fn(|a| f64::from_le_bytes(word(1 + a))),
            )
        })
        .collect()
}

fn main() {
    let comm = Mpi::initialize().expect("MPI initialised once");
    let device = Device::from_env().expect("an OpenCL device");
    let scene = bed();
    let first = run_ranks(&comm, &device, &scene);
    // A rerun on the same ranks: the same particles, bit for bit.
    let again = run_ranks(&comm, &device, &scene);
    let same = first.len() == again.len()
        && first.iter().zip(&again).all(|(a, b)| {
            a.0 == b.0
                && a.1
                    .iter()
                    .zip(&b.1)
                    .all(|(x, y)| x.to_bits() == y.to_bits())
        });
    assert!(same, "rank {}: the rerun differs", comm.rank());
    let gathered = comm.gather_to(0, to_bytes(&first));
    if comm.rank() == 0 {
        let mut all: Vec<(u64, [f64; 9])> = gathered.iter().flat_map(|b| from_bytes(b)).collect();
        all.sort_by_key(|s| s.0);
        assert_eq!(
            all.len(),
            scene.particles.len(),
            "particles lost or doubled"
        );
        let mut single = Simulation::new(&device, &scene, &options(&scene)).expect("one rank");
        let rebuilds = single.rebuilds().expect("rebuilds");
        for _ in 0..STEPS {
            single.step().expect("step");
        }
        single.check().expect("guards");
        assert_eq!(
            single.rebuilds().expect("rebuilds"),
            rebuilds,
            "the window rebuilt its lists"
        );
        let s = single.state().expect("state");
        let (mut dx, mut dv, mut dw, mut moved) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for (id, got) in &all {
            let i = *id as usize;
            for a in 0..3 {
                dx = dx.max((got[a] - s.positions[i][a]).abs());
                dv = dv.max((got[3 + a] - s.velocities[i][a]).abs());
                dw = dw.max((got[6 + a] - s.angular_velocities[i][a]).abs());
                moved = moved.max((s.positions[i][a] - scene.particles[i].position[a]).abs());
            }
        }
        // Rounding: the ranks sum each particle's contacts in another order (its local slots).
        println!(
            "mpi_stepping: {} ranks, {STEPS} steps: largest difference from one rank {dx:.2e} m in position, {dv:.2e} m/s in velocity, {dw:.2e} rad/s in angular velocity (particles moved up to {moved:.2e} m)",
            comm.size()
        );
        assert!(
            moved > 1e-6,
            "the bed did not move: nothing tested ({moved:.2e} m)"
        );
        assert!(dx <= 1e-15, "positions differ from one rank by {dx:.2e} m");
        assert!(
            dv <= 1e-12,
            "velocities differ from one rank by {dv:.2e} m/s"
        );
        assert!(
            dw <= 1e-10,
            "angular velocities differ from one rank by {dw:.2e} rad/s"
        );
    }
    // A bad particle on one rank: every rank stops with an error, the owner's naming the radius.
    let mut bad = scene.clone();
    bad.particles[0].radius = -1.0;
    let share = if comm.rank() == 0 {
        bad
    } else {
        Scene {
            particles: Vec::new(),
            ..scene.clone()
        }
    };
    match RankSimulation::new(&device, &share, &options(&scene), &comm) {
        Ok(_) => panic!("rank {}: a negative radius was accepted", comm.rank()),
        Err(DistributedError::Dem(DemError::InvalidInput { field, .. })) => {
            assert!(field.contains("radi"), "rank {}: {field}", comm.rank());
        }
        Err(DistributedError::OtherRankFailed { .. }) => assert!(comm.size() > 1),
        Err(e) => panic!("rank {}: unexpected error {e}", comm.rank()),
    }
    if comm.rank() == 0 {
        println!("mpi_stepping: every case passed on {} ranks", comm.size());
    }
}
