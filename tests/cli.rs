//! The scenario examples' command line (`dem::scenarios::cli`, which `examples/hopper.rs` and
//! `examples/avalanche.rs` call): what a new user may type.
//!
//! * Every numeric option of both examples at extreme values (0, negative, NaN, infinite, huge,
//!   tiny) is a clean error naming the option, from clap (exit status 2) or typed (exit status
//!   1), never a panic or an abort, and nothing large is allocated first: sizes are checked
//!   against the host's memory before the scene is built and against the device's before the
//!   simulation is.
//! * An output folder holding an earlier run is refused, unless `--overwrite` (which removes
//!   only that run's files) or `--resume` is given; an `--out` that is a file is a clear error.
//! * A resumed run refuses options that contradict its checkpoint and says what it takes from it;
//!   `--hash`/`--table` with `--method ugm` are refused.
//! * The interrupted row of a resumed CSV keeps its potential contacts.
//! * Errors name the option typed, not the runtime's field (`--dt-fraction`, not `dt`).
//! * The stop conditions `--until-rest` and `--until-discharged` are swept too (their runs:
//!   `tests/stop_conditions.rs`).
//!
//! Longer than 600 lines: the sweep, the memory refusals, the folder rules and the resume rules
//! share the run helpers at the top, and the sweep lists every option with its values.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use clap::{CommandFactory, Parser};
use dem::runtime::{Checkpoint, DemError, Device, HostMemory, Simulation, SimulationOptions};
use dem::scenarios::cli::{AvalancheCli, HopperCli, Outcome, Prepared};
use dem::scenarios::{RunConfig, Sample, hopper, run};

/// A fresh folder for one test.
fn folder(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dem-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The host memory the sweeps are checked against: 16 GiB, whatever the machine has.
const HOST: HostMemory = HostMemory {
    available: Some(16 << 30),
    source: "the test's 16 GiB",
};

/// What parsing and preparing a command line gave.
enum Result {
    /// clap refused it: the exit status and the message.
    Usage(i32, String),
    /// The run is prepared.
    Prepared(Box<Prepared>),
    /// A typed error.
    Refused(DemError),
}

fn prepare(args: &[&str], host: &HostMemory) -> Result {
    let prepared = if args[0] == "hopper" {
        HopperCli::try_parse_from(args).map(|cli| cli.prepare(host))
    } else {
        AvalancheCli::try_parse_from(args).map(|cli| cli.prepare(host))
    };
    match prepared {
        Err(e) => Result::Usage(e.exit_code(), e.to_string()),
        Ok(Ok(p)) => Result::Prepared(Box::new(p)),
        Ok(Err(e)) => Result::Refused(e),
    }
}

fn refused(args: &[&str]) -> DemError {
    match prepare(args, &HostMemory::detect()) {
        Result::Refused(e) => e,
        Result::Usage(_, m) => panic!("{args:?}: clap refused it: {m}"),
        Result::Prepared(p) => panic!("{args:?}: prepared: {p:?}"),
    }
}

fn prepared(args: &[&str]) -> Prepared {
    match prepare(args, &HostMemory::detect()) {
        Result::Prepared(p) => *p,
        Result::Usage(_, m) => panic!("{args:?}: clap refused it: {m}"),
        Result::Refused(e) => panic!("{args:?}: {e}"),
    }
}

/// Parses, prepares and runs a command line, as the example's `main` does.
fn execute(args: &[&str]) -> std::result::Result<Outcome, DemError> {
    match prepare(args, &HostMemory::detect()) {
        Result::Prepared(p) => p.execute(),
        Result::Refused(e) => Err(e),
        Result::Usage(_, m) => panic!("{args:?}: clap refused it: {m}"),
    }
}

fn device() -> &'static Device {
    static DEVICE: OnceLock<Device> = OnceLock::new();
    DEVICE.get_or_init(|| Device::from_env().unwrap())
}

