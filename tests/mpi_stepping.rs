//! Stepping over MPI ranks (issue 17): every rank steps its region and its ghosts (the ghosts
//! overwritten with their owners' states after every step) and the particles migrate between
//! ranks, carrying their springs and wall contacts, before any could outrun a ghost layer. The
//! run over ranks is the single-rank run with `reorder_interval` 0, bit for bit: each rank keeps
//! its particles in global id order, so every particle sums its contacts in the single-rank
//! order. Checked on a bed's short window, on a window of the hopper demo, on a granular gas whose particles cross the boundaries
//! (rebalanced at every migration) and on a sphere sliding over the floor across a boundary
//! (its wall spring carried: the same force as on one rank). Reruns on the same ranks are bit
//! for bit the same. Checkpoints gathered over the ranks hold the single-rank state and restart
//! on one rank or all, bit for bit. A bad particle on one rank stops every rank with one error;
//! a fault mid-run (a guard) stops every rank at one step, naming the particle by global id,
//! and leaves the last checkpoint intact.
//!
//! A program of its own, like `mpi_contacts.rs`, run by `cargo xtask test` on 1, 2 and 4 ranks.

use dem::distributed::{Collective, DistributedError, Mpi, RankSimulation, Serial};
use dem::runtime::{
    Checkpoint, DemError, Device, HashFunction, Material, Particle, ParticleOverwrite, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, TimeStepPolicy, Wall, rayleigh_time,
};
use dem::scenarios::hopper;

