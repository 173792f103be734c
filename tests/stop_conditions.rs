//! The scenario runs' stop conditions (`--until-rest`, `--until-discharged`; `Until` in
//! `RunConfig`): a tiny fill stops at rest before its end time, a tiny discharge once a fraction
//! of its mass has left, each with its last row, frame and checkpoint as at the end time (a
//! resume continues from it), the summary and the program saying which condition stopped it and
//! when, and exit status 0; bad values and a fraction on a fill or an avalanche are refused
//! before anything is built or written.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::example;

use clap::Parser;
use dem::runtime::{Checkpoint, DemError, Device, HostMemory, Simulation};
use dem::scenarios::cli::{AvalancheCli, HopperCli, Outcome, Prepared};
use dem::scenarios::{RunConfig, Sample, Stopped, Until, hopper, run};

/// A fresh folder for one test.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dem-stop-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn prepare(args: &[&str]) -> Result<Prepared, DemError> {
    let host = HostMemory::detect();
    if args[0] == "hopper" {
        HopperCli::try_parse_from(args).unwrap().prepare(&host)
    } else {
        AvalancheCli::try_parse_from(args).unwrap().prepare(&host)
    }
}

fn execute(args: &[&str]) -> Outcome {
    prepare(args)
        .and_then(Prepared::execute)
        .unwrap_or_else(|e| panic!("{args:?}: {e}"))
}

/// The CSV's rows: time, kinetic energy, discharged mass.
fn csv(path: &Path) -> Vec<(f64, f64, Option<f64>)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let discharged = c[4].parse().ok();
            (c[0].parse().unwrap(), c[1].parse().unwrap(), discharged)
        })
        .collect()
}

/// The checkpoint's simulated time and total particle mass.
fn checkpoint(path: &Path) -> (f64, f64) {
    let c = Checkpoint::read(path).unwrap();
    let scene = &c.scene;
    let mass = scene
        .particles
        .iter()
        .map(|p| p.mass(scene.materials[p.material].density))
        .sum();
    (c.steps as f64 * c.dt, mass)
}