/// A fill's checkpoint (64 particles, a few steps), for the discharge's `--from`.
fn fill_checkpoint() -> &'static Path {
    static PATH: OnceLock<PathBuf> = OnceLock::new();
    PATH.get_or_init(|| {
        let dir = folder("from");
        std::fs::create_dir_all(&dir).unwrap();
        let scene = hopper::fill_scene(0.12, 4).unwrap();
        let dt = 0.2 * dem::runtime::rayleigh_time(&scene.materials[0], 0.12);
        let mut options = SimulationOptions::new(
            dem::runtime::SearchOptions::igm(
                dem::runtime::HashFunction::Morton,
                dem::runtime::TableSize::S5,
            ),
            dt,
        );
        options.impact_speed = Some(5.3);
        let mut sim = Simulation::new(device(), &scene, &options).unwrap();
        sim.run(3).unwrap();
        let path = dir.join("fill.ckpt");
        sim.checkpoint().unwrap().write(&path).unwrap();
        path
    })
}

const FLOATS: [&str; 11] = [
    "0", "-0", "-1", "NaN", "inf", "-inf", "1e300", "1e-300", "5e-324", "1e-9", "1e9",
];
const INTEGERS: [&str; 12] = [
    "0",
    "-1",
    "NaN",
    "1e3",
    "2147483648",
    "4294967296",
    "5000000000",
    "100000000000",
    "1000000000",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999",
];

fn always(_: &str) -> bool {
    true
}

/// Sweeps `option` over `values` on the command line `base`: each is refused with a message
/// naming the option (by clap with exit status 2, or with a typed error), or, where `must_fail`
/// allows, prepared, checked against the device and its device found. Returns the cases.
/// `must_fail` says whether a value must be refused (`false`: a valid, if extreme, value).
fn sweep(base: &[&str], option: &str, values: &[&str], must_fail: impl Fn(&str) -> bool) -> usize {
    for value in values {
        let mut args = base.to_vec();
        args.extend([option, value]);
        let outcome = std::panic::catch_unwind(|| prepare(&args, &HOST))
            .unwrap_or_else(|_| panic!("{args:?} panicked"));
        let message = match outcome {
            Result::Usage(code, message) => {
                assert_eq!(code, 2, "{args:?}: {message}");
                assert!(
                    !message.contains("multiple times"),
                    "{args:?}: the base has {option}"
                );
                message
            }
            Result::Refused(e) => e.to_string(),
            Result::Prepared(p) => {
                // The rest of what comes before the scene is built: the device.
                let checked = p.check_device(device()).and_then(|()| p.device().map(drop));
                match checked {
                    Ok(()) => {
                        assert!(!must_fail(value), "{args:?} was accepted: {p:?}");
                        continue;
                    }
                    Err(e) => e.to_string(),
                }
            }
        };
        assert!(message.contains(option), "{args:?}: {message}");
        assert!(
            !message.contains("panicked") && !message.contains("os error"),
            "{args:?}: {message}"
        );
    }
    values.len()
}

