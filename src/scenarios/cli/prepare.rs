//! From what a user typed to a planned run: every option checked against its range, against the
//! other options and against the checkpoint a run continues, the output folder checked, and the
//! run's memory planned for the full scene from a few representative particles, before anything
//! large is allocated.

use std::path::Path;

use dem_runtime::{
    Checkpoint, DemError, HostMemory, Particle, Result, Scene, SimulationOptions, SimulationPlan,
    TimeStepReport, Wall,
};

use super::RunArgs;
use super::search::{Continued, search_options, search_text, typed_search};
use crate::scenarios::{RunConfig, Until, avalanche, hopper};

/// Most steps a run may take: 2^53, so that step counts and times stay exact in f64.
pub const MAX_STEPS: f64 = 9_007_199_254_740_992.0;

/// Host bytes per particle of a run loop's output on top of the simulation
/// ([`SimulationPlan::host_bytes`]): the state read back for a frame (its `[f64; 4]` arrays and
/// the state made from them), the ParaView frame's arrays and their encoding, and the picture's
/// projection.
pub const OUTPUT_BYTES_PER_PARTICLE: u64 = 400;

/// The scenario of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Scenario {
    Fill,
    Discharge,
    Avalanche,
}

impl Scenario {
    /// The series' name: its files are `<name>.csv`, ...
    pub(crate) fn name(self) -> &'static str {
        match self {
            Scenario::Fill => "fill",
            Scenario::Discharge => "discharge",
            Scenario::Avalanche => "avalanche",
        }
    }

    /// The scenario with its article, for messages.
    fn noun(self) -> &'static str {
        match self {
            Scenario::Fill => "a hopper fill",
            Scenario::Discharge => "a hopper discharge",
            Scenario::Avalanche => "an avalanche",
        }
    }

    /// The domain a uniform grid covers (and the picture frames).
    pub(crate) fn domain(self) -> ([f64; 3], [f64; 3]) {
        match self {
            Scenario::Fill => hopper::domain(false),
            Scenario::Discharge => hopper::domain(true),
            Scenario::Avalanche => avalanche::domain(),
        }
    }

    /// The walls of the scenario's scene.
    pub(crate) fn walls(self) -> Vec<Wall> {
        match self {
            Scenario::Fill => hopper::hopper_walls(),
            Scenario::Discharge => hopper::discharge_walls(),
            Scenario::Avalanche => avalanche::walls(),
        }
    }

    /// The time step's default fraction of the Rayleigh time.
    fn default_fraction(self) -> f64 {
        match self {
            Scenario::Fill | Scenario::Discharge => 0.2,
            Scenario::Avalanche => 0.1,
        }
    }

    /// The characteristic impact speed: a fall through the scene's height.
    fn impact_speed(self) -> f64 {
        let height = match self {
            Scenario::Fill => hopper::PYRAMID_HEIGHT + hopper::CUBIC_HEIGHT,
            Scenario::Discharge => {
                hopper::PYRAMID_HEIGHT + hopper::CUBIC_HEIGHT + hopper::BOX_HEIGHT
            }
            Scenario::Avalanche => {
                avalanche::SLOPE_LENGTH * avalanche::SLOPE_DEGREES.to_radians().sin()
            }
        };
        (2.0 * 9.81 * height).sqrt()
    }

    /// Half-size of the squares that draw infinite planes.
    pub(crate) fn plane_extent(self) -> f64 {
        match self {
            Scenario::Avalanche => 10.0,
            _ => 4.0,
        }
    }
}

/// Where the run's scene comes from.
pub(crate) enum Source {
    /// The hopper fill's lattice.
    Fill { radius: f64, side: usize },
    /// The avalanche's block.
    Avalanche { count: usize, radius: f64 },
    /// A checkpoint (continued, or the fill's state for a discharge), with its walls set.
    Checkpoint(Box<Checkpoint>),
}

/// A run checked and planned from its command line, before its scene is built: the scene's
/// recipe (or the checkpoint it continues), the simulation's options, the run loop's
/// configuration, and the plan of the full scene's memory, which [`HopperCli::prepare`]
/// checked against the host and [`Prepared::check_device`] checks against the device.
///
/// [`HopperCli::prepare`]: super::HopperCli::prepare
pub struct Prepared {
    pub(crate) scenario: Scenario,
    pub(crate) source: Source,
    pub(crate) options: SimulationOptions,
    pub(crate) config: RunConfig,
    pub(crate) notes: Vec<String>,
    /// The options that sized the run, as typed (`--count 27`), for errors.
    pub(crate) sized_by: String,
    /// The contact-search options as typed (`--method ugm`), for errors.
    pub(crate) search_typed: String,
    pub(crate) plan: SimulationPlan,
    pub(crate) particles: usize,
    pub(crate) host_bytes: u64,
    pub(crate) device: Option<String>,
    pub(crate) png: bool,
    /// The avalanche's count as asked (the block holds it within 1 %).
    pub(crate) asked: Option<usize>,
}

