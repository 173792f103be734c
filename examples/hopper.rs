//! Hopper fill and discharge (paper Section 4), the project's main job.
//!
//! ```text
//! cargo run --release --example hopper -- fill --size 1 --out out/fill      # 117 649 particles
//! cargo run --release --example hopper -- discharge --from out/fill/fill.ckpt --out out/discharge
//! cargo run --release --example hopper -- fill --radius 0.0175 --end-time 0.25   # the demo
//! cargo run --release --example hopper -- fill --resume out/fill/fill.ckpt --out out/fill
//! ```
//!
//! Output: a ParaView series (`<name>.pvd` with particle and wall `.vtp` files), a CSV time series
//! (`<name>.csv`: time, kinetic energy, contacts, potential contacts, discharged mass, mass flow
//! rate, max speed) and a checkpoint (`<name>.ckpt`), written at every output (see
//! `--checkpoint-interval`) and at the end. Ctrl-C (SIGINT) or SIGTERM stops the run with a last
//! frame and checkpoint and exit status 130 (SIGINT) or 143 (SIGTERM); `--resume` continues it (a
//! discharge continues with `--from`). A wrong option prints its message, without a backtrace.

mod common;

use anyhow::{Result, bail};
use clap::{Parser, Subcommand};
use common::RunArgs;
use dem::runtime::{Checkpoint, Simulation, SimulationOptions};
use dem::scenarios::{Sample, hopper, run};

/// Hopper fill and discharge.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Particles on a cubic lattice fall into the hopper with the orifice closed.
    Fill {
        /// Paper size level 1–5: 117 649, 970 299, 1 906 624, 2 863 288 or 3 723 875 particles.
        #[arg(long, conflicts_with_all = ["radius", "count"])]
        size: Option<usize>,
        /// Custom radius in m (as many particles as fit the lattice).
        #[arg(long, conflicts_with = "count")]
        radius: Option<f64>,
        /// Custom particle count (rounded to a cube; the radius follows).
        #[arg(long)]
        count: Option<usize>,
        /// End time in s.
        #[arg(long, default_value_t = hopper::FILL_TIME)]
        end_time: f64,
        #[command(flatten)]
        run: RunArgs,
    },
    /// The fill's final state with the orifice open, into an 8 m × 8 m box.
    Discharge {
        /// The fill's checkpoint.
        #[arg(long)]
        from: std::path::PathBuf,
        /// Simulated time to run, in s (from the fill's end).
        #[arg(long, default_value_t = 1.0)]
        duration: f64,
        #[command(flatten)]
        run: RunArgs,
    },
}

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    match Cli::parse().command {
        Command::Fill {
            size,
            radius,
            count,
            end_time,
            run: args,
        } => {
            let (radius, side) = match (size, radius, count) {
                (Some(level), _, _) => {
                    let Some(&(_, r)) = hopper::PAPER_SIZES.get(level.wrapping_sub(1)) else {
                        bail!("--size {level}: the paper's levels are 1 to 5");
                    };
                    (r, hopper::lattice_side(r))
                }
                (None, Some(r), _) => {
                    if !(r > 0.0 && r < 0.25) {
                        bail!("--radius {r}: must be in (0, 0.25) m");
                    }
                    (r, hopper::lattice_side(r))
                }
                (None, None, Some(n)) => {
                    let side = (n as f64).cbrt().round() as usize;
                    if side < 2 {
                        bail!("--count {n}: at least 8 particles (a 2 × 2 × 2 lattice)");
                    }
                    (0.995 / (2.0 * side as f64), side)
                }
                (None, None, None) => (
                    hopper::PAPER_SIZES[0].1,
                    hopper::lattice_side(hopper::PAPER_SIZES[0].1),
                ),
            };
            let resumed = args.resume_checkpoint()?;
            let scene = match &resumed {
                Some(c) => c.scene.clone(),
                None => hopper::fill_scene(radius, side),
            };
            let radius = scene.max_radius();
            let dt = match (&resumed, args.dt_fraction) {
                (Some(c), None) => c.dt,
                _ => args.dt(&scene, 0.2),
            };
            let mut options =
                SimulationOptions::new(args.search(hopper::domain(false), 2.0 * radius)?, dt);
            options.impact_speed =
                Some((2.0 * 9.81 * (hopper::PYRAMID_HEIGHT + hopper::CUBIC_HEIGHT)).sqrt());
            let device = args.device()?;
            let mut sim = args.simulation(&device, &scene, &mut options, resumed.as_ref())?;
            args.validate(sim.time(), end_time)?;
            report(&sim, "fill", &device);
            let config = args.config("fill", end_time, sim.dt(), 4.0);
            let summary = run(&mut sim, &scene.walls, &config, |_, _| Sample::default())?;
            if args.png {
                let path = common::write_png(
                    &sim,
                    &scene.walls,
                    &args.out,
                    "fill",
                    hopper::domain(false),
                    [1.0, -1.3, 0.7],
                )?;
                println!("wrote {}", path.display());
            }
            finish(&sim, &summary)
        }
        Command::Discharge {
            from,
            duration,
            run: args,
        } => {
            let mut checkpoint = Checkpoint::read(&from)?;
            // A fill's state (the gate is removed) or a discharge's (it continues).
            let continues = checkpoint.scene.walls == hopper::discharge_walls();
            if checkpoint.scene.walls == hopper::hopper_walls() {
                checkpoint.scene.walls = hopper::discharge_walls();
            } else if checkpoint.scene.walls != hopper::discharge_walls() {
                bail!(
                    "{}: not a hopper fill or discharge checkpoint (its walls differ)",
                    from.display()
                );
            }
            let start = checkpoint.steps as f64 * checkpoint.dt;
            args.validate(start, start + duration)?;
            let radius = checkpoint.scene.max_radius();
            let dt = match args.dt_fraction {
                Some(_) => args.dt(&checkpoint.scene, 0.2),
                None => checkpoint.dt,
            };
            let mut options =
                SimulationOptions::new(args.search(hopper::domain(true), 2.0 * radius)?, dt);
            options.impact_speed = Some(
                (2.0 * 9.81 * (hopper::PYRAMID_HEIGHT + hopper::CUBIC_HEIGHT + hopper::BOX_HEIGHT))
                    .sqrt(),
            );
            options.search.contact_capacity = checkpoint.contact_capacity;
            let device = args.device()?;
            let mut sim = Simulation::from_checkpoint(&device, &checkpoint, &options)?;
            report(&sim, "discharge", &device);
            let end = sim.time() + duration;
            let walls = checkpoint.scene.walls.clone();
            let mut config = args.config("discharge", end, sim.dt(), 4.0);
            config.resume |= continues;
            let summary = run(&mut sim, &walls, &config, |s, masses| Sample {
                discharged_mass: Some(hopper::discharged_mass(&s.positions, masses)),
                front_position: None,
            })?;
            if args.png {
                let path = common::write_png(
                    &sim,
                    &walls,
                    &args.out,
                    "discharge",
                    hopper::domain(true),
                    [1.0, -1.3, 0.7],
                )?;
                println!("wrote {}", path.display());
            }
            finish(&sim, &summary)
        }
    }
}

