//! One run in two precisions side by side, from the same scene: where and when their states
//! part (issue 16: the 4.24 M avalanche made in mixed precision ends denser and faster than
//! f64's). Every `--every` s of simulated time both states are read in id order and compared:
//! contacts per particle, kinetic energy and fastest speed of each; the largest and the
//! root-mean-square distance between a particle's two positions; that largest by bins of the
//! particle ids and of x (the chute's length for the avalanche), so a part of the system that
//! departs first (some ids, some place) shows before the flow's own chaos mixes it.

use std::time::Instant;

use anyhow::{Result, bail};
use dem::runtime::{Precision, Simulation, SimulationOptions};

use crate::Bench;
use crate::problems::{Hash, Problem, Variant, simulation_options};
use crate::search::PrecisionArg;
use crate::states::speeds;
use crate::table::Table;

/// `bench diverge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The problem run (the fill from its lattice, the avalanche from its block).
    #[arg(long, value_enum, default_value_t = Problem::Avalanche)]
    problem: Problem,
    /// The two precisions compared.
    #[arg(long, value_enum, value_delimiter = ',', num_args = 1.., default_values_t = [PrecisionArg::Mixed, PrecisionArg::F64])]
    precisions: Vec<PrecisionArg>,
    /// Simulated seconds between the comparisons.
    #[arg(long, default_value_t = 0.05)]
    every: f64,
    /// Simulated seconds run.
    #[arg(long, default_value_t = 1.0)]
    until: f64,
    /// Bins of ids and of x in each row.
    #[arg(long, default_value_t = 8)]
    bins: usize,
    /// Renumber every this many steps (default: never, so both runs keep the scene's slots).
    #[arg(long, default_value_t = 0)]
    reorder_interval: u64,
    /// One size of its own instead of the scale's: this many particles of `--radius` (m).
    #[arg(long, requires = "radius")]
    count: Option<usize>,
    /// The particles' radius (m) with `--count`.
    #[arg(long, requires = "count")]
    radius: Option<f64>,
}

/// What one comparison found.
struct Comparison {
    largest: f64,
    rms: f64,
    largest_id: usize,
    by_id: Vec<f64>,
    by_x: Vec<f64>,
}

/// Compares `a` with `b` (positions in id order), binning by id and by `a`'s x.
fn compare(a: &[[f64; 3]], b: &[[f64; 3]], bins: usize) -> Comparison {
    let n = a.len();
    let (lo, hi) = a
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p[0]), hi.max(p[0]))
        });
    let width = ((hi - lo) / bins as f64).max(f64::MIN_POSITIVE);
    let mut c = Comparison {
        largest: 0.0,
        rms: 0.0,
        largest_id: 0,
        by_id: vec![0.0; bins],
        by_x: vec![0.0; bins],
    };
    let mut sum = 0.0;
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        let d2: f64 = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum();
        let d = d2.sqrt();
        sum += d2;
        if d > c.largest {
            c.largest = d;
            c.largest_id = i;
        }
        let id_bin = (i * bins / n.max(1)).min(bins - 1);
        let x_bin = (((p[0] - lo) / width) as usize).min(bins - 1);
        c.by_id[id_bin] = c.by_id[id_bin].max(d);
        c.by_x[x_bin] = c.by_x[x_bin].max(d);
    }
    c.rms = (sum / n.max(1) as f64).sqrt();
    c
}

/// Pairs of `pairs` that overlap, per particle: by more than `GRAZING` of the smaller radius
/// (firm) and by less (grazing: the knife edge where rounding decides), and the deepest overlap
/// as a fraction of the smaller radius.
pub fn overlaps(pairs: &[(u32, u32)], positions: &[[f64; 3]], radii: &[f64]) -> (f64, f64, f64) {
    let (mut firm, mut grazing, mut deepest) = (0usize, 0usize, 0.0f64);
    for &(i, j) in pairs {
        let (i, j) = (i as usize, j as usize);
        let d: f64 = (0..3)
            .map(|k| (positions[i][k] - positions[j][k]).powi(2))
            .sum::<f64>()
            .sqrt();
        let overlap = (radii[i] + radii[j] - d) / radii[i].min(radii[j]);
        if overlap > GRAZING {
            firm += 1;
        } else if overlap > 0.0 {
            grazing += 1;
        }
        deepest = deepest.max(overlap);
    }
    let n = positions.len().max(1) as f64;
    (2.0 * firm as f64 / n, 2.0 * grazing as f64 / n, deepest)
}

/// Overlaps below this fraction of the smaller radius are grazing.
pub const GRAZING: f64 = 1e-6;