impl std::fmt::Debug for Prepared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Prepared")
            .field("scenario", &self.scenario)
            .field("sized_by", &self.sized_by)
            .field("particles", &self.particles)
            .field("from_checkpoint", &self.from_checkpoint())
            .field("search", &self.plan.spec().method)
            .field("dt", &self.options.dt)
            .field("end_time", &self.config.end_time)
            .field("until", &self.config.until)
            .field("out", &self.config.out)
            .field("host_bytes", &self.host_bytes)
            .field("notes", &self.notes)
            .finish_non_exhaustive()
    }
}

impl Prepared {
    /// What the run takes from its checkpoint or changed from what was typed, one line each
    /// (printed before the run).
    pub fn notes(&self) -> &[String] {
        &self.notes
    }

    /// Particles of the run.
    pub fn particles(&self) -> usize {
        self.particles
    }

    /// The simulation's options.
    pub fn options(&self) -> &SimulationOptions {
        &self.options
    }

    /// The run loop's configuration.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The memory plan of the full scene (checked against the device by
    /// [`Prepared::check_device`]).
    pub fn plan(&self) -> &SimulationPlan {
        &self.plan
    }

    /// Host memory the run needs at its peak, in bytes, as checked: the scene, the
    /// simulation's own ([`SimulationPlan::host_bytes`]) and the output's
    /// ([`OUTPUT_BYTES_PER_PARTICLE`]).
    pub fn host_bytes(&self) -> u64 {
        self.host_bytes
    }

    /// Whether the run continues a checkpoint (or a discharge starts from a fill's).
    pub fn from_checkpoint(&self) -> bool {
        matches!(self.source, Source::Checkpoint(_))
    }
}

pub(crate) fn invalid(option: &str, value: impl ToString, problem: impl Into<String>) -> DemError {
    DemError::InvalidOption {
        option: option.into(),
        value: value.to_string(),
        problem: problem.into(),
    }
}