/// A 12 × 12 × 8 lattice of spheres of 4.9–5 mm at `spacing` (at 9.85 mm every neighbour is
/// pressed, by up to 3 % of a radius; wider, it is a gas), jostled with velocity components of up to `speed`/2, on a floor and
/// between four side walls, under gravity: every ghost has contacts of its own beyond the ghost
/// layer, which its rank does not see.
fn bed(spacing: f64, speed: f64) -> Scene {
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

/// The single-rank run's options; the ranks' are these (their simulations do not renumber).
fn options(scene: &Scene) -> SimulationOptions {
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    let mut options = SimulationOptions::new(search, 7e-5);
    options.time_step_policy = TimeStepPolicy::Warn;
    options.search.skin = Some(scene.default_skin());
    options.reorder_interval = 0;
    options
}

/// A particle's state between steps, by id: position, velocity, angular velocity, force, torque.
type Row = (u64, [f64; 15]);

fn row(id: u64, s: &ParticleOverwrite) -> Row {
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
    ranked.set_max_imbalance(max_imbalance);
    let first: Vec<u64> = ranked
        .owned()
        .iter()
        .map(|&i| ranked.global_ids()[i])
        .collect();
    for _ in 0..steps {
        ranked.step(comm).expect("step over ranks");
    }
    let owned = ranked.owned();
    let states = ranked
        .simulation()
        .particle_overwrites(owned)
        .expect("states");
    let rows: Vec<Row> = owned
        .iter()
        .zip(&states)
        .map(|(&i, s)| row(ranked.global_ids()[i], s))
        .collect();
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

fn to_bytes(rows: &[Row]) -> Vec<u8> {
    let mut bytes = Vec::new();
    for (id, s) in rows {
        bytes.extend_from_slice(&id.to_le_bytes());
        for x in s {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
    }
    bytes
}

fn from_bytes(bytes: &[u8]) -> Vec<Row> {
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

/// Every particle's state over the ranks, by id, on rank 0 (empty on the others). Collective.
fn gathered_rows(comm: &impl Collective, ranked: &RankSimulation) -> Vec<Row> {
    let owned = ranked.owned();
    let states = ranked
        .simulation()
        .particle_overwrites(owned)
        .expect("states");
    let rows: Vec<Row> = owned
        .iter()
        .zip(&states)
        .map(|(&i, s)| row(ranked.global_ids()[i], s))
        .collect();
    let mut all: Vec<Row> = comm
        .gather_to(0, to_bytes(&rows))
        .iter()
        .flat_map(|b| from_bytes(b))
        .collect();
    all.sort_by_key(|r| r.0);
    all
}

/// Whether `rows` (by id) are `states` (in id order) bit for bit.
fn same_bits(rows: &[Row], states: &[ParticleOverwrite]) -> bool {
    rows.len() == states.len()
        && rows.iter().zip(states).all(|((id, got), s)| {
            let want = row(*id, s).1;
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        })
}

/// Checkpoints over ranks: the gas run over the ranks for `steps` steps, gathered on rank 0,
/// has the single-rank run's state; restarted on one rank (plain and through the distributed
/// code on `Serial`) and on all ranks (from it and from the single-rank run's own checkpoint),
/// it continues `steps` more steps as the single-rank run does, bit for bit.
fn checkpoint_case(comm: &Mpi, device: &Device, steps: u64) {
    let scene = bed(0.0125, 1.2);
    let share = if comm.rank() == 0 {
        scene.clone()
    } else {
        Scene {
            particles: Vec::new(),
            ..scene.clone()
        }
    };
    let o = options(&scene);
    let mut ranked = RankSimulation::new(device, &share, &o, comm).expect("ranks built");
    ranked.set_max_imbalance(0.0);
    for _ in 0..steps {
        ranked.step(comm).expect("step over ranks");
    }
    assert!(ranked.migrations() > 0);
    let whole = ranked.checkpoint(comm).expect("checkpoint over ranks");
    assert_eq!(whole.is_some(), comm.rank() == 0);
    let everyone: Vec<usize> = (0..scene.particles.len()).collect();
    let mut single = Simulation::new(device, &scene, &o).expect("one rank");
    single.run(steps).expect("steps");
    let single_checkpoint = single.checkpoint().expect("single checkpoint");
    single.run(steps).expect("steps");
    let expected = single.particle_overwrites(&everyone).expect("states");
    let whole = whole.map(|c| {
        // Through a file, as a user restarts.
        let path = std::env::temp_dir().join(format!("dem-mpi-{}.ckpt", std::process::id()));
        c.write(&path).expect("written");
        let read = Checkpoint::read(&path).expect("read");
        std::fs::remove_file(&path).expect("removed");
        assert!(read == c, "the file differs from the checkpoint");
        assert_eq!(read.steps, steps);
        assert_eq!(
            read.scene.particles, single_checkpoint.scene.particles,
            "the gathered state is not the single-rank run's"
        );
        // On one rank, plainly and through the distributed code.
        let mut one = Simulation::from_checkpoint(device, &read, &o).expect("restored on one rank");
        one.run(steps).expect("steps");
        let states = one.particle_overwrites(&everyone).expect("states");
        let rows: Vec<Row> = (0u64..).zip(&states).map(|(id, s)| row(id, s)).collect();
        assert!(
            same_bits(&rows, &expected),
            "restarted on one rank, it differs"
        );
        let mut serial = RankSimulation::from_checkpoint(device, Some(&read), &o, &Serial)
            .expect("restored over one rank");
        for _ in 0..steps {
            serial.step(&Serial).expect("step");
        }
        assert!(
            same_bits(&gathered_rows(&Serial, &serial), &expected),
            "restarted over one rank (Serial), it differs"
        );
        read
    });
    // On all ranks, from the gathered checkpoint and from the single-rank run's.
    for (name, start) in [
        ("gathered", whole.as_ref()),
        ("single-rank", Some(&single_checkpoint)),
    ] {
        let mut restarted = RankSimulation::from_checkpoint(device, start, &o, comm)
            .expect("restored over the ranks");
        restarted.set_max_imbalance(0.0);
        for _ in 0..steps {
            restarted.step(comm).expect("step over ranks");
        }
        let rows = gathered_rows(comm, &restarted);
        if comm.rank() == 0 {
            assert!(
                same_bits(&rows, &expected),
                "the {name} checkpoint restarted on {} ranks differs",
                comm.size()
            );
        }
    }
    if comm.rank() == 0 {
        println!(
            "mpi_stepping: checkpoints: {} ranks wrote one checkpoint after {steps} steps ({} migrations) with the single-rank state; restarted on 1 rank, on 1 rank through the distributed code and on {} ranks (from it and from the single-rank checkpoint), {steps} more steps equal the single-rank run bit for bit",
            comm.size(),
            ranked.migrations(),
            comm.size()
        );
    }
}

/// A fault in the middle of a run: the bed with a soft grain dropped on it at 6 m/s, which
/// sinks into the bed past the overlap guard (`max_overlap`, a radius) on impact. A checkpoint
/// gathered before is written; every rank stops at the same step with one error (the owner's
/// guard, `OtherRankFailed` elsewhere), and the file on disk is the last good state and
/// restores. Collective.
fn fault_case(comm: &Mpi, device: &Device) {
    let mut scene = bed(0.00985, 0.04);
    let soft = Material {
        friction: 0.4,
        restitution: 0.7,
        ..Material::elastic(1e5, 0.3, 2500.0)
    };
    scene.materials.push(soft);
    scene
        .particles
        .push(Particle::at([0.05, 0.05, 0.1], 0.005, 1).with_velocity([0.0, 0.0, -6.0]));
    let share = if comm.rank() == 0 {
        scene.clone()
    } else {
        Scene {
            particles: Vec::new(),
            ..scene.clone()
        }
    };
    let o = options(&scene);
    let mut ranked = RankSimulation::new(device, &share, &o, comm).expect("ranks built");
    for _ in 0..30 {
        ranked.step(comm).expect("step before the impact");
    }
    let path = std::env::temp_dir().join(format!("dem-mpi-fault-{}.ckpt", std::process::id()));
    let written = ranked.checkpoint(comm).expect("checkpoint");
    if let Some(c) = &written {
        c.write(&path).expect("written");
    }
    let failure = (31..200).find_map(|_| ranked.step(comm).err());
    let Some(failure) = failure else {
        panic!("rank {}: the impact passed the guards", comm.rank());
    };
    // One step for all: the owner names the guard, the others the step.
    let step = ranked.simulation().steps() as f64;
    let (mut lowest, mut highest) = ([step], [step]);
    comm.min_f64(&mut lowest);
    comm.max_f64(&mut highest);
    assert_eq!(lowest, highest, "the ranks stopped at different steps");
    match &failure {
        DistributedError::Dem(DemError::Unstable { quantity, .. }) => {
            assert!(
                quantity.contains("overlap"),
                "rank {}: {quantity}",
                comm.rank()
            );
        }
        DistributedError::OtherRankFailed { step } => {
            assert!(
                comm.size() > 1 && *step > 30,
                "rank {}: {failure}",
                comm.rank()
            );
        }
        e => panic!("rank {}: unexpected error {e}", comm.rank()),
    }
    // The ranks that hold the pair (as owners or ghosts) name it, by global id.
    let named = match &failure {
        DistributedError::Dem(DemError::Unstable { particle, step, .. }) => {
            [1.0, f64::from(*particle), *step as f64]
        }
        _ => [0.0, f64::NEG_INFINITY, f64::NEG_INFINITY],
    };
    let mut count = [named[0] as u64];
    comm.sum_u64(&mut count);
    let (mut most, mut least) = ([named[1], named[2]], [named[1], named[2]]);
    comm.max_f64(&mut most);
    least = least.map(|x| if x.is_finite() { x } else { f64::INFINITY });
    comm.min_f64(&mut least);
    assert!(count[0] >= 1, "no rank named the fault");
    assert_eq!(most, least, "the ranks named different particles or steps");
    if let Some(c) = written {
        let read = Checkpoint::read(&path).expect("the last checkpoint reads");
        std::fs::remove_file(&path).expect("removed");
        assert!(read == c, "the last checkpoint changed");
        assert_eq!(read.steps, 30);
        Simulation::from_checkpoint(device, &read, &o).expect("the last checkpoint restores");
        println!(
            "mpi_stepping: fault: {} ranks stopped at one step, {} naming the guard by global id ({failure}); the checkpoint of step 30 is intact and restores",
            comm.size(),
            count[0]
        );
    }
}

/// The hopper demo's scene (`hopper fill --radius 0.0175`: 21 952 grains poured into the hopper
/// of polygon walls) run on rank 0 for `prefix` steps, then a window of `window` steps over
/// the ranks restarted from that checkpoint: the same states as the single-rank run, bit for
/// bit. Collective (run on 2 and 4 ranks: on one it would only repeat the checkpoint case).
fn hopper_case(comm: &Mpi, device: &Device, prefix: u64, window: u64) {
    let radius = 0.0175;
    let scene = hopper::fill_scene(radius, hopper::lattice_side(radius)).expect("the demo scene");
    let mut o = options(&scene);
    o.dt = 0.2 * rayleigh_time(&hopper::particle_material(), radius);
    let mut start = None;
    let mut expected = Vec::new();
    let mut contacts = 0.0;
    if comm.rank() == 0 {
        let mut single = Simulation::new(device, &scene, &o).expect("one rank");
        single.run(prefix).expect("steps");
        start = Some(single.checkpoint().expect("checkpoint"));
        single.run(window).expect("steps");
        let counts = single.contact_counts().expect("counts");
        contacts = counts.particle_entries as f64 / scene.particles.len() as f64;
        let everyone: Vec<usize> = (0..scene.particles.len()).collect();
        expected = single.particle_overwrites(&everyone).expect("states");
    }
    let mut ranked = RankSimulation::from_checkpoint(device, start.as_ref(), &o, comm)
        .expect("restored over the ranks");
    for _ in 0..window {
        ranked.step(comm).expect("step over ranks");
    }
    let rows = gathered_rows(comm, &ranked);
    if comm.rank() == 0 {
        assert!(
            contacts > 0.5,
            "the window has no contacts to test ({contacts:.2} per grain)"
        );
        assert!(
            same_bits(&rows, &expected),
            "the hopper window over {} ranks differs from one rank",
            comm.size()
        );
        println!(
            "mpi_stepping: hopper demo: steps {prefix}..{} over {} ranks ({} migrations, {contacts:.2} contacts per grain at the end) equal the single-rank run bit for bit",
            prefix + window,
            comm.size(),
            ranked.migrations()
        );
    }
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
    checkpoint_case(&comm, &device, 120);
    if comm.size() > 1 {
        hopper_case(&comm, &device, 2500, 100);
    }
    fault_case(&comm, &device);
    // A bad particle on one rank: every rank stops with an error, the owner's naming the radius.
    let scene = bed(0.00985, 0.04);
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
