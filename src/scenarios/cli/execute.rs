//! A prepared run on the device: the device chosen and checked against the plan, the scene
//! built, the simulation made, the run loop, the picture and the report.

use std::path::{Path, PathBuf};

use dem_runtime::{DemError, Device, Result, Simulation, Wall};

use super::prepare::{Prepared, Scenario, Source};

/// `println!` that ignores a closed standard output (`| head`) instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}
use crate::scenarios::{RunSummary, Sample, avalanche, hopper, run};

/// What a run did.
#[derive(Debug)]
pub struct Outcome {
    /// The run loop's summary ([`RunSummary::interrupted`]: a signal stopped it;
    /// [`RunSummary::stopped_by`]: `--until-rest` or `--until-discharged` did).
    pub summary: RunSummary,
    /// Particles simulated.
    pub particles: usize,
    /// The picture written (`--png`).
    pub png: Option<PathBuf>,
}

/// Renders the final state of `sim` to `<out>/<name>.png`, framing the box `min ..= max` seen from
/// `eye` (z up), with the legend (the simulated time and the speed's colour bar, 0 to the largest
/// speed, in m/s); returns the path.
///
/// # Errors
/// A transfer failure or [`DemError::Io`].
pub fn write_png(
    sim: &Simulation,
    walls: &[Wall],
    out: &Path,
    name: &str,
    (min, max): ([f64; 3], [f64; 3]),
    eye: [f64; 3],
) -> Result<PathBuf> {
    let view = crate::render::View::fit(min, max, eye, [0.0, 0.0, 1.0], 1200, 900);
    let state = sim.state()?;
    let mut image = crate::render::render(&state, walls, &sim.wall_offsets()?, &view, None, 0.0);
    let top = crate::render::speed_scale(&state, None);
    image.draw_legend(&crate::render::Legend::speed(top, Some(sim.time())));
    let path = out.join(format!("{name}.png"));
    image.write_png(&path)?;
    Ok(path)
}

/// Whether the runtime refused what the options asked for (rather than failing on its own).
fn caused_by_options(e: &DemError) -> bool {
    matches!(
        e,
        DemError::InvalidInput { .. }
            | DemError::TimeStep { .. }
            | DemError::DeviceMemory { .. }
            | DemError::DeviceMemoryTotal { .. }
            | DemError::OutOfDeviceMemory { .. }
            | DemError::GridTooLarge { .. }
            | DemError::HostMemory { .. }
            | DemError::Fp64Unsupported { .. }
            | DemError::CheckpointMismatch { .. }
    )
}

impl Prepared {
    /// The options that sized the run, with the contact-search options typed.
    fn blame(&self) -> String {
        if self.search_typed.is_empty() {
            self.sized_by.clone()
        } else {
            format!("{} with {}", self.sized_by, self.search_typed)
        }
    }

    /// Wraps a runtime error caused by the options in the options that caused it.
    fn in_options(&self, e: DemError) -> DemError {
        if caused_by_options(&e) {
            DemError::OptionRefused {
                option: self.blame(),
                error: Box::new(e),
            }
        } else {
            e
        }
    }

    /// The device of `--device` (else `DEM_DEVICE`, else the first GPU, else the first device).
    ///
    /// # Errors
    /// [`DemError::NoDevice`] listing the devices (in [`DemError::OptionRefused`] naming
    /// `--device`), or no OpenCL at all.
    pub fn device(&self) -> Result<Device> {
        match &self.device {
            Some(selector) => Device::select(Some(selector)).map_err(|e| match e {
                DemError::NoDevice { .. } => DemError::OptionRefused {
                    option: format!("--device {selector}"),
                    error: Box::new(e),
                },
                other => other,
            }),
            None => Device::from_env(),
        }
    }

    /// Checks the plan of the full scene against `device` (its precision and memory), before
    /// the scene is built.
    ///
    /// # Errors
    /// [`DemError::OptionRefused`] wrapping the device's refusal
    /// ([`DemError::DeviceMemory`], [`DemError::DeviceMemoryTotal`], [`DemError::Fp64Unsupported`]).
    pub fn check_device(&self, device: &Device) -> Result<()> {
        device
            .check_spec(self.plan.spec())
            .and_then(|()| device.check_plan(&self.plan.memory, "simulation"))
            .map_err(|e| self.in_options(e))
    }

