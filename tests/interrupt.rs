//! SIGINT and SIGTERM during a scenario run (the run loop of `examples/hopper.rs` and
//! `examples/avalanche.rs`): the run stops at the end of its current stride of steps (at the next
//! output or check of the guards, at most `CHECK_EVERY` steps on) with a last frame, CSV row and
//! checkpoint, the ParaView series is whole, and the run resumes from the checkpoint, continuing
//! the series and the CSV (the row at the stop keeps its contact counts).
//!
//! The signal is raised by the process itself from the output callback, at a known step, so the
//! test does not depend on timing. Its own test binary: the handlers are process-wide, and the
//! tests here take turns ([`SERIAL`]), since a signal asks every armed run to stop.

mod common;

use std::path::PathBuf;
use std::sync::{Mutex, MutexGuard, PoisonError};

use dem::runtime::{Checkpoint, Device, Simulation};
use dem::scenarios::{RunConfig, Sample, run};

/// One test at a time: signals reach every armed run of the process.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The hopper fill of the tests: 216 spheres, 20 % of the Rayleigh time.
fn fill() -> (dem::runtime::Scene, dem::runtime::SimulationOptions) {
    common::small_fill()
}

/// Raises `signal` and waits until the handler (on its own thread) has seen it.
fn raise_and_wait(signal: i32) {
    signal_hook::low_level::raise(signal).unwrap();
    let start = std::time::Instant::now();
    while !dem::scenarios::stop_requested() {
        assert!(start.elapsed().as_secs() < 30, "the signal was not seen");
        std::thread::yield_now();
    }
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("dem-interrupt-{}-{name}", std::process::id()))
}

fn config(out: PathBuf, end_time: f64, resume: bool) -> RunConfig {
    RunConfig {
        end_time,
        output_every: 10,
        out,
        name: "fill".into(),
        quiet: true,
        plane_extent: 1.0,
        vtk: true,
        checkpoint_every: 0,
        handle_signals: true,
        resume,
        overwrite: false,
        until: Vec::new(),
    }
}

