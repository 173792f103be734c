//! Paper Fig. 3: device memory of the whole simulation and of its contact search, UGM against
//! IGM (S1, S2, S5), for the three problems over their sizes.
//!
//! Every number is the allocation plan ([`SimulationPlan`]), which a test checks against the
//! live buffers of built simulations name by name. Cases up to `--allocate-up-to` particles that
//! fit the device are also built here and their live buffers compared with the plan again
//! ("allocated"); the others are planned only and marked so.

use anyhow::{Result, bail};
use dem::runtime::{Category, MAX_PARTICLES, MemoryReport, Precision, Simulation, SimulationPlan};

use crate::Bench;
use crate::plot::{Plot, Series};
use crate::problems::{Hash, Problem, Variant, simulation_options};
use crate::table::Table;

/// Options of the memory benchmark.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Build (allocate) the cases of at most this many particles that fit the device, and
    /// compare their live buffers with the plan.
    #[arg(long, default_value_t = 0)]
    allocate_up_to: usize,
    /// Precision.
    #[arg(long, value_enum, default_value_t = crate::search::PrecisionArg::F64)]
    precision: crate::search::PrecisionArg,
}

const MIB: f64 = 1024.0 * 1024.0;

fn sorted(report: &MemoryReport) -> Vec<(String, u64)> {
    let mut v: Vec<_> = report
        .buffers
        .iter()
        .map(|b| (b.name.clone(), b.bytes))
        .collect();
    v.sort();
    v
}

/// Runs the memory benchmark.
pub fn run(ctx: &Bench, args: &Args) -> Result<()> {
    let precision: Precision = args.precision.into();
    let variants = [
        Variant::Ugm,
        Variant::Igm(Hash::Morton, 1),
        Variant::Igm(Hash::Morton, 2),
        Variant::Igm(Hash::Morton, 5),
    ];
    let mut table = Table::new(&[
        "problem",
        "particles",
        "method",
        "total_MiB",
        "contact_search_MiB",
        "contact_search_share_pct",
        "bytes_per_particle",
        "search_bytes_per_particle",
        "state_bytes_per_particle",
        "contacts_bytes_per_particle",
        "walls_bytes_per_particle",
        "other_bytes_per_particle",
        "source",
    ]);
    let mut ratios = Table::new(&[
        "problem",
        "particles",
        "ugm_over_igm_s1_contact_search",
        "ugm_over_igm_s1_total",
        "igm_s1_contact_search_share_pct",
        "igm_s5_contact_search_share_pct",
    ]);
    // Every buffer of the largest size of each problem, IGM Morton S1: what the bytes per
    // particle are made of.
    let mut buffers = Table::new(&[
        "problem",
        "particles",
        "method",
        "buffer",
        "category",
        "bytes",
        "bytes_per_particle",
    ]);
    let global = ctx.device.info().global_mem_bytes;
    let mut curves: Vec<Series> = Vec::new();
    let mut search_curves: Vec<Series> = Vec::new();
    for problem in Problem::ALL {
        let mut per_variant: Vec<Vec<(f64, f64)>> = vec![Vec::new(); variants.len()];
        let mut per_variant_search: Vec<Vec<(f64, f64)>> = vec![Vec::new(); variants.len()];
        let mut largest_s1: Option<(usize, MemoryReport)> = None;
        for (count, radius) in problem.sizes(ctx.scale) {
            if count > ctx.max_particles {
                continue;
            }
            let scene = problem.scene(count, radius)?;
            let mut bytes = Vec::new();
            for (k, &variant) in variants.iter().enumerate() {
                let options = simulation_options(problem, variant, precision, radius);
                let plan = match SimulationPlan::new(&scene, &options) {
                    Ok(p) => p,
                    Err(e) => {
                        eprintln!(
                            "{} {count} {}: cannot be planned: {e}",
                            problem.label(),
                            variant.label()
                        );
                        bytes.push(None);
                        continue;
                    }
                };
                let report = plan.memory.report();
                let (per_category, per_particle) = plan.bytes_per_particle();
                let total = report.total_bytes();
                if variant == Variant::Igm(Hash::Morton, 1) {
                    largest_s1 = Some((count, report.clone()));
                }
                let search = report.category_bytes(Category::ContactSearch);
                let fits = total < global / 10 * 9;
                let source = if count <= args.allocate_up_to && fits {
                    let sim = Simulation::new(&ctx.device, &scene, &options)?;
                    if sorted(&sim.memory_report()) != sorted(&report) {
                        bail!(
                            "{} {count} {}: live buffers differ from the plan",
                            problem.label(),
                            variant.label()
                        );
                    }
                    "allocated"
                } else if fits {
                    "planned"
                } else {
                    "planned (exceeds the device)"
                };
                eprintln!(
                    "{} {count:>8} {:<16} total {:>10.1} MiB, contact search {:>10.1} MiB ({source})",
                    problem.label(),
                    variant.label(),
                    total as f64 / MIB,
                    search as f64 / MIB
                );
                table.push(vec![
                    problem.label().into(),
                    count.into(),
                    variant.label().into(),
                    (total as f64 / MIB).into(),
                    (search as f64 / MIB).into(),
                    (100.0 * search as f64 / total as f64).into(),
                    per_particle.into(),
                    per_category[0].1.into(),
                    per_category[1].1.into(),
                    per_category[2].1.into(),
                    per_category[3].1.into(),
                    per_category[4].1.into(),
                    source.into(),
                ]);
                per_variant[k].push((count as f64, total as f64 / MIB));
                per_variant_search[k].push((count as f64, search as f64 / MIB));
                bytes.push(Some((total, search)));
            }
            if let (Some(Some(ugm)), Some(Some(s1)), Some(Some(s5))) =
                (bytes.first(), bytes.get(1), bytes.get(3))
            {
                ratios.push(vec![
                    problem.label().into(),
                    count.into(),
                    (ugm.1 as f64 / s1.1 as f64).into(),
                    (ugm.0 as f64 / s1.0 as f64).into(),
                    (100.0 * s1.1 as f64 / s1.0 as f64).into(),
                    (100.0 * s5.1 as f64 / s5.0 as f64).into(),
                ]);
            }
        }
        if let Some((count, report)) = largest_s1 {
            for b in &report.buffers {
                buffers.push(vec![
                    problem.label().into(),
                    count.into(),
                    variants[1].label().into(),
                    b.name.clone().into(),
                    b.category.label().into(),
                    b.bytes.into(),
                    (b.bytes as f64 / count as f64).into(),
                ]);
            }
        }
        for (k, points) in per_variant_search.into_iter().enumerate() {
            search_curves.push(Series {
                label: format!("{} {}", problem.label(), variants[k].label()),
                points,
            });
        }
        for (k, points) in per_variant.into_iter().enumerate() {
            if k == 0 || k == 1 {
                curves.push(Series {
                    label: format!("{} {}", problem.label(), variants[k].label()),
                    points,
                });
            }
        }
    }
    let meta = ctx.meta();
    table.write(&ctx.out, "memory", &meta)?;
    ratios.write(&ctx.out, "memory_ratios", &meta)?;
    buffers.write(&ctx.out, "memory_buffers", &meta)?;
    Plot {
        title: format!("Device memory of the simulation ({})", precision.name()),
        x_label: "particles".into(),
        y_label: "total device memory (MiB)".into(),
        log_x: true,
        log_y: true,
        series: curves,
    }
    .write(&ctx.out, "memory")?;
    Plot {
        title: format!("Contact-search device memory ({})", precision.name()),
        x_label: "particles".into(),
        y_label: "contact-search memory (MiB)".into(),
        log_x: true,
        log_y: true,
        series: search_curves,
    }
    .write(&ctx.out, "memory_search")?;
    let max_ratio = ratios
        .column("ugm_over_igm_s1_contact_search")
        .iter()
        .filter_map(|v| v.number())
        .fold(0.0, f64::max);
    let largest = largest_systems(ctx, precision)?;
    largest.write(&ctx.out, "memory_largest", &meta)?;
    let mut md = ctx.section_header("Memory (paper Fig. 3)");
    md.push_str(&format!(
        "Total device memory of the simulation and of its contact search, from the allocation \
         plan (`SimulationPlan`; a test compares it with the live buffers). \"allocated\": also \
         built on this device and compared again. Largest UGM ÷ IGM S1 contact-search ratio: \
         {max_ratio:.1}× (paper: up to 69.7×).\n\n![memory](memory.png)\n![contact-search memory](memory_search.png)\n\n"
    ));
    md.push_str(&ratios.markdown());
    md.push('\n');
    md.push_str(&table.markdown());
    md.push_str(
        "\nThe largest system of each problem whose plan fits this device (every buffer within \
         `CL_DEVICE_MAX_MEM_ALLOC_SIZE`, the total within its global memory; the compact lists \
         planned at their default entries per particle, as for a settled bed), found by \
         bisection of the particle count:\n\n",
    );
    md.push_str(&largest.markdown());
    ctx.write_section("memory", &md)?;
    Ok(())
}

