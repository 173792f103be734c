//! The benchmark suite: one subcommand per figure of the paper, plus run time against error.
//!
//! ```text
//! cargo run --release --example bench -- memory            # Fig. 3: device memory, UGM vs IGM
//! cargo run --release --example bench -- search            # Figs. 4–5: contact-search time per step
//! cargo run --release --example bench -- states            # settled fill, flowing discharge, running avalanche
//! cargo run --release --example bench -- scaling           # Fig. 6: time per step, Cundall number
//! cargo run --release --example bench -- accuracy          # run time against error
//! cargo run --release --example bench -- peer              # the particle sets of the Warp peer
//! ```
//!
//! Each writes CSV, JSON, a plot (PNG and SVG) and a Markdown section naming the device, the
//! driver, the command and the date into `--out` (default `out/bench`). `--scale small` runs
//! sizes a CPU (PoCL) handles in seconds; `--scale paper` runs the paper's particle counts.
//! Every run checks itself (contacts found, no overflow, energy finite) and stops with an error
//! rather than report a fast wrong run.

mod accuracy;
mod diverge;
mod exchange;
mod memory;
mod plot;
mod problems;
mod search;
mod states;
mod table;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use dem::runtime::{Device, write_atomically};

/// Benchmarks of dem against the paper's figures, and run time against error.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// Output folder.
    #[arg(long, default_value = "out/bench", global = true)]
    out: PathBuf,
    /// Sizes: `small` (seconds on a CPU) or `paper` (the paper's particle counts).
    #[arg(long, value_enum, default_value_t = Scale::Small, global = true)]
    scale: Scale,
    /// Skip sizes with more particles than this.
    #[arg(long, global = true)]
    max_particles: Option<usize>,
    /// Skip sizes with fewer particles than this (`states` and `scaling`).
    #[arg(long, global = true, default_value_t = 0)]
    min_particles: usize,
    /// Device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long, global = true)]
    device: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Paper Fig. 3: total and contact-search device memory of UGM and IGM (S1, S2, S5).
    Memory(memory::Args),
    /// Paper Figs. 4–5: contact-search time per step of every hash function and table size
    /// and of the UGM, on the same states of a running simulation.
    Search(search::SearchArgs),
    /// Paper Fig. 6: time per step and Cundall number over the sizes, per method (on the
    /// initial lattices, or with `--states` on the states `states` produced).
    Scaling(search::ScalingArgs),
    /// The states a user's run has, as checkpoints for `scaling --states`: the fill settled at
    /// rest, the discharge while it flows, the avalanche while it runs.
    States(states::Args),
    /// Run time against error: Chung & Ooi impacts and a small hopper discharge over dt and
    /// precision.
    Accuracy(accuracy::Args),
    /// The Warp peer's particle sets: writes them as .npy and times our contact search on them.
    Peer(search::PeerArgs),
    /// One run in two precisions side by side from the same scene: where and when their
    /// states part.
    Diverge(diverge::Args),
    /// The ghost exchange of a run over ranks per step on one device: particle sets against
    /// whole arrays.
    Exchange(exchange::Args),
}

/// Sizes of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Scale {
    /// Small enough for a CPU in seconds (CI).
    Small,
    /// The paper's particle counts.
    Paper,
}

/// What every subcommand needs.
pub struct Bench {
    /// The device.
    pub device: Device,
    /// Output folder.
    pub out: PathBuf,
    /// Sizes.
    pub scale: Scale,
    /// Upper bound on particles.
    pub max_particles: usize,
    /// Lower bound on particles (`states` and `scaling`).
    pub min_particles: usize,
}

impl Bench {
    /// Device, driver, command line and date, as JSON metadata.
    pub fn meta(&self) -> Vec<(&'static str, String)> {
        let info = self.device.info();
        vec![
            ("device", info.name.clone()),
            ("platform", info.platform_name.clone()),
            ("driver", info.driver_version.clone()),
            ("command", command_line()),
            ("date", utc_now()),
        ]
    }

    /// The header of a Markdown section: what ran where, when.
    pub fn section_header(&self, title: &str) -> String {
        let info = self.device.info();
        format!(
            "## {title}\n\n- device: {} ({}, driver {}), {} compute units, {:.1} GiB\n- command: `{}`\n- date: {}\n\n",
            info.name,
            info.platform_name,
            info.driver_version,
            info.compute_units,
            info.global_mem_bytes as f64 / (1u64 << 30) as f64,
            command_line(),
            utc_now()
        )
    }

    /// Writes `text` to `<stem>.md` in the output folder.
    pub fn write_section(&self, stem: &str, text: &str) -> Result<()> {
        write_atomically(&self.out.join(format!("{stem}.md")), text.as_bytes())?;
        Ok(())
    }
}

fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    format!("bench {}", args.join(" "))
}

/// The date and time now, UTC, as `YYYY-MM-DD HH:MM UTC`.
fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    let cli = Cli::parse();
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {:?}", cli.out))?;
    let device = match &cli.device {
        Some(s) => Device::select(Some(s))?,
        None => Device::from_env()?,
    };
    let info = device.info();
    eprintln!(
        "device: {} ({}, driver {})",
        info.name, info.platform_name, info.driver_version
    );
    let ctx = Bench {
        device,
        out: cli.out.clone(),
        scale: cli.scale,
        max_particles: cli.max_particles.unwrap_or(usize::MAX),
        min_particles: cli.min_particles,
    };
    match &cli.command {
        Command::Memory(a) => memory::run(&ctx, a),
        Command::Search(a) => search::run_search(&ctx, a),
        Command::Scaling(a) => search::run_scaling(&ctx, a),
        Command::States(a) => states::run(&ctx, a),
        Command::Accuracy(a) => accuracy::run(&ctx, a),
        Command::Peer(a) => search::run_peer(&ctx, a),
        Command::Diverge(a) => diverge::run(&ctx, a),
        Command::Exchange(a) => exchange::run(&ctx, a),
    }
}

/// `path` relative to the output folder, for links in Markdown.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}