#[test]
fn every_numeric_option_at_extreme_values_is_a_clean_error_naming_it() {
    let out = folder("sweep");
    let out = out.to_str().unwrap();
    let from = fill_checkpoint().to_str().unwrap();
    let fill: &[&str] = &["hopper", "fill", "--out", out, "--quiet", "--no-vtk"];
    let small_fill: &[&str] = &[
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "0.01",
        "--out",
        out,
        "--quiet",
    ];
    let discharge: &[&str] = &[
        "hopper",
        "discharge",
        "--from",
        from,
        "--out",
        out,
        "--quiet",
    ];
    let avalanche: &[&str] = &["avalanche", "--out", out, "--quiet"];
    let small_avalanche: &[&str] = &[
        "avalanche",
        "--count",
        "200",
        "--radius",
        "0.2",
        "--end-time",
        "0.1",
        "--out",
        out,
    ];
    let mut cases = 0;
    // Scene sizes.
    cases += sweep(fill, "--size", &INTEGERS, always);
    cases += sweep(fill, "--count", &INTEGERS, always);
    cases += sweep(fill, "--count", &["1", "3"], always);
    cases += sweep(fill, "--radius", &FLOATS, always);
    cases += sweep(avalanche, "--size", &INTEGERS, always);
    cases += sweep(avalanche, "--count", &INTEGERS, always);
    cases += sweep(avalanche, "--radius", &FLOATS, always);
    // Times: tiny and large positive values are valid.
    let positive = |v: &str| matches!(v, "0" | "-0" | "-1" | "NaN" | "inf" | "-inf");
    let end = |v: &str| positive(v) || v == "1e300";
    for base in [small_fill, small_avalanche] {
        // The base without its own --end-time.
        let at = base.iter().position(|&a| a == "--end-time").unwrap();
        let without_end = [&base[..at], &base[at + 2..]].concat();
        cases += sweep(&without_end, "--end-time", &FLOATS, end);
        cases += sweep(base, "--output-interval", &FLOATS, positive);
        cases += sweep(base, "--checkpoint-interval", &FLOATS, |v| {
            matches!(v, "-1" | "NaN" | "inf" | "-inf")
        });
        // At most 0.4 of the Rayleigh time, and a time step that is not 0.
        cases += sweep(base, "--dt-fraction", &FLOATS, |v| v != "1e-9");
        // 0 (a rebuild every step) or 0.01 to 10.
        cases += sweep(base, "--skin-over-radius", &FLOATS, |v| {
            !matches!(v, "0" | "-0")
        });
        // From the skin's fraction (0.2 by default) to 10.
        cases += sweep(base, "--max-skin-over-radius", &FLOATS, always);
        cases += sweep(base, "--max-skin-over-radius", &["0.19", "10.5"], always);
        cases += sweep(base, "--max-skin-over-radius", &["0.2", "2", "10"], |_| {
            false
        });
        cases += sweep(base, "--table", &INTEGERS, |v| {
            !matches!(v, "1000000000" | "5000000000")
        });
        cases += sweep(base, "--table", &["s0", "abc", "", "-5"], always);
        // 1 to 1024 partners per particle.
        cases += sweep(base, "--contact-capacity", &INTEGERS, always);
        cases += sweep(base, "--contact-capacity", &["1025", "1.5"], always);
        cases += sweep(base, "--contact-capacity", &["1", "64", "1024"], |_| false);
        // Any step count (0: never); not a negative or a fraction.
        cases += sweep(base, "--reorder-interval", &INTEGERS, |v| {
            v.parse::<u64>().is_err()
        });
        cases += sweep(base, "--device", &["99:99", "no such device", ""], |v| {
            !v.is_empty()
        });
        // Any positive speed; the discharged fraction is a discharge's only.
        cases += sweep(base, "--until-rest", &FLOATS, positive);
        cases += sweep(base, "--until-discharged", &FLOATS, always);
        cases += sweep(base, "--until-discharged", &["0.5", "1"], always);
    }
    cases += sweep(discharge, "--duration", &FLOATS, |v| {
        positive(v) || matches!(v, "1e300" | "1e-300" | "5e-324")
    });
    cases += sweep(discharge, "--dt-fraction", &FLOATS, |v| v != "1e-9");
    cases += sweep(discharge, "--output-interval", &FLOATS, positive);
    cases += sweep(discharge, "--table", &INTEGERS, |v| {
        !matches!(v, "1000000000" | "5000000000")
    });
    cases += sweep(discharge, "--until-rest", &FLOATS, positive);
    // A fraction in (0, 1].
    cases += sweep(discharge, "--until-discharged", &FLOATS, |v| {
        !matches!(v, "1e-300" | "5e-324" | "1e-9")
    });
    cases += sweep(discharge, "--until-discharged", &["1.0000001", "2"], always);
    cases += sweep(discharge, "--until-discharged", &["1", "0.5"], |_| false);
    assert!(cases >= 240, "{cases}");
    assert!(!Path::new(out).exists(), "nothing was written");
}

/// The options of a command that take a value, by name (`--count`).
fn valued_options(command: &clap::Command) -> BTreeSet<String> {
    command
        .get_arguments()
        .filter(|a| a.get_action().takes_values() && a.get_long().is_some())
        .map(|a| format!("--{}", a.get_long().unwrap_or_default()))
        .collect()
}

