//! Checkpoints and faults over MPI ranks (issue 17): a checkpoint gathered over the ranks holds
//! the single-rank state and restarts on one rank or all, bit for bit; a window of the hopper
//! demo over the ranks, restarted from a single-rank checkpoint, equals the single-rank run bit
//! for bit, and so does a restart whose walls changed; a fault mid-run (a guard) stops every rank at one step, naming the particle by
//! global id, and leaves the last checkpoint intact.
//!
//! A program of its own, like `mpi_stepping.rs`, run by `cargo xtask test` on 1, 2 and 4 ranks.

mod mpi_common;

use dem::distributed::{Collective, DistributedError, Mpi, RankSimulation, Serial};
use dem::runtime::{
    Checkpoint, DemError, Device, Material, Particle, Simulation, Wall, rayleigh_time,
};
use dem::scenarios::hopper;
use mpi_common::{Row, bed, gathered_rows, options, row, same_bits, share};

/// Checkpoints over ranks: the gas run over the ranks for `steps` steps, gathered on rank 0,
/// has the single-rank run's state; restarted on one rank (plain and through the distributed
/// code on `Serial`) and on all ranks (from it and from the single-rank run's own checkpoint),
/// it continues `steps` more steps as the single-rank run does, bit for bit.
fn checkpoint_case(comm: &Mpi, device: &Device, steps: u64) {
    let scene = bed(0.0125, 1.2);
    let given = share(comm, &scene);
    let o = options(&scene);
    let mut ranked = RankSimulation::new(device, &given, &o, comm).expect("ranks built");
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
            "mpi_checkpoints: checkpoints: {} ranks wrote one checkpoint after {steps} steps ({} migrations) with the single-rank state; restarted on 1 rank, on 1 rank through the distributed code and on {} ranks (from it and from the single-rank checkpoint), {steps} more steps equal the single-rank run bit for bit",
            comm.size(),
            ranked.migrations(),
            comm.size()
        );
    }
}

/// A restart over the ranks from a checkpoint whose walls changed (as `hopper discharge --from`
/// restarts a fill with the gate gone): the restore evaluates the forces afresh, the ghosts'
/// without their contacts beyond the layer, and the ranks replace them with their owners'
/// before the first kick. A pressed bed with a ceiling added far above it, `steps` steps on the
/// ranks against one rank, bit for bit (without the replacement every particle differs).
fn changed_walls_case(comm: &Mpi, device: &Device, steps: u64) {
    let scene = bed(0.00985, 0.05);
    let o = options(&scene);
    let mut start = None;
    let mut expected = Vec::new();
    if comm.rank() == 0 {
        let mut single = Simulation::new(device, &scene, &o).expect("one rank");
        single.run(40).expect("steps");
        let mut c = single.checkpoint().expect("checkpoint");
        c.scene
            .walls
            .push(Wall::plane([0.0, 0.0, 1.0], [0.0, 0.0, -1.0], 0));
        let mut one = Simulation::from_checkpoint(device, &c, &o).expect("restored");
        one.run(steps).expect("steps");
        let everyone: Vec<usize> = (0..scene.particles.len()).collect();
        expected = one.particle_overwrites(&everyone).expect("states");
        start = Some(c);
    }
    let mut ranked = RankSimulation::from_checkpoint(device, start.as_ref(), &o, comm)
        .expect("restored over the ranks");
    for _ in 0..steps {
        ranked.step(comm).expect("step over ranks");
    }
    let rows = gathered_rows(comm, &ranked);
    if comm.rank() == 0 {
        assert!(
            same_bits(&rows, &expected),
            "restarted with changed walls on {} ranks, it differs",
            comm.size()
        );
        println!(
            "mpi_checkpoints: changed walls: restarted on {} ranks with a wall added, {steps} steps equal the single-rank run bit for bit",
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
    let given = share(comm, &scene);
    let o = options(&scene);
    let mut ranked = RankSimulation::new(device, &given, &o, comm).expect("ranks built");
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
            "mpi_checkpoints: fault: {} ranks stopped at one step, {} naming the guard by global id ({failure}); the checkpoint of step 30 is intact and restores",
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
            "mpi_checkpoints: hopper demo: steps {prefix}..{} over {} ranks ({} migrations, {contacts:.2} contacts per grain at the end) equal the single-rank run bit for bit",
            prefix + window,
            comm.size(),
            ranked.migrations()
        );
    }
}

fn main() {
    let comm = Mpi::initialize().expect("MPI initialised once");
    let device = Device::from_env().expect("an OpenCL device");
    checkpoint_case(&comm, &device, 120);
    changed_walls_case(&comm, &device, 30);
    if comm.size() > 1 {
        hopper_case(&comm, &device, 2500, 100);
    }
    fault_case(&comm, &device);
    if comm.rank() == 0 {
        println!(
            "mpi_checkpoints: every case passed on {} ranks",
            comm.size()
        );
    }
}
