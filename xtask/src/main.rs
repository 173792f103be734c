//! `cargo xtask <task>`: the project's two entry points on a fresh Debian machine.
//!
//! * `cargo xtask demo [ARGS]` installs an OpenCL driver if none is present (PoCL through apt),
//!   then runs a small hopper fill (the `hopper` example) in release mode; `ARGS`, when given,
//!   replace the demo's arguments.
//! * `cargo xtask test` installs what is missing (PoCL, cargo-insta), then runs formatting,
//!   clippy with `-D warnings`, the API docs with `-D warnings`, the whole test suite with
//!   `cargo insta test --check`, and every benchmark subcommand at its smallest
//!   (`examples/bench`), then the MPI tests (`--features mpi`: clippy, and
//!   `tests/mpi_contacts.rs`, `tests/mpi_stepping.rs`, `tests/mpi_checkpoints.rs` and
//!   `tests/mpi_scenarios.rs` on 1 rank and under `mpirun -n 2` and `-n 4 --oversubscribe`, and
//!   the hopper and avalanche examples under `mpirun -n 2`; Open MPI and libclang installed
//!   through apt when missing).
//! * `cargo xtask mpi` runs only the MPI tests.
//!
//! Set `DEM_NO_INSTALL=1` to forbid installing anything (the task then fails with a message).

use std::path::Path;
use std::process::{Command, ExitCode};

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let task = args.next().unwrap_or_default();
    let rest: Vec<String> = args.collect();
    let result = match task.as_str() {
        "demo" => ensure_opencl().and_then(|()| demo(&rest)),
        "test" => ensure_opencl()
            .and_then(|()| ensure_cargo_insta())
            .and_then(|()| test(&rest)),
        "setup" => ensure_opencl().and_then(|()| ensure_cargo_insta()),
        "mpi" => ensure_opencl()
            .and_then(|()| ensure_mpi())
            .and_then(|()| mpi_tests()),
        _ => {
            eprintln!(
                "usage: cargo xtask <demo [ARGS] | test | mpi | setup>\n  \
                 demo   run the small hopper fill demo (installs PoCL when no OpenCL driver is found)\n  \
                 test   fmt, clippy -D warnings, cargo insta test --check (installs what is missing)\n  \
                 mpi    only the MPI tests (installs Open MPI when missing)\n  \
                 setup  only install what is missing"
            );
            return ExitCode::from(2);
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("xtask {task}: {message}");
            ExitCode::FAILURE
        }
    }
}

/// The demo: a hopper fill of 21 952 particles to 0.25 s, with ParaView output and a picture in
/// `out/demo`; arguments replace the defaults (`cargo xtask demo -- fill --size 1`).
fn demo(args: &[String]) -> Result<(), String> {
    let mut cmd = cargo();
    cmd.args(["run", "--release", "--example", "hopper", "--"]);
    // `cargo xtask demo -- ARGS` passes the `--` through: it is not the example's.
    let args = args.strip_prefix(&["--".to_string()]).unwrap_or(args);
    if args.is_empty() {
        cmd.args([
            "fill",
            "--radius",
            "0.0175",
            "--end-time",
            "0.25",
            "--output-interval",
            "0.025",
            "--out",
            "out/demo",
            // The demo replaces its own earlier run.
            "--overwrite",
            "--png",
        ]);
    } else {
        cmd.args(args);
    }
    run(&mut cmd)
}

