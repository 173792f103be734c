//! SIGINT and SIGTERM during a scenario run (the run loop of `examples/hopper.rs` and
//! `examples/avalanche.rs`): the run stops after the current step with a last frame, CSV row and
//! checkpoint, the ParaView series is whole, and the run resumes from the checkpoint, continuing
//! the series and the CSV (the row at the stop keeps its contact counts).
//!
//! The signal is raised by the process itself from the output callback, at a known step, so the
//! test does not depend on timing. Its own test binary: the handlers are process-wide.

use std::path::PathBuf;

use dem::runtime::{
    Checkpoint, Device, HashFunction, SearchOptions, Simulation, SimulationOptions, TableSize,
    rayleigh_time,
};
use dem::scenarios::{RunConfig, Sample, hopper, run};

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
    }
}

#[test]
fn a_signal_stops_the_run_with_a_checkpoint_and_the_run_resumes() {
    let device = Device::from_env().unwrap();
    let r = 0.08;
    let scene = hopper::fill_scene(r, hopper::lattice_side(r)).unwrap();
    let dt = 0.2 * rayleigh_time(&scene.materials[0], r);
    let mut options =
        SimulationOptions::new(SearchOptions::igm(HashFunction::Morton, TableSize::S2), dt);
    options.impact_speed = Some(5.0);
    let end = 30.0 * dt;
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let out =
            std::env::temp_dir().join(format!("dem-interrupt-{}-{signal}", std::process::id()));
        let mut sim = Simulation::new(&device, &scene, &options).unwrap();
        let mut outputs = 0;
        let summary = run(
            &mut sim,
            &scene.walls,
            &config(out.clone(), end, false),
            |_, _| {
                outputs += 1;
                if outputs == 2 {
                    // The output at step 10: the loop stops after step 11.
                    signal_hook::low_level::raise(signal).unwrap();
                    // The handler runs on its own thread: wait for it (no timing assumptions).
                    let start = std::time::Instant::now();
                    while !dem::scenarios::stop_requested() {
                        assert!(start.elapsed().as_secs() < 30, "the signal was not seen");
                        std::thread::yield_now();
                    }
                }
                Sample::default()
            },
        )
        .unwrap();
        assert!(summary.interrupted);
        assert_eq!((summary.steps, sim.steps()), (11, 11));
        let stopped = *summary.rows.last().unwrap();
        assert!(stopped.3 > 0, "potential contacts at the stop: {stopped:?}");
        let checkpoint = Checkpoint::read(&summary.checkpoint).unwrap();
        assert_eq!(checkpoint.steps, 11);
        // The file holds exactly the state the run stopped in.
        assert!(checkpoint == sim.checkpoint().unwrap());
        let pvd = std::fs::read_to_string(summary.pvd.as_ref().unwrap()).unwrap();
        assert!(pvd.trim_end().ends_with("</VTKFile>"), "{pvd}");
        assert_eq!(
            pvd.matches("<DataSet").count(),
            2 * 3,
            "frames at steps 0, 10, 11"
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
            &config(out.clone(), end, true),
            |_, _| Sample::default(),
        )
        .unwrap();
        assert!(!summary.interrupted);
        assert_eq!(resumed.steps(), 30);
        let state = resumed.state().unwrap();
        assert!(state.positions.iter().flatten().all(|x| x.is_finite()));
        // Not asserted: that the resumed state equals the uninterrupted run's bit for bit. It
        // does without a signal (tests/checkpoint.rs), but on PoCL with its kernel cache on, a
        // signal during the run changes the last bits of later steps in about one run in four
        // (never with POCL_KERNEL_CACHE=0): see docs/stability.md.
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
        assert_eq!(steps, [0, 10, 11, 20, 30]);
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
        assert_eq!(Checkpoint::read(&summary.checkpoint).unwrap().steps, 30);
        std::fs::remove_dir_all(&out).unwrap();
    }
}
