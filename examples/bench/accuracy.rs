//! Run time against error: which time step and precision is cheapest for a given error.
//!
//! 1. Chung & Ooi's normal impact of an alumina sphere on a wall (their Tests 1 and 3): the
//!    peak force of the elastic impact against Hertz's closed form, and the realised coefficient
//!    of restitution of a damped one (e = 0.5) against the set value.
//! 2. A small hopper discharge: the mass flow rate through the orifice against a fine-step f64
//!    reference (dt = 2.5 % of the Rayleigh time), with the wall time of each run as its cost.

use std::f64::consts::PI;
use std::time::Instant;

use anyhow::{Result, bail};
use dem::runtime::probe::record_impact;
use dem::runtime::{
    HashFunction, HertzImpact, Material, PairConstants, Particle, ParticleStates, Precision, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, TimeStepPolicy, Wall, rayleigh_time,
};
use dem::scenarios::hopper;

use crate::Bench;
use crate::plot::{Plot, Series};
use crate::table::Table;

/// Options of the accuracy benchmark.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Time steps, as fractions of the Rayleigh time.
    #[arg(long, value_delimiter = ',', default_values_t = [0.05, 0.1, 0.2, 0.4])]
    fractions: Vec<f64>,
    /// Reference time step of the discharge, as a fraction of the Rayleigh time.
    #[arg(long, default_value_t = 0.025)]
    reference: f64,
    /// Perturbed repeats of the reference that measure the flow's own noise.
    #[arg(long, default_value_t = 3)]
    twins: u32,
}

fn options(dt: f64, precision: Precision) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        dt,
    );
    o.time_step_policy = TimeStepPolicy::Warn;
    o.min_steps_per_contact = 1.0;
    o.max_rayleigh_fraction = 1.0;
    o
}

fn wall_overlap(s: &ParticleStates) -> f64 {
    s.radii[0] - s.positions[0][2]
}

/// One impact of an alumina sphere (r = 2.5 mm) at `speed` on an alumina wall.
fn impact(
    ctx: &Bench,
    restitution: f64,
    speed: f64,
    fraction: f64,
    precision: Precision,
) -> Result<(dem::runtime::probe::ImpactRecord, HertzImpact, f64, f64)> {
    let r = 2.5e-3;
    let alumina = Material {
        restitution,
        friction: 0.0,
        ..Material::elastic(380e9, 0.23, 4000.0)
    };
    let scene = Scene {
        materials: vec![alumina],
        wall_materials: vec![alumina],
        particles: vec![
            Particle::at([0.0, 0.0, r * 1.001], r, 0).with_velocity([0.0, 0.0, -speed]),
        ],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        ..Scene::default()
    };
    let tr = rayleigh_time(&alumina, r);
    let mut sim = Simulation::new(&ctx.device, &scene, &options(fraction * tr, precision))?;
    let t0 = Instant::now();
    let got = record_impact(&mut sim, wall_overlap, 10_000_000)?;
    let seconds = t0.elapsed().as_secs_f64();
    let mass = alumina.density * 4.0 / 3.0 * PI * r.powi(3);
    let closed = HertzImpact::new(
        PairConstants::new(&alumina, &alumina).e_star,
        r,
        mass,
        speed,
    );
    Ok((got, closed, tr, seconds))
}

