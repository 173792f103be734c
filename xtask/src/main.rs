//! `cargo xtask <task>`: the project's two entry points on a fresh Debian machine.
//!
//! * `cargo xtask demo [ARGS]` installs an OpenCL driver if none is present (PoCL through apt),
//!   then runs a small hopper fill (the `hopper` example) in release mode; `ARGS`, when given,
//!   replace the demo's arguments.
//! * `cargo xtask test` installs what is missing (PoCL, cargo-insta), then runs formatting,
//!   clippy with `-D warnings`, the whole test suite with `cargo insta test --check`, and every
//!   benchmark subcommand at its smallest (`examples/bench`).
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
        _ => {
            eprintln!(
                "usage: cargo xtask <demo [ARGS] | test | setup>\n  \
                 demo   run the small hopper fill demo (installs PoCL when no OpenCL driver is found)\n  \
                 test   fmt, clippy -D warnings, cargo insta test --check (installs what is missing)\n  \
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
    bench_smoke()
}

/// Every benchmark subcommand at its smallest, on whatever device there is (PoCL in CI), so the
/// suite cannot rot: each run checks its own results and fails on a wrong one.
fn bench_smoke() -> Result<(), String> {
    let runs: [&[&str]; 5] = [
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

fn ensure_opencl() -> Result<(), String> {
    if opencl_present() {
        return Ok(());
    }
    eprintln!("xtask: no OpenCL driver found; installing PoCL (CPU OpenCL) through apt");
    apt_install(&["pocl-opencl-icd", "ocl-icd-opencl-dev", "clinfo"])?;
    if opencl_present() {
        Ok(())
    } else {
        Err("PoCL was installed but no OpenCL ICD was found afterwards".into())
    }
}

fn apt_install(packages: &[&str]) -> Result<(), String> {
    if std::env::var_os("DEM_NO_INSTALL").is_some() {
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
    if std::env::var_os("DEM_NO_INSTALL").is_some() {
        return Err("cargo-insta is missing and DEM_NO_INSTALL is set".into());
    }
    eprintln!("xtask: installing cargo-insta");
    run(cargo().args(["install", "cargo-insta", "--locked"]))
}
