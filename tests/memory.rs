//! Memory accounting: reports come from the real allocations, IGM contact-search memory depends
//! only on the particle count, UGM memory grows with the cells of the domain.

mod common;

use common::*;
use dem::runtime::{
    Category, ContactSearch, Device, HashFunction, MemoryReport, Positions, SearchOptions,
    SearchPlan, TableSize,
};

const N: usize = 3000;
const R: f64 = 0.05;

/// The same particle count spread over a box of edge `edge`.
fn cloud(edge: f64) -> Cloud {
    random_box(&mut Rng::new(31), N, R, [-0.5 * edge, 0.0, 1.0], edge)
}

fn sorted_records(report: &MemoryReport) -> Vec<(String, u64, Category)> {
    let mut v: Vec<_> = report
        .buffers
        .iter()
        .map(|b| (b.name.clone(), b.bytes, b.category))
        .collect();
    v.sort();
    v
}

/// Builds a search on a fresh device and returns the tracker's live report with the plan's.
fn live_and_planned(options: &SearchOptions, cloud: &Cloud) -> (MemoryReport, MemoryReport) {
    let device = Device::from_env().unwrap();
    let positions =
        Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
    let mut search = ContactSearch::new(&device, options, &positions).unwrap();
    search.run(&positions).unwrap();
    search.check().unwrap();
    (device.memory_report(), search.memory_report())
}

#[test]
fn igm_memory_does_not_depend_on_the_domain() {
    let small = cloud(1.5);
    let large = cloud(15.0); // 1000 × the volume
    for table in [TableSize::S1, TableSize::S2, TableSize::S5] {
        let options = SearchOptions::igm(HashFunction::Morton, table);
        let (live_small, plan_small) = live_and_planned(&options, &small);
        let (live_large, _) = live_and_planned(&options, &large);
        // The report is the tracker's record of what was really allocated, and the plan agrees.
        assert_eq!(sorted_records(&live_small), sorted_records(&plan_small));
        let cs_small = live_small.category_bytes(Category::ContactSearch);
        let cs_large = live_large.category_bytes(Category::ContactSearch);
        assert_eq!(cs_small, cs_large, "{table:?}");
        // Bucket, slot and sorted id per particle, one start per bucket plus the end, and the
        // prefix sum's block sums (blocks of 128 × 8 starts).
        let factor = match table {
            TableSize::PerParticle(f) => u64::from(f),
            TableSize::Explicit(_) => unreachable!(),
        };
        let starts = factor * N as u64 + 1;
        let block_sums = starts.div_ceil(128 * 8);
        assert_eq!(cs_small, 12 * N as u64 + 4 * (starts + block_sums));
    }
}

#[test]
fn ugm_memory_grows_with_the_domain() {
    let small = cloud(1.5);
    let large = cloud(15.0);
    let ugm = |c: &Cloud| {
        let (min, max) = c.bounds();
        SearchOptions::ugm(min, max)
    };
    let (live_small, plan_small) = live_and_planned(&ugm(&small), &small);
    let (live_large, plan_large) = live_and_planned(&ugm(&large), &large);
    assert_eq!(sorted_records(&live_small), sorted_records(&plan_small));
    assert_eq!(sorted_records(&live_large), sorted_records(&plan_large));
    let cs_small = live_small.category_bytes(Category::ContactSearch);
    let cs_large = live_large.category_bytes(Category::ContactSearch);
    // Cells × (1 count + 8 slots) words, and the block sums of the prefix sum of the N + 1
    // contact counts (blocks of 128 × 8).
    let scan = (N as u64 + 1).div_ceil(128 * 8) * 4;
    let cells = |c: &Cloud| {
        let (min, max) = c.bounds();
        (0..3)
            .map(|a| {
                (dem::codegen::cell_coord(max[a], 0.1) - dem::codegen::cell_coord(min[a], 0.1) + 1)
                    as u64
            })
            .product::<u64>()
    };
    assert_eq!(cs_small, cells(&small) * 9 * 4 + scan);
    assert_eq!(cs_large, cells(&large) * 9 * 4 + scan);
    assert!(cs_large > 500 * cs_small, "{cs_large} vs {cs_small}");
}

/// A plan needs no device: the memory of a UGM too large for any device is still reported.
#[test]
fn plans_report_memory_without_a_device() {
    let options = SearchOptions::ugm([0.0; 3], [8.0, 8.0, 1.5]);
    let plan = SearchPlan::new(&options, 3_723_875, 0.0032).unwrap();
    // Cells from the exact floor of each corner: the stored 6.4 mm is slightly more than 6.4 mm, so
    // 8 m spans 1250 cells (0 ..= 1249), not 1251; 1.5 m spans 235.
    let c = 2.0 * 0.0032;
    assert_eq!(dem::codegen::cell_coord(8.0, c), 1249);
    let cells = 1250u64 * 1250 * 235;
    let report = plan.memory.report();
    let scan = (3_723_875u64 + 1).div_ceil(128 * 8) * 4;
    assert_eq!(
        report.category_bytes(Category::ContactSearch),
        cells * 9 * 4 + scan
    );
    let igm = SearchPlan::new(
        &SearchOptions::igm(HashFunction::Morton, TableSize::S1),
        3_723_875,
        0.0032,
    )
    .unwrap();
    let ratio = report.category_bytes(Category::ContactSearch) as f64
        / igm.memory.report().category_bytes(Category::ContactSearch) as f64;
    assert!(ratio > 100.0, "UGM ÷ IGM contact-search memory = {ratio}");
}