#[test]
fn the_sweep_covers_every_option_that_takes_a_number() {
    // Those taking a path, a name or an enumeration; every other one is swept above.
    let not_numbers = [
        "--out",
        "--resume",
        "--from",
        "--method",
        "--hash",
        "--precision",
    ];
    let swept = |names: &[&str]| -> BTreeSet<String> {
        names
            .iter()
            .map(|n| n.to_string())
            .chain(not_numbers.map(String::from))
            .collect()
    };
    let run = [
        "--table",
        "--dt-fraction",
        "--skin-over-radius",
        "--max-skin-over-radius",
        "--reorder-interval",
        "--contact-capacity",
        "--output-interval",
        "--checkpoint-interval",
        "--device",
        "--until-rest",
        "--until-discharged",
    ];
    let hopper = HopperCli::command();
    let fill = hopper.find_subcommand("fill").unwrap();
    let discharge = hopper.find_subcommand("discharge").unwrap();
    let mut expected = swept(&["--size", "--count", "--radius", "--end-time"]);
    expected.extend(run.map(String::from));
    assert_eq!(
        valued_options(fill).difference(&expected).count(),
        0,
        "{:?}",
        valued_options(fill)
    );
    assert_eq!(
        valued_options(&AvalancheCli::command())
            .difference(&expected)
            .count(),
        0
    );
    let mut expected = swept(&["--duration"]);
    expected.extend(run.map(String::from));
    assert_eq!(
        valued_options(discharge).difference(&expected).count(),
        0,
        "{:?}",
        valued_options(discharge)
    );
}

#[test]
fn sizes_beyond_the_host_memory_are_refused_before_anything_is_built() {
    let out = folder("host");
    let out = out.to_str().unwrap();
    let small = HostMemory::known(32 << 20, "the test's 32 MiB");
    for args in [
        &["hopper", "fill", "--count", "100000", "--out", out][..],
        &["hopper", "fill", "--radius", "0.005", "--out", out],
        &["hopper", "fill", "--size", "2", "--out", out],
        &[
            "avalanche",
            "--count",
            "20000",
            "--radius",
            "0.05",
            "--out",
            out,
        ],
        &["avalanche", "--size", "1", "--out", out],
    ] {
        let Result::Refused(e) = prepare(args, &small) else {
            panic!("{args:?} was not refused");
        };
        let DemError::HostMemory {
            what,
            bytes,
            available,
            ..
        } = &e
        else {
            panic!("{args:?}: {e}");
        };
        assert!(what.contains(args[args.len() - 4]), "{what}");
        assert!(*bytes > 32 << 20 && *available == Some(32 << 20), "{e}");
        let text = e.to_string();
        assert!(
            text.contains("bytes") && text.contains("available") && text.contains("32 MiB"),
            "{text}"
        );
    }
    // The discharge's scene is its checkpoint's: the simulation and the output still count.
    let from = fill_checkpoint().to_str().unwrap();
    let tiny = HostMemory::known(1 << 10, "the test's 1 KiB");
    match prepare(
        &["hopper", "discharge", "--from", from, "--out", out],
        &tiny,
    ) {
        Result::Refused(DemError::HostMemory { what, .. }) => assert!(what.contains("--from")),
        _ => panic!("the discharge was not refused"),
    }
    // Enough memory: prepared, and the estimate grows with the particles.
    let estimate =
        |count: &str| match prepare(&["hopper", "fill", "--count", count, "--out", out], &HOST) {
            Result::Prepared(p) => (p.particles(), p.host_bytes()),
            _ => panic!("--count {count} was not prepared"),
        };
    let (n1, b1) = estimate("1000");
    let (n2, b2) = estimate("100000");
    assert_eq!((n1, n2), (1000, 97336));
    assert!(b2 > 90 * b1 && b2 < 110 * b1, "{b1} {b2}");
    // At least the scene and one copy of the checkpoint's raw state, at most a few KiB each.
    let per_particle = b2 / n2 as u64;
    assert!((1000..20_000).contains(&per_particle), "{per_particle}");
}