/// The run stops at the end of the stride in which the signal came (here a check of the guards
/// between two outputs), with a checkpoint of exactly that state, and the resumed run ends bit
/// for bit where the uninterrupted run ends.
#[test]
fn a_signal_stops_the_run_with_a_checkpoint_and_the_run_resumes() {
    let _serial = serial();
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    let dt = options.dt;
    let end = 130.0 * dt;
    // Outputs at steps 0, 60, 120 and 130; checks at 50, 100 and at the outputs.
    let config = |out: PathBuf, resume: bool| RunConfig {
        output_every: 60,
        ..config(out, end, resume)
    };
    assert_eq!(dem::scenarios::CHECK_EVERY, 50);
    // The uninterrupted run, at the step the interrupted one stops and at the end.
    let mut straight = Simulation::new(&device, &scene, &options).unwrap();
    straight.run(100).unwrap();
    let at_stop = straight.checkpoint().unwrap();
    straight.run(30).unwrap();
    let at_end = straight.checkpoint().unwrap();
    drop(straight);
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let out = temp(&signal.to_string());
        let mut sim = Simulation::new(&device, &scene, &options).unwrap();
        let mut outputs = 0;
        let summary = run(&mut sim, &scene.walls, &config(out.clone(), false), |_| {
            outputs += 1;
            if outputs == 2 {
                // The output at step 60: the loop stops at the end of the next stride, at
                // the check at step 100. The handler runs on its own thread: wait for it
                // (no timing assumptions).
                raise_and_wait(signal);
            }
            Sample::default()
        })
        .unwrap();
        assert!(summary.interrupted);
        assert_eq!(summary.signal, Some(signal));
        // The conventional statuses: 128 + the signal's number.
        let expected = if signal == signal_hook::consts::SIGTERM {
            143
        } else {
            130
        };
        assert_eq!(summary.exit_status(), Some(expected));
        assert_eq!((summary.steps, sim.steps()), (100, 100));
        let stopped = *summary.rows.last().unwrap();
        assert!(stopped.3 > 0, "potential contacts at the stop: {stopped:?}");
        let checkpoint = Checkpoint::read(&summary.checkpoint).unwrap();
        assert_eq!(checkpoint.steps, 100);
        // The file holds exactly the state the run stopped in, the uninterrupted run's.
        assert!(checkpoint == sim.checkpoint().unwrap());
        assert!(
            checkpoint == at_stop,
            "signal {signal}: the stopped state differs from the uninterrupted run's at step 100"
        );
        let pvd = std::fs::read_to_string(summary.pvd.as_ref().unwrap()).unwrap();
        assert!(pvd.trim_end().ends_with("</VTKFile>"), "{pvd}");
        assert_eq!(
            pvd.matches("<DataSet").count(),
            2 * 3,
            "frames at steps 0, 60, 100"
        );
        for line in pvd.lines().filter(|l| l.contains("file=")) {
            let file = line
                .split("file=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            let vtp = std::fs::read(out.join(file)).unwrap();
            assert!(vtp.ends_with(b"</VTKFile>\n"), "{file} is not whole");
        }

        // Resume to the end: the series continues where it stopped.
        let mut resumed = Simulation::from_checkpoint(&device, &checkpoint, &options).unwrap();
        let summary = run(
            &mut resumed,
            &scene.walls,
            &config(out.clone(), true),
            |_| Sample::default(),
        )
        .unwrap();
        assert!(!summary.interrupted);
        assert_eq!((summary.signal, summary.exit_status()), (None, None));
        assert_eq!(resumed.steps(), 130);
        // Every buffer of the state (positions, velocities, spins, forces, contact lists,
        // tangential histories, wall contacts) equals the uninterrupted run's, bit for bit.
        assert!(
            resumed.checkpoint().unwrap() == at_end,
            "signal {signal}: the resumed run ends elsewhere than the uninterrupted one"
        );
        let pvd = std::fs::read_to_string(summary.pvd.as_ref().unwrap()).unwrap();
        let times: Vec<f64> = pvd
            .lines()
            .filter(|l| l.contains("part=\"0\""))
            .map(|l| {
                l.split("timestep=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap()
            })
            .collect();
        let steps: Vec<u64> = times.iter().map(|t| (t / dt).round() as u64).collect();
        assert_eq!(steps, [0, 60, 100, 120, 130]);
        let csv = std::fs::read_to_string(&summary.csv).unwrap();
        assert_eq!(csv.lines().count(), 1 + 5, "{csv}");
        // The row at the stop, written again by the resumed run from the restored state: its
        // contacts and potential contacts as before the stop (not 0).
        let restart = summary.rows.iter().find(|r| r.0 == stopped.0).unwrap();
        assert_eq!(
            (restart.2, restart.3),
            (stopped.2, stopped.3),
            "contacts and potential contacts at the restart"
        );
        assert_eq!(Checkpoint::read(&summary.checkpoint).unwrap().steps, 130);
        std::fs::remove_dir_all(&out).unwrap();
    }
}

/// Two runs armed at once (here the second is started from the first's output callback, which
/// keeps the order of events fixed): a signal that stops the inner run also stops the outer one,
/// though the inner run ends (and disarms) first.
#[test]
fn a_stop_reaches_every_armed_run() {
    let _serial = serial();
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    let end = 30.0 * options.dt;
    let (outer_out, inner_out) = (temp("outer"), temp("inner"));
    let mut outer = Simulation::new(&device, &scene, &options).unwrap();
    let mut outputs = 0;
    let mut inner_summary = None;
    let summary = run(
        &mut outer,
        &scene.walls,
        &config(outer_out.clone(), end, false),
        |_| {
            outputs += 1;
            if outputs == 2 {
                // Step 10 of the outer run: the inner run is raised a signal at its step 10,
                // and both stop at the end of that stride, at their next output (step 20).
                let mut inner = Simulation::new(&device, &scene, &options).unwrap();
                let mut inner_outputs = 0;
                let s = run(
                    &mut inner,
                    &scene.walls,
                    &config(inner_out.clone(), end, false),
                    |_| {
                        inner_outputs += 1;
                        if inner_outputs == 2 {
                            raise_and_wait(signal_hook::consts::SIGINT);
                        }
                        Sample::default()
                    },
                )
                .unwrap();
                inner_summary = Some(s);
            }
            Sample::default()
        },
    )
    .unwrap();
    let inner = inner_summary.unwrap();
    assert!(inner.interrupted && inner.steps == 20, "inner: {inner:?}");
    assert!(
        summary.interrupted,
        "the outer run did not stop: the inner run's end swallowed the signal"
    );
    assert_eq!(summary.steps, 20);
    assert!(!dem::scenarios::stop_requested());
    std::fs::remove_dir_all(&outer_out).unwrap();
    std::fs::remove_dir_all(&inner_out).unwrap();
}

/// A run armed after a signal (started from the callback of a run that was asked to stop) is
/// not asked to stop by it, and does not clear the stop asked of the other run.
#[test]
fn a_run_that_starts_keeps_a_stop_pending() {
    let _serial = serial();
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    let end = 30.0 * options.dt;
    let (outer_out, inner_out) = (temp("pending-outer"), temp("pending-inner"));
    let mut outer = Simulation::new(&device, &scene, &options).unwrap();
    let mut outputs = 0;
    let mut inner_summary = None;
    let summary = run(
        &mut outer,
        &scene.walls,
        &config(outer_out.clone(), end, false),
        |_| {
            outputs += 1;
            if outputs == 2 {
                raise_and_wait(signal_hook::consts::SIGTERM);
                let mut inner = Simulation::new(&device, &scene, &options).unwrap();
                let s = run(
                    &mut inner,
                    &scene.walls,
                    &config(inner_out.clone(), 20.0 * options.dt, false),
                    |_| Sample::default(),
                )
                .unwrap();
                inner_summary = Some(s);
            }
            Sample::default()
        },
    )
    .unwrap();
    let inner = inner_summary.unwrap();
    assert!(!inner.interrupted && inner.steps == 20, "inner: {inner:?}");
    assert!(
        summary.interrupted,
        "the outer run did not stop: the inner run's start cleared the signal"
    );
    assert_eq!(summary.steps, 20);
    std::fs::remove_dir_all(&outer_out).unwrap();
    std::fs::remove_dir_all(&inner_out).unwrap();
}

/// The same request delivered twice (coreutils' `timeout` signals the command and then its
/// process group) stops the run with its checkpoint, as one signal does: the repeat does not
/// end the process, whether the two came together (one number left in signal-hook's flag for
/// two wake-ups of the handler's thread) or the second after the first was handled. (Before, it
/// did, with status 130 and no checkpoint: a discharge lost 496 s of a GPU run that way.)
#[test]
fn a_signal_delivered_twice_still_stops_with_a_checkpoint() {
    let _serial = serial();
    let device = Device::from_env().unwrap();
    let (scene, options) = fill();
    for together in [true, false] {
        let out = temp(&format!("twice-{together}"));
        let mut sim = Simulation::new(&device, &scene, &options).unwrap();
        let mut outputs = 0;
        let summary = run(
            &mut sim,
            &scene.walls,
            &config(out.clone(), 30.0 * options.dt, false),
            |_| {
                outputs += 1;
                if outputs == 2 {
                    let term = signal_hook::consts::SIGTERM;
                    if together {
                        signal_hook::low_level::raise(term).unwrap();
                        raise_and_wait(term);
                    } else {
                        raise_and_wait(term);
                        signal_hook::low_level::raise(term).unwrap();
                    }
                    // Longer than the handler's wait for a signal's number (1 s): the repeat
                    // would have ended the process by then.
                    std::thread::sleep(std::time::Duration::from_millis(1500));
                }
                Sample::default()
            },
        )
        .unwrap();
        assert!(summary.interrupted);
        assert_eq!(summary.exit_status(), Some(143), "together: {together}");
        assert_eq!(Checkpoint::read(&summary.checkpoint).unwrap().steps, 20);
        std::fs::remove_dir_all(&out).unwrap();
    }
}
