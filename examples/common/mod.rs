//! Command-line options shared by the scenario examples.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use dem::runtime::{
    Device, HashFunction, Method, Precision, Scene, SearchOptions, TableSize, rayleigh_time,
    uniform_wrap_for_box,
};

/// Contact-search method.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum MethodArg {
    /// Infinite grid method: a hash table of cells (memory grows with the particles only).
    Igm,
    /// Uniform grid method: a dense grid over the whole domain (the baseline).
    Ugm,
}

/// Cell hash function of the IGM.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum HashArg {
    /// Linear index of the cell in a grid the size of the domain, wrapped.
    Uniform,
    /// Z-order interleaving of the cell's bits.
    Morton,
    /// Carter–Wegman universal hashing modulo 2^61 − 1.
    UniversalCw,
    /// Teschner et al.'s XOR of prime multiples.
    UniversalTeschner,
}

/// Precision.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PrecisionArg {
    /// Single precision.
    F32,
    /// Double precision (needs cl_khr_fp64).
    F64,
}

/// Options of every scenario run.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Contact-search method.
    #[arg(long, value_enum, default_value_t = MethodArg::Igm)]
    pub method: MethodArg,
    /// Cell hash function (IGM).
    #[arg(long, value_enum, default_value_t = HashArg::Morton)]
    pub hash: HashArg,
    /// Hash table size: s1, s2, s5 (1, 2, 5 × particle count) or a number of buckets (IGM).
    #[arg(long, default_value = "s5")]
    pub table: String,
    /// Precision of the state and of the device arithmetic.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    pub precision: PrecisionArg,
    /// Time step as a fraction of the smallest particle's Rayleigh time (default: the
    /// scenario's, 0.2 for the hopper, 0.1 for the avalanche, whose impacts are faster).
    ///
    /// Both defaults give about 12 steps per Hertz contact at the fastest impact the scene
    /// allows (the run prints the number), fewer than the 100 that docs/verification.md asks for
    /// accurate single impacts (about 0.02 for the hopper, 0.01 for the avalanche). Measured (docs/benchmarks.md, "Run time against error", on an H200): a
    /// hopper discharge's mass flow rate at 0.2 is within 1.2 % (f64) / 2.1 % (f32) of a run at
    /// 0.025, and at 0.1 within 1.4 % / 0.4 %, all inside that measurement's noise (1.2 %). Chung
    /// & Ooi impacts at 10 and 20 steps per contact (docs/verification.md) keep the peak overlap,
    /// force and contact time within 0.6 %, and the restitution within 4.7 % at 10 steps and
    /// 0.08 % at 20.
    #[arg(long)]
    pub dt_fraction: Option<f64>,
    /// Simulated time between outputs (ParaView frame and CSV row), in s.
    #[arg(long, default_value_t = 0.02)]
    pub output_interval: f64,
    /// Simulated time between checkpoints (`<out>/<name>.ckpt`, overwritten), in s; written at
    /// the next output, only after the guards passed. 0: only at the end and on SIGINT/SIGTERM
    /// (default: every output).
    #[arg(long)]
    pub checkpoint_interval: Option<f64>,
    /// Continue an interrupted run from its checkpoint (same options), appending to its series
    /// in `--out`.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Output folder (ParaView series, CSV time series, checkpoint).
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// OpenCL device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long)]
    pub device: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Do not write ParaView files (CSV and checkpoint only).
    #[arg(long)]
    pub no_vtk: bool,
    /// Also render the final state to `<out>/<name>.png` (headless, no ParaView needed).
    #[arg(long)]
    pub png: bool,
}

/// Renders the final state of `sim` to `<out>/<name>.png`, framing the box `min ..= max` seen from
/// `eye` (z up), with the legend (the simulated time and the speed's colour bar, 0 to the largest
/// speed, in m/s); returns the path.
pub fn write_png(
    sim: &dem::runtime::Simulation,
    walls: &[dem::runtime::Wall],
    out: &std::path::Path,
    name: &str,
    (min, max): ([f64; 3], [f64; 3]),
    eye: [f64; 3],
) -> Result<PathBuf> {
    let view = dem::render::View::fit(min, max, eye, [0.0, 0.0, 1.0], 1200, 900);
    let state = sim.state()?;
    let mut image = dem::render::render(&state, walls, &sim.wall_offsets()?, &view, None, 0.0);
    let top = dem::render::speed_scale(&state, None);
    image.draw_legend(&dem::render::Legend::speed(top, Some(sim.time())));
    let path = out.join(format!("{name}.png"));
    image.write_png(&path)?;
    Ok(path)
}

