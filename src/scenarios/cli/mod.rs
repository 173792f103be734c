//! The command line of the scenario examples (`examples/hopper.rs`, `examples/avalanche.rs`):
//! its options ([`HopperCli`], [`AvalancheCli`], [`RunArgs`]), the checks that turn what a user
//! typed into a [`Prepared`] run or a typed error naming the option, and the run.
//!
//! Everything a user can type is checked before anything large is allocated: numbers against
//! their ranges, conflicting options against each other and against the checkpoint a run
//! continues, the output folder, and the sizes against the host's memory
//! ([`HostMemory`], at [`HopperCli::prepare`]) and the device's
//! ([`Prepared::check_device`]) from the plan of the full scene, before that scene is built.
//!
//! ```no_run
//! use clap::Parser;
//! use dem::scenarios::cli::{self, HopperCli};
//!
//! let args = HopperCli::parse();
//! std::process::exit(cli::main(|host| args.prepare(host)));
//! ```

/// `println!` that ignores a closed standard output (`| head`) instead of panicking.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod execute;
mod prepare;
mod ranked;
mod requests;
mod search;
mod skin;

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};
use dem_runtime::{DemError, HostMemory};

use crate::distributed::Collective;

pub use execute::{Outcome, write_png};
pub use prepare::{MAX_STEPS, OUTPUT_BYTES_PER_PARTICLE, Prepared};
pub use ranked::{LOCAL_RANK_ENV, local_rank};

/// Contact-search method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Infinite grid method: a hash table of cells (memory grows with the particles only).
    Igm,
    /// Uniform grid method: a dense grid over the whole domain (the baseline).
    Ugm,
}

/// Cell hash function of the IGM.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum HashArg {
    /// Linear index of the cell in a grid the size of the domain, wrapped.
    Uniform,
    /// Z-order interleaving of the cell's bits.
    Morton,
    /// Carter–Wegman universal hashing modulo 2^61 − 1.
    UniversalCw,
    /// Teschner et al.'s XOR of prime multiples.
    UniversalTeschner,
}

impl HashArg {
    /// All hash functions.
    pub const ALL: [HashArg; 4] = [
        HashArg::Uniform,
        HashArg::Morton,
        HashArg::UniversalCw,
        HashArg::UniversalTeschner,
    ];

    /// The runtime's name of the function ([`dem_runtime::HashFunction::name`]).
    pub fn runtime_name(self) -> &'static str {
        match self {
            HashArg::Uniform => "uniform",
            HashArg::Morton => "morton",
            HashArg::UniversalCw => "universal_cw",
            HashArg::UniversalTeschner => "universal_teschner",
        }
    }

    /// The value as typed on the command line.
    pub fn typed(self) -> &'static str {
        match self {
            HashArg::Uniform => "uniform",
            HashArg::Morton => "morton",
            HashArg::UniversalCw => "universal-cw",
            HashArg::UniversalTeschner => "universal-teschner",
        }
    }
}

/// Precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PrecisionArg {
    /// Single precision.
    F32,
    /// Double precision (needs cl_khr_fp64).
    F64,
    /// Single-precision arithmetic and state with double-precision positions, for f32 speed at
    /// any distance from the origin (needs cl_khr_fp64).
    Mixed,
}