/// A number as a message shows it: exponent notation when very large or small.
pub(crate) fn num(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A number with six significant digits, for messages.
pub(crate) fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() || !(1e-4..1e15).contains(&v.abs()) {
        return num(v);
    }
    let digits = (5 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let text = format!("{v:.digits$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

pub(crate) fn refused(option: impl Into<String>, error: DemError) -> DemError {
    DemError::OptionRefused {
        option: option.into(),
        error: Box::new(error),
    }
}

impl RunArgs {
    /// The numbers that need no scene, and the stop conditions `scenario` has.
    pub(crate) fn check_numbers(&self, scenario: Scenario) -> Result<()> {
        self.check_until(scenario)?;
        if let Some(f) = self.dt_fraction
            && !(f > 0.0 && f.is_finite())
        {
            return Err(invalid(
                "--dt-fraction",
                num(f),
                "must be a positive fraction of the Rayleigh time (at most 0.4)",
            ));
        }
        super::skin::check_skin_numbers(self)?;
        if !(self.output_interval > 0.0 && self.output_interval.is_finite()) {
            return Err(invalid(
                "--output-interval",
                num(self.output_interval),
                "must be a positive time in s",
            ));
        }
        if let Some(t) = self.checkpoint_interval
            && !(t >= 0.0 && t.is_finite())
        {
            return Err(invalid(
                "--checkpoint-interval",
                num(t),
                "must be a time >= 0 in s (0: only at the end)",
            ));
        }
        Ok(())
    }

    /// `--until-rest` and `--until-discharged`: in range, and the latter on a discharge only.
    fn check_until(&self, scenario: Scenario) -> Result<()> {
        if let Some(f) = self.until_discharged {
            if scenario != Scenario::Discharge {
                return Err(invalid(
                    "--until-discharged",
                    num(f),
                    format!(
                        "only a hopper discharge has a discharged mass (the mass below the \
                         orifice), not {}: leave --until-discharged out (--until-rest stops any \
                         run at rest)",
                        scenario.noun()
                    ),
                ));
            }
            if !(f > 0.0 && f <= 1.0) {
                return Err(invalid(
                    "--until-discharged",
                    num(f),
                    "must be a fraction of the total particle mass in (0, 1]",
                ));
            }
        }
        if let Some(v) = self.until_rest
            && !(v > 0.0 && v.is_finite())
        {
            return Err(invalid(
                "--until-rest",
                num(v),
                "must be a positive, finite root-mean-square speed in m/s",
            ));
        }
        Ok(())
    }

    /// The stop conditions asked for (checked by [`RunArgs::check_numbers`]).
    fn until(&self) -> Vec<Until> {
        let rest = self.until_rest.map(|speed| Until::Rest { speed });
        let discharged = self
            .until_discharged
            .map(|fraction| Until::Discharged { fraction });
        rest.into_iter().chain(discharged).collect()
    }

    /// The `--dt-fraction` as typed, or the default's.
    fn fraction_text(&self, scenario: Scenario) -> String {
        match self.dt_fraction {
            Some(f) => num(f),
            None => format!("{} (the default)", scenario.default_fraction()),
        }
    }

    /// The run loop's configuration for `scenario` to `end_time` with time step `dt`.
    fn config(&self, scenario: Scenario, end_time: f64, dt: f64, resume: bool) -> RunConfig {
        let output_every = ((self.output_interval / dt).round() as u64).max(1);
        let checkpoint_every = match self.checkpoint_interval {
            None => output_every,
            Some(t) if t > 0.0 => ((t / dt).round() as u64).max(1),
            Some(_) => 0,
        };
        RunConfig {
            end_time,
            output_every,
            out: self.out.clone(),
            name: scenario.name().into(),
            quiet: self.quiet,
            plane_extent: scenario.plane_extent(),
            vtk: !self.no_vtk,
            checkpoint_every,
            handle_signals: true,
            resume,
            overwrite: self.overwrite,
            until: self.until(),
        }
    }
}

/// The time step's check against the scene's characteristic times (what
/// [`dem_runtime::Simulation::new`] refuses), naming `--dt-fraction`.
fn check_time_step(
    r: &RunArgs,
    scenario: Scenario,
    scene: &Scene,
    options: &SimulationOptions,
) -> Result<()> {
    let report = TimeStepReport::new(scene, options.dt, options.impact_speed);
    match report.violation(options.max_rayleigh_fraction, options.min_steps_per_contact) {
        Some(problem) => Err(invalid(
            "--dt-fraction",
            r.fraction_text(scenario),
            format!("{problem}: choose a smaller --dt-fraction"),
        )),
        None => Ok(()),
    }
}

/// The end of a run at `end` (`option` typed as `value`) from `start` with time step `dt`
/// (`dt_text` says where it comes from).
fn check_end(option: &str, value: f64, start: f64, end: f64, dt: f64, dt_text: &str) -> Result<()> {
    if !(end.is_finite() && end > start) {
        return Err(invalid(
            option,
            num(value),
            format!("the run must end at a finite time after its start, t = {start} s"),
        ));
    }
    let steps = ((end - start) / dt).ceil();
    if steps.is_nan() || steps > MAX_STEPS {
        return Err(invalid(
            option,
            num(value),
            format!(
                "from t = {start} s this needs {steps:.3e} steps of {dt_text}: at most \
                 {MAX_STEPS:.3e} (2^53)"
            ),
        ));
    }
    Ok(())
}

/// Reads the checkpoint named by `option`.
pub(crate) fn read_checkpoint(option: &str, path: &Path) -> Result<Checkpoint> {
    Checkpoint::read(path).map_err(|e| match e {
        DemError::Io { source, .. } => invalid(
            option,
            path.display(),
            format!("the checkpoint cannot be read ({source})"),
        ),
        other => refused(format!("{option} {}", path.display()), other),
    })
}

/// What a run asks for, before it is planned.
pub(crate) struct Request<'a> {
    pub(crate) scenario: Scenario,
    pub(crate) run: &'a RunArgs,
    pub(crate) source: Source,
    /// The checkpoint's option and path, for a run from a checkpoint.
    pub(crate) from: Option<(&'static str, &'a Path)>,
    /// Whether the run continues the checkpoint's run (its series and contact search).
    pub(crate) continues: bool,
    pub(crate) particles: usize,
    /// The options that sized the run, as typed.
    pub(crate) sized_by: String,
    /// The end: (time, its option, the value typed).
    pub(crate) end: (f64, &'static str, f64),
    pub(crate) notes: Vec<String>,
    /// The avalanche's count as asked.
    pub(crate) asked: Option<usize>,
}

/// Plans a request: the search options, the time step and the end checked, the full scene's
/// memory planned from its template (or the checkpoint's scene) and checked against `host`.
pub(crate) fn plan(host: &HostMemory, req: Request<'_>) -> Result<Prepared> {
    let Request {
        scenario,
        run: r,
        source,
        from,
        continues,
        particles,
        sized_by,
        end,
        mut notes,
        asked,
    } = req;
    let template = match &source {
        Source::Fill { radius, side } => {
            hopper::fill_template(*radius, *side).map_err(|e| refused(sized_by.clone(), e))?
        }
        Source::Avalanche { count, radius } => {
            avalanche::template(*count, *radius).map_err(|e| refused(sized_by.clone(), e))?
        }
        // The checkpoint's scene is in memory already: it is its own template.
        Source::Checkpoint(_) => Scene::default(),
    };
    let (scene, checkpoint) = match &source {
        Source::Checkpoint(c) => (&c.scene, Some(c.as_ref())),
        _ => (&template, None),
    };
    let continued = checkpoint.zip(from).map(|(c, (option, path))| Continued {
        option,
        path,
        checkpoint: c,
        keeps_search: continues,
    });
    if let (Some(c), Some((_, path))) = (checkpoint, from) {
        let what = if continues {
            "continuing"
        } else {
            "starting from"
        };
        notes.push(format!(
            "{what} {} at t = {} s (step {}): its {} particles of radius {} m",
            path.display(),
            sig(c.time()),
            c.steps,
            c.scene.particles.len(),
            sig(c.scene.max_radius())
        ));
    }
    let cell = 2.0 * scene.max_radius();
    let search = search_options(
        r,
        continued.as_ref(),
        scenario,
        cell,
        particles,
        &sized_by,
        &mut notes,
    )?;
    let mut search = search;
    super::skin::set_skin(r, scene, &mut search);
    let rayleigh = TimeStepReport::new(scene, 1.0, None).rayleigh_time;
    let dt = match (checkpoint, r.dt_fraction) {
        (Some(c), None) => c.dt,
        (_, f) => f.unwrap_or(scenario.default_fraction()) * rayleigh,
    };
    if let Some(c) = checkpoint {
        notes.push(match r.dt_fraction {
            Some(f) => format!(
                "time step {dt:.4e} s from --dt-fraction {} (the checkpoint's was {:.4e} s)",
                num(f),
                c.dt
            ),
            None => format!("time step from the checkpoint: {:.4e} s", c.dt),
        });
    }
    let mut options = SimulationOptions::new(search, dt);
    options.impact_speed = Some(scenario.impact_speed());
    if let Some(interval) = r.reorder_interval {
        options.reorder_interval = interval;
    }
    super::skin::set_adaptive_skin(r, scene, &mut options, &mut notes);
    super::skin::check_contact_capacity(r, checkpoint)?;
    super::skin::set_contact_capacity(r, checkpoint, &mut options);
    let start = checkpoint.map_or(0.0, |c| c.time());
    let dt_text = match (checkpoint, r.dt_fraction) {
        (Some(_), None) => format!("dt = {dt:.3e} s (the checkpoint's)"),
        (_, Some(f)) => format!("dt = {dt:.3e} s from --dt-fraction {}", num(f)),
        (None, None) => format!(
            "dt = {dt:.3e} s from the default --dt-fraction {}",
            scenario.default_fraction()
        ),
    };
    if !(dt > 0.0 && dt.is_finite()) {
        return Err(invalid(
            "--dt-fraction",
            r.fraction_text(scenario),
            format!("gives {dt_text}, not a positive time step"),
        ));
    }
    check_end(end.1, end.2, start, end.0, dt, &dt_text)?;
    // What the simulation checks for a new scene or a new time step.
    if checkpoint.is_none_or(|c| c.dt != dt) {
        if let Err(e) = scene.check_precision(options.search.precision, None) {
            let p = options.search.precision.name();
            return Err(refused(format!("--precision {p} with {sized_by}"), e));
        }
        check_time_step(r, scenario, scene, &options)?;
    }
    let plan = SimulationPlan::for_particle_count(scene, particles, &options).map_err(|e| {
        let what = match &e {
            DemError::Spec(_) | DemError::GridTooLarge { .. } => {
                format!("{} with {sized_by}", search_text(r, &options.search))
            }
            _ => sized_by.clone(),
        };
        refused(what, e)
    })?;
    // The scene still to be built counts; a checkpoint's is in memory already.
    let n = particles as u64;
    let scene_bytes = match source {
        Source::Checkpoint(_) => 0,
        _ => n.saturating_mul(std::mem::size_of::<Particle>() as u64),
    };
    let host_bytes = scene_bytes
        .saturating_add(plan.host_bytes())
        .saturating_add(n.saturating_mul(OUTPUT_BYTES_PER_PARTICLE));
    host.check(host_bytes, || {
        format!(
            "{sized_by}: {} of {particles} particles (the scene, the simulation's upload and \
             checkpoints, and the output)",
            scenario.noun()
        )
    })?;
    Ok(Prepared {
        scenario,
        source,
        config: r.config(scenario, end.0, dt, continues),
        options,
        notes,
        search_typed: typed_search(r),
        sized_by,
        plan,
        particles,
        host_bytes,
        device: r.device.clone(),
        png: r.png,
        asked,
    })
}
