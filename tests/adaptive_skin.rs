//! An adaptive skin (`SimulationOptions::adaptive_skin`) widens the skin in a fast flow, so that
//! the lists are rebuilt less often, and narrows it again when the flow slows down; the run
//! stays the fixed skin's run bit for bit, and the contacts the forces see stay brute force's in
//! every step, across the changes of the skin.

mod common;

use common::{Rng, brute_force_pairs};
use dem::runtime::{
    AdaptiveSkin, DemError, Device, HashFunction, Material, Particle, ParticleOverwrite, Precision,
    Scene, SearchOptions, Simulation, SimulationOptions, TableSize, TimeStepPolicy,
};

/// 343 spheres of radius 4.5 to 5.5 mm in a 9 cm box with walls, moving at up to 1.5 m/s in
/// random directions (0.1 mm per step of 70 µs against the default skin's trigger of 0.44 mm).
fn cloud() -> Scene {
    common::colliding_cloud(&mut Rng::new(0xADA9_71FE), 7, 0.09)
}

fn options(precision: Precision, adaptive: Option<AdaptiveSkin>) -> SimulationOptions {
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    options_with(search, precision, adaptive)
}

fn options_with(
    search: SearchOptions,
    precision: Precision,
    adaptive: Option<AdaptiveSkin>,
) -> SimulationOptions {
    let mut options = SimulationOptions::new(search.with_precision(precision), 7e-5);
    // A renumbering into cell order every 100 steps: in the same order with either skin.
    options.reorder_interval = 100;
    options.time_step_policy = TimeStepPolicy::Warn;
    options.adaptive_skin = adaptive;
    options
}

/// Four times the default skin at most.
fn up_to_four_times(scene: &Scene) -> AdaptiveSkin {
    AdaptiveSkin::up_to(4.0 * scene.default_skin())
}

#[test]
fn an_adaptive_skin_widens_in_a_fast_flow_and_changes_nothing() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = cloud();
    let start = scene.default_skin();
    let igm = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    let ugm = SearchOptions::ugm([0.0; 3], [0.09; 3]);
    for (search, precision) in [
        (igm, Precision::F64),
        (igm, Precision::Mixed),
        (ugm, Precision::F64),
    ] {
        let fixed_options = options_with(search, precision, None);
        let mut fixed = Simulation::new(&device, &scene, &fixed_options).unwrap();
        let adaptive_options = options_with(search, precision, Some(up_to_four_times(&scene)));
        let mut adaptive = Simulation::new(&device, &scene, &adaptive_options).unwrap();
        let mut widest: f64 = 0.0;
        let mut halfway = (0, 0);
        let (mut changes, mut changed) = (0, None);
        for step in 0..240 {
            if step == 120 {
                halfway = (fixed.rebuilds().unwrap(), adaptive.rebuilds().unwrap());
            }
            fixed.step().unwrap();
            adaptive.step().unwrap();
            if step == 0 {
                // The same skin to begin with: the same lists.
                assert_eq!(
                    adaptive.listed_pairs().unwrap(),
                    fixed.listed_pairs().unwrap()
                );
            }
            if let Some(before) = changed.take() {
                // Lists built with a thinner skin do not stand for the wider one's trigger: the
                // step after a change rebuilds them.
                assert!(
                    adaptive.rebuilds().unwrap() > before,
                    "step {step}: no rebuild"
                );
            }
            // The skin is reconsidered at every check (after 40 steps of a window).
            let skin = adaptive.skin();
            adaptive.check().unwrap();
            if adaptive.skin() != skin {
                changes += 1;
                changed = Some(adaptive.rebuilds().unwrap());
            }
            widest = widest.max(adaptive.skin());
            let state = adaptive.state().unwrap();
            let expected = brute_force_pairs(
                &common::Cloud {
                    centres: state.positions.clone(),
                    radii: state.radii.clone(),
                },
                precision,
            );
            assert_eq!(
                adaptive.contact_pairs().unwrap(),
                expected,
                "{precision:?}, step {step}: the forces' contacts are not brute force's"
            );
            if step % 40 == 39 {
                let got = fixed.state().unwrap();
                assert_eq!(got.positions, state.positions, "{precision:?}, step {step}");
                assert_eq!(
                    got.velocities, state.velocities,
                    "{precision:?}, step {step}"
                );
                assert_eq!(
                    got.angular_velocities, state.angular_velocities,
                    "{precision:?}, step {step}"
                );
            }
        }
        fixed.check().unwrap();
        let (rebuilt_fixed, rebuilt_adaptive) = (
            fixed.rebuilds().unwrap() - halfway.0,
            adaptive.rebuilds().unwrap() - halfway.1,
        );
        // Over the last 120 steps the fixed skin rebuilds every few steps; the widened one
        // stands at least twice as long, and never past the largest skin.
        assert!(
            rebuilt_fixed > 20 && 2 * rebuilt_adaptive < rebuilt_fixed,
            "{precision:?}: {rebuilt_adaptive} rebuilds adaptive, {rebuilt_fixed} fixed, \
             in steps 120 to 240"
        );
        assert!(
            widest > 1.9 * start && widest <= 4.0 * start,
            "{precision:?}: the skin reached {widest} m from {start} m"
        );
        assert_eq!(fixed.skin(), start);
        assert!(changes > 0);
        // More pairs are listed than the fixed skin lists.
        assert!(adaptive.listed_pairs().unwrap().len() > fixed.listed_pairs().unwrap().len());
    }
}

