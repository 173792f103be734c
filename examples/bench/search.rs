//! Contact-search time per step (paper Figs. 4–5), time per step and Cundall number over the
//! sizes (Fig. 6), and the Warp peer's particle sets.
//!
//! Longer than 600 lines: `search`, `scaling` and `peer` share the variant list, the timing
//! helpers and the stage breakdown.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use dem::runtime::{
    AdaptiveSkin, Checkpoint, ContactSearch, KernelTimes, Positions, Precision, Simulation,
    SimulationPlan,
};

use crate::Bench;
use crate::plot::{Plot, Series};
use crate::problems::{Hash, Problem, Variant, simulation_options};
use crate::states;
use crate::table::Table;
use dem::runtime::write_atomically;

/// Precision on the command line.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PrecisionArg {
    /// Single.
    F32,
    /// Double.
    F64,
    /// Single arithmetic, double positions.
    Mixed,
}

impl From<PrecisionArg> for Precision {
    fn from(p: PrecisionArg) -> Precision {
        match p {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F64 => Precision::F64,
            PrecisionArg::Mixed => Precision::Mixed,
        }
    }
}

/// Options of the contact-search benchmark.
#[derive(Debug, clap::Args)]
pub struct SearchArgs {
    /// Problems.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Problem::ALL)]
    problems: Vec<Problem>,
    /// Sizes, by index into the problem's list (0: ~100k, 1: ~1M at paper scale).
    #[arg(long, value_delimiter = ',', default_values_t = [0, 1])]
    sizes: Vec<usize>,
    /// Precision.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    precision: PrecisionArg,
    /// Steps of dynamics before the window.
    #[arg(long, default_value_t = 200)]
    warmup: u64,
    /// States sampled in the window.
    #[arg(long, default_value_t = 5)]
    samples: u32,
    /// Steps between samples.
    #[arg(long, default_value_t = 50)]
    every: u64,
    /// Searches per variant per sample.
    #[arg(long, default_value_t = 3)]
    repeat: u32,
}

/// Groups the kernels of a search into the paper's stages (by their declarations in
/// `dem::codegen::kernels`, so a renamed kernel cannot fall into the wrong stage).
fn stage(kernel: &str) -> &'static str {
    use dem::codegen::kernels as k;
    let stages: [(&[&k::KernelDecl], &'static str); 10] = [
        (&[&k::IGM_HASH_PARTICLES], "hash"),
        (&[&k::IGM_SCATTER], "sort"),
        (
            &[
                &k::IGM_CLEAR_COUNTS,
                &k::SCAN_BLOCK_SUMS,
                &k::SCAN_SINGLE_GROUP,
                &k::SCAN_BLOCKS,
            ],
            "buckets",
        ),
        (&[&k::UGM_CLEAR_CELLS, &k::UGM_INSERT], "grid"),
        (
            &[
                &k::IGM_NARROW_COUNT,
                &k::IGM_NARROW_FILL,
                &k::UGM_NARROW_COUNT,
                &k::UGM_NARROW_FILL,
            ],
            "narrow",
        ),
        (&[&k::DEM_RESET_GUARDS], "guards"),
        (
            &[
                &k::DEM_FORCES,
                &k::DEM_FORCES_OF_SET,
                &k::DEM_WALL_FORCES,
                &k::DEM_WALL_FORCES_OF_SET,
            ],
            "forces",
        ),
        (
            &[&k::DEM_COUNT_WALL_CONTACTS, &k::DEM_FILL_WALL_CONTACTS],
            "walls",
        ),
        // (The prefix sums of the wall lists and of the springs at a rebuild run the search's
        // scan kernels: their time is in "buckets".)
        (
            &[
                &k::DEM_REMAP_HISTORY,
                &k::DEM_SAVE_LIST,
                &k::DEM_SAVE_CONTACTS,
                &k::DEM_COUNT_SPRINGS,
                &k::DEM_REMAP_SPRINGS,
            ],
            "history",
        ),
        (
            &[
                &k::DEM_REORDER_BEGIN,
                &k::DEM_REORDER_BOUNDS,
                &k::DEM_REORDER_KEYS,
                &k::DEM_REORDER_BITONIC,
                &k::DEM_GATHER_REAL3,
                &k::DEM_SPLIT_REAL4,
                &k::DEM_JOIN_REAL4,
                &k::DEM_GATHER_POSITIONS,
                &k::DEM_JOIN_POSITIONS,
                &k::DEM_GATHER_UINT,
            ],
            "renumber",
        ),
    ];
    stages
        .iter()
        .find(|(decls, _)| decls.iter().any(|d| d.name == kernel))
        .map_or("integration", |(_, stage)| stage)
}