/// Options of every scenario run.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct RunArgs {
    /// Contact-search method [default: igm; a continued run: the checkpoint's].
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
    /// Cell hash function, IGM only [default: morton; a continued run: the checkpoint's].
    #[arg(long, value_enum)]
    pub hash: Option<HashArg>,
    /// Hash table size, IGM only: s1, s2, s5 (1, 2, 5 × particle count) or a number of buckets
    /// [default: s5; a continued run: the checkpoint's].
    #[arg(long, allow_hyphen_values = true)]
    pub table: Option<String>,
    /// Precision of the state and of the device arithmetic [default: f64; a continued run: the
    /// checkpoint's].
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
    /// Time step as a fraction of the smallest particle's Rayleigh time, at most 0.4 (default:
    /// the scenario's, 0.2 for the hopper, 0.1 for the avalanche, whose impacts are faster; a
    /// continued run: the checkpoint's time step).
    ///
    /// Both defaults give about 12 steps per Hertz contact at the fastest impact the scene
    /// allows (the run prints the number), fewer than the 100 that docs/verification.md asks for
    /// accurate single impacts (about 0.02 for the hopper, 0.01 for the avalanche). Measured
    /// (docs/benchmarks.md, "Run time against error", on an H200): a hopper discharge's mass flow
    /// rate at 0.2 is within 1.2 % (f64) / 2.1 % (f32) of a run at 0.025, and at 0.1 within
    /// 1.4 % / 0.4 %, all inside that measurement's noise (1.2 %). Chung & Ooi impacts at 10 and
    /// 20 steps per contact (docs/verification.md) keep the peak overlap, force and contact time
    /// within 0.6 %, and the restitution within 4.7 % at 10 steps and 0.08 % at 20.
    #[arg(long, allow_hyphen_values = true)]
    pub dt_fraction: Option<f64>,
    /// Skin of the contact lists as a fraction of the smallest radius (default 0.2,
    /// `DEFAULT_SKIN_OVER_RADIUS`): the lists hold the pairs closer than r_i + r_j + skin and are
    /// rebuilt when a particle has moved about half the skin. 0 rebuilds them every step;
    /// otherwise 0.01 to 10. A larger skin rebuilds less often and lists more pairs (the
    /// progress bar shows the rebuilds per 1000 steps); the results are the same bit for bit.
    #[arg(long, allow_hyphen_values = true)]
    pub skin_over_radius: Option<f64>,
    /// Let the skin follow the flow, up to this fraction of the smallest radius (from the skin's
    /// fraction to 10; `AdaptiveSkin`): widened while the lists are rebuilt every few steps,
    /// aiming for 10 steps between rebuilds, and narrowed again, down to the skin, when they
    /// stand much longer, and no wider than the volume within reach says would fill 75 % of
    /// the contact capacity at the most crowded particle of the last rebuilds. Default 2 with the IGM (whose cells follow the skin) and a skin
    /// below it; with the UGM (whose grid is laid out for the largest skin), none. The skin's
    /// own fraction keeps it fixed. The results are the same bit for bit. Runs over ranks keep
    /// the skin fixed.
    #[arg(long, allow_hyphen_values = true)]
    pub max_skin_over_radius: Option<f64>,
    /// Steps between renumberings of the particles into cell order on the device (spatial
    /// order, for coalesced memory access on a GPU; default 1000, `DEFAULT_REORDER_INTERVAL`);
    /// 0 never. Output keeps the scene's particle ids; the results agree to rounding.
    #[arg(long)]
    pub reorder_interval: Option<u64>,
    /// Most partners one particle's contact list holds: the pairs within the skin, 1 to 1024
    /// (default 32, `DEFAULT_CONTACT_CAPACITY`; a continued run: the checkpoint's, or more). A
    /// run stopped because a particle listed more continues from its checkpoint (--resume,
    /// or a discharge's --from) with a larger one; the results do not depend on it.
    #[arg(long)]
    pub contact_capacity: Option<u32>,
    /// Simulated time between outputs (ParaView frame and CSV row), in s.
    #[arg(long, default_value_t = 0.02, allow_hyphen_values = true)]
    pub output_interval: f64,
    /// Stop once the particles are at rest: their root-mean-square speed, sqrt(2 · kinetic
    /// energy / total mass), is below SPEED (m/s) at an output, after it was at least SPEED at an
    /// earlier one (a fill starts at rest). The end time (--end-time, --duration) stays the cap.
    /// The last row, frame and checkpoint are written as at the end time, the run says which
    /// condition stopped it and when, and exits with status 0.
    #[arg(long, value_name = "SPEED", allow_hyphen_values = true)]
    pub until_rest: Option<f64>,
    /// Hopper discharge only: stop once the discharged mass (below the orifice, the CSV's
    /// discharged_mass_kg) is at least FRACTION (0 < FRACTION <= 1) of the total particle mass at
    /// an output; as --until-rest otherwise (with both, the first met stops the run).
    #[arg(long, value_name = "FRACTION", allow_hyphen_values = true)]
    pub until_discharged: Option<f64>,
    /// Simulated time between checkpoints (`<out>/<name>.ckpt`, overwritten), in s; written at
    /// the next output, only after the guards passed. 0: only at the end and on SIGINT/SIGTERM
    /// (default: every output).
    #[arg(long, allow_hyphen_values = true)]
    pub checkpoint_interval: Option<f64>,
    /// Continue an interrupted run from its checkpoint, appending to its series in `--out`. The
    /// scene, contact search, precision and time step come from the checkpoint; options that
    /// contradict it are refused (a new --dt-fraction is taken, and said).
    #[arg(long, conflicts_with = "overwrite")]
    pub resume: Option<PathBuf>,
    /// Replace an earlier run of the same series in `--out`: remove its files first (its CSV,
    /// checkpoint, ParaView series and picture; nothing else). Without it, or --resume, a
    /// folder holding such a run is refused.
    #[arg(long)]
    pub overwrite: bool,
    /// Output folder (ParaView series, CSV time series, checkpoint), created when missing.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// OpenCL device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long)]
    pub device: Option<String>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Do not write ParaView files (CSV and checkpoint only).
    #[arg(long)]
    pub no_vtk: bool,
    /// Also render the final state to `<out>/<name>.png` (headless, no ParaView needed).
    #[arg(long)]
    pub png: bool,
}

