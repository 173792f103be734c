//! A prepared run on the device: the device chosen and checked against the plan, the scene
//! built, the simulation made, the run loop, the picture and the report.

use std::path::{Path, PathBuf};

use dem_runtime::{DemError, Device, ParticleStates, Result, Simulation, Wall};

use super::prepare::{Prepared, Scenario, Source};

use crate::scenarios::{RunSummary, Sample, SampledParticles, avalanche, hopper, run};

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
    domain: ([f64; 3], [f64; 3]),
    eye: [f64; 3],
) -> Result<PathBuf> {
    let picture = Picture {
        walls,
        offsets: &sim.wall_offsets()?,
        time: sim.time(),
        domain,
        eye,
    };
    picture.write(&sim.state()?, &out.join(format!("{name}.png")))
}

/// What a picture of a state shows besides the particles.
pub(super) struct Picture<'a> {
    pub(super) walls: &'a [Wall],
    pub(super) offsets: &'a [[f64; 3]],
    pub(super) time: f64,
    pub(super) domain: ([f64; 3], [f64; 3]),
    pub(super) eye: [f64; 3],
}

impl Picture<'_> {
    /// Renders `state` to `path` ([`write_png`]); returns the path.
    pub(super) fn write(&self, state: &ParticleStates, path: &Path) -> Result<PathBuf> {
        let (min, max) = self.domain;
        let view = crate::render::View::fit(min, max, self.eye, [0.0, 0.0, 1.0], 1200, 900);
        let mut image = crate::render::render(state, self.walls, self.offsets, &view, None, 0.0);
        let top = crate::render::speed_scale(state, None);
        image.draw_legend(&crate::render::Legend::speed(top, Some(self.time)));
        image.write_png(path)?;
        Ok(path.to_path_buf())
    }
}

/// The scenario's measurements of `particles` at an output.
pub(super) fn sample(scenario: Scenario, particles: &SampledParticles<'_>) -> Sample {
    match scenario {
        Scenario::Fill => Sample::default(),
        Scenario::Discharge => Sample {
            discharged_mass: Some(hopper::discharged_mass_of(particles)),
            front_position: None,
        },
        Scenario::Avalanche => Sample {
            discharged_mass: None,
            front_position: Some(avalanche::front_position_of(particles)),
        },
    }
}

/// The camera of the scenario's picture.
pub(super) fn eye(scenario: Scenario) -> [f64; 3] {
    match scenario {
        Scenario::Avalanche => [0.6, -1.0, 0.8],
        _ => [1.0, -1.3, 0.7],
    }
}

/// Whether the runtime refused what the options asked for (rather than failing on its own).
pub(super) fn caused_by_options(e: &DemError) -> bool {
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

/// The precision and contact search of `sim`, and its time step.
pub(super) fn time_step_line(sim: &Simulation) -> String {
    format!(
        "spec: {:?}\ndt = {:.3e} s ({:.0} % of the Rayleigh time, {:.0} steps per contact)",
        sim.spec(),
        sim.dt(),
        100.0 * sim.time_step().rayleigh_fraction(),
        sim.time_step().steps_per_contact()
    )
}

impl Prepared {
    /// "hopper fill: N particles" (the avalanche's count as asked too).
    pub(super) fn headline(&self, particles: usize) -> String {
        match (self.scenario, self.asked) {
            (Scenario::Avalanche, Some(asked)) => {
                format!("avalanche: {particles} particles (asked {asked})")
            }
            (Scenario::Avalanche, None) => format!("avalanche: {particles} particles"),
            _ => format!("hopper {}: {particles} particles", self.scenario.name()),
        }
    }

    /// The options that sized the run, with the contact-search options typed.
    fn blame(&self) -> String {
        if self.search_typed.is_empty() {
            self.sized_by.clone()
        } else {
            format!("{} with {}", self.sized_by, self.search_typed)
        }
    }

    /// Wraps a runtime error caused by the options in the options that caused it.
    pub(super) fn in_options(&self, e: DemError) -> DemError {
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
        say!(
            "{} on {}",
            self.headline(sim.particle_count()),
            device.info()
        );
        say!("{}", time_step_line(&sim));
        let scenario = self.scenario;
        let summary = run(&mut sim, &walls, &self.config, |p| sample(scenario, p))?;
        let png = if self.png {
            let path = write_png(
                &sim,
                &walls,
                &self.config.out,
                name,
                scenario.domain(),
                eye(scenario),
            )?;
            say!("wrote {}", path.display());
            Some(path)
        } else {
            None
        };
        report(sim.time(), sim.particle_count(), scenario, &summary);
        Ok(Outcome {
            particles: sim.particle_count(),
            summary,
            png,
        })
    }
}

/// The end of a run at time `time` of `particles` particles, printed.
pub(super) fn report(time: f64, particles: usize, scenario: Scenario, summary: &RunSummary) {
    if summary.interrupted {
        say!(
            "stopped by a signal at t = {time:.4} s; continue with {}",
            match scenario {
                Scenario::Discharge => format!("--from {}", summary.checkpoint.display()),
                _ => format!("--resume {}", summary.checkpoint.display()),
            }
        );
    }
    if let Some(stopped) = &summary.stopped_by {
        say!("stopped {stopped}");
    }
    say!("{}", summary.throughput(particles));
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
