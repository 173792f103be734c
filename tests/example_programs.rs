//! The scenario programs as a user runs them (`examples/hopper.rs`, `examples/avalanche.rs`):
//! a user error prints its message and causes, never a stack backtrace, even with
//! `RUST_BACKTRACE=1`; SIGTERM and SIGINT stop a run with a checkpoint and the conventional exit
//! statuses 143 and 130.
//!
//! The examples are built here with the profile of this test (`cargo build --example`, a no-op
//! when `cargo test` has just built them), so the binaries run are never stale.

mod common;

use std::path::PathBuf;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use common::example;

fn text(output: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn out_dir(what: &str) -> PathBuf {
    std::env::temp_dir().join(format!(
        "dem-example-programs-{}-{what}",
        std::process::id()
    ))
}

#[test]
fn a_user_error_prints_its_message_and_causes_without_a_backtrace() {
    let out = out_dir("errors");
    let cases: [(&str, &[&str], &[&str]); 3] = [
        (
            "hopper",
            &["fill", "--count", "8", "--table", "foo"],
            &["error: --table foo: expected s1, s2, s5 or a number of buckets (1 to 2147483647)\n"],
        ),
        (
            "hopper",
            &["fill", "--size", "9"],
            &["error: --size 9: the paper's levels are 1 to 5 ("],
        ),
        (
            "avalanche",
            &["--size", "9"],
            &["error: --size 9: the paper's levels are 1 to 6 ("],
        ),
    ];
    for (name, args, expected) in cases {
        let output = Command::new(example(name))
            .args(args)
            .arg("--out")
            .arg(&out)
            .env("RUST_BACKTRACE", "1")
            .env("RUST_LIB_BACKTRACE", "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(
            output.status.code(),
            Some(1),
            "{name} {args:?}: {}",
            text(&output)
        );
        for line in expected {
            assert!(stderr.contains(line), "{name} {args:?}: {}", text(&output));
        }
        assert!(
            !stderr.to_lowercase().contains("backtrace"),
            "{name} {args:?} printed a backtrace: {}",
            text(&output)
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
#[cfg(not(feature = "mpi"))]
fn launched_by_mpirun_without_the_mpi_feature_it_refuses_to_run_once_per_rank() {
    let out = out_dir("mpirun");
    // What `mpirun -n 2` sets in the processes it starts (Open MPI's and MPICH's names).
    for variable in ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"] {
        let output = Command::new(example("hopper"))
            .args(["fill", "--count", "8", "--quiet", "--out"])
            .arg(&out)
            .env(variable, "2")
            .output()
            .expect("the hopper program runs");
        let all = text(&output);
        assert_eq!(output.status.code(), Some(1), "{all}");
        assert!(
            String::from_utf8_lossy(&output.stderr).starts_with(
                "error: mpirun = 2 ranks: a run over ranks needs a program built with the cargo \
                 feature `mpi`"
            ),
            "{all}"
        );
        assert!(!out.exists(), "nothing written: {all}");
    }
}

#[test]
fn sigterm_and_sigint_stop_a_run_with_statuses_143_and_130() {
    let hopper = example("hopper");
    for (signal, status) in [("TERM", 143), ("INT", 130)] {
        let out = out_dir(signal);
        let _ = std::fs::remove_dir_all(&out);
        let mut child = Command::new(&hopper)
            .args([
                "fill",
                "--count",
                "8",
                "--end-time",
                "1000",
                "--quiet",
                "--no-vtk",
            ])
            .args(["--output-interval", "0.01", "--out"])
            .arg(&out)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // The first CSV row is written at step 0, after the handler is armed.
        let start = Instant::now();
        while !out.join("fill.csv").exists() {
            if child.try_wait().unwrap().is_some() {
                let output = child.wait_with_output().unwrap();
                panic!("{signal}: ended before the run started: {}", text(&output));
            }
            assert!(
                start.elapsed() < Duration::from_secs(600),
                "{signal}: no CSV"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        let kill = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(kill.success());
        let output = child.wait_with_output().unwrap();
        assert_eq!(
            output.status.code(),
            Some(status),
            "SIG{signal}: {}",
            text(&output)
        );
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(stdout.contains("stopped by a signal"), "{}", text(&output));
        assert!(out.join("fill.ckpt").exists(), "{}", text(&output));
        std::fs::remove_dir_all(&out).unwrap();
    }
}

/// `text` with every run of white space made one space (Markdown wraps its lines anywhere).
fn one_line(text: &str) -> String {
    text.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[test]
fn the_default_time_steps_are_what_the_help_and_the_docs_say() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = one_line(&std::fs::read_to_string(root.join("README.md")).unwrap());
    let verification =
        one_line(&std::fs::read_to_string(root.join("docs/verification.md")).unwrap());
    for (doc, phrase) in [
        (
            &readme,
            "(of the Rayleigh time: 0.2 for the hopper, 0.1 for the avalanche by default)",
        ),
        (&readme, "20 % of the Rayleigh time (the hopper's default)"),
        (&readme, "under 0.13 % at 10 % (the avalanche's)"),
        (
            &verification,
            "their defaults are 20 % of the Rayleigh time for the hopper and 10 % for the avalanche",
        ),
        (&verification, "These give about **12 steps per contact**"),
    ] {
        assert!(doc.contains(phrase), "the docs lack {phrase:?}");
    }
    assert!(!readme.contains("the examples' default"));

    let help = Command::new(example("hopper"))
        .args(["fill", "--help"])
        .output()
        .unwrap();
    let help = one_line(&String::from_utf8_lossy(&help.stdout));
    for phrase in [
        "0.2 for the hopper, 0.1 for the avalanche",
        "Both defaults give about 12 steps per Hertz contact",
    ] {
        assert!(help.contains(phrase), "--help lacks {phrase:?}: {help}");
    }

    // What the programs do with no --dt-fraction (they print it before running).
    let out = out_dir("defaults");
    let runs: [(&str, &[&str], &str); 2] = [
        (
            "hopper",
            &["fill", "--count", "8"],
            "(20 % of the Rayleigh time, 12 steps per contact)",
        ),
        (
            "avalanche",
            &["--count", "8", "--radius", "0.1"],
            "(10 % of the Rayleigh time, 12 steps per contact)",
        ),
    ];
    for (name, args, expected) in runs {
        let output = Command::new(example(name))
            .args(args)
            .args(["--end-time", "0.002", "--quiet", "--no-vtk", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(output.status.success(), "{name}: {}", text(&output));
        let stdout = String::from_utf8_lossy(&output.stdout);
        assert!(stdout.contains(expected), "{name}: {}", text(&output));
    }
    let _ = std::fs::remove_dir_all(&out);
}
