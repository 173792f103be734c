//! States a user's run has, for the timings: the fill settled at rest, the discharge while it
//! flows, the avalanche while it runs. Each is produced by running its problem on the device and
//! saved as a checkpoint (`<problem>-<particles>.ckpt` in `<out>/states`), which
//! `scaling --states` restores with every method.
//!
//! * Settled fill (a denser packing relaxed to rest): the paper's fill lattice in the hopper,
//!   run with gravity raised to `--boost` × g for `--boost-time` s (the lattice falls into the
//!   pyramid and packs about √boost times sooner than at g), then at g until the particles'
//!   root-mean-square speed is below `--rest-speed` m/s (checked every `--check-every` s, at most
//!   `--max-relax` s; the row says whether it got there). The packing is a little denser than the paper's fill at 0.5 s.
//!
//! The runs renumber their particles into cell order every `--reorder-interval` steps (the
//! solver's default unless given; 0 never), so a state's slots are in the order its run left
//! them: the lattice order for runs that do not renumber.
//! * Flowing discharge: the settled fill with the gate removed and the box below, run
//!   `--flow-time` s.
//! * Running avalanche: the block released on the chute, run `--run-time` s.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use dem::runtime::{Checkpoint, Precision, Simulation, SimulationOptions};
use dem::scenarios::hopper;

use crate::Bench;
use crate::diverge::{GRAZING, overlaps};
use crate::problems::{Hash, Problem, Variant, simulation_options};
use crate::search::PrecisionArg;
use crate::table::Table;

/// Arguments of `states`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    /// Problems.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Problem::ALL)]
    problems: Vec<Problem>,
    /// Precision.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    precision: PrecisionArg,
    /// Gravity multiplier while the fill falls.
    #[arg(long, default_value_t = 10.0)]
    boost: f64,
    /// Seconds of raised gravity.
    #[arg(long, default_value_t = 0.2)]
    boost_time: f64,
    /// The settled fill's root-mean-square particle speed, m/s.
    #[arg(long, default_value_t = 0.01)]
    rest_speed: f64,
    /// Seconds between the rest checks.
    #[arg(long, default_value_t = 0.01)]
    check_every: f64,
    /// Most seconds at g after the raised gravity.
    #[arg(long, default_value_t = 1.0)]
    max_relax: f64,
    /// Seconds the discharge flows from the settled fill.
    #[arg(long, default_value_t = 0.1)]
    flow_time: f64,
    /// Seconds the avalanche runs from its release.
    #[arg(long, default_value_t = 1.0)]
    run_time: f64,
    /// Renumber the particles into cell order every this many steps while the states are made
    /// (0: never; default: the solver's, `DEFAULT_REORDER_INTERVAL`).
    #[arg(long)]
    reorder_interval: Option<u64>,
}

/// The folder of the states in the output folder.
pub fn states_dir(out: &Path) -> PathBuf {
    out.join("states")
}

/// The checkpoint of `problem` at `particles` in `dir`.
pub fn state_path(dir: &Path, problem: Problem, particles: usize) -> PathBuf {
    dir.join(format!(
        "{}-{particles}.ckpt",
        problem.label().to_lowercase()
    ))
}

/// What a restored state is, for the timing rows: the state (with its time and the particles'
/// root-mean-square speed) and the particle order.
pub fn describe(problem: Problem, checkpoint: &Checkpoint) -> (String, &'static str) {
    let time = checkpoint.time();
    let (_, rms) = speeds(checkpoint.scene.particles.iter().map(|p| p.velocity));
    let what = match problem {
        Problem::Fill => "fill settled",
        Problem::Discharge => "discharge flowing",
        Problem::Avalanche => "avalanche running",
    };
    (
        format!("{what}, t = {time:.3} s, rms speed {rms:.3} m/s"),
        "as the run that made it left them",
    )
}

/// The options the states are produced with: the IGM (Morton, S5) at the problem's time step,
/// and no speed guard (the raised gravity gives speeds the scene's energy bound does not cover).
fn options(args: &Args, problem: Problem, precision: Precision, radius: f64) -> SimulationOptions {
    let mut o = SimulationOptions {
        max_speed: Some(f64::INFINITY),
        ..simulation_options(problem, Variant::Igm(Hash::Morton, 5), precision, radius)
    };
    if let Some(interval) = args.reorder_interval {
        o.reorder_interval = interval;
    }
    o
}

/// Runs `seconds` of simulated time (whole steps, at least one).
fn run_for(sim: &mut Simulation, seconds: f64) -> Result<()> {
    let steps = (seconds / sim.dt()).ceil().max(1.0) as u64;
    sim.run(steps)?;
    Ok(())
}

/// The largest and the root-mean-square speed of `velocities`.
pub fn speeds(velocities: impl Iterator<Item = [f64; 3]>) -> (f64, f64) {
    let (mut max, mut sum, mut n) = (0.0f64, 0.0, 0usize);
    for v in velocities {
        let sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        max = max.max(sq);
        sum += sq;
        n += 1;
    }
    (max.sqrt(), (sum / n.max(1) as f64).sqrt())
}

