//! The run loop shared by the scenarios.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError};
use std::time::Instant;

use dem_runtime::{DemError, Result, VtkSeries, Wall, write_atomically};
use indicatif::{ProgressBar, ProgressStyle};

use crate::scenarios::output::{prepare_output, remove_stale};
use crate::scenarios::particles::SampledParticles;
use crate::scenarios::runnable::Runnable;
use crate::scenarios::stop::{Stopped, Until, first_met};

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
    /// Write the checkpoint `<out>/<name>.ckpt` every this many steps, at the first output at or
    /// after each multiple of it in the absolute step count (0: only at the end). It is written
    /// only after the guards passed, so the file on disk is always the last good state.
    pub checkpoint_every: u64,
    /// Catch SIGINT, SIGTERM and SIGHUP during the run: the run stops at the end of its current
    /// stride of steps (within [`CHECK_EVERY`] steps: the loop advances to the next output or
    /// check at a time), writes a last frame, CSV row and checkpoint, and returns with
    /// [`RunSummary::interrupted`] and [`RunSummary::signal`] set. A second signal (a second or more after the first: one
    /// sooner repeats it, as `timeout` and batch systems deliver one request twice) ends the
    /// process at once, with the
    /// conventional status 128 + the signal's number ([`exit_status`]: 130 for SIGINT, 143 for
    /// SIGTERM, 129 for SIGHUP); the files on disk stay whole. The handler is process-wide and
    /// stays installed: outside a run it ends the process with that status, as the default action
    /// would end it by the signal. Runs armed at the same time (threads, or a run started from
    /// another's callback) are each asked to stop by the first signal.
    pub handle_signals: bool,
    /// Continue the series of an earlier run in `out` (after [`Simulation::from_checkpoint`](dem_runtime::Simulation::from_checkpoint)):
    /// keep its CSV rows and ParaView frames before the simulation's time and append to them;
    /// its later frames and its picture (`<name>.png`) are removed.
    pub resume: bool,
    /// Replace an earlier run of the series in `out`: remove its files first (those of
    /// [`is_run_file`](crate::scenarios::is_run_file), nothing else). Without it (or `resume`)
    /// a folder holding such a run is refused ([`DemError::RunExists`]).
    pub overwrite: bool,
    /// Conditions that end the run before `end_time` (which stays its cap), checked at every
    /// output, the run's first included: the first one met there ends the run with that output's
    /// CSV row, frame and checkpoint, as at the end time, and is reported in
    /// [`RunSummary::stopped_by`]. Empty: the run goes to `end_time`.
    pub until: Vec<Until>,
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
    /// Wall-clock seconds of the stepping, the outputs and checkpoints written on the way
    /// included.
    pub seconds: f64,
    /// Of [`RunSummary::seconds`], those of the outputs (the measurements, the CSV row and the
    /// frame), the run's first included.
    pub output_seconds: f64,
    /// Of [`RunSummary::seconds`], those of writing checkpoints.
    pub checkpoint_seconds: f64,
    /// Steps taken.
    pub steps: u64,
    /// Rebuilds of the skin lists during these steps (over ranks: the most of any rank).
    pub rebuilds: u64,
    /// The CSV file.
    pub csv: PathBuf,
    /// The ParaView index, when written.
    pub pvd: Option<PathBuf>,
    /// The checkpoint of the last state written.
    pub checkpoint: PathBuf,
    /// Whether a signal (SIGINT, SIGTERM or SIGHUP) stopped the run early.
    pub interrupted: bool,
    /// The number of the signal that stopped the run (`None` when none did).
    pub signal: Option<i32>,
    /// The stop condition of [`RunConfig::until`] that ended the run before its end time, with
    /// the time of the output where it was met and the value measured there (`None` when none
    /// was met). The run completed what was asked: [`RunSummary::exit_status`] is `None`, unless
    /// a signal came in the same step.
    pub stopped_by: Option<Stopped>,
}

impl RunSummary {
    /// "N steps in T s: R steps/s, Cundall number C particle-steps/s, B rebuilds per 1000
    /// steps; outputs O s, checkpoints K s" for `particles` particles (the outputs and
    /// checkpoints are part of T).
    pub fn throughput(&self, particles: usize) -> String {
        let rate = self.steps as f64 / self.seconds.max(1e-9);
        format!(
            "{} steps in {:.1} s: {rate:.0} steps/s, Cundall number {:.3e} particle-steps/s, {:.0} rebuilds per 1000 steps; outputs {:.1} s, checkpoints {:.1} s",
            self.steps,
            self.seconds,
            rate * particles as f64,
            1000.0 * self.rebuilds as f64 / self.steps.max(1) as f64,
            self.output_seconds,
            self.checkpoint_seconds
        )
    }

