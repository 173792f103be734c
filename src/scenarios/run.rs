//! The run loop shared by the scenarios.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use dem_runtime::{Result, Simulation, VtkSeries, Wall, write_atomically};
use indicatif::{ProgressBar, ProgressStyle};

/// How a scenario runs and what it writes.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Stop at this simulated time (s).
    pub end_time: f64,
    /// Write ParaView and CSV output every this many steps (0: only at the start and the end).
    pub output_every: u64,
    /// Output folder.
    pub out: PathBuf,
    /// Name of the series (file prefix).
    pub name: String,
    /// No progress bar.
    pub quiet: bool,
    /// Half-size of the squares that draw infinite planes in ParaView.
    pub plane_extent: f64,
    /// Write ParaView output (CSV and the checkpoint are always written).
    pub vtk: bool,
}

/// The scenario's own measurements at an output time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sample {
    /// Mass below the orifice (hopper), kg.
    pub discharged_mass: Option<f64>,
    /// Position of the front (avalanche), m.
    pub front_position: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    /// Rows of the CSV time series: time, kinetic energy, contacts, potential contacts, sample,
    /// largest speed.
    pub rows: Vec<(f64, f64, u64, u64, Sample, f64)>,
    /// Wall-clock seconds of the stepping.
    pub seconds: f64,
    /// Steps taken.
    pub steps: u64,
    /// The CSV file.
    pub csv: PathBuf,
    /// The ParaView index, when written.
    pub pvd: Option<PathBuf>,
}

impl RunSummary {
    /// "N steps in T s: R steps/s, Cundall number C particle-steps/s" for `particles` particles.
    pub fn throughput(&self, particles: usize) -> String {
        let rate = self.steps as f64 / self.seconds.max(1e-9);
        format!(
            "{} steps in {:.1} s: {rate:.0} steps/s, Cundall number {:.3e} particle-steps/s",
            self.steps,
            self.seconds,
            rate * particles as f64
        )
    }
}

/// Runs `sim` to `config.end_time`, writing a CSV time series (and ParaView frames) every
/// `output_every` steps and at the end, with a progress bar showing simulated time, steps per
/// second, the Cundall number (particles × steps per second) and the time left.
/// `walls` are the scene's walls (for drawing); `sample` measures the scenario's quantities.
///
/// # Errors
/// Device errors, guards raised (contact overflows) and I/O errors; the output written until
/// then stays valid.
pub fn run(
    sim: &mut Simulation,
    walls: &[Wall],
    config: &RunConfig,
    mut sample: impl FnMut(&dem_runtime::ParticleStates, &[f64]) -> Sample,
) -> Result<RunSummary> {
    let total = ((config.end_time - sim.time()) / sim.dt()).ceil().max(0.0) as u64;
    let mut series = if config.vtk {
        Some(VtkSeries::new(&config.out, &config.name)?)
    } else {
        std::fs::create_dir_all(&config.out).map_err(|e| dem_runtime::DemError::Io {
            path: config.out.display().to_string(),
            message: e.to_string(),
        })?;
        None
    };
    let csv = config.out.join(format!("{}.csv", config.name));
    let bar = if config.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, {msg}, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut summary = RunSummary {
        rows: Vec::new(),
        seconds: 0.0,
        steps: 0,
        csv: csv.clone(),
        pvd: series.as_ref().map(VtkSeries::index_path),
    };
    let mut output = |sim: &Simulation, summary: &mut RunSummary| -> Result<()> {
        let state = sim.state()?;
        let stats = sim.search_stats()?;
        let masses = sim.masses();
        let kinetic: f64 = state
            .velocities
            .iter()
            .zip(masses)
            .map(|(v, m)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
            .sum();
        let max_speed = state
            .velocities
            .iter()
            .map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
            .fold(0.0, f64::max);
        let s = sample(&state, masses);
        summary.rows.push((
            sim.time(),
            kinetic,
            stats.contact_entries / 2,
            stats.potential_contacts,
            s,
            max_speed,
        ));
        if let Some(series) = &mut series {
            series.write_frame(
                sim.time(),
                &state,
                walls,
                &sim.wall_offsets()?,
                config.plane_extent,
            )?;
        }
        write_atomically(&csv, render_csv(&summary.rows).as_bytes())
    };
    output(sim, &mut summary)?;
    let start = Instant::now();
    for step in 1..=total {
        sim.step()?;
        if (config.output_every > 0 && step % config.output_every == 0) || step == total {
            sim.check()?;
            output(sim, &mut summary)?;
        }
        if step % 50 == 0 || step == total {
            // Measure what the device has done, not what was enqueued.
            sim.device().finish()?;
            let rate = step as f64 / start.elapsed().as_secs_f64().max(1e-9);
            bar.set_position(step);
            bar.set_message(format!(
                "t = {:.4} s, {:.0} steps/s, Cundall {:.3e}",
                sim.time(),
                rate,
                rate * sim.particle_count() as f64
            ));
        }
    }
    sim.device().finish()?;
    summary.seconds = start.elapsed().as_secs_f64();
    summary.steps = total;
    bar.finish_and_clear();
    Ok(summary)
}

fn render_csv(rows: &[(f64, f64, u64, u64, Sample, f64)]) -> String {
    let mut out = String::from(
        "time_s,kinetic_energy_j,contacts,potential_contacts,discharged_mass_kg,mass_flow_rate_kg_s,front_position_m,max_speed_m_s\n",
    );
    let mut previous: Option<(f64, f64)> = None;
    for &(t, ke, contacts, potential, sample, max_speed) in rows {
        let flow = match (sample.discharged_mass, previous) {
            (Some(m), Some((t0, m0))) if t > t0 => format!("{}", (m - m0) / (t - t0)),
            _ => String::new(),
        };
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        let _ = writeln!(
            out,
            "{t},{ke},{contacts},{potential},{},{flow},{},{max_speed}",
            opt(sample.discharged_mass),
            opt(sample.front_position)
        );
        if let Some(m) = sample.discharged_mass {
            previous = Some((t, m));
        }
    }
    out
}