#[test]
fn a_fill_stops_at_rest_before_its_end_time_and_resumes_from_there() {
    let dir = folder("rest");
    let out = dir.to_str().unwrap();
    let args = [
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "4",
        "--output-interval",
        "0.05",
        "--until-rest",
        "0.05",
        "--checkpoint-interval",
        "0",
        "--out",
        out,
        "--quiet",
    ];
    let outcome = execute(&args);
    let summary = &outcome.summary;
    let Some(Stopped {
        until,
        time,
        measured,
    }) = summary.stopped_by
    else {
        panic!("not stopped: {summary:?}");
    };
    assert_eq!(until, Until::Rest { speed: 0.05 });
    // 27 spheres settle in about 1.5 s (at most 2.5 s on any device).
    assert!(time > 0.2 && time < 2.5, "stopped at t = {time}");
    assert!(!summary.interrupted && summary.exit_status().is_none());
    // The last row, frame and checkpoint (written only at the end) are those of the time it
    // stopped.
    let (ckpt_time, mass) = checkpoint(&summary.checkpoint);
    let rows = csv(&summary.csv);
    let rms = |ke: f64| (2.0 * ke / mass).sqrt();
    let last = rows.last().unwrap();
    assert!((last.0 - time).abs() < 1e-9 && (ckpt_time - time).abs() < 1e-9);
    assert!((rms(last.1) - measured).abs() <= 1e-9 * measured.max(1e-9));
    assert!(measured < 0.05, "{measured}");
    // It moved first, and no earlier row after that was at rest.
    let moving = rows.iter().position(|r| rms(r.1) >= 0.05).unwrap();
    assert!(
        rows[moving..rows.len() - 1]
            .iter()
            .all(|r| rms(r.1) >= 0.05),
        "{rows:?}"
    );
    let frames = std::fs::read_dir(&dir)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            name.to_string_lossy().starts_with("fill_particles_")
        })
        .count();
    assert_eq!(frames, rows.len());
    let text = summary.stopped_by.unwrap().to_string();
    assert!(
        text.starts_with("at rest at t = ") && text.contains("below 0.05 m/s"),
        "{text}"
    );

    // Resumed with the condition, it is met at the restart: no step, the rows kept.
    let ckpt = summary.checkpoint.to_str().unwrap().to_owned();
    let mut resume = args.to_vec();
    resume.extend(["--resume", &ckpt]);
    let again = execute(&resume);
    assert_eq!(again.summary.steps, 0);
    let restart = again.summary.stopped_by.map_or(f64::NAN, |s| s.time);
    assert!((restart - time).abs() < 1e-9, "{:?}", again.summary);
    assert_eq!(csv(&summary.csv), rows);
    // Resumed without it, the run goes on to its end time.
    execute(&[
        "hopper",
        "fill",
        "--resume",
        &ckpt,
        "--end-time",
        &(time + 0.1).to_string(),
        "--output-interval",
        "0.05",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ]);
    let resumed = csv(&summary.csv);
    assert_eq!(resumed[..rows.len() - 1], rows[..rows.len() - 1]);
    assert!(
        resumed.last().unwrap().0 >= time + 0.1 - 1e-9,
        "{resumed:?}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_discharge_stops_once_its_fraction_has_left_and_says_so() {
    let dir = folder("discharged");
    let out = dir.to_str().unwrap();
    let fill = execute(&[
        "hopper",
        "fill",
        "--count",
        "64",
        "--end-time",
        "0.01",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ]);
    let from = fill.summary.checkpoint.to_str().unwrap().to_owned();
    let (start, mass) = checkpoint(&fill.summary.checkpoint);
    // Run as a user runs it: what it prints, and its exit status.
    let output = Command::new(example("hopper"))
        .args([
            "discharge",
            "--from",
            &from,
            "--duration",
            "3",
            "--output-interval",
            "0.05",
            "--until-discharged",
            "0.05",
            "--until-rest",
            "0.001",
            "--out",
            out,
            "--quiet",
            "--no-vtk",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{:?}\n{stdout}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
    let said = stdout
        .lines()
        .find(|l| l.starts_with("stopped discharged at t = "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(said.contains("a fraction of at least 0.05"), "{said}");
    let rows = csv(&dir.join("discharge.csv"));
    let discharged: Vec<f64> = rows.iter().map(|r| r.2.unwrap()).collect();
    let (last, earlier) = discharged.split_last().unwrap();
    let time = rows.last().unwrap().0;
    // The last row has the fraction out, none before it had; well before the cap.
    assert!(*last >= 0.05 * mass && *last < mass, "{last} of {mass} kg");
    assert!(earlier.iter().all(|&m| m < 0.05 * mass), "{rows:?}");
    assert!(time < start + 2.0, "{rows:?}");
    assert!(said.contains(&format!("t = {time:.4} s")), "{said}");
    // The checkpoint is the last row's state, and a further discharge continues it.
    let (ckpt_time, _) = checkpoint(&dir.join("discharge.ckpt"));
    assert!((ckpt_time - time).abs() < 1e-9);
    let more = execute(&[
        "hopper",
        "discharge",
        "--from",
        &format!("{out}/discharge.ckpt"),
        "--duration",
        "0.05",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ]);
    assert!(more.summary.stopped_by.is_none() && more.summary.steps > 0);
    assert!(csv(&dir.join("discharge.csv")).len() > rows.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_stop_conditions_are_refused_before_anything_is_built() {
    let dir = folder("refused");
    let out = dir.to_str().unwrap();
    // A discharge's checkpoint is not needed to refuse a bad value: the values come first.
    let from = dir.join("none.ckpt");
    let from = from.to_str().unwrap();
    let fill = ["hopper", "fill", "--count", "27", "--out", out];
    let discharge = ["hopper", "discharge", "--from", from, "--out", out];
    let avalanche = [
        "avalanche",
        "--count",
        "200",
        "--radius",
        "0.2",
        "--out",
        out,
    ];
    let cases: [(&[&str], &str, &str, &str); 10] = [
        (
            &fill,
            "--until-discharged",
            "0.5",
            "only a hopper discharge",
        ),
        (&avalanche, "--until-discharged", "0.5", "not an avalanche"),
        (&discharge, "--until-discharged", "1.5", "(0, 1]"),
        (&discharge, "--until-discharged", "0", "(0, 1]"),
        (&discharge, "--until-discharged", "NaN", "(0, 1]"),
        (&fill, "--until-rest", "0", "positive"),
        (&fill, "--until-rest", "-0.1", "positive"),
        (&discharge, "--until-rest", "inf", "finite"),
        (&avalanche, "--until-rest", "NaN", "positive"),
        (&avalanche, "--until-rest", "-1e-9", "m/s"),
    ];
    for (base, option, value, says) in cases {
        let mut args = base.to_vec();
        args.extend([option, value]);
        match prepare(&args) {
            Err(DemError::InvalidOption {
                option: named,
                value: typed,
                problem,
            }) => {
                assert_eq!(named, option, "{args:?}");
                assert_eq!(typed.to_lowercase(), value.to_lowercase(), "{args:?}");
                assert!(problem.contains(says), "{args:?}: {problem}");
            }
            Err(e) => panic!("{args:?}: {e}"),
            Ok(p) => panic!("{args:?} was accepted: {p:?}"),
        }
    }
    // Good values are taken, as typed conditions of the run.
    let p = prepare(&[&fill[..], &["--until-rest", "0.02"]].concat()).unwrap();
    assert_eq!(p.config().until, [Until::Rest { speed: 0.02 }]);
    assert!(!dir.exists(), "nothing was written");
    // The library's run loop refuses them too, before writing anything.
    let device = Device::from_env().unwrap();
    let options = *p.options();
    let scene = hopper::fill_scene(0.2, 2).unwrap();
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    for until in [
        Until::Rest { speed: 0.0 },
        Until::Rest {
            speed: f64::INFINITY,
        },
        Until::Discharged { fraction: 1.5 },
        Until::Discharged { fraction: -0.0 },
    ] {
        let config = RunConfig {
            end_time: 0.01,
            output_every: 5,
            out: dir.clone(),
            name: "fill".into(),
            quiet: true,
            plane_extent: 1.0,
            vtk: false,
            checkpoint_every: 0,
            handle_signals: false,
            resume: false,
            overwrite: false,
            until: vec![Until::Rest { speed: 1.0 }, until],
        };
        let e = run(&mut sim, &scene.walls, &config, |_| Sample::default()).unwrap_err();
        assert!(matches!(e, DemError::InvalidInput { .. }), "{until:?}: {e}");
        assert!(until.check().is_err());
    }
    assert_eq!(sim.steps(), 0);
    assert!(!dir.exists(), "nothing was written");
    assert!(Until::Discharged { fraction: 1.0 }.check().is_ok());
}