    /// The exit status a program should end with after this run: `None` when it ran to its
    /// end or a stop condition ended it ([`RunSummary::stopped_by`]); after a signal, 128 + the
    /// signal's number ([`exit_status`]), as shells report a process ended by that signal, so
    /// that scripts see the run is not complete.
    pub fn exit_status(&self) -> Option<i32> {
        self.signal.map(exit_status)
    }
}

/// The conventional exit status of a process ended by signal `signal`: 128 + its number (130
/// for SIGINT, 143 for SIGTERM, 129 for SIGHUP).
pub fn exit_status(signal: i32) -> i32 {
    128 + signal
}

/// Runs `sim` to `config.end_time`, or until one of `config.until` is met at an output
/// ([`RunSummary::stopped_by`]), writing a CSV time series (and ParaView frames) every
/// `output_every` steps and at the end, and the checkpoint every `checkpoint_every` steps and at
/// the end, with a progress bar showing simulated time, steps per second, the Cundall number
/// (particles × steps per second), the skin lists' rebuilds per 1000 steps and the time left.
/// `walls` are the scene's walls (for drawing); `sample` measures the scenario's quantities
/// from the particles it is given ([`SampledParticles`], whose reductions cover every rank).
///
/// `sim` is a [`Simulation`](dem_runtime::Simulation) on one process, or one rank's
/// [`RankedRun`](crate::scenarios::RankedRun) of a run over ranks: every rank calls `run` with
/// the same `config`, the loop is collective, the totals are reduced over the ranks, each rank
/// writes its particles as a piece of every ParaView frame, and rank 0 writes the CSV, the
/// index, the gathered checkpoint and shows the progress bar. An error on any rank ends the run
/// on every rank (the others with [`DistributedError::OtherRankFailed`](crate::distributed::DistributedError::OtherRankFailed)).
///
/// Nothing computed is lost: every file is written atomically, output and checkpoints are
/// written only after the guards passed (an unstable state is never written), and the `.pvd`
/// index is rewritten whole with every frame, so the series on disk is always complete. On an
/// error the last good checkpoint stays (when the state is still a good one, e.g. after an I/O
/// error, a checkpoint of it is written first; a step that failed part-way is never saved).
/// With `handle_signals`, SIGINT or SIGTERM stops the run within [`CHECK_EVERY`] steps with a
/// last frame and a checkpoint, from which
/// [`Simulation::from_checkpoint`](dem_runtime::Simulation::from_checkpoint) and `resume`
/// continue; [`RunSummary::exit_status`] is then the status to end the program with.
///
/// The output folder is checked first ([`prepare_output`](crate::scenarios::prepare_output)): a
/// file, or an earlier run of the series that the run neither continues (`resume`) nor replaces
/// (`overwrite`), is refused before anything is written.
///
/// # Errors
/// [`DemError::InvalidInput`] for a stop condition's value ([`Until::check`]), before anything
/// is written; [`DemError::OutputIsFile`] and [`DemError::RunExists`] for the folder; device
/// errors, guards raised (contact overflows, [`DemError::Unstable`]) and I/O errors; the output
/// written until then stays valid.
pub fn run<R: Runnable>(
    sim: &mut R,
    walls: &[Wall],
    config: &RunConfig,
    mut sample: impl FnMut(&SampledParticles<'_>) -> Sample,
) -> std::result::Result<RunSummary, R::Error> {
    for until in &config.until {
        until.check()?;
    }
    let root = sim.ranks().rank() == 0;
    let total = ((config.end_time - sim.time()) / sim.dt()).ceil().max(0.0) as u64;
    // Frames and rows of the earlier run up to (not including) the restart time.
    let before = sim.time() - 0.5 * sim.dt();
    let csv = config.out.join(format!("{}.csv", config.name));
    let checkpoint = config.out.join(format!("{}.ckpt", config.name));
    // Rank 0 checks the folder and continues or replaces the earlier run; the others name
    // their pieces after the same series.
    let prepared = (|| -> Result<(Option<VtkSeries>, String)> {
        if !root {
            let series = config
                .vtk
                .then(|| VtkSeries::new(&config.out, &config.name));
            return Ok((series.transpose()?, String::new()));
        }
        prepare_output(&config.out, &config.name, config.resume, config.overwrite)?;
        std::fs::create_dir_all(&config.out).map_err(|e| DemError::Io {
            path: config.out.display().to_string(),
            source: e,
        })?;
        let series = match (config.vtk, config.resume) {
            (false, _) => None,
            (true, false) => Some(VtkSeries::new(&config.out, &config.name)?),
            (true, true) => Some(VtkSeries::resume(&config.out, &config.name, before)?),
        };
        let mut earlier = String::new();
        if config.resume {
            let kept = series.as_ref().map_or(usize::MAX, VtkSeries::frames);
            remove_stale(&config.out, &config.name, kept)?;
            earlier = std::fs::read_to_string(&csv).unwrap_or_default();
        }
        Ok((series, earlier))
    })();
    let (mut series, earlier) = sim.agree(prepared)?;
    let earlier = sim.ranks().broadcast_from(0, earlier.into_bytes());
    let bar = if config.quiet || !root {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, {msg}, ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut summary = RunSummary {
        rows: parse_csv(&String::from_utf8_lossy(&earlier), before),
        seconds: 0.0,
        output_seconds: 0.0,
        checkpoint_seconds: 0.0,
        steps: 0,
        rebuilds: 0,
        csv: csv.clone(),
        pvd: series.as_ref().map(VtkSeries::index_path),
        checkpoint: checkpoint.clone(),
        interrupted: false,
        signal: None,
        stopped_by: None,
    };
    // One output: the totals over the ranks, the frame, the CSV (rank 0); returns the total
    // mass.
    let mut output =
        |sim: &mut R, summary: &mut RunSummary| -> std::result::Result<f64, R::Error> {
            let began = Instant::now();
            let measured = sim.measure(&mut sample)?;
            summary.rows.push((
                sim.time(),
                measured.kinetic_energy,
                measured.contacts,
                measured.potential_contacts,
                measured.sample,
                measured.max_speed,
            ));
            if let Some(series) = &mut series {
                sim.write_frame(series, walls, config.plane_extent)?;
            }
            let written = match root {
                true => write_atomically(&csv, render_csv(&summary.rows).as_bytes()),
                false => Ok(()),
            };
            sim.agree(written)?;
            summary.output_seconds += began.elapsed().as_secs_f64();
            Ok(measured.total_mass)
        };
    // The checkpoint, its seconds counted.
    let checkpoint_to =
        |sim: &mut R, summary: &mut RunSummary| -> std::result::Result<(), R::Error> {
            let began = Instant::now();
            sim.write_checkpoint(&checkpoint)?;
            summary.checkpoint_seconds += began.elapsed().as_secs_f64();
            Ok(())
        };
    let signals = if config.handle_signals {
        Some(sim.agree(Signals::register())?)
    } else {
        None
    };
    let start = Instant::now();
    let rebuilds_before = sim.rebuilds()?;
    // The step count from which the next checkpoint is due: the next multiple of
    // `checkpoint_every`, written at the first output there or after (an interval that is not a
    // multiple of the outputs' still writes one per interval).
    let every = config.checkpoint_every;
    let next_due = |steps: u64| match every {
        0 => u64::MAX,
        _ => (steps / every + 1).saturating_mul(every),
    };
    let mut checkpoint_due = next_due(sim.steps());
    let mut stepped = 0;
    let mut rebuilt = 0;
    let result = (|| -> std::result::Result<(), R::Error> {
        sim.check()?;
        let total_mass = output(sim, &mut summary)?;
        summary.stopped_by = first_met(&config.until, &summary.rows, total_mass);
        // Met at the start (a resumed run already at rest): no step.
        let total = if summary.stopped_by.is_some() {
            0
        } else {
            total
        };
        // The loop advances in strides to the next check (every CHECK_EVERY steps of this run),
        // output (the absolute step count's multiples of `output_every`) or the end, each
        // stride one `run` (its guards checked at its end), so that the checks, outputs and
        // the adaptive skin's decisions fall on the steps they would with single steps.
        let mut step = 0;
        while step < total {
            let absolute = sim.steps();
            let to_output = match config.output_every {
                0 => u64::MAX,
                every => every - absolute % every,
            };
            let stride = (CHECK_EVERY - step % CHECK_EVERY)
                .min(to_output)
                .min(total - step);
            sim.run(stride)?;
            step += stride;
            stepped = step;
            let signalled = signals.as_ref().is_some_and(Signals::received);
            // Every rank stops at the same step, whichever ranks the signal reached.
            let stop = match sim.ranks().size() {
                1 => signalled,
                _ => sim.ranks().any(signalled),
            };
            // Cadence of the absolute step count: a resumed run keeps the original's.
            let absolute = sim.steps();
            let at_output = (config.output_every > 0
                && absolute.is_multiple_of(config.output_every))
                || step == total
                || stop;
            if at_output {
                let total_mass = output(sim, &mut summary)?;
                summary.stopped_by = first_met(&config.until, &summary.rows, total_mass);
                let scheduled = every > 0 && absolute >= checkpoint_due;
                if scheduled {
                    checkpoint_due = next_due(absolute);
                }
                let at_checkpoint =
                    scheduled || step == total || stop || summary.stopped_by.is_some();
                if at_checkpoint {
                    checkpoint_to(sim, &mut summary)?;
                }
            }
            let met = summary.stopped_by.is_some();
            if step.is_multiple_of(CHECK_EVERY) || step == total || met {
                // Measure what the device has done, not what was enqueued.
                sim.finish()?;
                let rate = step as f64 / start.elapsed().as_secs_f64().max(1e-9);
                let rebuilds = sim.rebuilds()?.saturating_sub(rebuilds_before);
                bar.set_position(step);
                bar.set_message(format!(
                    "t = {:.4} s, {:.0} steps/s, Cundall {:.3e}, {:.0} rebuilds/1000 steps",
                    sim.time(),
                    rate,
                    rate * sim.particle_count() as f64,
                    1000.0 * rebuilds as f64 / step.max(1) as f64
                ));
            }
            if stop {
                summary.interrupted = true;
                // The number of the signal where it came (the largest, where several did).
                let mut signal = [signals
                    .as_ref()
                    .and_then(Signals::received_signal)
                    .map_or(0.0, f64::from)];
                sim.ranks().max_f64(&mut signal);
                summary.signal = (signal[0] > 0.0).then_some(signal[0] as i32);
                break;
            }
            if met {
                break;
            }
        }
        if stepped == 0 {
            checkpoint_to(sim, &mut summary)?;
        }
        rebuilt = sim.rebuilds()?.saturating_sub(rebuilds_before);
        sim.finish()
    })();
    bar.finish_and_clear();
    drop(signals);
    if let Err(e) = result {
        // Keep what is good: the last good checkpoint stays, or the state is saved when it is
        // still a good one.
        sim.save_after(&e, &checkpoint);
        return Err(e);
    }
    summary.seconds = start.elapsed().as_secs_f64();
    summary.steps = stepped;
    summary.rebuilds = rebuilt;
    Ok(summary)
}

/// The most steps between two checks of the guards (and the adaptive skin's chances to
/// follow the flow), two looks for a signal and two updates of the progress bar: a raised guard
/// stops the run within this many steps, and so does a signal.
pub const CHECK_EVERY: u64 = 50;

/// What the process-wide SIGINT/SIGTERM/SIGHUP handler (ctrlc; installed once) does: with no
/// run armed, end the process with [`exit_status`] of the signal, as the default action would
/// end it by the signal; with runs armed, the first signal asks every one of them to stop, and
/// a second one while any of them has not yet stopped ends the process, unless it came within
/// [`REPEATED_WITHIN`] of the first (the same request delivered twice).
///
/// Each armed run keeps the signal count it started from and stops once the count has passed
/// it, so a run that starts or ends does not clear a stop asked of another one (the state is
/// per run, not one flag for the process).
#[derive(Debug, Default)]
struct Armed {
    /// Signals received while a run was armed.
    signals: u64,
    /// The number of the last of them.
    last_signal: i32,
    /// When the last of them came.
    last_at: Option<Instant>,
    /// The armed runs: id and the signal count when it was armed.
    runs: Vec<(u64, u64)>,
    /// The next run's id.
    next_id: u64,
}

impl Armed {
    /// Whether a signal has asked some armed run to stop that has not stopped yet.
    fn pending(&self) -> bool {
        self.runs.iter().any(|&(_, from)| from < self.signals)
    }
}

static ARMED: Mutex<Armed> = Mutex::new(Armed {
    signals: 0,
    last_signal: 0,
    last_at: None,
    runs: Vec::new(),
    next_id: 0,
});
static INSTALLED: OnceLock<std::result::Result<(), String>> = OnceLock::new();
/// A signal this soon after the one that asked the runs to stop repeats it: it does not end the
/// process (a second signal later does).
const REPEATED_WITHIN: std::time::Duration = std::time::Duration::from_secs(1);

/// The signals handled: SIGINT, SIGTERM and SIGHUP (ctrlc's set with its `termination` feature).
const HANDLED: [i32; 3] = [
    signal_hook::consts::SIGINT,
    signal_hook::consts::SIGTERM,
    signal_hook::consts::SIGHUP,
];

fn armed() -> MutexGuard<'static, Armed> {
    ARMED.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Whether a signal has asked an armed run to stop (it stops within [`CHECK_EVERY`] steps).
pub fn stop_requested() -> bool {
    armed().pending()
}

/// The handler armed for the length of a run.
///
/// Not signal-hook alone: it chains to the handler it replaces, and the LLVM inside PoCL
/// installs one for SIGINT that restores the default action and re-raises, which kills the
/// process. ctrlc replaces the handler and runs ours on its own thread (so it may take a lock),
/// but does not say which signal came. So signal-hook's flags are registered after ctrlc (they
/// chain to ctrlc's handler, not to LLVM's) and record the number of the signal for ours to read.
struct Signals {
    id: u64,
}

impl Signals {
    fn register() -> Result<Signals> {
        let installed = INSTALLED.get_or_init(|| {
            let last = Arc::new(AtomicUsize::new(0));
            let seen = Arc::clone(&last);
            ctrlc::set_handler(move || {
                let woke = Instant::now();
                // Within a second of the stop asked, the same request delivered twice
                // (coreutils' `timeout` signals the command and its process group; a batch
                // system may signal every process of a job): the run is stopping already. Two
                // signals that came together leave one number in the flag, so a repeat does not
                // wait for its own.
                let repeat = {
                    let armed = armed();
                    armed.pending()
                        && armed
                            .last_at
                            .is_some_and(|t| woke.duration_since(t) < REPEATED_WITHIN)
                };
                if repeat {
                    // Take the repeat's own number: the chained ctrlc handler runs before
                    // signal-hook's flag is set, so this thread may wake before the number is
                    // there, and clearing the flag at once left it for the next signal to be
                    // named by (a SIGINT reported as SIGTERM). Two signals that came together
                    // left one number, already taken: the wait then ends empty.
                    take_signal(&seen);
                    return;
                }
                let signal = take_signal(&seen);
                let mut armed = armed();
                if armed.runs.is_empty() || armed.pending() {
                    std::process::exit(exit_status(signal));
                }
                armed.signals += 1;
                armed.last_signal = signal;
                armed.last_at = Some(Instant::now());
            })
            .map_err(|e| e.to_string())?;
            for signal in HANDLED {
                signal_hook::flag::register_usize(signal, Arc::clone(&last), signal as usize)
                    .map_err(|e| format!("signal {signal}: {e}"))?;
            }
            Ok(())
        });
        if let Err(message) = installed {
            return Err(DemError::Io {
                path: "<signal handler>".into(),
                source: std::io::Error::other(message.clone()),
            });
        }
        let mut armed = armed();
        let id = armed.next_id;
        armed.next_id += 1;
        let from = armed.signals;
        armed.runs.push((id, from));
        Ok(Signals { id })
    }

    /// Whether a signal came since this run was armed.
    fn received(&self) -> bool {
        let armed = armed();
        armed
            .runs
            .iter()
            .any(|&(id, from)| id == self.id && from < armed.signals)
    }

    /// The number of the signal that asked the run to stop.
    fn received_signal(&self) -> Option<i32> {
        if self.received() {
            Some(armed().last_signal)
        } else {
            None
        }
    }
}

/// The number of the signal that woke ctrlc's thread, taken from `last` (reset to 0 for the
/// next one). signal-hook's flag is set in the same signal handler as ctrlc is woken, just after
/// it (signal-hook calls the handler it chains to first), so it is waited for (at most a
/// second); SIGINT if it never shows.
fn take_signal(last: &AtomicUsize) -> i32 {
    let start = Instant::now();
    loop {
        let n = last.swap(0, Ordering::SeqCst);
        if n != 0 {
            return i32::try_from(n).unwrap_or(signal_hook::consts::SIGINT);
        }
        if start.elapsed().as_secs_f64() > 1.0 {
            return signal_hook::consts::SIGINT;
        }
        std::thread::yield_now();
    }
}

impl Drop for Signals {
    fn drop(&mut self) {
        armed().runs.retain(|&(id, _)| id != self.id);
    }
}

/// The rows of an earlier run's CSV `text` before time `before` (none for an empty text).
fn parse_csv(text: &str, before: f64) -> Vec<(f64, f64, u64, u64, Sample, f64)> {
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let c: Vec<&str> = line.split(',').collect();
            if c.len() < 8 {
                return None;
            }
            let opt = |s: &str| s.parse::<f64>().ok();
            let t = c[0].parse::<f64>().ok()?;
            (t < before).then_some((
                t,
                c[1].parse().ok()?,
                c[2].parse().ok()?,
                c[3].parse().ok()?,
                Sample {
                    discharged_mass: opt(c[4]),
                    front_position: opt(c[6]),
                },
                c[7].parse().ok()?,
            ))
        })
        .collect()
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