/// Builds a simulation of `scene` on a fresh device; returns its live buffers and its plan.
fn simulation_live_and_planned(
    scene: &dem::runtime::Scene,
    search: SearchOptions,
) -> (MemoryReport, MemoryReport) {
    use dem::runtime::{Simulation, SimulationOptions, SimulationPlan, TimeStepPolicy};
    let mut options = SimulationOptions::new(search, 1e-6);
    options.time_step_policy = TimeStepPolicy::Warn;
    let plan = SimulationPlan::new(scene, &options).unwrap();
    let device = Device::from_env().unwrap();
    let sim = Simulation::new(&device, scene, &options).unwrap();
    assert_eq!(sim.spec(), plan.spec());
    (sim.memory_report(), plan.memory.report())
}

#[test]
fn simulation_plan_lists_every_buffer_the_simulation_allocates() {
    use dem::runtime::{Material, Particle, Precision, Scene, Wall};
    use dem::scenarios::hopper;
    // Hopper walls (polygons), friction and rotation.
    let fill = hopper::fill_scene(0.05, 4).unwrap();
    let (min, max) = hopper::domain(false);
    // No walls, no friction, no rotation.
    let mut bare = Scene {
        materials: vec![Material::elastic(1e7, 0.3, 2500.0)],
        wall_materials: Vec::new(),
        particles: (0..27)
            .map(|i| {
                let p = [(i % 3) as f64, ((i / 3) % 3) as f64, (i / 9) as f64];
                Particle::at(p.map(|c| 0.3 * c), 0.1, 0)
            })
            .collect(),
        walls: Vec::new(),
        gravity: [0.0, 0.0, -9.81],
    };
    // A moving triangle mesh beside a plane.
    let mut meshed = fill.clone();
    meshed.walls = vec![
        Wall::plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0),
        Wall::mesh(
            vec![
                [[-1.0, -1.0, 0.1], [1.0, -1.0, 0.1], [1.0, 1.0, 0.1]],
                [[-1.0, -1.0, 0.1], [1.0, 1.0, 0.1], [-1.0, 1.0, 0.1]],
            ],
            0,
        )
        .moving([0.0, 0.0, 0.01]),
    ];
    bare.materials[0].restitution = 0.8;
    let cases = [
        (
            "hopper igm s2 f64",
            &fill,
            SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        ),
        (
            "hopper ugm f32",
            &fill,
            SearchOptions::ugm(min, max).with_precision(Precision::F32),
        ),
        (
            "bare igm s5 f32",
            &bare,
            SearchOptions::igm(HashFunction::UniversalTeschner, TableSize::S5)
                .with_precision(Precision::F32),
        ),
        (
            "mesh igm s1 f64",
            &meshed,
            SearchOptions::igm(HashFunction::Morton, TableSize::S1),
        ),
    ];
    for (name, scene, search) in cases {
        let (live, planned) = simulation_live_and_planned(scene, search);
        assert_eq!(sorted_records(&live), sorted_records(&planned), "{name}");
        assert!(live.total_bytes() > 0, "{name}");
    }
}

/// The compact lists are indexed with 32-bit words. A search of its own holds every particle's
/// capacity: a plan whose particles × contact capacity exceed them is refused, naming both, and
/// a smaller capacity admits the same particles. A simulation sizes its lists from the contacts
/// (growing them up to the same bound, where the run stops with an error naming the lists), so
/// the same 200 M particles at the default capacity of 32 plan, and only lists planned past the
/// bound are refused.
#[test]
fn list_entries_stay_within_32_bit_indices() {
    use dem::runtime::{MAX_LIST_ENTRIES, SimulationPlan};
    let mut options = SearchOptions::igm(HashFunction::Morton, TableSize::S1);
    let err = SearchPlan::new(&options, 200_000_000, 0.001).unwrap_err();
    assert!(
        matches!(&err, dem::runtime::DemError::InvalidInput { field, .. }
            if field == "particles × contact_capacity"),
        "{err}"
    );
    options.contact_capacity = 16;
    SearchPlan::new(&options, 200_000_000, 0.001).expect("16 entries each fit");

    let (scene, mut sim_options) = small_fill();
    assert_eq!(sim_options.search.contact_capacity, 32);
    let plan = SimulationPlan::for_particle_count(&scene, 200_000_000, &sim_options)
        .expect("a simulation plans its lists from the contacts");
    let listed = plan
        .memory
        .buffers
        .iter()
        .find(|b| b.name == "contact_ids")
        .map(|b| b.bytes)
        .unwrap();
    assert_eq!(listed, 4 * 1_600_000_000, "8 entries per particle planned");
    sim_options.list_entries_per_particle = 22.0;
    let err = SimulationPlan::for_particle_count(&scene, 200_000_000, &sim_options).unwrap_err();
    assert!(
        matches!(&err, dem::runtime::DemError::InvalidInput { field, value, .. }
            if field == "particles × list_entries_per_particle" && value == "4400000000"),
        "{err}"
    );
    assert!(
        err.to_string().contains(&MAX_LIST_ENTRIES.to_string()),
        "{err}"
    );
}