fn list(values: &[f64], scale: f64) -> String {
    values
        .iter()
        .map(|v| format!("{:.2}", v / scale))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Runs `diverge` and writes `diverge.csv` and `diverge.md`.
pub fn run(ctx: &Bench, args: &Args) -> Result<()> {
    let [first, second] = args.precisions[..] else {
        bail!(
            "--precisions: two precisions, not {}",
            args.precisions.len()
        );
    };
    if !(args.every > 0.0 && args.until >= args.every) || args.bins == 0 {
        bail!("--every, --until, --bins: 0 < every <= until and at least one bin");
    }
    let precisions: [Precision; 2] = [first.into(), second.into()];
    let names = precisions.map(|p| p.name());
    let mut table = Table::new(&[
        "particles",
        "time_s",
        "contacts_per_particle_a",
        "contacts_per_particle_b",
        "kinetic_energy_a_j",
        "kinetic_energy_b_j",
        "fastest_a_m_per_s",
        "fastest_b_m_per_s",
        "firm_contacts_per_particle_a",
        "firm_contacts_per_particle_b",
        "grazing_contacts_per_particle_a",
        "grazing_contacts_per_particle_b",
        "deepest_overlap_a",
        "deepest_overlap_b",
        "largest_distance_radii",
        "rms_distance_radii",
        "largest_id",
    ]);
    let mut text = ctx.section_header(&format!(
        "{} in {} (a) and {} (b) from the same scene",
        args.problem.label(),
        names[0],
        names[1]
    ));
    let sizes = match (args.count, args.radius) {
        (Some(count), Some(radius)) => vec![(count, radius)],
        _ => args.problem.sizes(ctx.scale),
    };
    for (count, radius) in sizes
        .into_iter()
        .filter(|&(n, _)| n <= ctx.max_particles && n >= ctx.min_particles)
    {
        let scene = args.problem.scene(count, radius)?;
        let options = |precision| SimulationOptions {
            max_speed: Some(f64::INFINITY),
            reorder_interval: args.reorder_interval,
            ..simulation_options(
                args.problem,
                Variant::Igm(Hash::Morton, 5),
                precision,
                radius,
            )
        };
        let mut sims = [
            Simulation::new(&ctx.device, &scene, &options(precisions[0]))?,
            Simulation::new(&ctx.device, &scene, &options(precisions[1]))?,
        ];
        let n = sims[0].particle_count();
        text.push_str(&format!(
            "\n{n} particles of radius {radius} m, dt {:.3e} s; distances in radii; the bins \
             of ids and of x (a's) in order; contacts per particle as the forces count them, \
             then firm (overlap above {GRAZING} of the smaller radius) and grazing (below), and \
             the deepest overlap (of the smaller radius)\n\n| t (s) | contacts a, b | firm a, b \
             | grazing a, b | deepest a, b | kinetic energy a, b (J) | fastest a, b (m/s) | \
             largest distance (id) | rms | largest by id bin | largest by x bin |\n\
             |---|---|---|---|---|---|---|---|---|---|---|\n",
            sims[0].dt()
        ));
        let started = Instant::now();
        let mut k = 1u64;
        while k as f64 * args.every <= args.until * (1.0 + 1e-9) {
            let mut states = Vec::new();
            let mut row = Vec::new();
            for sim in &mut sims {
                let target = (k as f64 * args.every / sim.dt()).round() as u64;
                sim.run(target.saturating_sub(sim.steps()))?;
                let counts = sim.contact_counts()?;
                let state = sim.state()?;
                row.push((
                    counts.particle_entries as f64 / n as f64,
                    sim.kinetic_energy()?,
                    overlaps(&sim.listed_pairs()?, &state.positions, &state.radii),
                ));
                states.push(state);
            }
            if row.iter().any(|r| !r.1.is_finite()) || !(row[0].0 > 0.0 && row[1].0 > 0.0) {
                bail!(
                    "{n} particles at {:.3} s: a run without contacts or energy",
                    sims[0].time()
                );
            }
            let c = compare(&states[0].positions, &states[1].positions, args.bins);
            let speeds = [0, 1].map(|k| speeds(states[k].velocities.iter().copied()).0);
            let time = sims[0].time();
            eprintln!(
                "diverge {n}: t = {time:.3} s: contacts {:.3} / {:.3}, firm {:.3} / {:.3}, \
                 largest distance {:.3} radii (id {}), rms {:.2e} ({:.0} s)",
                row[0].0,
                row[1].0,
                row[0].2.0,
                row[1].2.0,
                c.largest / radius,
                c.largest_id,
                c.rms / radius,
                started.elapsed().as_secs_f64()
            );
            text.push_str(&format!(
                "| {time:.3} | {:.3}, {:.3} | {:.3}, {:.3} | {:.3}, {:.3} | {:.4}, {:.4} | {:.4e}, {:.4e} | {:.3}, {:.3} | {:.3} ({}) | {:.2e} | {} | {} |\n",
                row[0].0,
                row[1].0,
                row[0].2.0,
                row[1].2.0,
                row[0].2.1,
                row[1].2.1,
                row[0].2.2,
                row[1].2.2,
                row[0].1,
                row[1].1,
                speeds[0],
                speeds[1],
                c.largest / radius,
                c.largest_id,
                c.rms / radius,
                list(&c.by_id, radius),
                list(&c.by_x, radius),
            ));
            table.push(vec![
                n.into(),
                time.into(),
                row[0].0.into(),
                row[1].0.into(),
                row[0].1.into(),
                row[1].1.into(),
                speeds[0].into(),
                speeds[1].into(),
                row[0].2.0.into(),
                row[1].2.0.into(),
                row[0].2.1.into(),
                row[1].2.1.into(),
                row[0].2.2.into(),
                row[1].2.2.into(),
                (c.largest / radius).into(),
                (c.rms / radius).into(),
                c.largest_id.into(),
            ]);
            table.write(&ctx.out, "diverge", &ctx.meta())?;
            k += 1;
        }
    }
    ctx.write_section("diverge", &text)?;
    println!("{text}");
    Ok(())
}