/// Runs the accuracy benchmark.
pub fn run(ctx: &Bench, args: &Args) -> Result<()> {
    let meta = ctx.meta();
    let mut impacts = Table::new(&[
        "dt_rayleigh_pct",
        "precision",
        "steps_per_contact",
        "peak_force_error_pct",
        "restitution_error_pct",
    ]);
    let mut impact_curves = Vec::new();
    // (setting, cost, |error| %) of every run, for the Pareto fronts.
    let mut impact_runs: Vec<(String, f64, f64)> = Vec::new();
    for precision in [Precision::F32, Precision::F64, Precision::Mixed] {
        let mut points = Vec::new();
        for &f in &args.fractions {
            let (elastic, closed, tr, _) = impact(ctx, 1.0, 0.2, f, precision)?;
            let (damped, _, _, _) = impact(ctx, 0.5, 0.2, f, precision)?;
            let force_error = 100.0 * (elastic.max_force / closed.max_force - 1.0);
            let e = damped.velocity[2] / 0.2;
            let e_error = 100.0 * (e / 0.5 - 1.0);
            if !(force_error.is_finite() && e_error.is_finite()) {
                bail!(
                    "impact at {f} of the Rayleigh time ({}): non-finite",
                    precision.name()
                );
            }
            let spc = closed.duration / (f * tr);
            impacts.push(vec![
                (100.0 * f).into(),
                precision.name().into(),
                spc.into(),
                force_error.into(),
                e_error.into(),
            ]);
            points.push((spc, force_error.abs().max(e_error.abs()).max(1e-9)));
            impact_runs.push((
                format!("{} % of t_R, {}", 100.0 * f, precision.name()),
                spc,
                force_error.abs().max(e_error.abs()),
            ));
        }
        impact_curves.push(Series {
            label: format!("impact, {}", precision.name()),
            points,
        });
    }
    impacts.write(&ctx.out, "accuracy_impacts", &meta)?;

    // The discharge: a fill settled once in f64 at the reference step, then discharged at every
    // step and precision from the same positions and velocities.
    let radius = match ctx.scale {
        crate::Scale::Paper => 0.02,
        crate::Scale::Small => 0.04,
    };
    let (fill_time, window) = match ctx.scale {
        crate::Scale::Paper => (0.5, (0.1, 0.4)),
        crate::Scale::Small => (0.3, (0.1, 0.3)),
    };
    let side = hopper::lattice_side(radius);
    let fill = hopper::fill_scene(radius, side)?;
    let tr = rayleigh_time(&hopper::particle_material(), radius);
    let fill_dt = 0.1 * tr;
    let mut fill_sim = Simulation::new(&ctx.device, &fill, &options(fill_dt, Precision::F64))?;
    fill_sim.run((fill_time / fill_dt).round() as u64)?;
    let settled = fill_sim.state()?;
    drop(fill_sim);
    let mut discharge = fill.clone();
    discharge.walls = hopper::discharge_walls();
    for (p, i) in discharge.particles.iter_mut().zip(0..) {
        p.position = settled.positions[i];
        p.velocity = settled.velocities[i];
        p.angular_velocity = settled.angular_velocities[i];
    }
    let masses: Vec<f64> = discharge
        .particles
        .iter()
        .map(|p| p.mass(hopper::particle_material().density))
        .collect();
    let flow = |scene: &Scene, fraction: f64, precision: Precision| -> Result<(f64, f64, u64)> {
        let dt = fraction * tr;
        let mut sim = Simulation::new(&ctx.device, scene, &options(dt, precision))?;
        let steps_to = |t: f64| (t / dt).round() as u64;
        let t0 = Instant::now();
        // Discharged mass at 11 times over the window; the flow rate is their least-squares slope.
        let mut samples = Vec::new();
        for k in 0..=10 {
            let t = window.0 + (window.1 - window.0) * f64::from(k) / 10.0;
            sim.run(steps_to(t) - sim.steps())?;
            samples.push((
                sim.time(),
                hopper::discharged_mass(&sim.state()?.positions, &masses),
            ));
        }
        let (m0, m1) = (samples[0].1, samples[10].1);
        let seconds = t0.elapsed().as_secs_f64();
        let energy = sim.kinetic_energy()?;
        if !energy.is_finite() || m1 <= m0 {
            bail!(
                "discharge at {fraction} ({}): mass {m0} → {m1}, energy {energy}: not a valid run",
                precision.name()
            );
        }
        let rate = slope(&samples);
        eprintln!(
            "discharge at {:.1} % of t_R, {}: {rate:.4} kg/s, {} steps in {seconds:.1} s",
            100.0 * fraction,
            precision.name(),
            sim.steps()
        );
        Ok((rate, seconds, sim.steps()))
    };
    let (reference, ref_seconds, ref_steps) = flow(&discharge, args.reference, Precision::F64)?;
    // The flow's own variability: the reference run again, `--twins` times, with every particle
    // moved by up to 10⁻³ of its radius (a different pseudo-random pattern each time). Their
    // spread is the noise of the measured flow rate: a setting whose error is within two
    // standard deviations of it cannot be told apart from the reference.
    let mut twins = Vec::new();
    for t in 0..args.twins {
        let mut nudged = discharge.clone();
        let mut state = 0x2545_F491_4F6C_DD1Du64 ^ (u64::from(t) + 1).wrapping_mul(0x9E37_79B9);
        for p in &mut nudged.particles {
            for x in &mut p.position {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *x += 1e-3 * radius * ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5);
            }
        }
        twins.push(flow(&nudged, args.reference, Precision::F64)?);
    }
    let ensemble: Vec<f64> = std::iter::once(reference)
        .chain(twins.iter().map(|t| t.0))
        .collect();
    let mean = ensemble.iter().sum::<f64>() / ensemble.len() as f64;
    let noise_pct = if ensemble.len() > 1 {
        let var =
            ensemble.iter().map(|w| (w - mean).powi(2)).sum::<f64>() / (ensemble.len() - 1) as f64;
        100.0 * var.sqrt() / mean
    } else {
        f64::NAN
    };
    let mut discharges = Table::new(&[
        "dt_rayleigh_pct",
        "precision",
        "mass_flow_kg_s",
        "flow_error_pct",
        "wall_s",
        "steps",
        "resolved",
    ]);
    discharges.push(vec![
        (100.0 * args.reference).into(),
        "f64 (reference)".into(),
        reference.into(),
        0.0.into(),
        ref_seconds.into(),
        ref_steps.into(),
        "reference".into(),
    ]);
    for (k, (w, seconds, steps)) in twins.iter().enumerate() {
        discharges.push(vec![
            (100.0 * args.reference).into(),
            format!("f64 (reference, particles moved 1e-3 r, #{})", k + 1).into(),
            (*w).into(),
            (100.0 * (w / reference - 1.0)).into(),
            (*seconds).into(),
            (*steps).into(),
            "noise".into(),
        ]);
    }
    let mut flow_curves = Vec::new();
    let mut flow_runs: Vec<(String, f64, f64)> = Vec::new();
    for precision in [Precision::F32, Precision::F64, Precision::Mixed] {
        let mut points = Vec::new();
        for &f in &args.fractions {
            let (w, seconds, steps) = flow(&discharge, f, precision)?;
            let error = 100.0 * (w / reference - 1.0);
            discharges.push(vec![
                (100.0 * f).into(),
                precision.name().into(),
                w.into(),
                error.into(),
                seconds.into(),
                steps.into(),
                (if error.abs() > 2.0 * noise_pct {
                    "yes"
                } else {
                    "no: within the noise"
                })
                .into(),
            ]);
            points.push((seconds, error.abs().max(1e-6)));
            flow_runs.push((
                format!("{} % of t_R, {}", 100.0 * f, precision.name()),
                seconds,
                error.abs(),
            ));
        }
        flow_curves.push(Series {
            label: format!("discharge, {}", precision.name()),
            points,
        });
    }
    discharges.write(&ctx.out, "accuracy_discharge", &meta)?;
    let mut pareto = Table::new(&["benchmark", "setting", "cost", "cost_unit", "abs_error_pct"]);
    for (name, unit, runs) in [
        ("impact", "steps per contact", &impact_runs),
        ("discharge", "wall s", &flow_runs),
    ] {
        for (setting, cost, error) in pareto_front(runs) {
            pareto.push(vec![
                name.into(),
                setting.into(),
                cost.into(),
                unit.into(),
                error.into(),
            ]);
        }
    }
    pareto.write(&ctx.out, "accuracy_pareto", &meta)?;
    Plot {
        title: "Run time against error: hopper discharge mass flow rate".into(),
        x_label: "wall time of the run (s)".into(),
        y_label: "|error| of the mass flow rate (%)".into(),
        log_x: true,
        log_y: true,
        series: flow_curves,
    }
    .write(&ctx.out, "accuracy_discharge")?;
    Plot {
        title: "Error against steps per contact: Chung & Ooi normal impact".into(),
        x_label: "steps per contact".into(),
        y_label: "largest |error| of peak force and restitution (%)".into(),
        log_x: true,
        log_y: true,
        series: impact_curves,
    }
    .write(&ctx.out, "accuracy_impacts")?;
    let mut md = ctx.section_header("Run time against error");
    md.push_str(
        "Normal impact of an alumina sphere (r = 2.5 mm, 0.2 m/s) on an alumina wall: peak \
         force of the elastic impact against Hertz's closed form, realised restitution of a \
         damped one (e = 0.5) against the set value.\n\n![impacts](accuracy_impacts.png)\n\n",
    );
    md.push_str(&impacts.markdown());
    md.push_str(&format!(
        "\nHopper discharge of {} particles (r = {radius} m): filled once to {fill_time} s in \
         f64, then discharged from those positions and velocities (contact history not carried \
         over) at every step and precision; mass flow rate (least-squares slope of the discharged mass at 11 times) over {:.2}–{:.2} s after opening \
         against the f64 run at {} % of the Rayleigh time. A discharge is chaotic: runs that \
         differ in rounding part ways, so the error floor is the flow's own variability, not \
         zero: the rows after the reference repeat it with every particle moved by up to 10⁻³ \
         of its radius. Their spread, {noise:.2} % (one standard deviation of the flow rate over \
         the reference and its {twins} repeats), is the noise of the measurement: errors \
         within twice it are not resolved.\n\n![discharge](accuracy_discharge.png)\n\n",
        side.pow(3),
        window.0,
        window.1,
        100.0 * args.reference,
        noise = noise_pct,
        twins = args.twins,
    ));
    md.push_str(&discharges.markdown());
    md.push_str(
        "\nPareto fronts, cheapest first: no other run is both cheaper and more accurate. For a \
         given error, the cheapest setting is the first row whose error is below it.\n\n",
    );
    md.push_str(&pareto.markdown());
    ctx.write_section("accuracy", &md)?;
    Ok(())
}

/// Least-squares slope of `y` over `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

/// The runs no other run beats on both cost and error, cheapest first: sorted by cost, a run is
/// kept when it is more accurate than every cheaper one.
fn pareto_front(runs: &[(String, f64, f64)]) -> Vec<(String, f64, f64)> {
    let mut sorted = runs.to_vec();
    sorted.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.2.total_cmp(&b.2)));
    let mut best = f64::INFINITY;
    sorted
        .into_iter()
        .filter(|run| {
            let keep = run.2 < best;
            best = best.min(run.2);
            keep
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::pareto_front;

    #[test]
    fn the_front_keeps_only_runs_no_other_beats() {
        let run = |name: &str, cost: f64, error: f64| (name.to_string(), cost, error);
        let runs = [
            run("cheap, rough", 1.0, 10.0),
            run("dominated", 2.0, 12.0),
            run("middle", 3.0, 5.0),
            run("expensive, exact", 9.0, 0.1),
            run("expensive, worse", 10.0, 0.2),
        ];
        let names: Vec<String> = pareto_front(&runs).into_iter().map(|r| r.0).collect();
        assert_eq!(names, ["cheap, rough", "middle", "expensive, exact"]);
    }
}