fn stage_ms(times: &KernelTimes, per: f64) -> BTreeMap<&'static str, f64> {
    let mut out = BTreeMap::new();
    for (k, t) in times {
        *out.entry(stage(k)).or_insert(0.0) += t.nanoseconds as f64 * 1e-6 / per;
    }
    out
}

const SEARCH_STAGES: [&str; 5] = ["hash", "sort", "buckets", "grid", "narrow"];

/// Runs the contact-search benchmark.
pub fn run_search(ctx: &Bench, args: &SearchArgs) -> Result<()> {
    let precision: Precision = args.precision.into();
    let mut columns = vec![
        "problem",
        "particles",
        "method",
        "precision",
        "search_ms",
        "contacts_per_particle",
        "candidates_per_particle",
    ];
    columns.extend(SEARCH_STAGES.iter().copied());
    let mut table = Table::new(&columns);
    let mut bars: Vec<Series> = Vec::new();
    for &problem in &args.problems {
        let sizes = problem.sizes(ctx.scale);
        for &index in &args.sizes {
            let Some(&(count, radius)) = sizes.get(index) else {
                continue;
            };
            if count > ctx.max_particles {
                continue;
            }
            let scene = problem.scene(count, radius)?;
            let driver_variant = Variant::Igm(Hash::Morton, 5);
            let options = simulation_options(problem, driver_variant, precision, radius);
            let mut sim = Simulation::new(&ctx.device, &scene, &options)?;
            sim.run(args.warmup)?;
            let mut searches = Vec::new();
            for variant in Variant::all() {
                let o = variant.options(precision, problem.domain(), radius);
                let plan = SimulationPlan::new(
                    &scene,
                    &simulation_options(problem, variant, precision, radius),
                )?;
                // Beside the driving simulation: half the device, and every buffer within the
                // allocation limit.
                let too_large = plan.total_bytes() > ctx.device.info().global_mem_bytes / 2
                    || ctx.device.check_plan(&plan.memory, "search").is_err();
                if too_large {
                    eprintln!(
                        "{} {count} {}: skipped, too large",
                        problem.label(),
                        variant.label()
                    );
                    continue;
                }
                let mut s = ContactSearch::new(&ctx.device, &o, sim.positions())?;
                s.set_profiling(true);
                searches.push((variant, s, 0u64, 0u64));
            }
            for sample in 0..args.samples {
                if sample > 0 {
                    sim.run(args.every)?;
                }
                // The contacts the simulation's forces see (its lists hold the pairs within its
                // skin; these searches list the pairs in contact).
                let reference = sim.contact_counts()?.particle_entries;
                if reference == 0 {
                    bail!(
                        "{} {count}: no contacts at sample {sample}",
                        problem.label()
                    );
                }
                for (variant, s, contacts, candidates) in &mut searches {
                    for _ in 0..args.repeat {
                        s.run(sim.positions())?;
                    }
                    let stats = s.stats()?;
                    if stats.contact_entries != reference {
                        bail!(
                            "{} {count} {}: {} contact entries, the simulation's forces see {}",
                            problem.label(),
                            variant.label(),
                            stats.contact_entries,
                            reference
                        );
                    }
                    *contacts += stats.contact_entries;
                    *candidates += stats.potential_contacts;
                }
            }
            let mut series = Series {
                label: format!("{} {count}", problem.label()),
                points: Vec::new(),
            };
            for (k, (variant, s, contacts, candidates)) in searches.iter_mut().enumerate() {
                let runs = f64::from(args.samples * args.repeat);
                let times = s.kernel_times()?.clone();
                let stages = stage_ms(&times, runs);
                let total: f64 = stages.values().sum();
                let per = (f64::from(args.samples) * count as f64).max(1.0);
                eprintln!(
                    "{} {count:>8} {:<26} {total:>9.3} ms/search",
                    problem.label(),
                    variant.label()
                );
                let mut row = vec![
                    problem.label().into(),
                    count.into(),
                    variant.label().into(),
                    precision.name().into(),
                    total.into(),
                    (*contacts as f64 / per).into(),
                    (*candidates as f64 / per).into(),
                ];
                row.extend(
                    SEARCH_STAGES
                        .iter()
                        .map(|st| stages.get(st).copied().unwrap_or(0.0).into()),
                );
                table.push(row);
                series.points.push((k as f64, total));
            }
            bars.push(series);
            sim.check()?;
            table.write(&ctx.out, "search", &ctx.meta())?; // kept if a later size is cut off
        }
    }
    let meta = ctx.meta();
    table.write(&ctx.out, "search", &meta)?;
    let labels: Vec<String> = Variant::all()
        .iter()
        .enumerate()
        .map(|(k, v)| format!("{k}: {}", v.label()))
        .collect();
    Plot {
        title: format!("Contact search per step ({})", precision.name()),
        x_label: "variant (see the table)".into(),
        y_label: "device time per search (ms)".into(),
        log_x: false,
        log_y: true,
        series: bars,
    }
    .write(&ctx.out, "search")?;
    let mut md = ctx.section_header("Contact-search time per step (paper Figs. 4–5)");
    md.push_str(&format!(
        "Each problem runs under gravity with IGM Morton S5 for {} steps; then, at {} states {} \
         steps apart, every variant searches the same positions {} times. Device time from \
         OpenCL profiling events, per search, by stage. Every variant must find the simulation's \
         own contacts exactly, or the run fails. Variants in the plot: {}.\n\n![search](search.png)\n\n",
        args.warmup,
        args.samples,
        args.every,
        args.repeat,
        labels.join(", ")
    ));
    md.push_str(&table.markdown());
    ctx.write_section("search", &md)?;
    Ok(())
}

