//! The artificial avalanche (paper Section 4; geometry in `dem::scenarios::avalanche` and
//! `docs/avalanche-geometry.png`).
//!
//! ```text
//! cargo run --release --example avalanche -- --size 1 --out out/avalanche   # 108 640 particles
//! cargo run --release --example avalanche -- --count 5000 --radius 0.1 --end-time 8
//! cargo run --release --example avalanche -- --resume out/avalanche/avalanche.ckpt --out out/avalanche
//! cargo run --release --example avalanche -- --size 1 --until-rest 0.05 --end-time 12 --out out/avalanche
//! ```
//!
//! `--until-rest SPEED` stops the run, before its `--end-time` (the cap), at the first output
//! where the particles' root-mean-square speed, sqrt(2 · kinetic energy / total mass), is below
//! SPEED m/s after it was at least SPEED at an earlier one; the last row, frame and checkpoint are
//! written as at the end time, the program prints `stopped at rest at t = ... s: ...` and exits
//! with status 0 (see `examples/hopper.rs`). `--until-discharged` is a hopper discharge's only:
//! refused here.
//!
//! Output: a ParaView series, a CSV time series (with the front position) and a checkpoint,
//! written at every output (see `--checkpoint-interval`) and at the end. A folder holding an
//! earlier avalanche run is refused unless `--overwrite` or `--resume` is given. Ctrl-C (SIGINT)
//! or SIGTERM stops the run with a last frame and checkpoint; `--resume` continues it.
//! Everything typed is checked before the scene is built (see `examples/hopper.rs`).

use clap::Parser;
use dem::scenarios::cli::{self, AvalancheCli};

fn main() {
    let args = AvalancheCli::parse();
    std::process::exit(cli::main(|host| args.prepare(host)));
}