#[test]
fn sizes_beyond_the_device_are_refused_before_the_scene_is_built() {
    let out = folder("device");
    let out = out.to_str().unwrap();
    // A uniform grid over the whole avalanche domain in cells of 4 cm: 2·10⁹ cells.
    let args = [
        "avalanche",
        "--count",
        "5000",
        "--radius",
        "0.02",
        "--method",
        "ugm",
        "--out",
        out,
    ];
    let message = match prepare(&args, &HOST) {
        Result::Refused(e) => e.to_string(),
        Result::Prepared(p) => {
            // The scene has not been built: the plan alone is checked.
            let e = p.check_device(device()).unwrap_err();
            assert!(
                matches!(&e, DemError::OptionRefused { error, .. }
                    if matches!(**error, DemError::DeviceMemory { .. } | DemError::DeviceMemoryTotal { .. })),
                "{e}"
            );
            e.to_string()
        }
        Result::Usage(_, m) => panic!("{m}"),
    };
    assert!(
        message.contains("--method ugm") && message.contains("--count 5000"),
        "{message}"
    );
    assert!(message.contains("bytes"), "{message}");
}

#[test]
fn errors_name_the_option_typed() {
    let out = folder("names");
    let out = out.to_str().unwrap();
    let fill = |extra: &[&'static str]| {
        let mut args = vec!["hopper", "fill", "--count", "27", "--out", out];
        args.extend_from_slice(extra);
        refused(&args).to_string()
    };
    // Not `dt = 0` nor `dt = -0.0031`: the option and its value.
    for (extra, starts) in [
        (&["--dt-fraction", "0"][..], "--dt-fraction 0:"),
        (&["--dt-fraction", "-1"], "--dt-fraction -1:"),
        (&["--dt-fraction", "0.5"], "--dt-fraction 0.5:"),
        (&["--table", "0"], "--table 0:"),
        (&["--end-time", "-1"], "--end-time -1:"),
        (&["--output-interval", "0"], "--output-interval 0:"),
        (
            &["--checkpoint-interval", "-1"],
            "--checkpoint-interval -1:",
        ),
        (&["--precision", "f32", "--end-time", "0"], "--end-time 0:"),
    ] {
        let message = fill(extra);
        assert!(message.starts_with(starts), "{extra:?}: {message}");
        assert!(!message.starts_with("dt ="), "{message}");
    }
    let message = refused(&[
        "hopper",
        "fill",
        "--radius",
        "0.001",
        "--precision",
        "f32",
        "--out",
        out,
    ]);
    let text = message.to_string();
    assert!(
        text.starts_with("--precision f32 with --radius 0.001:"),
        "{text}"
    );
    let from = fill_checkpoint().to_str().unwrap();
    let text = refused(&[
        "hopper",
        "discharge",
        "--from",
        from,
        "--duration",
        "0",
        "--out",
        out,
    ])
    .to_string();
    assert!(text.starts_with("--duration 0:"), "{text}");
    let text = refused(&[
        "hopper",
        "discharge",
        "--from",
        "/no/such.ckpt",
        "--out",
        out,
    ])
    .to_string();
    assert!(
        text.starts_with("--from /no/such.ckpt: the checkpoint cannot be read"),
        "{text}"
    );
    let text = refused(&["avalanche", "--radius", "0.9", "--out", out]).to_string();
    assert!(
        text.starts_with("--radius 0.9:") && text.contains("chute"),
        "{text}"
    );
}

