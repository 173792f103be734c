//! The ghost exchange of a run over ranks, per step, on one device (issue 17): its device
//! transfers with particle sets (the boundary particles' rows read, the ghosts' rows written,
//! the owned particles' motion reduced on the device: `Simulation::read_set`, `write_set`,
//! `set_motion`) against the whole arrays of the first version (every owned particle's state
//! read back, every array read and written again to overwrite the ghosts:
//! `particle_overwrites`, `overwrite_particles`), next to the step itself, and the split step a
//! rank takes now with the exchange inside it (the boundary's forces first and read, the
//! others' forces submitted, the ghosts' forces written before the last half kick:
//! `Simulation::begin_split_step`, `read_set_forces`, `continue_split_step`,
//! `write_set_forces`, `finish_split_step`).
//!
//! One process owns every particle; a fraction of them plays the boundary (read) and another
//! the ghosts (their own states written back, so the run stays the same). The messages between
//! ranks are not part of it: this is what a rank's device costs per step. The state is the
//! problem's run after `--settle` steps (for the fill: grains falling into the hopper), or a
//! checkpoint of `bench states` (`--from`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use dem::runtime::{Checkpoint, Precision, Simulation};

use crate::Bench;
use crate::problems::{Hash, Problem, Variant, simulation_options};
use crate::search::PrecisionArg;

/// `bench exchange`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The problem whose state is stepped.
    #[arg(long, value_enum, default_value_t = Problem::Fill)]
    problem: Problem,
    /// Precision.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    precision: PrecisionArg,
    /// Steps before timing (from the problem's initial scene).
    #[arg(long, default_value_t = 200)]
    settle: u64,
    /// Steps timed per path and round (three rounds, the paths alternating).
    #[arg(long, default_value_t = 30)]
    steps: u64,
    /// The fraction of the particles on the boundary, and as many ghosts.
    #[arg(long, default_value_t = 0.05)]
    boundary: f64,
    /// Start from this checkpoint (of `bench states`) instead of the problem's scene.
    #[arg(long)]
    from: Option<PathBuf>,
}

/// The four paths timed.
#[derive(Clone, Copy)]
enum Path {
    Step,
    Arrays,
    Sets,
    Split,
}

/// ms per step of `path` over `steps` steps of `sim` (guards checked after each, as a rank does).
fn time(
    sim: &mut Simulation,
    path: Path,
    steps: u64,
    boundary: &[usize],
    ghosts: &[usize],
) -> Result<f64> {
    let all: Vec<usize> = (0..sim.particle_count()).collect();
    let mut sets = match path {
        Path::Sets | Path::Split => Some((
            sim.particle_set(&all)?,
            sim.particle_set(boundary)?,
            sim.particle_set(ghosts)?,
        )),
        _ => None,
    };
    let split = sim.force_split(boundary)?;
    sim.device().finish()?;
    let start = Instant::now();
    for _ in 0..steps {
        if let (Path::Split, Some((owned, boundary, ghosts))) = (path, &mut sets) {
            let begun = sim.begin_split_step(&split)?;
            let _sent = sim.read_set_forces(boundary)?;
            let forces = sim.continue_split_step(begun, &split)?;
            let _motion = sim.set_motion(owned)?;
            let arrived = sim.read_set_forces(ghosts)?;
            sim.write_set_forces(ghosts, &arrived)?;
            sim.finish_split_step(forces)?;
            sim.check()?;
            continue;
        }
        sim.step()?;
        sim.check()?;
        match (path, &mut sets) {
            (Path::Arrays, _) => {
                let owned = sim.particle_overwrites(&all)?;
                let states: Vec<_> = ghosts.iter().map(|&i| owned[i]).collect();
                sim.overwrite_particles(ghosts, &states)?;
            }
            (Path::Sets, Some((owned, boundary, ghosts))) => {
                let _sent = sim.read_set(boundary)?;
                let _motion = sim.set_motion(owned)?;
                let states = sim.read_set(ghosts)?;
                sim.write_set(ghosts, &states)?;
            }
            _ => {}
        }
    }
    sim.device().finish()?;
    Ok(1e3 * start.elapsed().as_secs_f64() / steps as f64)
}