fn report(sim: &Simulation, what: &str, device: &dem::runtime::Device) {
    println!(
        "hopper {what}: {} particles on {}",
        sim.particle_count(),
        device.info()
    );
    println!(
        "spec: {:?}\ndt = {:.3e} s ({:.0} % of the Rayleigh time, {:.0} steps per contact)",
        sim.spec(),
        sim.dt(),
        100.0 * sim.time_step().rayleigh_fraction(),
        sim.time_step().steps_per_contact()
    );
}

fn finish(sim: &Simulation, summary: &dem::scenarios::RunSummary) -> Result<()> {
    if summary.interrupted {
        println!(
            "stopped by a signal at t = {:.4} s; continue with --resume {}",
            sim.time(),
            summary.checkpoint.display()
        );
    }
    println!("{}", summary.throughput(sim.particle_count()));
    if let Some(last) = summary.rows.last() {
        println!(
            "t = {:.4} s: kinetic energy {:.4e} J, {} contacts, max speed {:.3} m/s",
            last.0, last.1, last.2, last.5
        );
        if let Some(m) = last.4.discharged_mass {
            println!("discharged mass {m:.3} kg");
        }
    }
    println!("wrote {}", summary.csv.display());
    if let Some(pvd) = &summary.pvd {
        println!("wrote {} (open it in ParaView)", pvd.display());
    }
    println!("wrote {}", summary.checkpoint.display());
    if let Some(status) = summary.exit_status() {
        // Like a process ended by the signal (130 for SIGINT, 143 for SIGTERM): scripts see that
        // the run is not complete.
        std::process::exit(status);
    }
    Ok(())
}