/// What both examples' `--help` ends with.
const AFTER_HELP: &str = "Everything typed is checked before the scene is built: a value out of \
range, options that contradict each other or the checkpoint a run continues, an --out that \
holds an earlier run of the series (see --overwrite, --resume) or is a file, and sizes beyond \
the host's or the device's memory are errors naming the option. Exit status: 0 (also when \
--until-rest or --until-discharged stopped the run); 1 after an error; 2 for what the parser \
refuses; after a signal stopped the run (its checkpoint continues it), 128 + the signal's \
number: 130 for SIGINT, 143 for SIGTERM.";

/// Hopper fill and discharge.
#[derive(Debug, Parser)]
#[command(name = "hopper", version, after_help = AFTER_HELP)]
pub struct HopperCli {
    /// The part of the problem to run.
    #[command(subcommand)]
    pub command: HopperCommand,
}

/// The hopper's subcommands.
#[derive(Debug, Subcommand)]
pub enum HopperCommand {
    /// Particles on a cubic lattice fall into the hopper with the orifice closed.
    Fill(FillArgs),
    /// The fill's final state with the orifice open, into an 8 m × 8 m box.
    Discharge(DischargeArgs),
}

/// Options of `hopper fill`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct FillArgs {
    /// Paper size level 1–5: 117 649, 970 299, 1 906 624, 2 863 288 or 3 723 875 particles
    /// (default 1).
    #[arg(long, conflicts_with_all = ["radius", "count"])]
    pub size: Option<usize>,
    /// Custom radius in m, below 0.25 (as many particles as fit the lattice).
    #[arg(long, conflicts_with = "count", allow_hyphen_values = true)]
    pub radius: Option<f64>,
    /// Custom particle count, at least 8 (rounded to a cube; the radius follows).
    #[arg(long)]
    pub count: Option<usize>,
    /// End time in s.
    #[arg(long, default_value_t = crate::scenarios::hopper::FILL_TIME, allow_hyphen_values = true)]
    pub end_time: f64,
    /// Options of every run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// Options of `hopper discharge`.
#[derive(Debug, Clone, Args)]
#[command(allow_negative_numbers = true)]
pub struct DischargeArgs {
    /// The fill's checkpoint (a new discharge), or a discharge's (it continues, appending to its
    /// series in --out; --resume is not used).
    #[arg(long)]
    pub from: PathBuf,
    /// Simulated time to run, in s (from the checkpoint's time).
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub duration: f64,
    /// Options of every run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// An avalanche down a 35° chute onto a runout with braking mounds and a dam.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "avalanche",
    version,
    allow_negative_numbers = true,
    after_help = AFTER_HELP
)]
pub struct AvalancheCli {
    /// Paper size level 1–6: 108 640, 963 600, 1 649 520, 2 053 430, 3 237 300 or 4 241 517
    /// particles.
    #[arg(long, conflicts_with_all = ["radius", "count"])]
    pub size: Option<usize>,
    /// Custom particle count (with --radius; default 5000).
    #[arg(long)]
    pub count: Option<usize>,
    /// Custom radius in m, below 1 (with --count; default 0.1).
    #[arg(long, allow_hyphen_values = true)]
    pub radius: Option<f64>,
    /// End time in s.
    #[arg(long, default_value_t = 12.0, allow_hyphen_values = true)]
    pub end_time: f64,
    /// Options of every run.
    #[command(flatten)]
    pub run: RunArgs,
}

