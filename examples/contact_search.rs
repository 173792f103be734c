//! Contact search on a jittered cubic packing: prints the device, the memory report, the contact
//! counts and the device time of each kernel.
//!
//! ```text
//! cargo run --release --example contact_search -- --particles 100000 --method igm --hash morton --table s5
//! ```
//!
//! Contact search alone, for looking at its kernels and memory.

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use dem::runtime::{
    Category, ContactSearch, Device, HashFunction, Method, Positions, Precision, SearchOptions,
    TableSize, uniform_wrap_for_box,
};

#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Infinite grid method (hash table of cells).
    Igm,
    /// Uniform grid method (dense grid over the packing's box).
    Ugm,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum HashArg {
    Uniform,
    Morton,
    UniversalCw,
    UniversalTeschner,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PrecisionArg {
    F32,
    F64,
    /// Mixed precision's search: f64 positions, so f64's search program.
    Mixed,
}

/// Contact search on a jittered cubic packing of equal spheres.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Args {
    /// Number of particles (rounded down to a cube).
    #[arg(long, default_value_t = 100_000)]
    particles: usize,
    /// Particle radius in metres.
    #[arg(long, default_value_t = 0.005)]
    radius: f64,
    /// Contact-search method.
    #[arg(long, value_enum, default_value_t = MethodArg::Igm)]
    method: MethodArg,
    /// Cell hash function (IGM).
    #[arg(long, value_enum, default_value_t = HashArg::Morton)]
    hash: HashArg,
    /// Hash table size: s1, s2, s5 (times the particle count) or a number of buckets (IGM).
    #[arg(long, default_value = "s2")]
    table: String,
    /// Precision.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    precision: PrecisionArg,
    /// Searches to run and time.
    #[arg(long, default_value_t = 20)]
    repeat: u32,
    /// Device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long)]
    device: Option<String>,
}

fn parse_table(text: &str) -> Result<TableSize> {
    Ok(match text.to_ascii_lowercase().as_str() {
        "s1" => TableSize::S1,
        "s2" => TableSize::S2,
        "s5" => TableSize::S5,
        n => {
            TableSize::Explicit(n.parse().with_context(|| {
                format!("--table {text:?}: expected s1, s2, s5 or a bucket count")
            })?)
        }
    })
}

/// A cubic lattice of spacing 1.96 r with ±1 % jitter: most neighbours overlap slightly.
fn packing(count: usize, radius: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let side = (count as f64).cbrt().floor().max(1.0) as usize;
    let spacing = 1.96 * radius;
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut jitter = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.02 * radius
    };
    let mut centres = Vec::with_capacity(side * side * side);
    for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                centres.push([
                    i as f64 * spacing + jitter(),
                    j as f64 * spacing + jitter(),
                    k as f64 * spacing + jitter(),
                ]);
            }
        }
    }
    let radii = vec![radius; centres.len()];
    (centres, radii)
}

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    let args = Args::parse();
    if !(args.radius.is_finite() && args.radius > 0.0) {
        bail!("--radius {} must be positive", args.radius);
    }
    let device = match &args.device {
        Some(sel) => Device::select(Some(sel)),
        None => Device::from_env(),
    }?;
    println!("device: {}", device.info());

    let (centres, radii) = packing(args.particles, args.radius);
    let precision = match args.precision {
        PrecisionArg::F32 => Precision::F32,
        PrecisionArg::F64 => Precision::F64,
        PrecisionArg::Mixed => Precision::Mixed,
    };
    let margin = args.radius * 1.1;
    let extent = centres.last().map_or(0.0, |c| c[0]);
    let (lo, hi) = ([-margin; 3], [extent + margin; 3]);
    let mut options = match args.method {
        MethodArg::Ugm => SearchOptions::ugm(lo, hi),
        MethodArg::Igm => {
            let hash = match args.hash {
                HashArg::Uniform => HashFunction::Uniform {
                    wrap: uniform_wrap_for_box(lo, hi, 2.0 * args.radius),
                },
                HashArg::Morton => HashFunction::Morton,
                HashArg::UniversalCw => HashFunction::UniversalCarterWegman,
                HashArg::UniversalTeschner => HashFunction::UniversalTeschner,
            };
            SearchOptions::igm(hash, parse_table(&args.table)?)
        }
    };
    options.precision = precision;
    if let Method::Ugm { .. } = options.method {
        println!("method: UGM over {lo:?} .. {hi:?}");
    }

    let positions = Positions::upload(&device, precision, &centres, &radii)?;
    let mut search = ContactSearch::new(&device, &options, &positions)?;
    println!("particles: {}", centres.len());
    println!("spec: {:?}", search.spec());

    // One search to warm up (first launches include driver set-up), then the timed ones.
    search.run(&positions)?;
    search.check()?;
    search.set_profiling(true);
    for _ in 0..args.repeat {
        search.run(&positions)?;
    }
    let stats = search.stats()?;
    println!(
        "contacts: {} pairs, potential contacts: {}, max per particle: {}",
        stats.contact_entries / 2,
        stats.potential_contacts,
        stats.max_contacts_per_particle
    );

    let report = device.memory_report();
    println!("\nmemory (tracked device buffers):\n{report}");
    println!(
        "contact search share of total: {:.2} %",
        100.0 * report.share(Category::ContactSearch)
    );

    let repeat = f64::from(args.repeat.max(1));
    let times = search.kernel_times()?;
    let total: u64 = times.values().map(|t| t.nanoseconds).sum();
    println!("\ndevice time per search ({} searches):", args.repeat);
    for (name, t) in times {
        println!(
            "  {name:<24} {:>10.3} ms  ({} launches)",
            t.nanoseconds as f64 / 1e6 / repeat,
            t.launches
        );
    }
    println!("  {:<24} {:>10.3} ms", "total", total as f64 / 1e6 / repeat);
    Ok(())
}