fn test(args: &[String]) -> Result<(), String> {
    run(cargo().args(["fmt", "--all", "--check"]))?;
    run(cargo().args([
        "clippy",
        "--workspace",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    // The API docs build without a broken or private link.
    run(cargo()
        .args(["doc", "--no-deps", "--workspace"])
        .env("RUSTDOCFLAGS", "-D warnings"))?;
    let mut cmd = cargo();
    cmd.args([
        "insta",
        "test",
        "--workspace",
        "--check",
        "--unreferenced=reject",
    ]);
    if !args.is_empty() {
        cmd.arg("--").args(args);
        return run(&mut cmd);
    }
    run(&mut cmd)?;
    bench_smoke()?;
    ensure_mpi()?;
    mpi_tests()
}

/// The executable of the test program `tests/<name>.rs`, built with the `mpi` feature.
fn mpi_test_program(name: &str) -> Result<String, String> {
    built_with_mpi(&["test", "--test", name, "--no-run"], name)
}

/// The executable of target `name` that `cargo <what> --features mpi` builds.
fn built_with_mpi(what: &[&str], name: &str) -> Result<String, String> {
    let built = cargo()
        .args(what)
        .args(["--features", "mpi", "--message-format=json"])
        .output()
        .map_err(|e| format!("cargo {what:?}: {e}"))?;
    if !built.status.success() {
        return Err(format!(
            "building {name} with --features mpi failed:\n{}",
            String::from_utf8_lossy(&built.stderr)
        ));
    }
    let stdout = String::from_utf8_lossy(&built.stdout);
    let target = format!("\"name\":\"{name}\"");
    let key = "\"executable\":\"";
    stdout
        .lines()
        .filter(|l| l.contains(&target))
        .find_map(|l| {
            let at = l.find(key)? + key.len();
            Some(l[at..].split('"').next()?.to_string())
        })
        .ok_or(format!("no executable of {name} in cargo's output"))
}

/// The apt packages of the `mpi` feature: Open MPI (its `mpirun` and headers) and libclang
/// (the `mpi` crate's bindings are generated at build time).
const MPI_PACKAGES: [&str; 3] = ["openmpi-bin", "libopenmpi-dev", "libclang-dev"];

/// Whether apt has installed `package`.
fn package_installed(package: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", package])
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
}

fn ensure_mpi() -> Result<(), String> {
    let missing: Vec<&str> = MPI_PACKAGES
        .iter()
        .copied()
        .filter(|p| !package_installed(p))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    eprintln!("xtask: installing MPI for the `mpi` feature's tests through apt: {missing:?}");
    apt_install(&missing)
}

/// The `mpi` feature: clippy over it, its test programs (`tests/mpi_*.rs`: the contact sets,
/// the stepping, the checkpoints and the scenarios' command line) on 1, 2 and 4 ranks (PoCL's
/// CPU device on every rank; four ranks oversubscribe a 2-core machine), and the hopper and
/// avalanche examples under `mpirun -n 2`.
fn mpi_tests() -> Result<(), String> {
    run(cargo().args([
        "clippy",
        "-p",
        "dem",
        "--features",
        "mpi",
        "--all-targets",
        "--",
        "-D",
        "warnings",
    ]))?;
    let mpirun = |ranks: &[&str]| {
        let mut command = Command::new("mpirun");
        command
            .args(ranks)
            // Containers and CI run as root, which Open MPI refuses unless told.
            .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
        command
    };
    for test in [
        "mpi_contacts",
        "mpi_stepping",
        "mpi_checkpoints",
        "mpi_scenarios",
    ] {
        let program = mpi_test_program(test)?;
        run(&mut Command::new(&program))?;
        for ranks in [&["-n", "2"][..], &["-n", "4", "--oversubscribe"]] {
            run(mpirun(ranks).arg(&program))?;
        }
    }
    // The examples as a user runs them over ranks: unchanged, under the launcher.
    let out = std::env::temp_dir().join(format!("dem-xtask-mpirun-{}", std::process::id()));
    let runs: [(&str, &[&str]); 2] = [
        (
            "hopper",
            &["fill", "--radius", "0.035", "--end-time", "0.01"],
        ),
        ("avalanche", &["--count", "1000", "--end-time", "0.02"]),
    ];
    for (example, args) in runs {
        let program = built_with_mpi(&["build", "--example", example], example)?;
        run(mpirun(&["-n", "2"])
            .arg(&program)
            .args(args)
            .args(["--quiet", "--png", "--overwrite", "--out"])
            .arg(out.join(example)))?;
    }
    let _ = std::fs::remove_dir_all(&out);
    Ok(())
}

/// Every benchmark subcommand at its smallest, on whatever device there is (PoCL in CI), so the
/// suite cannot rot: each run checks its own results and fails on a wrong one.
fn bench_smoke() -> Result<(), String> {
    let runs: [&[&str]; 9] = [
        &["memory", "--allocate-up-to", "2000"],
        &[
            "search",
            "--problems",
            "fill",
            "--sizes",
            "0",
            "--warmup",
            "5",
            "--samples",
            "1",
            "--repeat",
            "1",
        ],
        &[
            "scaling",
            "--problems",
            "fill,avalanche",
            "--methods",
            "ugm,morton-s5",
            "--max-particles",
            "1000",
            "--warmup",
            "2",
            "--steps",
            "5",
            "--profiled",
            "2",
        ],
        &["peer", "--max-particles", "2000", "--repeat", "1"],
        &["states", "--max-particles", "1000"],
        &[
            "exchange",
            "--max-particles",
            "1000",
            "--settle",
            "20",
            "--steps",
            "3",
        ],
        &[
            "diverge",
            "--max-particles",
            "1000",
            "--until",
            "0.02",
            "--every",
            "0.01",
        ],
        &[
            "scaling",
            "--states",
            "--max-particles",
            "1000",
            "--methods",
            "ugm,morton-s5",
            "--warmup",
            "2",
            "--steps",
            "5",
            "--profiled",
            "2",
        ],
        &[
            "accuracy",
            "--fractions",
            "0.4",
            "--reference",
            "0.2",
            "--twins",
            "1",
        ],
    ];
    for args in runs {
        run(cargo()
            .args([
                "run",
                "--quiet",
                "--example",
                "bench",
                "--",
                "--out",
                "target/bench-smoke",
            ])
            .args(args))?;
    }
    Ok(())
}

fn cargo() -> Command {
    Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
}

fn run(cmd: &mut Command) -> Result<(), String> {
    eprintln!("xtask: running {cmd:?}");
    let status = cmd
        .status()
        .map_err(|e| format!("could not start {cmd:?}: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("{cmd:?} failed with {status}"))
    }
}

/// An OpenCL setup is usable when the ICD loader is installed and at least one driver is registered.
fn opencl_present() -> bool {
    let loader = [
        "/usr/lib/x86_64-linux-gnu/libOpenCL.so",
        "/usr/lib/aarch64-linux-gnu/libOpenCL.so",
        "/usr/lib64/libOpenCL.so",
        "/usr/lib/libOpenCL.so",
    ]
    .iter()
    .any(|p| Path::new(p).exists())
        || std::env::var_os("LD_LIBRARY_PATH").is_some_and(|paths| {
            std::env::split_paths(&paths).any(|dir| dir.join("libOpenCL.so").exists())
        });
    let vendors_dir =
        std::env::var_os("OCL_ICD_VENDORS").unwrap_or_else(|| "/etc/OpenCL/vendors".into());
    let driver = std::fs::read_dir(&vendors_dir).is_ok_and(|entries| {
        entries
            .flatten()
            .any(|e| e.path().extension().is_some_and(|x| x == "icd"))
    });
    loader && driver
}

/// The apt packages that give a CPU OpenCL: the PoCL driver, the ICD loader and `clinfo`.
const POCL_PACKAGES: [&str; 3] = ["pocl-opencl-icd", "ocl-icd-opencl-dev", "clinfo"];

/// What to do about a missing tool or driver.
#[derive(Debug, PartialEq, Eq)]
enum Install {
    /// It is there: nothing to do.
    Nothing,
    /// It is missing and installing is forbidden (`DEM_NO_INSTALL`): fail with this message,
    /// having installed (and announced) nothing.
    Refuse(String),
    /// It is missing: install it, announcing this first.
    Go {
        /// What is printed before installing.
        announcement: String,
    },
}

/// The decision for OpenCL: `present` from [`opencl_present`], `no_install` whether
/// `DEM_NO_INSTALL` is set. The refusal is decided before anything is announced.
fn opencl_install(present: bool, no_install: bool) -> Install {
    match (present, no_install) {
        (true, _) => Install::Nothing,
        (false, true) => Install::Refuse(format!(
            "no OpenCL driver found, and DEM_NO_INSTALL is set, so nothing was installed; \
             install one, e.g. `sudo apt-get install --no-install-recommends {}` (PoCL, a CPU \
             OpenCL; it pulls clang and LLVM, about 390 MB installed), or unset DEM_NO_INSTALL",
            POCL_PACKAGES.join(" ")
        )),
        (false, false) => Install::Go {
            announcement: format!(
                "xtask: no OpenCL driver found; installing PoCL (CPU OpenCL) through apt: {} \
                 (with their dependencies: clang and LLVM 15, 32-bit C libraries, and possibly a \
                 libc upgrade; about 390 MB installed)",
                POCL_PACKAGES.join(" ")
            ),
        },
    }
}

/// Whether `DEM_NO_INSTALL` forbids installing (set to anything).
fn no_install() -> bool {
    std::env::var_os("DEM_NO_INSTALL").is_some()
}

fn ensure_opencl() -> Result<(), String> {
    match opencl_install(opencl_present(), no_install()) {
        Install::Nothing => return Ok(()),
        Install::Refuse(message) => return Err(message),
        Install::Go { announcement } => eprintln!("{announcement}"),
    }
    apt_install(&POCL_PACKAGES)?;
    if opencl_present() {
        Ok(())
    } else {
        Err("PoCL was installed but no OpenCL ICD was found afterwards".into())
    }
}

/// Installs `packages` through apt (with `sudo` when not root); refuses when `DEM_NO_INSTALL`
/// is set (callers decide and announce before, this is the last safeguard).
fn apt_install(packages: &[&str]) -> Result<(), String> {
    if no_install() {
        return Err(format!(
            "missing packages {packages:?} and DEM_NO_INSTALL is set; install them with apt-get"
        ));
    }
    let is_root = Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    let apt = |args: &[&str]| {
        let mut cmd = if is_root {
            Command::new("apt-get")
        } else {
            let mut c = Command::new("sudo");
            c.arg("apt-get");
            c
        };
        cmd.env("DEBIAN_FRONTEND", "noninteractive").args(args);
        cmd
    };
    run(&mut apt(&["update", "-qq"]))?;
    let mut install = apt(&["install", "-y", "-qq", "--no-install-recommends"]);
    install.args(packages);
    run(&mut install)
}

fn ensure_cargo_insta() -> Result<(), String> {
    let present = cargo()
        .args(["insta", "--version"])
        .output()
        .is_ok_and(|o| o.status.success());
    if present {
        return Ok(());
    }
    if no_install() {
        return Err("cargo-insta is missing and DEM_NO_INSTALL is set".into());
    }
    eprintln!("xtask: installing cargo-insta");
    run(cargo().args(["install", "cargo-insta", "--locked"]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn with_dem_no_install_a_missing_driver_is_refused_without_announcing_an_install() {
        let Install::Refuse(message) = opencl_install(false, true) else {
            panic!("not refused: {:?}", opencl_install(false, true));
        };
        assert!(message.contains("DEM_NO_INSTALL"), "{message}");
        assert!(message.contains("nothing was installed"), "{message}");
        assert!(!message.contains("installing"), "{message}");
        assert_eq!(opencl_install(true, true), Install::Nothing);
        assert_eq!(opencl_install(true, false), Install::Nothing);
        let Install::Go { announcement } = opencl_install(false, false) else {
            panic!("no install without DEM_NO_INSTALL");
        };
        assert!(announcement.contains("installing PoCL"), "{announcement}");
        for package in POCL_PACKAGES {
            assert!(announcement.contains(package), "{announcement}");
        }
    }
}