/// 64 spheres of radius 5 mm 20 mm apart, all moving at the same 2.4 m/s without gravity or
/// walls: no contacts, and every particle moves 0.17 mm per step.
fn drifting_lattice() -> Scene {
    let particles = (0..64)
        .map(|k| {
            let c = [k % 4, (k / 4) % 4, k / 16].map(|i| 0.02 * i as f64);
            Particle::at(c, 0.005, 0).with_velocity([2.0, 1.2, 0.6])
        })
        .collect();
    Scene {
        materials: vec![Material::elastic(1e7, 0.3, 2500.0)],
        wall_materials: Vec::new(),
        particles,
        walls: Vec::new(),
        gravity: [0.0; 3],
    }
}

#[test]
fn an_adaptive_skin_narrows_again_when_the_flow_slows_down() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = drifting_lattice();
    let start = scene.default_skin();
    let mut options = options(Precision::F64, Some(up_to_four_times(&scene)));
    // No renumbering (each rebuilds the lists).
    options.reorder_interval = 0;
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    // The default skin's trigger (0.49 mm) passes every 3 steps: widened at the first check.
    sim.run(50).unwrap();
    let wide = sim.skin();
    assert!(wide > 1.5 * start, "{wide} m from {start} m");
    sim.run(100).unwrap();
    let rebuilt = sim.rebuilds().unwrap();
    // Every particle a hundred times slower: the lists stand for hundreds of steps.
    let ids: Vec<usize> = (0..sim.particle_count()).collect();
    let slow: Vec<ParticleOverwrite> = sim
        .particle_overwrites(&ids)
        .unwrap()
        .into_iter()
        .map(|o| ParticleOverwrite {
            velocity: o.velocity.map(|v| 0.01 * v),
            ..o
        })
        .collect();
    sim.overwrite_particles(&ids, &slow).unwrap();
    for _ in 0..4 {
        sim.run(50).unwrap();
    }
    assert_eq!(sim.skin(), start, "narrowed from {wide} m");
    // Each narrowing rebuilt the lists once; nothing else did.
    assert!(sim.rebuilds().unwrap() - rebuilt <= 3);
}

#[test]
fn a_run_restored_with_an_adaptive_skin_continues_bit_for_bit() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = cloud();
    let options = options(Precision::F64, Some(up_to_four_times(&scene)));
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    sim.run(100).unwrap();
    let checkpoint = sim.checkpoint().unwrap();
    sim.run(100).unwrap();
    let mut restored = Simulation::from_checkpoint(&device, &checkpoint, &options).unwrap();
    // The restored run starts again from the starting skin and widens it again.
    assert_eq!(restored.skin(), scene.default_skin());
    restored.run(100).unwrap();
    assert!(restored.skin() > scene.default_skin());
    let (a, b) = (sim.state().unwrap(), restored.state().unwrap());
    assert_eq!(a.positions, b.positions);
    assert_eq!(a.velocities, b.velocities);
    assert_eq!(a.angular_velocities, b.angular_velocities);
}

#[test]
fn bad_adaptive_skins_are_refused_naming_the_field() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = cloud();
    let refused = |options: SimulationOptions| match Simulation::new(&device, &scene, &options) {
        Err(DemError::InvalidInput { field, .. }) => field.to_string(),
        other => panic!("expected InvalidInput, got {other:?}"),
    };
    let start = scene.default_skin();
    let narrower = options(Precision::F64, Some(AdaptiveSkin::up_to(0.5 * start)));
    assert_eq!(refused(narrower), "adaptive_skin.max_skin");
    let infinite = options(Precision::F64, Some(AdaptiveSkin::up_to(f64::INFINITY)));
    assert_eq!(refused(infinite), "adaptive_skin.max_skin");
    let mut no_skin = options(Precision::F64, Some(AdaptiveSkin::up_to(start)));
    no_skin.search.skin = Some(0.0);
    assert_eq!(refused(no_skin), "adaptive_skin.max_skin");
    let never = AdaptiveSkin {
        target_interval: 0,
        ..AdaptiveSkin::up_to(2.0 * start)
    };
    assert_eq!(
        refused(options(Precision::F64, Some(never))),
        "adaptive_skin.target_interval"
    );
}

#[test]
fn an_adaptive_skin_leaves_room_in_the_contact_capacity() {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let scene = cloud();
    let start = scene.default_skin();
    // Aiming for 40 steps between rebuilds: wider than the cloud's flow needs at 10.
    let rule = AdaptiveSkin {
        target_interval: 40,
        ..AdaptiveSkin::up_to(12.0 * start)
    };
    let mut options = options(Precision::F64, Some(rule));
    // A capacity the widest skin's lists would overflow: 26 partners within 2 r + 12 skins on
    // the cloud's 12 mm lattice, and as many in the gas it turns into.
    options.search.contact_capacity = 16;
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    let mut widest: f64 = 0.0;
    for step in 0..480 {
        sim.step().unwrap();
        sim.check()
            .unwrap_or_else(|e| panic!("step {step}, skin {} m: {e}", sim.skin()));
        widest = widest.max(sim.skin());
        let starts = sim.listed_pairs().unwrap();
        let mut per_particle = vec![0u32; sim.particle_count()];
        for (i, j) in starts {
            per_particle[i as usize] += 1;
            per_particle[j as usize] += 1;
        }
        let most = per_particle.into_iter().max().unwrap_or(0);
        assert!(
            most <= 16,
            "step {step}: {most} partners listed at {} m",
            sim.skin()
        );
    }
    // The flow wants a wider skin than the starting one, and the capacity stops it well short
    // of the largest (without the room it reaches 10 skins, and 20 partners at step 320).
    assert!(
        widest > 2.0 * start,
        "the skin reached {widest} m from {start} m"
    );
    assert!(
        widest < 8.0 * start,
        "the skin reached {widest} m from {start} m"
    );
}