impl RunArgs {
    /// The run loop's configuration for series `name` to `end_time` with time step `dt`; SIGINT
    /// and SIGTERM stop the run with a checkpoint.
    pub fn config(
        &self,
        name: &str,
        end_time: f64,
        dt: f64,
        plane_extent: f64,
    ) -> dem::scenarios::RunConfig {
        let output_every = ((self.output_interval / dt).round() as u64).max(1);
        let checkpoint_every = match self.checkpoint_interval {
            None => output_every,
            Some(t) if t > 0.0 => ((t / dt).round() as u64).max(1),
            Some(_) => 0,
        };
        dem::scenarios::RunConfig {
            end_time,
            output_every,
            out: self.out.clone(),
            name: name.into(),
            quiet: self.quiet,
            plane_extent,
            vtk: !self.no_vtk,
            checkpoint_every,
            handle_signals: true,
            resume: self.resume.is_some(),
        }
    }

    /// The checkpoint of `--resume`, read.
    pub fn resume_checkpoint(&self) -> Result<Option<dem::runtime::Checkpoint>> {
        self.resume
            .as_ref()
            .map(|p| Ok(dem::runtime::Checkpoint::read(p)?))
            .transpose()
    }

    /// The simulation: continued from `resumed` (the checkpoint of `--resume`, with its contact
    /// capacity) when there is one, else new from `scene`.
    pub fn simulation(
        &self,
        device: &Device,
        scene: &Scene,
        options: &mut dem::runtime::SimulationOptions,
        resumed: Option<&dem::runtime::Checkpoint>,
    ) -> Result<dem::runtime::Simulation> {
        Ok(match resumed {
            Some(c) => {
                options.search.contact_capacity = c.contact_capacity;
                dem::runtime::Simulation::from_checkpoint(device, c, options)?
            }
            None => dem::runtime::Simulation::new(device, scene, options)?,
        })
    }

    /// Checks the numbers (and that `end_time` lies after `now`).
    pub fn validate(&self, now: f64, end_time: f64) -> Result<()> {
        if let Some(f) = self.dt_fraction
            && !(f > 0.0 && f <= 1.0)
        {
            anyhow::bail!("--dt-fraction {f}: must be in (0, 1] (a fraction of the Rayleigh time)");
        }
        if let Some(t) = self.checkpoint_interval
            && !(t >= 0.0 && t.is_finite())
        {
            anyhow::bail!("--checkpoint-interval {t}: must be a time >= 0 in s");
        }
        if !(self.output_interval > 0.0 && self.output_interval.is_finite()) {
            anyhow::bail!(
                "--output-interval {}: must be a positive time in s",
                self.output_interval
            );
        }
        if !(end_time.is_finite() && end_time > now) {
            anyhow::bail!("end time {end_time} s: must be finite and after the start ({now} s)");
        }
        Ok(())
    }

    /// The chosen device.
    pub fn device(&self) -> Result<Device> {
        Ok(match &self.device {
            Some(sel) => Device::select(Some(sel)),
            None => Device::from_env(),
        }?)
    }

    /// Search options for a scene whose uniform grid would cover `domain`.
    pub fn search(&self, domain: ([f64; 3], [f64; 3]), cell: f64) -> Result<SearchOptions> {
        let table = match self.table.to_ascii_lowercase().as_str() {
            "s1" => TableSize::S1,
            "s2" => TableSize::S2,
            "s5" => TableSize::S5,
            n => TableSize::Explicit(n.parse().with_context(|| {
                format!(
                    "--table {:?}: expected s1, s2, s5 or a bucket count",
                    self.table
                )
            })?),
        };
        let mut options = match self.method {
            MethodArg::Ugm => SearchOptions::ugm(domain.0, domain.1),
            MethodArg::Igm => SearchOptions::igm(
                match self.hash {
                    HashArg::Uniform => HashFunction::Uniform {
                        wrap: uniform_wrap_for_box(domain.0, domain.1, cell),
                    },
                    HashArg::Morton => HashFunction::Morton,
                    HashArg::UniversalCw => HashFunction::UniversalCarterWegman,
                    HashArg::UniversalTeschner => HashFunction::UniversalTeschner,
                },
                table,
            ),
        };
        if let Method::Ugm { .. } = options.method {
            // A particle that leaves the domain is an error: widen the grid by a cell.
            if let Method::Ugm {
                domain_min,
                domain_max,
                ..
            } = &mut options.method
            {
                for a in 0..3 {
                    domain_min[a] -= cell;
                    domain_max[a] += cell;
                }
            }
        }
        options.precision = match self.precision {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F64 => Precision::F64,
        };
        Ok(options)
    }

    /// The time step: `dt_fraction` (or `default_fraction`) × the smallest Rayleigh time of the
    /// scene's particles.
    pub fn dt(&self, scene: &Scene, default_fraction: f64) -> f64 {
        let rayleigh = scene
            .particles
            .iter()
            .map(|p| rayleigh_time(&scene.materials[p.material], p.radius))
            .fold(f64::INFINITY, f64::min);
        self.dt_fraction.unwrap_or(default_fraction) * rayleigh
    }
}