/// The largest particle count of each problem (IGM Morton S1 and S5, the largest paper size's
/// particles) whose plan the device accepts, by bisection, with what stops the next size.
fn largest_systems(ctx: &Bench, precision: Precision) -> Result<Table> {
    let mut table = Table::new(&[
        "problem",
        "method",
        "precision",
        "largest_particles",
        "bytes_per_particle",
        "host_bytes_per_particle",
        "limit",
    ]);
    for problem in Problem::ALL {
        let Some(&(count, radius)) = problem.sizes(ctx.scale).last() else {
            continue;
        };
        let scene = problem.scene(count, radius)?;
        for variant in [Variant::Igm(Hash::Morton, 1), Variant::Igm(Hash::Morton, 5)] {
            let options = simulation_options(problem, variant, precision, radius);
            // Why `n` particles do not fit (a plan refused or over the device), or None.
            let fits = |n: usize| -> Result<Option<String>> {
                Ok(SimulationPlan::for_particle_count(&scene, n, &options)
                    .and_then(|plan| ctx.device.check_plan(&plan.memory, "simulation"))
                    .err()
                    .map(|e| e.to_string()))
            };
            let (mut lo, mut hi) = (1usize, MAX_PARTICLES);
            let mut limit = "every count up to MAX_PARTICLES fits".to_string();
            if let Some(reason) = fits(hi)? {
                limit = reason;
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    match fits(mid)? {
                        None => lo = mid,
                        Some(reason) => {
                            hi = mid;
                            limit = reason;
                        }
                    }
                }
            } else {
                lo = hi;
            }
            let plan = SimulationPlan::for_particle_count(&scene, lo, &options)?;
            let (_, per_particle) = plan.bytes_per_particle();
            // The host's share: a simulation's upload and checkpoints (the other limit).
            let host = plan.host_bytes() as f64 / lo as f64;
            eprintln!(
                "{} {:<16} {}: at most {lo} particles ({per_particle:.0} B each, {host:.0} B of \
                 host memory): {limit}",
                problem.label(),
                variant.label(),
                precision.name()
            );
            table.push(vec![
                problem.label().into(),
                variant.label().into(),
                precision.name().into(),
                lo.into(),
                per_particle.into(),
                host.into(),
                limit.into(),
            ]);
        }
    }
    Ok(table)
}
