//! The kernels of a rebuild loop over their items (grid stride) and are launched with at most
//! `DEM_GATED_ITEMS` work items (2^18 by default), because between rebuilds they only return,
//! and every work item launched costs. Launched with one work group (the variable at 1) on a
//! thousand particles, each work item takes eight or more particles: the run must be the same,
//! bit for bit, as with a work item per particle. One test in this file, since it sets the
//! process's environment.

mod common;

use common::Rng;
use dem::runtime::{
    ContactSearch, Device, HashFunction, Positions, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize, TimeStepPolicy,
};

/// A thousand frictional spheres of 4.5 to 5.5 mm with random velocities in a 12.2 cm box of
/// six walls, without gravity.
fn scene() -> Scene {
    common::colliding_cloud(&mut Rng::new(0x6A7E), 10, 0.007 + 0.012 * 9.0 + 0.007)
}

#[test]
fn rebuild_kernels_over_few_work_items_give_the_same_run() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = scene();
    for ugm in [false, true] {
        let run = |gated: Option<&str>| {
            // SAFETY (of the test): the only test of this binary, so no other thread reads the
            // environment meanwhile.
            match gated {
                Some(v) => unsafe { std::env::set_var("DEM_GATED_ITEMS", v) },
                None => unsafe { std::env::remove_var("DEM_GATED_ITEMS") },
            }
            let search = match ugm {
                false => SearchOptions::igm(HashFunction::Morton, TableSize::S2),
                true => SearchOptions::ugm([0.0; 3], [0.13; 3]),
            };
            let mut options = SimulationOptions::new(search, 7e-5);
            options.time_step_policy = TimeStepPolicy::Warn;
            options.reorder_interval = 7;
            // Small storage: the lists grow on the way (the frozen steps run again).
            options.list_entries_per_particle = 1.0;
            options.wall_entries_per_particle = 0.05;
            let mut sim = Simulation::new(&device, &scene, &options).unwrap();
            sim.run(80).unwrap();
            let rebuilds = sim.rebuilds().unwrap();
            (
                sim.state().unwrap(),
                sim.contact_pairs().unwrap(),
                sim.forces().unwrap(),
                rebuilds,
            )
        };
        let (few, few_pairs, few_forces, rebuilds) = run(Some("1"));
        let (all, all_pairs, all_forces, _) = run(None);
        assert!(rebuilds > 10, "{rebuilds} rebuilds");
        assert!(!all_pairs.is_empty());
        assert_eq!(few.positions, all.positions, "ugm {ugm}");
        assert_eq!(few.velocities, all.velocities, "ugm {ugm}");
        assert_eq!(few.angular_velocities, all.angular_velocities, "ugm {ugm}");
        assert_eq!(few_pairs, all_pairs, "ugm {ugm}");
        assert_eq!(few_forces, all_forces, "ugm {ugm}");
    }
    // The prefix sum's block kernels loop over blocks by work group: a table of 40 000 buckets
    // (8000 particles, S5) has 40 blocks of 1024 entries, all taken by one work group.
    let mut rng = Rng::new(0x5CA7);
    let cloud = common::random_box(&mut rng, 8000, 0.004, [0.0; 3], 0.2);
    let lists = |gated: Option<&str>| {
        // SAFETY (of the test): as above.
        match gated {
            Some(v) => unsafe { std::env::set_var("DEM_GATED_ITEMS", v) },
            None => unsafe { std::env::remove_var("DEM_GATED_ITEMS") },
        }
        let options = SearchOptions::igm(HashFunction::Morton, TableSize::S5);
        let positions =
            Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
        let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
        search.run(&positions).unwrap();
        search.check().unwrap();
        (
            search.contacts().unwrap(),
            search.igm_tables().unwrap().expect("an IGM search"),
        )
    };
    let (few, few_tables) = lists(Some("1"));
    let (all, all_tables) = lists(None);
    // The order within a bucket comes from atomics: the tables' buckets and starts, and the
    // pairs, are what must agree.
    assert_eq!(few_tables.bucket_start, all_tables.bucket_start);
    assert_eq!(few_tables.particle_bucket, all_tables.particle_bucket);
    assert_eq!(few.pairs(), all.pairs());
    assert_eq!(
        common::brute_force_pairs(&cloud, dem::runtime::Precision::F64),
        all.pairs()
    );
}
