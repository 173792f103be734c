//! Stepping over MPI ranks (issue 17): every rank steps its region and its ghosts (the ghosts
//! overwritten with their owners' states after every step) and the particles migrate between
//! ranks, carrying their springs and wall contacts, before any could outrun a ghost layer. The
//! run over ranks is the single-rank run with `reorder_interval` 0, bit for bit: each rank keeps
//! its particles in global id order, so every particle sums its contacts in the single-rank
//! order. Checked on a bed's short window, on a granular gas whose particles cross the
//! boundaries (rebalanced at every migration) and on a sphere sliding over the floor across a
//! boundary (its wall spring carried: the same force as on one rank). Reruns on the same ranks
//! are bit for bit the same. A bad particle on one rank stops every rank with one error.
//! Checkpoints, the hopper demo's window and faults mid-run: `mpi_checkpoints.rs`.
//!
//! A program of its own, like `mpi_contacts.rs`, run by `cargo xtask test` on 1, 2 and 4 ranks.

mod mpi_common;

use dem::distributed::{Collective, DistributedError, Mpi, RankSimulation};
use dem::runtime::{
    DemError, Device, Material, Particle, ParticleOverwrite, Scene, Simulation, Wall,
};
use mpi_common::{Row, bed, from_bytes, options, owned_rows, row, share, to_bytes};

/// A sphere of 5 mm sliding over the floor at 0.6 m/s without spin (sliding until about 500
/// steps, when friction has made it roll), beside a row of 12 resting spheres along its path
/// (out of its reach) that puts a rank boundary across the path.
fn slider() -> Scene {
    let grain = Material {
        friction: 0.4,
        restitution: 0.5,
        ..Material::elastic(1e7, 0.3, 2500.0)
    };
    let r = 0.005;
    let mut particles =
        vec![Particle::at([-0.008, 0.0, r * 0.999], r, 0).with_velocity([0.6, 0.0, 0.0])];
    for k in 0..12 {
        particles.push(Particle::at([-0.045 + 0.0101 * k as f64, 0.03, r], r, 0));
    }
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles,
        walls: vec![Wall::plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0)],
        gravity: [0.0, 0.0, -9.81],
    }
}

/// What a run over the ranks left on this rank.
struct RankRun {
    /// The owned particles' states.
    rows: Vec<Row>,
    migrations: u64,
    rebalances: u64,
    /// Owned particles that started on another rank.
    arrived: u64,
    /// Whether particle 0 is one of them (summed over the ranks: how many ranks it reached).
    first_arrived: u64,
}

/// `steps` steps over the ranks of `scene`, read on rank 0, rebalanced past `max_imbalance`.
fn run_ranks(
    comm: &Mpi,
    device: &Device,
    scene: &Scene,
    steps: u64,
    max_imbalance: f64,
) -> RankRun {
    let given = share(comm, scene);
    let mut ranked =
        RankSimulation::new(device, &given, &options(scene), comm).expect("ranks built");
    ranked.set_max_imbalance(max_imbalance);
    let first: Vec<u64> = ranked
        .owned()
        .iter()
        .map(|&i| ranked.global_ids()[i])
        .collect();
    for _ in 0..steps {
        ranked.step(comm).expect("step over ranks");
    }
    let rows = owned_rows(&ranked);
    let came: Vec<u64> = rows
        .iter()
        .map(|(id, _)| *id)
        .filter(|id| first.binary_search(id).is_err())
        .collect();
    RankRun {
        rows,
        migrations: ranked.migrations(),
        rebalances: ranked.rebalances(),
        arrived: came.len() as u64,
        first_arrived: u64::from(came.contains(&0)),
    }
}

/// The single-rank run's states after `steps` steps.
fn run_single(device: &Device, scene: &Scene, steps: u64) -> Vec<ParticleOverwrite> {
    let mut single = Simulation::new(device, scene, &options(scene)).expect("one rank");
    for _ in 0..steps {
        single.step().expect("step");
    }
    single.check().expect("guards");
    let ids: Vec<usize> = (0..scene.particles.len()).collect();
    single.particle_overwrites(&ids).expect("states")
}

