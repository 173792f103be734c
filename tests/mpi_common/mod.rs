//! Shared by the MPI test programs (`mpi_stepping.rs`, `mpi_checkpoints.rs`): the bed scene,
//! the options, and each particle's state as a row gathered over the ranks.
#![allow(dead_code)]

use dem::distributed::{Collective, RankSimulation};
use dem::runtime::{
    HashFunction, Material, Particle, ParticleOverwrite, Scene, SearchOptions, SimulationOptions,
    TableSize, TimeStepPolicy, Wall,
};

/// A 12 × 12 × 8 lattice of spheres of 4.9–5 mm at `spacing` (at 9.85 mm every neighbour is
/// pressed, by up to 3 % of a radius; wider, it is a gas), jostled with velocity components of up to `speed`/2, on a floor and
/// between four side walls, under gravity: every ghost has contacts of its own beyond the ghost
/// layer, which its rank does not see.
pub fn bed(spacing: f64, speed: f64) -> Scene {
    let grain = Material {
        friction: 0.4,
        restitution: 0.7,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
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
                    .with_velocity(v.map(|c| speed * c)),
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

/// The single-rank run's options; the ranks' are these (their simulations do not renumber).
pub fn options(scene: &Scene) -> SimulationOptions {
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    let mut options = SimulationOptions::new(search, 7e-5);
    options.time_step_policy = TimeStepPolicy::Warn;
    options.search.skin = Some(scene.default_skin());
    options.reorder_interval = 0;
    options
}

/// A particle's state between steps, by id: position, velocity, angular velocity, force, torque.
pub type Row = (u64, [f64; 15]);

pub fn row(id: u64, s: &ParticleOverwrite) -> Row {
    let mut words = [0.0; 15];
    for (k, v) in [
        s.position,
        s.velocity,
        s.angular_velocity,
        s.force,
        s.torque,
    ]
    .iter()
    .enumerate()
    {
        words[3 * k..3 * k + 3].copy_from_slice(v);
    }
    (id, words)
}

pub fn to_bytes(rows: &[Row]) -> Vec<u8> {
    let mut bytes = Vec::new();
    for (id, s) in rows {
        bytes.extend_from_slice(&id.to_le_bytes());
        for x in s {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    bytes
}

pub fn from_bytes(bytes: &[u8]) -> Vec<Row> {
    bytes
        .chunks_exact(128)
        .map(|c| {
            let word = |k: usize| c[8 * k..8 * k + 8].try_into().expect("8 bytes");
            (
                u64::from_le_bytes(word(0)),
                std::array::from_fn(|a| f64::from_le_bytes(word(1 + a))),
            )
        })
        .collect()
}

/// `scene` as the ranks read it: all of it on rank 0, only its frame (no particles) elsewhere.
pub fn share(comm: &impl Collective, scene: &Scene) -> Scene {
    match comm.rank() {
        0 => scene.clone(),
        _ => Scene {
            particles: Vec::new(),
            ..scene.clone()
        },
    }
}

/// The states of the particles this rank owns, by id.
pub fn owned_rows(ranked: &RankSimulation) -> Vec<Row> {
    let owned = ranked.owned();
    let states = ranked
        .simulation()
        .particle_overwrites(owned)
        .expect("states");
    owned
        .iter()
        .zip(&states)
        .map(|(&i, s)| row(ranked.global_ids()[i], s))
        .collect()
}

/// Every particle's state over the ranks, by id, on rank 0 (empty on the others). Collective.
pub fn gathered_rows(comm: &impl Collective, ranked: &RankSimulation) -> Vec<Row> {
    let mut all: Vec<Row> = comm
        .gather_to(0, to_bytes(&owned_rows(ranked)))
        .iter()
        .flat_map(|b| from_bytes(b))
        .collect();
    all.sort_by_key(|r| r.0);
    all
}

/// Whether `rows` (by id) are `states` (in id order) bit for bit.
pub fn same_bits(rows: &[Row], states: &[ParticleOverwrite]) -> bool {
    rows.len() == states.len()
        && rows.iter().zip(states).all(|((id, got), s)| {
            let want = row(*id, s).1;
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        })
}
