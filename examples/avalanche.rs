//! The artificial avalanche (paper Section 4; geometry in `dem::scenarios::avalanche` and
//! `docs/avalanche-geometry.png`).
//!
//! ```text
//! cargo run --release --example avalanche -- --size 1 --out out/avalanche   # 108 640 particles
//! cargo run --release --example avalanche -- --count 5000 --radius 0.1 --end-time 8
//! cargo run --release --example avalanche -- --resume out/avalanche/avalanche.ckpt --out out/avalanche
//! ```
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