/// Options of the scaling benchmark.
#[derive(Debug, clap::Args)]
pub struct ScalingArgs {
    /// Problems.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = Problem::ALL)]
    problems: Vec<Problem>,
    /// Methods: `ugm`, or `<hash>-s<factor>` (e.g. `morton-s5`).
    #[arg(long, value_delimiter = ',', default_values_t = ["ugm".to_string(), "morton-s1".into(), "morton-s5".into()])]
    methods: Vec<String>,
    /// Precision.
    #[arg(long, value_enum, default_value_t = PrecisionArg::F64)]
    precision: PrecisionArg,
    /// Steps before timing.
    #[arg(long, default_value_t = 50)]
    warmup: u64,
    /// Steps timed (wall clock).
    #[arg(long, default_value_t = 200)]
    steps: u64,
    /// Steps profiled per kernel after the timed ones.
    #[arg(long, default_value_t = 20)]
    profiled: u64,
    /// Time the states `states` wrote to `<out>/states` (a settled fill, a flowing discharge, a
    /// running avalanche) instead of the initial lattices.
    #[arg(long)]
    states: bool,
    /// Skin of the contact lists as a fraction of the smallest radius (default: the scene's,
    /// `dem::runtime::DEFAULT_SKIN_OVER_RADIUS`); 0 rebuilds them every step (a full contact
    /// search per step, as before skin lists).
    #[arg(long)]
    skin_over_radius: Option<f64>,
    /// An adaptive skin up to this fraction of the smallest radius (`AdaptiveSkin`, aiming for
    /// 10 steps between rebuilds): the warm-up then runs in windows of 40 steps (at least 4 of
    /// them) so that the skin settles before the timed steps, which keep it.
    #[arg(long)]
    max_skin_over_radius: Option<f64>,
    /// Particle order of the timed state: `as-run` keeps the ids the run (or the lattice) left;
    /// `morton` renumbers the particles along the Morton curve of cells one largest diameter
    /// wide, `shuffled` at random (seed 1). A renumbered state is built afresh from its
    /// positions and velocities, so its tangential springs start from zero.
    #[arg(long, value_enum, default_value_t = Order::AsRun)]
    order: Order,
    /// Renumber the particles into cell order on the device (`Simulation::renumber`, springs
    /// kept) at the first warm-up step, and once more at the first profiled step (so the
    /// renumbering's kernels and its rebuild show in the profile). Without it the runs do not
    /// renumber at all (`reorder_interval` 0), so each times one particle order.
    #[arg(long)]
    renumber: bool,
}