    /// Builds the scene (or takes the checkpoint's) and the simulation on `device`; returns it
    /// with the scene's walls.
    ///
    /// # Errors
    /// The scene's and the simulation's errors, those caused by the options wrapped in
    /// [`DemError::OptionRefused`].
    pub fn simulation(&self, device: &Device) -> Result<(Simulation, Vec<Wall>)> {
        let new = |scene: Result<dem_runtime::Scene>| {
            scene.and_then(|scene| {
                Simulation::new(device, &scene, &self.options).map(|sim| (sim, scene.walls))
            })
        };
        let result = match &self.source {
            Source::Fill { radius, side } => new(hopper::fill_scene(*radius, *side)),
            Source::Avalanche { count, radius } => new(avalanche::scene(*count, *radius)),
            Source::Checkpoint(c) => Simulation::from_checkpoint(device, c, &self.options)
                .map(|sim| (sim, c.scene.walls.clone())),
        };
        result.map_err(|e| self.in_options(e))
    }

    /// Runs the whole thing, printing as it goes: the notes, the device, the plan checked
    /// against it, the simulation, the run loop (with its progress bar), the picture and the
    /// report.
    ///
    /// # Errors
    /// Those of [`Prepared::device`], [`Prepared::check_device`], [`Prepared::simulation`],
    /// [`crate::scenarios::run`] and the picture.
    pub fn execute(self) -> Result<Outcome> {
        for note in &self.notes {
            say!("{note}");
        }
        let device = self.device()?;
        self.check_device(&device)?;
        let (mut sim, walls) = self.simulation(&device)?;
        let name = self.scenario.name();
        match (self.scenario, self.asked) {
            (Scenario::Avalanche, Some(asked)) => say!(
                "avalanche: {} particles (asked {asked}) on {}",
                sim.particle_count(),
                device.info()
            ),
            (Scenario::Avalanche, None) => say!(
                "avalanche: {} particles on {}",
                sim.particle_count(),
                device.info()
            ),
            _ => say!(
                "hopper {name}: {} particles on {}",
                sim.particle_count(),
                device.info()
            ),
        }
        say!(
            "spec: {:?}\ndt = {:.3e} s ({:.0} % of the Rayleigh time, {:.0} steps per contact)",
            sim.spec(),
            sim.dt(),
            100.0 * sim.time_step().rayleigh_fraction(),
            sim.time_step().steps_per_contact()
        );
        let scenario = self.scenario;
        let summary = run(&mut sim, &walls, &self.config, |s, masses| match scenario {
            Scenario::Fill => Sample::default(),
            Scenario::Discharge => Sample {
                discharged_mass: Some(hopper::discharged_mass(&s.positions, masses)),
                front_position: None,
            },
            Scenario::Avalanche => Sample {
                discharged_mass: None,
                front_position: Some(avalanche::front_position(&s.positions)),
            },
        })?;
        let png = if self.png {
            let eye = match scenario {
                Scenario::Avalanche => [0.6, -1.0, 0.8],
                _ => [1.0, -1.3, 0.7],
            };
            let path = write_png(&sim, &walls, &self.config.out, name, scenario.domain(), eye)?;
            say!("wrote {}", path.display());
            Some(path)
        } else {
            None
        };
        report(&sim, scenario, &summary);
        Ok(Outcome {
            particles: sim.particle_count(),
            summary,
            png,
        })
    }
}

/// The end of a run, printed.
fn report(sim: &Simulation, scenario: Scenario, summary: &RunSummary) {
    if summary.interrupted {
        say!(
            "stopped by a signal at t = {:.4} s; continue with {}",
            sim.time(),
            match scenario {
                Scenario::Discharge => format!("--from {}", summary.checkpoint.display()),
                _ => format!("--resume {}", summary.checkpoint.display()),
            }
        );
    }
    if let Some(stopped) = &summary.stopped_by {
        say!("stopped {stopped}");
    }
    say!("{}", summary.throughput(sim.particle_count()));
    if let Some(last) = summary.rows.last() {
        say!(
            "t = {:.4} s: kinetic energy {:.4e} J, {} contacts, max speed {:.3} m/s",
            last.0,
            last.1,
            last.2,
            last.5
        );
        if let Some(m) = last.4.discharged_mass {
            say!("discharged mass {m:.3} kg");
        }
        if let Some(front) = last.4.front_position {
            say!(
                "front at x = {front:.2} m (foot of the slope at {:.2} m, dam at {:.2} m)",
                avalanche::foot(),
                avalanche::foot() + avalanche::DAM_DISTANCE
            );
        }
    }
    say!("wrote {}", summary.csv.display());
    if let Some(pvd) = &summary.pvd {
        say!("wrote {} (open it in ParaView)", pvd.display());
    }
    say!("wrote {}", summary.checkpoint.display());
}