#[test]
fn an_out_that_is_a_file_is_a_clear_error() {
    let dir = folder("file");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("results.txt");
    std::fs::write(&file, "mine").unwrap();
    for out in [file.clone(), file.join("sub")] {
        let out = out.to_str().unwrap();
        let e = refused(&["hopper", "fill", "--count", "27", "--out", out]);
        let DemError::OutputIsFile { path, .. } = &e else {
            panic!("{e}");
        };
        assert_eq!(Path::new(path), file);
        let text = e.to_string();
        assert!(
            text.contains("existing file") && text.contains("--out") && !text.contains("os error"),
            "{text}"
        );
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
}

/// The files in `dir`, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

#[test]
fn a_folder_holding_a_run_is_refused_unless_overwritten_or_resumed() {
    let dir = folder("reuse");
    let out = dir.to_str().unwrap();
    let first = execute(&[
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "0.01",
        "--output-interval",
        "0.002",
        "--out",
        out,
        "--quiet",
        "--png",
    ])
    .unwrap();
    assert!(!first.summary.interrupted);
    let frames = |dir: &Path| files(dir).iter().filter(|f| f.ends_with(".vtp")).count();
    assert_eq!(frames(&dir), 2 * 6);
    // Files that are not the fill's: another series, and the user's own.
    std::fs::write(dir.join("notes.md"), "mine").unwrap();
    std::fs::write(dir.join("discharge.csv"), "other series").unwrap();
    std::fs::write(dir.join("fill_mesh.vtp"), "not a frame").unwrap();
    let before = files(&dir);

    // Reused: refused, nothing touched.
    let second = [
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "0.004",
        "--out",
        out,
        "--quiet",
    ];
    let e = execute(&second).unwrap_err();
    let DemError::RunExists {
        name, files: found, ..
    } = &e
    else {
        panic!("{e}");
    };
    assert_eq!(name, "fill");
    assert!(
        found.contains(&"fill.png".to_string()) && found.len() == 4 + 12,
        "{found:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("--overwrite") && text.contains("--resume") && text.contains("fill.ckpt"),
        "{text}"
    );
    assert_eq!(files(&dir), before);
    // The library's run loop refuses it too.
    let c = Checkpoint::read(&dir.join("fill.ckpt")).unwrap();
    let options = prepared(&[
        "hopper",
        "fill",
        "--resume",
        &format!("{out}/fill.ckpt"),
        "--out",
        out,
    ])
    .options()
    .to_owned();
    let mut sim = Simulation::from_checkpoint(device(), &c, &options).unwrap();
    let config = RunConfig {
        end_time: 0.02,
        output_every: 5,
        out: dir.clone(),
        name: "fill".into(),
        quiet: true,
        plane_extent: 1.0,
        vtk: true,
        checkpoint_every: 0,
        handle_signals: false,
        resume: false,
        overwrite: false,
        until: Vec::new(),
    };
    let e = run(&mut sim, &c.scene.walls, &config, |_| Sample::default()).unwrap_err();
    assert!(matches!(e, DemError::RunExists { .. }), "{e}");
    assert_eq!(files(&dir), before);

    // Overwritten: the earlier run's files are gone (no stale frames or picture), the others
    // stay.
    let mut overwrite = second.to_vec();
    overwrite.extend(["--overwrite", "--no-vtk"]);
    execute(&overwrite).unwrap();
    assert_eq!(
        files(&dir),
        [
            "discharge.csv",
            "fill.ckpt",
            "fill.csv",
            "fill_mesh.vtp",
            "notes.md"
        ]
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.md")).unwrap(),
        "mine"
    );
    let rows = csv_rows(&dir.join("fill.csv"));
    let last: f64 = rows.last().unwrap()[0].parse().unwrap();
    assert!(last < 0.005, "the new run's rows only: {rows:?}");

    // Resumed: continued, its rows kept.
    let checkpoint = format!("{out}/fill.ckpt");
    execute(&[
        "hopper",
        "fill",
        "--resume",
        &checkpoint,
        "--end-time",
        "0.008",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ])
    .unwrap();
    let resumed = csv_rows(&dir.join("fill.csv"));
    assert_eq!(resumed[..rows.len() - 1], rows[..rows.len() - 1]);
    assert!(resumed.len() > rows.len());
    // --overwrite and --resume exclude each other.
    let both = prepare(
        &[
            "hopper",
            "fill",
            "--resume",
            &checkpoint,
            "--overwrite",
            "--out",
            out,
        ],
        &HOST,
    );
    assert!(matches!(both, Result::Usage(2, _)));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_resumed_run_refuses_options_that_contradict_its_checkpoint() {
    let dir = folder("conflicts");
    let out = dir.to_str().unwrap();
    execute(&[
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "0.004",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ])
    .unwrap();
    let ckpt = format!("{out}/fill.ckpt");
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        args
    }
    let base = ["hopper", "fill", "--resume", &ckpt, "--out", out, "--quiet"];
    let resume = |extra: &[&'static str]| with(&base, extra);
    for (extra, option) in [
        (&["--count", "64"][..], "--count 64:"),
        (&["--radius", "0.1"], "--radius 0.1:"),
        (&["--size", "1"], "--size 1:"),
        (&["--method", "ugm"], "--method ugm:"),
        (&["--hash", "universal-cw"], "--hash universal-cw:"),
        (&["--table", "s2"], "--table s2:"),
        (&["--precision", "f32"], "--precision f32:"),
        (&["--precision", "mixed"], "--precision mixed:"),
    ] {
        let text = refused(&resume(extra)).to_string();
        assert!(text.starts_with(option), "{text}");
        assert!(text.contains(&ckpt) && text.contains("leave"), "{text}");
    }
    // The same values are no conflict; the run says what comes from the checkpoint.
    let p = prepared(&resume(&[
        "--count", "27", "--method", "igm", "--hash", "morton",
    ]));
    let notes = p.notes().join("\n");
    assert!(
        notes.contains("continuing")
            && notes.contains("27 particles")
            && notes.contains(
                "contact search from the checkpoint: IGM with the morton hash and 135 buckets"
            )
            && notes.contains("time step from the checkpoint"),
        "{notes}"
    );
    // The contact capacity may grow (a run stopped by an overflow continues with more), not
    // shrink below the checkpoint's; the resumed run then continues with 48.
    let text = refused(&resume(&["--contact-capacity", "31"])).to_string();
    assert!(
        text.starts_with("--contact-capacity 31:") && text.contains("the checkpoint's, 32"),
        "{text}"
    );
    let more = prepared(&resume(&["--contact-capacity", "48"]));
    assert_eq!(more.options().search.contact_capacity, 48);
    let kept = prepared(&resume(&[]));
    assert_eq!(kept.options().search.contact_capacity, 32);
    let p = prepared(&resume(&["--dt-fraction", "0.1"]));
    assert!(
        p.notes()
            .iter()
            .any(|n| n.contains("from --dt-fraction 0.1 (the checkpoint's was")),
        "{:?}",
        p.notes()
    );
    // The hash and the table belong to the IGM.
    for extra in [&["--hash", "morton"][..], &["--table", "s2"]] {
        let mut args = vec![
            "hopper", "fill", "--count", "27", "--method", "ugm", "--out",
        ];
        let other = format!("{out}-ugm");
        args.push(&other);
        args.extend_from_slice(extra);
        let text = refused(&args).to_string();
        assert!(
            text.starts_with(&format!("{} {}:", extra[0], extra[1]))
                && text.contains("--method ugm"),
            "{text}"
        );
    }
    // A checkpoint continued into a folder that holds another fill run.
    let other = folder("conflicts-other");
    let other_out = other.to_str().unwrap();
    execute(&[
        "hopper",
        "fill",
        "--count",
        "8",
        "--end-time",
        "0.002",
        "--out",
        other_out,
        "--quiet",
        "--no-vtk",
    ])
    .unwrap();
    let text = refused(&["hopper", "fill", "--resume", &ckpt, "--out", other_out]).to_string();
    assert!(
        text.starts_with(&format!("--resume {ckpt}:")) && text.contains("another fill run"),
        "{text}"
    );
    std::fs::remove_dir_all(&other).unwrap();
    // Another scenario's checkpoint.
    let text = refused(&["avalanche", "--resume", &ckpt, "--out", out]).to_string();
    assert!(text.starts_with(&format!("--resume {ckpt}:")), "{text}");
    let text = refused(&[
        "hopper",
        "discharge",
        "--from",
        &ckpt,
        "--resume",
        &ckpt,
        "--out",
        out,
    ])
    .to_string();
    assert!(text.starts_with("--resume"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_restart_row_of_a_resumed_csv_keeps_its_potential_contacts() {
    let dir = folder("potential");
    let out = dir.to_str().unwrap();
    execute(&[
        "hopper",
        "fill",
        "--count",
        "27",
        "--end-time",
        "0.004",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ])
    .unwrap();
    let before = csv_rows(&dir.join("fill.csv"));
    let stop = before.last().unwrap().clone();
    assert!(stop[3].parse::<u64>().unwrap() > 0, "{stop:?}");
    execute(&[
        "hopper",
        "fill",
        "--resume",
        &format!("{out}/fill.ckpt"),
        "--end-time",
        "0.008",
        "--out",
        out,
        "--quiet",
        "--no-vtk",
    ])
    .unwrap();
    let after = csv_rows(&dir.join("fill.csv"));
    let restart = after.iter().find(|r| r[0] == stop[0]).unwrap();
    assert_eq!(
        restart, &stop,
        "the row at the restart: contacts and potential contacts"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
