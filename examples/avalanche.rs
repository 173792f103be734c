//! The artificial avalanche (paper Section 4; geometry in `dem::scenarios::avalanche` and
//! `docs/avalanche-geometry.png`).
//!
//! ```text
//! cargo run --release --example avalanche -- --size 1 --out out/avalanche   # 108 640 particles
//! cargo run --release --example avalanche -- --count 5000 --radius 0.1 --end-time 8
//! cargo run --release --example avalanche -- --resume out/avalanche/avalanche.ckpt --out out/avalanche
//! ```
//!
//! Output: a ParaView series, a CSV time series (with the front position) and a checkpoint,
//! written at every output (see `--checkpoint-interval`) and at the end. Ctrl-C (SIGINT) or
//! SIGTERM stops the run with a last frame and checkpoint and exit status 130 (SIGINT) or 143
//! (SIGTERM); `--resume` continues it. A wrong option prints its message, without a backtrace.

mod common;

use anyhow::{Result, bail};
use clap::Parser;
use common::RunArgs;
use dem::runtime::SimulationOptions;
use dem::scenarios::{Sample, avalanche, run};

/// An avalanche down a 35° chute onto a runout with braking mounds and a dam.
#[derive(Debug, Parser)]
#[command(version)]
struct Cli {
    /// Paper size level 1–6: 108 640, 963 600, 1 649 520, 2 053 430, 3 237 300 or 4 241 517 particles.
    #[arg(long, conflicts_with_all = ["radius", "count"])]
    size: Option<usize>,
    /// Custom particle count (with --radius; default radius 0.1 m).
    #[arg(long)]
    count: Option<usize>,
    /// Custom radius in m (with --count; default count 5000).
    #[arg(long)]
    radius: Option<f64>,
    /// End time in s.
    #[arg(long, default_value_t = 12.0)]
    end_time: f64,
    #[command(flatten)]
    run: RunArgs,
}

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    let cli = Cli::parse();
    let (count, radius) = match cli.size {
        Some(level) => {
            let Some(&size) = avalanche::PAPER_SIZES.get(level.wrapping_sub(1)) else {
                bail!("--size {level}: the paper's levels are 1 to 6");
            };
            size
        }
        None => (cli.count.unwrap_or(5000), cli.radius.unwrap_or(0.1)),
    };
    if !(radius > 0.0 && radius < 1.0) || count == 0 {
        bail!("--radius {radius} must be in (0, 1) m and --count {count} positive");
    }
    if !avalanche::block_fits(count, radius) {
        bail!(
            "--count {count} --radius {radius}: the released block must fit the chute (at most {} m wide and {} m long)",
            avalanche::CHUTE_WIDTH,
            avalanche::SLOPE_LENGTH / 2.0
        );
    }
    let args = &cli.run;
    let resumed = args.resume_checkpoint()?;
    let scene = match &resumed {
        Some(c) => c.scene.clone(),
        None => avalanche::scene(count, radius),
    };
    let dt = match (&resumed, args.dt_fraction) {
        (Some(c), None) => c.dt,
        _ => args.dt(&scene, 0.1),
    };
    let mut options = SimulationOptions::new(
        args.search(avalanche::domain(), 2.0 * scene.max_radius())?,
        dt,
    );
    let drop = avalanche::SLOPE_LENGTH * avalanche::SLOPE_DEGREES.to_radians().sin();
    options.impact_speed = Some((2.0 * 9.81 * drop).sqrt());
    let device = args.device()?;
    let mut sim = args.simulation(&device, &scene, &mut options, resumed.as_ref())?;
    args.validate(sim.time(), cli.end_time)?;
    println!(
        "avalanche: {} particles (asked {count}) of radius {radius} m on {}",
        sim.particle_count(),
        device.info()
    );
    println!(
        "dt = {:.3e} s ({:.0} % of the Rayleigh time, {:.0} steps per contact)",
        sim.dt(),
        100.0 * sim.time_step().rayleigh_fraction(),
        sim.time_step().steps_per_contact()
    );
    let config = args.config("avalanche", cli.end_time, sim.dt(), 10.0);
    let summary = run(&mut sim, &scene.walls, &config, |s, _| Sample {
        discharged_mass: None,
        front_position: Some(avalanche::front_position(&s.positions)),
    })?;
    if args.png {
        let path = common::write_png(
            &sim,
            &scene.walls,
            &args.out,
            "avalanche",
            avalanche::domain(),
            [0.6, -1.0, 0.8],
        )?;
        println!("wrote {}", path.display());
    }
    let checkpoint = &summary.checkpoint;
    if summary.interrupted {
        println!(
            "stopped by a signal at t = {:.3} s; continue with --resume {}",
            sim.time(),
            checkpoint.display()
        );
    }
    println!("{}", summary.throughput(sim.particle_count()));
    if let Some(last) = summary.rows.last() {
        println!(
            "t = {:.3} s: front at x = {:.2} m (foot of the slope at {:.2} m, dam at {:.2} m), max speed {:.2} m/s",
            last.0,
            last.4.front_position.unwrap_or(f64::NAN),
            avalanche::foot(),
            avalanche::foot() + avalanche::DAM_DISTANCE,
            last.5
        );
    }
    println!(
        "wrote {}, {} and {}",
        summary.csv.display(),
        summary
            .pvd
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        checkpoint.display()
    );
    if let Some(status) = summary.exit_status() {
        // Like a process ended by the signal (130 for SIGINT, 143 for SIGTERM): scripts see that
        // the run is not complete.
        std::process::exit(status);
    }
    Ok(())
}
