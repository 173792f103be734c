//! Hopper fill and discharge (paper Section 4), the project's main job.
//!
//! ```text
//! cargo run --release --example hopper -- fill --size 1 --out out/fill      # 117 649 particles
//! cargo run --release --example hopper -- discharge --from out/fill/fill.ckpt --out out/discharge
//! cargo run --release --example hopper -- fill --radius 0.0175 --end-time 0.25   # the demo
//! cargo run --release --example hopper -- fill --resume out/fill/fill.ckpt --out out/fill
//! cargo run --release --example hopper -- fill --size 1 --until-rest 0.01 --end-time 3 --out out/fill
//! cargo run --release --example hopper -- discharge --from out/fill/fill.ckpt --until-discharged 0.999 --duration 5 --out out/discharge
//! ```
//!
//! Stop conditions, checked at every output (each CSV row), the end time (`--end-time`, a
//! discharge's `--duration`) staying the cap: `--until-rest SPEED` stops the run once the
//! particles' root-mean-square speed, sqrt(2 · kinetic energy / total mass), is below SPEED m/s,
//! after it was at least SPEED at an earlier output (a fill starts at rest);
//! `--until-discharged FRACTION` (discharge only, 0 < FRACTION <= 1) once that fraction of the
//! particle mass is below the orifice. The run then ends as at its end time: its last CSV row,
//! frame and checkpoint are written (`--resume` and `discharge --from` continue from them), it
//! prints `stopped at rest at t = ... s: ...` or `stopped discharged at t = ... s: ...`, and exits
//! with status 0. A bad value, or `--until-discharged` on a fill, is refused before anything is
//! built.
//!
//! Output: a ParaView series (`<name>.pvd` with particle and wall `.vtp` files), a CSV time series
//! (`<name>.csv`: time, kinetic energy, contacts, potential contacts, discharged mass, mass flow
//! rate, front position, max speed) and a checkpoint (`<name>.ckpt`), written at every output (see
//! `--checkpoint-interval`) and at the end. A folder holding an earlier run of the same series is
//! refused unless `--overwrite` (remove that run's files first) or `--resume` (continue it) is
//! given. Ctrl-C (SIGINT) or SIGTERM stops the run with a last frame and checkpoint; `--resume`
//! continues it (a discharge continues with `--from`). Everything typed is checked before the
//! scene is built: a bad value, a conflict, or a size beyond the host's or the device's memory is
//! an error naming the option (exit status 1; 2 for what the parser refuses).
//!
//! The command line is `dem::scenarios::cli`'s, which the tests call too.

use clap::Parser;
use dem::scenarios::cli::{self, HopperCli};

fn main() {
    let args = HopperCli::parse();
    std::process::exit(cli::main(|host| args.prepare(host)));
}