impl HopperCli {
    /// Checks everything typed and plans the run, allocating nothing large: see
    /// [`Prepared`]. `host` is the host's memory ([`HostMemory::detect`]).
    ///
    /// # Errors
    /// [`DemError::InvalidOption`] naming the option, [`DemError::HostMemory`] naming the size
    /// option, [`DemError::OptionRefused`] wrapping the runtime's error of what an option asked
    /// for, [`DemError::OutputIsFile`], [`DemError::RunExists`], and checkpoint errors.
    pub fn prepare(&self, host: &HostMemory) -> Result<Prepared, DemError> {
        match &self.command {
            HopperCommand::Fill(a) => requests::fill(a, host),
            HopperCommand::Discharge(a) => requests::discharge(a, host),
        }
    }
}

impl AvalancheCli {
    /// Checks everything typed and plans the run, allocating nothing large (see
    /// [`HopperCli::prepare`]).
    ///
    /// # Errors
    /// As [`HopperCli::prepare`].
    pub fn prepare(&self, host: &HostMemory) -> Result<Prepared, DemError> {
        requests::avalanche(self, host)
    }
}

/// What an example's `main` does: reads the host's memory, prepares the run with `prepare`
/// ([`HopperCli::prepare`], [`AvalancheCli::prepare`]), runs it ([`Prepared::execute`]), and
/// returns the exit status: 0; 1 after an error (its message and causes printed to standard
/// error, no backtrace whatever `RUST_BACKTRACE` says: [`crate::cli::report`]); after a signal
/// stopped the run (its checkpoint continues it), 128 + the signal's number as a shell reports a
/// process ended by it: 130 for SIGINT, 143 for SIGTERM ([`RunSummary::exit_status`](crate::scenarios::RunSummary::exit_status)).
///
/// Launched by an MPI launcher (`mpirun -n K`: one of [`MPI_LAUNCHER_ENV`] is set), a program
/// built with the cargo feature `mpi` runs over the K ranks ([`main_over`] with
/// `dem::distributed::Mpi`); built without it, it refuses to run K copies of the same run
/// side by side ([`DemError::InvalidInput`] naming `mpirun`).
pub fn main(prepare: impl FnOnce(&HostMemory) -> Result<Prepared, DemError>) -> i32 {
    let host = HostMemory::detect();
    if let Some(ranks) = launched_ranks() {
        #[cfg(feature = "mpi")]
        if let Some(comm) = crate::distributed::Mpi::initialize() {
            return main_over(prepare(&host), &comm);
        }
        if ranks > 1 {
            let e = DemError::InvalidInput {
                field: "mpirun".into(),
                value: format!("{ranks} ranks"),
                limit: "a run over ranks needs a program built with the cargo feature `mpi` \
                        (cargo build --release --features mpi --example ...); this one would run \
                        the whole simulation once per rank"
                    .into(),
            };
            eprint!("{}", crate::cli::report(&e));
            return 1;
        }
    }
    match prepare(&host).and_then(Prepared::execute) {
        Ok(outcome) => outcome.summary.exit_status().unwrap_or(0),
        Err(e) => {
            eprint!("{}", crate::cli::report(&e));
            1
        }
    }
}

/// Environment variables an MPI launcher sets in the processes it starts, to the number of
/// ranks (Open MPI, MPICH and Intel MPI) or, for PMIx, to the rank.
pub const MPI_LAUNCHER_ENV: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"];

/// The number of ranks an MPI launcher started this process among (1 where it says no number:
/// PMIx), `None` when no launcher did ([`MPI_LAUNCHER_ENV`]).
pub fn launched_ranks() -> Option<usize> {
    MPI_LAUNCHER_ENV.iter().find_map(|name| {
        let value = std::env::var(name).ok()?;
        Some(match *name {
            "PMIX_RANK" => 1,
            _ => value.trim().parse().unwrap_or(1),
        })
    })
}

/// [`main`]'s run over the ranks of `comm`, from every rank's `prepared` run (the same command
/// line on every rank): the run ([`Prepared::execute_ranked`]) and its exit status, the same on
/// every rank. An error on any rank stops every rank; the first rank whose own error it is
/// prints it (once: every rank's error, the same bad option, is printed by rank 0). Collective.
pub fn main_over(prepared: Result<Prepared, DemError>, comm: &impl Collective) -> i32 {
    let result = crate::distributed::simulation::agree(comm, 0, prepared)
        .and_then(|prepared| prepared.execute_ranked(comm));
    match result {
        Ok(outcome) => outcome.summary.exit_status().unwrap_or(0),
        Err(e) => {
            if ranked::reporting_rank(&e, comm) == comm.rank() {
                eprint!("{}", crate::cli::report(&e));
            }
            1
        }
    }
}