/// The settled fill of `count` particles of `radius`.
fn settle_fill(ctx: &Bench, args: &Args, count: usize, radius: f64) -> Result<Simulation> {
    let precision = args.precision.into();
    let mut scene = Problem::Fill.scene(count, radius)?;
    let gravity = scene.gravity;
    scene.gravity = gravity.map(|g| g * args.boost);
    let options = options(args, Problem::Fill, precision, radius);
    let mut sim = Simulation::new(&ctx.device, &scene, &options)?;
    run_for(&mut sim, args.boost_time)?;
    let mut checkpoint = sim.checkpoint()?;
    drop(sim);
    checkpoint.scene.gravity = gravity;
    let mut sim = Simulation::from_checkpoint(&ctx.device, &checkpoint, &options)?;
    let start = sim.time();
    while speeds(sim.state()?.velocities.into_iter()).1 > args.rest_speed
        && sim.time() - start < args.max_relax
    {
        run_for(&mut sim, args.check_every)?;
    }
    Ok(sim)
}

/// The discharge flowing from the settled fill in `dir` (produced first if missing).
fn flowing_discharge(
    ctx: &Bench,
    args: &Args,
    dir: &Path,
    count: usize,
    radius: f64,
) -> Result<Simulation> {
    let fill = state_path(dir, Problem::Fill, count);
    if !fill.exists() {
        settle_fill(ctx, args, count, radius)?
            .checkpoint()?
            .write(&fill)?;
    }
    let mut checkpoint = Checkpoint::read(&fill)?;
    checkpoint.scene.walls = hopper::discharge_walls();
    let options = options(args, Problem::Discharge, args.precision.into(), radius);
    let mut sim = Simulation::from_checkpoint(&ctx.device, &checkpoint, &options)?;
    run_for(&mut sim, args.flow_time)?;
    Ok(sim)
}

/// Runs `states`.
pub fn run(ctx: &Bench, args: &Args) -> Result<()> {
    let dir = states_dir(&ctx.out);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {dir:?}"))?;
    let mut table = Table::new(&[
        "problem",
        "particles",
        "precision",
        "time_s",
        "steps",
        "contacts_per_particle",
        "firm_contacts_per_particle",
        "wall_contacts_per_particle",
        "max_speed_m_per_s",
        "rms_speed_m_per_s",
        "kinetic_energy_j",
        "wall_seconds",
        "state",
    ]);
    for &problem in &args.problems {
        for (count, radius) in problem.sizes(ctx.scale) {
            if count > ctx.max_particles || count < ctx.min_particles {
                continue;
            }
            let t0 = Instant::now();
            let sim = match problem {
                Problem::Fill => settle_fill(ctx, args, count, radius)?,
                Problem::Discharge => flowing_discharge(ctx, args, &dir, count, radius)?,
                Problem::Avalanche => {
                    let scene = problem.scene(count, radius)?;
                    let options = options(args, problem, args.precision.into(), radius);
                    let mut sim = Simulation::new(&ctx.device, &scene, &options)?;
                    run_for(&mut sim, args.run_time)?;
                    sim
                }
            };
            let seconds = t0.elapsed().as_secs_f64();
            let checkpoint = sim.checkpoint()?;
            let counts = sim.contact_counts()?;
            // From the checkpoint's particles: no second read of the state.
            let (speed, rms) = speeds(checkpoint.scene.particles.iter().map(|p| p.velocity));
            let energy = sim.kinetic_energy()?;
            // Grazing pairs (lattice neighbours at 2r, decided by rounding) apart.
            let particles = &checkpoint.scene.particles;
            let (firm, _, _) = overlaps(
                &sim.listed_pairs()?,
                &particles.iter().map(|p| p.position).collect::<Vec<_>>(),
                &particles.iter().map(|p| p.radius).collect::<Vec<_>>(),
            );
            if counts.particle_entries == 0 || !energy.is_finite() {
                bail!(
                    "{} {count}: {} contacts, kinetic energy {energy}: not a state to time",
                    problem.label(),
                    counts.particle_entries
                );
            }
            checkpoint.write(&state_path(&dir, problem, count))?;
            let (state, _) = describe(problem, &checkpoint);
            let n = count as f64;
            eprintln!(
                "{} {count:>8}: {state}, {:.2} contacts ({firm:.2} overlapping by more than \
                 {GRAZING} of the smaller radius) and {:.3} wall contacts per particle, fastest \
                 {speed:.3} m/s, rms {rms:.4} m/s, {:.1} s",
                problem.label(),
                counts.particle_entries as f64 / n,
                counts.wall_contacts as f64 / n,
                seconds
            );
            table.push(vec![
                problem.label().into(),
                count.into(),
                Precision::from(args.precision).name().into(),
                sim.time().into(),
                (sim.steps() as f64).into(),
                (counts.particle_entries as f64 / n).into(),
                firm.into(),
                (counts.wall_contacts as f64 / n).into(),
                speed.into(),
                rms.into(),
                energy.into(),
                seconds.into(),
                state.into(),
            ]);
            table.write(&ctx.out, "states", &ctx.meta())?;
        }
    }
    table.write(&ctx.out, "states", &ctx.meta())?;
    Ok(())
}