/// Particle orders of `scaling --order`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Order {
    /// The ids the run or the lattice left.
    AsRun,
    /// Along the Morton curve of cells one largest diameter wide.
    Morton,
    /// At random (seed 1).
    Shuffled,
}

/// Spreads the low 21 bits of `v` to every third bit.
fn spread_bits(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// `scene` with its particles renumbered in `order` (`None` for [`Order::AsRun`]).
fn reordered(scene: &dem::runtime::Scene, order: Order) -> Option<dem::runtime::Scene> {
    let particles = &scene.particles;
    let mut ids: Vec<usize> = (0..particles.len()).collect();
    match order {
        Order::AsRun => return None,
        Order::Morton => {
            let cell = 2.0 * scene.max_radius();
            let mut low = [f64::INFINITY; 3];
            for p in particles {
                (0..3).for_each(|a| low[a] = low[a].min(p.position[a]));
            }
            let key = |i: usize| {
                let c = |a: usize| ((particles[i].position[a] - low[a]) / cell) as u64;
                spread_bits(c(0)) | spread_bits(c(1)) << 1 | spread_bits(c(2)) << 2
            };
            ids.sort_by_key(|&i| (key(i), i));
        }
        Order::Shuffled => {
            let mut rng = Rng(1);
            for i in (1..ids.len()).rev() {
                let j = ((rng.unit() * (i + 1) as f64) as usize).min(i);
                ids.swap(i, j);
            }
        }
    }
    Some(dem::runtime::Scene {
        particles: ids.iter().map(|&i| particles[i]).collect(),
        ..scene.clone()
    })
}

fn parse_method(s: &str) -> Result<Variant> {
    if s == "ugm" {
        return Ok(Variant::Ugm);
    }
    let (hash, factor) = s
        .rsplit_once("-s")
        .with_context(|| format!("method {s:?}: expected ugm or <hash>-s<factor>"))?;
    let hash = Hash::from_str(hash, true)
        .map_err(|e| anyhow::anyhow!("method {s:?}: hash {hash:?}: {e}"))?;
    Ok(Variant::Igm(hash, factor.parse().context("table factor")?))
}

/// Runs the scaling benchmark.
pub fn run_scaling(ctx: &Bench, args: &ScalingArgs) -> Result<()> {
    let precision: Precision = args.precision.into();
    let variants = args
        .methods
        .iter()
        .map(|m| parse_method(m))
        .collect::<Result<Vec<_>>>()?;
    let mut table = Table::new(&[
        "problem",
        "particles",
        "method",
        "precision",
        "ms_per_step",
        "cundall_particle_steps_per_s",
        "search_ms",
        "forces_ms",
        "walls_ms",
        "other_ms",
        "contacts_per_particle",
        "wall_contacts_per_particle",
        "listed_per_particle",
        "skin_m",
        "rebuilds_per_1000_steps",
        "state",
        "particle_order",
        "status",
    ]);
    // Device time per step of every kernel, for the breakdown behind each row.
    let mut kernels = Table::new(&[
        "problem",
        "particles",
        "method",
        "precision",
        "kernel",
        "stage",
        "launches_per_step",
        "ms_per_step",
    ]);
    let mut curves = Vec::new();
    for &problem in &args.problems {
        for &variant in &variants {
            let mut points = Vec::new();
            for (count, radius) in problem.sizes(ctx.scale) {
                if count > ctx.max_particles || count < ctx.min_particles {
                    continue;
                }
                let mut options = simulation_options(problem, variant, precision, radius);
                let restored = if args.states {
                    let path = states::state_path(&states::states_dir(&ctx.out), problem, count);
                    let checkpoint = Checkpoint::read(&path).with_context(|| {
                        format!("{path:?}: run `bench states` first with the same --out")
                    })?;
                    Some(checkpoint)
                } else {
                    None
                };
                let (state, mut order) = match &restored {
                    Some(c) => states::describe(problem, c),
                    None => ("lattice at t = 0".to_string(), "lattice (ids as built)"),
                };
                // A restored state's scene is borrowed from its checkpoint, not copied.
                let lattice;
                let mut scene = match &restored {
                    Some(c) => &c.scene,
                    None => {
                        lattice = problem.scene(count, radius)?;
                        &lattice
                    }
                };
                let renumbered = reordered(scene, args.order);
                if let Some(r) = &renumbered {
                    scene = r;
                    order = match args.order {
                        Order::Morton => "Morton order of cells 2 r_max wide (springs reset)",
                        _ => "shuffled (springs reset)",
                    };
                }
                // A state made in the other precision is built afresh from its scene.
                let fresh = renumbered.is_some()
                    || restored.as_ref().is_some_and(|c| c.precision != precision);
                if fresh && renumbered.is_none() {
                    order = "as the run left them (springs reset: state of the other precision)";
                }
                if fresh {
                    // A running flow's state has the overlaps its impacts made (up to 0.10 of a
                    // radius in the 4.24 M avalanche): it is a state to continue, not a packing
                    // to check, so only the run's own guard applies.
                    options.max_initial_overlap = options.max_overlap;
                }
                if let Some(f) = args.skin_over_radius {
                    options.search.skin = Some(f * scene.min_radius());
                }
                if let Some(f) = args.max_skin_over_radius {
                    options.adaptive_skin = Some(AdaptiveSkin::up_to(f * scene.min_radius()));
                }
                // With --renumber, buffers for the renumbering but no step of the schedule
                // (the step count never reaches a multiple of u64::MAX).
                options.reorder_interval = if args.renumber { u64::MAX } else { 0 };
                let order = if args.renumber {
                    format!("{order}, then renumbered on the device (springs kept)")
                } else {
                    order.to_string()
                };
                let skip = |status: String, table: &mut Table| {
                    eprintln!("{} {count} {}: {status}", problem.label(), variant.label());
                    table.push(vec![
                        problem.label().into(),
                        count.into(),
                        variant.label().into(),
                        precision.name().into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        f64::NAN.into(),
                        state.clone().into(),
                        order.clone().into(),
                        status.into(),
                    ]);
                };
                // Cases the device cannot hold (in total, or one buffer over the allocation
                // limit) are listed as not run, with the reason, and the others go on.
                let fits = SimulationPlan::new(scene, &options)
                    .and_then(|plan| ctx.device.check_plan(&plan.memory, "simulation"));
                if let Err(e) = fits {
                    skip(format!("not run: {e}"), &mut table);
                    continue;
                }
                let built = match &restored {
                    Some(c) if !fresh => Simulation::from_checkpoint(&ctx.device, c, &options),
                    _ => Simulation::new(&ctx.device, scene, &options),
                };
                // A scene the precision refuses (f32 beyond its distance from the origin) is
                // listed as not run, with the reason.
                let mut sim = match built {
                    Ok(sim) => sim,
                    Err(e)
                        if matches!(&e, dem::runtime::DemError::InvalidInput { field, .. }
                            if field.contains("position")) =>
                    {
                        skip(format!("not run: {e}"), &mut table);
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                };
                if args.renumber {
                    sim.renumber()?;
                }
                match options.adaptive_skin {
                    // Windows of the adaptive skin's decisions (4 × its target interval).
                    Some(a) => {
                        let window = a.window();
                        for _ in 0..args.warmup.div_ceil(window).max(4) {
                            sim.run(window)?;
                        }
                    }
                    None => sim.run(args.warmup)?,
                }
                // The timed steps' skin (one run: reconsidered only at its end).
                let skin = sim.skin();
                let rebuilds_before = sim.rebuilds()?; // a read: the queue is done
                let t0 = Instant::now();
                sim.run(args.steps)?; // ends with a guard check: a read, so the queue is done
                let seconds = t0.elapsed().as_secs_f64();
                let rebuilds = sim.rebuilds()? - rebuilds_before;
                sim.set_profiling(true);
                if args.renumber {
                    // One renumbering among the profiled steps, so its kernels show.
                    sim.renumber()?;
                }
                sim.run(args.profiled)?;
                let times = sim.kernel_times()?;
                let stages = stage_ms(&times, args.profiled as f64);
                for (kernel, t) in times.iter() {
                    kernels.push(vec![
                        problem.label().into(),
                        count.into(),
                        variant.label().into(),
                        precision.name().into(),
                        (*kernel).into(),
                        stage(kernel).into(),
                        (t.launches as f64 / args.profiled as f64).into(),
                        (t.nanoseconds as f64 * 1e-6 / args.profiled as f64).into(),
                    ]);
                }
                let counts = sim.contact_counts()?;
                let energy = sim.kinetic_energy()?;
                if counts.particle_entries == 0 || !energy.is_finite() {
                    bail!(
                        "{} {count} {}: {} contacts, kinetic energy {energy}: not a valid run",
                        problem.label(),
                        variant.label(),
                        counts.particle_entries
                    );
                }
                let ms = 1e3 * seconds / args.steps as f64;
                let search: f64 = SEARCH_STAGES
                    .iter()
                    .map(|s| stages.get(s).copied().unwrap_or(0.0))
                    .sum::<f64>()
                    + stages.get("guards").copied().unwrap_or(0.0);
                let forces = stages.get("forces").copied().unwrap_or(0.0);
                let walls = stages.get("walls").copied().unwrap_or(0.0);
                let all: f64 = stages.values().sum();
                let cundall = count as f64 / (seconds / args.steps as f64);
                eprintln!(
                    "{} {count:>8} {:<22} {ms:>8.3} ms/step, Cundall {cundall:.3e}",
                    problem.label(),
                    variant.label()
                );
                table.push(vec![
                    problem.label().into(),
                    count.into(),
                    variant.label().into(),
                    precision.name().into(),
                    ms.into(),
                    cundall.into(),
                    search.into(),
                    forces.into(),
                    walls.into(),
                    (all - search - forces - walls).into(),
                    (counts.particle_entries as f64 / count as f64).into(),
                    (counts.wall_contacts as f64 / count as f64).into(),
                    (counts.listed_entries as f64 / count as f64).into(),
                    skin.into(),
                    (1000.0 * rebuilds as f64 / args.steps as f64).into(),
                    state.clone().into(),
                    order.into(),
                    "ok".into(),
                ]);
                table.write(&ctx.out, "scaling", &ctx.meta())?; // kept if a later size is cut off
                kernels.write(&ctx.out, "scaling_kernels", &ctx.meta())?;
                points.push((count as f64, ms));
            }
            curves.push(Series {
                label: format!("{} {}", problem.label(), variant.label()),
                points,
            });
        }
    }
    let meta = ctx.meta();
    table.write(&ctx.out, "scaling", &meta)?;
    Plot {
        title: format!("Time per step ({})", precision.name()),
        x_label: "particles".into(),
        y_label: "wall time per step (ms)".into(),
        log_x: true,
        log_y: true,
        series: curves,
    }
    .write(&ctx.out, "scaling")?;
    let mut md = ctx.section_header("Time per step and Cundall number (paper Fig. 6)");
    md.push_str(&format!(
        "Wall time per step over {} steps after {} steps of warm-up, from the problem's initial \
         lattice (a window at the start of the run, not the paper's whole-run average); the \
         per-stage columns are device time per step from profiling events over {} more steps. \
         Contacts and wall contacts per particle are those the forces see; `listed` counts the \
         entries of the skin lists (pairs within the skin), and the rebuilds are those of the \
         timed steps. Cundall number = particles × steps per second. Paper, P100, f64, Morton S5: 6.11e7 \
         (FIL), 3.05e7 (DIS), 4.61e7 (AVA).\n\n![scaling](scaling.png)\n\n",
        args.steps, args.warmup, args.profiled
    ));
    md.push_str(&table.markdown());
    md.push_str(
        "\nDevice time per step of every kernel, for each row above: `scaling_kernels.csv`.\n",
    );
    ctx.write_section("scaling", &md)?;
    Ok(())
}

/// Options of the peer particle sets.
#[derive(Debug, clap::Args)]
pub struct PeerArgs {
    /// Write the particle sets here as .npy (float32, N × 3) for the Warp script.
    #[arg(long)]
    points: Option<PathBuf>,
    /// Searches timed per case.
    #[arg(long, default_value_t = 10)]
    repeat: u32,
}

/// A small deterministic generator (SplitMix64).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// The peer's `lattice(n, r, gap, jitter)`: an n³ cubic packing of pitch 2r(1 + gap), jittered.
fn lattice(n: usize, r: f64, gap: f64, jitter: f64, rng: &mut Rng) -> Vec<[f64; 3]> {
    let s = 2.0 * r * (1.0 + gap);
    let mut p = Vec::with_capacity(n * n * n);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let c = [i, j, k].map(|a| a as f64 * s);
                p.push(c.map(|x| x + rng.range(-jitter * r, jitter * r)));
            }
        }
    }
    p
}