/// Runs the benchmark and writes `exchange.md`.
pub fn run(ctx: &Bench, args: &Args) -> Result<()> {
    if !(args.boundary > 0.0 && args.boundary <= 0.5) {
        bail!("--boundary {}: a fraction in (0, 0.5]", args.boundary);
    }
    let precision: Precision = args.precision.into();
    let variant = Variant::Igm(Hash::Morton, 5);
    let mut text = ctx.section_header("The ghost exchange per step on one device");
    text.push_str(
        "| particles | boundary and ghosts | step ms | + whole arrays ms | + particle sets ms | split step + forces ms | arrays ÷ sets (exchange only) | split step = step, bit for bit |\n|---|---|---|---|---|---|---|---|\n",
    );
    let sizes = args.problem.sizes(ctx.scale);
    let mut forces_lines = Vec::new();
    // Sizes whose split step is not the step bit for bit: reported, then an error.
    let mut differ = Vec::new();
    for (count, radius) in sizes
        .into_iter()
        .filter(|&(n, _)| n <= ctx.max_particles && n >= ctx.min_particles)
    {
        let mut options = simulation_options(args.problem, variant, precision, radius);
        options.reorder_interval = 0;
        let mut sim = match &args.from {
            Some(path) => {
                Simulation::from_checkpoint(&ctx.device, &Checkpoint::read(path)?, &options)?
            }
            None => {
                let mut sim =
                    Simulation::new(&ctx.device, &args.problem.scene(count, radius)?, &options)?;
                sim.run(args.settle)?;
                sim
            }
        };
        let n = sim.particle_count();
        let every = (1.0 / args.boundary).round().max(2.0) as usize;
        let boundary: Vec<usize> = (0..n).step_by(every).collect();
        let ghosts: Vec<usize> = (1..n).step_by(every).collect();
        let mut best = [f64::INFINITY; 4];
        for _round in 0..3 {
            for (k, path) in [Path::Step, Path::Arrays, Path::Sets, Path::Split]
                .into_iter()
                .enumerate()
            {
                best[k] = best[k].min(time(&mut sim, path, args.steps, &boundary, &ghosts)?);
            }
        }
        // Both paths must read the same rows, or the timing compares different work.
        let by_arrays = sim.particle_overwrites(&boundary)?;
        let by_set = sim.read_set(&sim.particle_set(&boundary)?)?;
        if by_arrays != by_set {
            bail!("{n} particles: the particle set read other states than the whole arrays");
        }
        // The split step must be the step bit for bit on this device's compiler too.
        let checkpoint = sim.checkpoint()?;
        let mut whole = Simulation::from_checkpoint(&ctx.device, &checkpoint, &options)?;
        let mut parted = Simulation::from_checkpoint(&ctx.device, &checkpoint, &options)?;
        let halves = parted.force_split(&boundary)?;
        whole.set_profiling(true);
        parted.set_profiling(true);
        for _ in 0..args.steps {
            whole.step()?;
            whole.check()?;
            let begun = parted.begin_split_step(&halves)?;
            let forces = parted.continue_split_step(begun, &halves)?;
            parted.finish_split_step(forces)?;
            parted.check()?;
        }
        let same = whole.checkpoint()? == parted.checkpoint()?;
        if !same {
            eprintln!("exchange: {n} particles: the split step differs from the step");
            differ.push(n);
        }
        // The forces kernels' device time per step (pairs and walls): one launch of each
        // against the split's two.
        let forces_ms = |sim: &mut Simulation, kernels: [&str; 2]| -> Result<f64> {
            let times = sim.kernel_times()?;
            let ns: u64 = kernels
                .iter()
                .map(|k| times.get(*k).map_or(0, |t| t.nanoseconds))
                .sum();
            Ok(ns as f64 * 1e-6 / args.steps as f64)
        };
        let (one, two) = (
            forces_ms(&mut whole, ["dem_forces", "dem_wall_forces"])?,
            forces_ms(&mut parted, ["dem_forces_of_set", "dem_wall_forces_of_set"])?,
        );
        forces_lines.push(format!(
            "- {n} particles: `dem_forces` and `dem_wall_forces` {one:.3} ms per step; the split's two of each (`_of_set`) {two:.3} ms\n"
        ));
        let [step, arrays, sets, split] = best;
        let ratio = (arrays - step) / (sets - step).max(1e-9);
        eprintln!(
            "exchange: {n} particles: step {step:.3} ms, whole arrays {arrays:.3} ms, sets {sets:.3} ms, split step {split:.3} ms"
        );
        text.push_str(&format!(
            "| {n} | {} + {} | {step:.3} | {arrays:.3} | {sets:.3} | {split:.3} | {ratio:.1} | {} |\n",
            boundary.len(),
            ghosts.len(),
            if same { "yes" } else { "no" }
        ));
        if args.from.is_some() {
            break;
        }
    }
    text.push_str(
        "\nEach time is the fastest of three rounds of the paths alternating on the same run; \
         the exchange's own cost is a path's time less the step's. The split step has no \
         messages to overlap here (one process): its column is what splitting the forces costs \
         a rank's device.\n\nThe forces kernels' device time (profiled over the bit-for-bit check's steps):\n\n",
    );
    text.push_str(&forces_lines.concat());
    ctx.write_section("exchange", &text)?;
    println!("{text}");
    if !differ.is_empty() {
        bail!("the split step differs from the step at {differ:?} particles");
    }
    Ok(())
}