/// Runs `scene` over the ranks twice and on one rank: the rerun and the single-rank run must be
/// the same bit for bit. Returns the run's migrations, rebalances and arrivals summed over the
/// ranks, and (on rank 0) the states by id. Collective.
fn compare(
    comm: &Mpi,
    device: &Device,
    name: &str,
    scene: &Scene,
    steps: u64,
    max_imbalance: f64,
) -> (RankRun, Vec<Row>) {
    let run = run_ranks(comm, device, scene, steps, max_imbalance);
    let again = run_ranks(comm, device, scene, steps, max_imbalance);
    let bits = |rows: &[Row]| -> Vec<(u64, Vec<u64>)> {
        rows.iter()
            .map(|(id, s)| (*id, s.iter().map(|x| x.to_bits()).collect()))
            .collect()
    };
    assert!(
        bits(&run.rows) == bits(&again.rows),
        "{name}, rank {}: the rerun differs",
        comm.rank()
    );
    let mut counts = [
        run.migrations,
        run.rebalances,
        run.arrived,
        run.first_arrived,
    ];
    comm.sum_u64(&mut counts[2..]);
    let gathered = comm.gather_to(0, to_bytes(&run.rows));
    let mut all: Vec<Row> = gathered.iter().flat_map(|b| from_bytes(b)).collect();
    all.sort_by_key(|s| s.0);
    if comm.rank() == 0 {
        assert_eq!(
            all.len(),
            scene.particles.len(),
            "{name}: particles lost or doubled"
        );
        let single = run_single(device, scene, steps);
        let (mut differ, mut moved) = (0usize, 0.0f64);
        let mut largest = [0.0f64; 5];
        for ((id, got), s) in all.iter().zip(&single) {
            let want = row(*id, s).1;
            differ += usize::from(
                got.iter()
                    .zip(&want)
                    .any(|(a, b)| a.to_bits() != b.to_bits()),
            );
            for (k, l) in largest.iter_mut().enumerate() {
                for a in 3 * k..3 * k + 3 {
                    *l = l.max((got[a] - want[a]).abs());
                }
            }
            let start = scene.particles[*id as usize].position;
            for a in 0..3 {
                moved = moved.max((got[a] - start[a]).abs());
            }
        }
        println!(
            "mpi_stepping: {name}: {} ranks, {steps} steps, {} migrations ({} rebalances, {} particles moved to another rank): {differ} particles differ from one rank (largest differences in position, velocity, spin, force, torque {}); particles moved up to {moved:.2e} m",
            comm.size(),
            counts[0],
            counts[1],
            counts[2],
            largest.map(|x| format!("{x:.1e}")).join(", ")
        );
        assert!(moved > 1e-6, "{name}: nothing moved ({moved:.2e} m)");
        assert_eq!(
            differ, 0,
            "{name}: the ranks' run is not the single-rank run"
        );
    }
    (
        RankRun {
            arrived: counts[2],
            first_arrived: counts[3],
            ..run
        },
        all,
    )
}

fn main() {
    let comm = Mpi::initialize().expect("MPI initialised once");
    let device = Device::from_env().expect("an OpenCL device");
    let ranks = comm.size() as u64;
    // A short window of a bed: no particle moves far enough to migrate.
    let (window, _) = compare(&comm, &device, "bed window", &bed(0.00985, 0.04), 30, 0.1);
    assert_eq!(window.migrations, 0, "the window migrated");
    // A gas of colliding grains: particles cross the boundaries; every migration rebalances.
    let (stirred, _) = compare(&comm, &device, "gas", &bed(0.0125, 1.2), 300, 0.0);
    assert!(stirred.migrations >= 3, "{} migrations", stirred.migrations);
    if ranks > 1 {
        assert!(
            stirred.rebalances >= 1 && stirred.arrived > 0,
            "nothing moved between ranks"
        );
    }
    // A sphere sliding across a boundary: its wall spring travels with it.
    let (sliding, rows) = compare(&comm, &device, "slider", &slider(), 400, 0.1);
    assert!(sliding.migrations >= 1);
    if comm.rank() == 0 {
        let s = rows[0].1;
        let (v, w, f) = ([s[3], s[4], s[5]], [s[6], s[7], s[8]], [s[9], s[10], s[11]]);
        // Still sliding (contact point moving at v_x + r ω_y) with the friction force at its cap.
        let slip = v[0] + 0.005 * w[1];
        assert!(
            slip > 0.05,
            "the sphere no longer slides: slip {slip:.3} m/s"
        );
        let normal = f[2] + 2500.0 * 4.0 / 3.0 * std::f64::consts::PI * 0.005f64.powi(3) * 9.81;
        assert!(
            f[0] < 0.0 && (-f[0] / normal - 0.4).abs() < 0.01,
            "friction {} of normal {normal}",
            f[0]
        );
        assert!(s[0] > 0.0, "the sphere did not reach x = 0 ({} m)", s[0]);
    }
    if ranks > 1 {
        assert_eq!(sliding.first_arrived, 1, "the sphere stayed on its rank");
    }
    // A bad particle on one rank: every rank stops with an error, the owner's naming the radius.
    let scene = bed(0.00985, 0.04);
    let mut bad = scene.clone();
    bad.particles[0].radius = -1.0;
    let given = share(&comm, &bad);
    match RankSimulation::new(&device, &given, &options(&scene), &comm) {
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