/// The peer's `spread(N, r, extent)`: clumps of 64 over a floor `extent` wide, 2 % as high.
fn spread(count: usize, r: f64, extent: f64, rng: &mut Rng) -> Vec<[f64; 3]> {
    let clumps = (count / 64).max(1);
    let clump = lattice(4, r, 0.02, 0.05, rng);
    let mut p = Vec::with_capacity(count);
    'outer: for _ in 0..clumps + 1 {
        let c = [
            rng.range(0.0, extent),
            rng.range(0.0, extent),
            0.02 * rng.range(0.0, extent),
        ];
        for q in &clump {
            if p.len() == count {
                break 'outer;
            }
            p.push([c[0] + q[0], c[1] + q[1], c[2] + q[2]]);
        }
    }
    p
}

fn write_npy(path: &std::path::Path, points: &[[f64; 3]]) -> Result<()> {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, 3), }}",
        points.len()
    );
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    f.write_all(b"\x93NUMPY\x01\x00")?;
    f.write_all(&(header.len() as u16).to_le_bytes())?;
    f.write_all(header.as_bytes())?;
    for p in points {
        for &x in p {
            f.write_all(&(x as f32).to_le_bytes())?;
        }
    }
    f.flush()?;
    Ok(())
}

/// Times our f32 contact search on the Warp peer's particle sets.
pub fn run_peer(ctx: &Bench, args: &PeerArgs) -> Result<()> {
    let mut rng = Rng(1);
    // (name, radius, centres, table factors)
    type Case = (String, f64, Vec<[f64; 3]>, Vec<u32>);
    let mut cases: Vec<Case> = Vec::new();
    let lattices: &[(usize, f64)] = match ctx.scale {
        crate::Scale::Paper => &[(49, 0.0100), (99, 0.0050), (155, 0.0032)],
        crate::Scale::Small => &[(12, 0.0100), (20, 0.0050)],
    };
    for &(n, r) in lattices {
        if n * n * n > ctx.max_particles {
            continue;
        }
        cases.push((
            format!("fill {n}^3 r={r}"),
            r,
            lattice(n, r, -0.01, 0.02, &mut rng),
            vec![1, 2, 5],
        ));
    }
    let spreads: &[(usize, f64)] = match ctx.scale {
        crate::Scale::Paper => &[(970_299, 0.0050), (3_723_875, 0.0032)],
        crate::Scale::Small => &[(8000, 0.0050)],
    };
    for &(count, r) in spreads {
        if count > ctx.max_particles {
            continue;
        }
        cases.push((
            format!("spread 8m {count}"),
            r,
            spread(count, r, 8.0, &mut rng),
            vec![1, 5],
        ));
    }
    let mut table = Table::new(&[
        "case",
        "particles",
        "method",
        "search_ms_device",
        "search_ms_wall",
        "contacts",
        "sort_ms",
        "narrow_ms",
    ]);
    let mut index = String::from("case,file,radius,factors\n");
    for (name, r, points, factors) in &cases {
        if let Some(dir) = &args.points {
            std::fs::create_dir_all(dir)?;
            let file = format!("{}.npy", name.replace([' ', '^', '='], "_"));
            write_npy(&dir.join(&file), points)?;
            let f: Vec<String> = factors.iter().map(|f| f.to_string()).collect();
            index.push_str(&format!("{name},{file},{r},{}\n", f.join(" ")));
            write_atomically(&dir.join("cases.csv"), index.as_bytes())?;
        }
        let n = points.len();
        let radii = vec![*r; n];
        let positions = Positions::upload(&ctx.device, Precision::F32, points, &radii)?;
        let (min, max) = bounds(points);
        for &f in factors {
            for hash in [Hash::Uniform, Hash::Morton] {
                let variant = Variant::Igm(hash, f);
                let mut o = variant.options(Precision::F32, (min, max), *r);
                if hash == Hash::Uniform {
                    // The peer's grid: d³ cells with d = round((f N)^(1/3)).
                    let d = ((f as f64 * n as f64).cbrt().round() as u32).max(1);
                    o = Variant::Igm(hash, f).options(Precision::F32, (min, max), *r);
                    if let dem::runtime::Method::Igm { table, .. } = o.method {
                        o.method = dem::runtime::Method::Igm {
                            hash: dem::runtime::HashFunction::Uniform { wrap: [d, d, d] },
                            table,
                        };
                    }
                }
                let mut s = ContactSearch::new(&ctx.device, &o, &positions)?;
                s.run(&positions)?;
                s.run(&positions)?;
                let stats = s.stats()?;
                if stats.contact_entries == 0 {
                    bail!("{name}: no contacts found");
                }
                s.set_profiling(true);
                ctx.device.finish()?;
                let t0 = Instant::now();
                for _ in 0..args.repeat {
                    s.run(&positions)?;
                }
                ctx.device.finish()?;
                let wall = 1e3 * t0.elapsed().as_secs_f64() / f64::from(args.repeat);
                s.check()?;
                let stages = stage_ms(s.kernel_times()?, f64::from(args.repeat));
                let device: f64 = stages.values().sum();
                eprintln!(
                    "{name:<24} {:<22} {device:>8.3} ms device, {wall:>8.3} ms wall, {} contacts",
                    variant.label(),
                    stats.contact_entries / 2
                );
                table.push(vec![
                    name.clone().into(),
                    n.into(),
                    variant.label().into(),
                    device.into(),
                    wall.into(),
                    (stats.contact_entries / 2).into(),
                    stages.get("sort").copied().unwrap_or(0.0).into(),
                    stages.get("narrow").copied().unwrap_or(0.0).into(),
                ]);
            }
        }
    }
    table.write(&ctx.out, "peer_ours", &ctx.meta())?;
    let mut md = ctx.section_header("Contact search on the Warp peer's particle sets (f32)");
    md.push_str(&table.markdown());
    ctx.write_section("peer_ours", &md)?;
    Ok(())
}

fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}
