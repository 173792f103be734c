//! The solver program generated for a scene contains only the physics the scene needs: snapshots
//! of four feature sets, each built and run by the OpenCL driver, with the absent code and buffers
//! checked to be absent.

mod common;

use dem::codegen::render_solver;
use dem::runtime::{
    Device, Features, HashFunction, Material, Particle, Precision, Scene, SearchOptions,
    Simulation, SimulationOptions, TableSize, Wall,
};

fn scene(friction: f64, rolling: f64, walls: bool) -> Scene {
    let grain = Material {
        friction,
        rolling_friction: rolling,
        restitution: 0.5,
        ..Material::elastic(1e7, 0.3, 2000.0)
    };
    Scene {
        materials: vec![grain],
        wall_materials: vec![grain],
        particles: vec![
            Particle::at([0.0, 0.0, 0.011], 0.01, 0),
            Particle::at([0.0199, 0.0, 0.011], 0.01, 0).with_velocity([-0.1, 0.0, 0.0]),
        ],
        walls: if walls {
            vec![
                Wall::plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0),
                Wall::polygon(
                    vec![[0.05, -1.0, 0.0], [0.05, 1.0, 0.0], [0.05, 0.0, 1.0]],
                    0,
                ),
            ]
        } else {
            Vec::new()
        },
        gravity: [0.0, 0.0, -9.81],
    }
}

fn cases() -> Vec<(&'static str, Scene, Features)> {
    let f = |friction, rotation, walls, rolling_resistance| Features {
        friction,
        rotation,
        walls,
        rolling_resistance,
        meshes: false,
        body_force: None,
        wall_motion: None,
    };
    let mut meshes = scene(0.5, 0.0, true);
    meshes.walls.push(Wall::mesh(
        vec![
            [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0]],
            [[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]],
        ],
        0,
    ));
    vec![
        (
            "frictionless",
            scene(0.0, 0.0, false),
            f(false, false, false, false),
        ),
        (
            "friction",
            scene(0.5, 0.0, false),
            f(true, true, false, false),
        ),
        (
            "frictionless_walls",
            scene(0.0, 0.0, true),
            f(false, false, true, false),
        ),
        (
            "everything",
            scene(0.5, 0.1, true),
            f(true, true, true, true),
        ),
        (
            "meshes",
            meshes,
            Features {
                meshes: true,
                ..f(true, true, true, false)
            },
        ),
    ]
}

fn options(precision: Precision) -> SimulationOptions {
    SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        1e-5,
    )
}

/// Source without comments, so that words in explanations do not count.
fn code(source: &str) -> String {
    source
        .lines()
        .map(|l| l.split("//").next().unwrap_or(""))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The feature set snapshotted whole; the others are snapshotted as what differs from it.
const REFERENCE: &str = "everything";

#[test]
fn solver_programs_have_only_the_physics_the_scene_needs() {
    let device = Device::from_env().unwrap();
    let reference = {
        let (_, scene, _) = cases()
            .into_iter()
            .find(|(n, _, _)| *n == REFERENCE)
            .expect("the reference case");
        let sim = Simulation::new(&device, &scene, &options(Precision::F64)).unwrap();
        render_solver(sim.spec()).unwrap()
    };
    // Each feature set's f64 program, which its mixed program is snapshotted against.
    let mut f64_sources: std::collections::HashMap<&str, String> = Default::default();
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        for (name, scene, features) in cases() {
            assert_eq!(scene.features(), features, "{name}");
            let mut sim = Simulation::new(&device, &scene, &options(precision)).unwrap();
            assert_eq!(sim.features(), features);
            let source = render_solver(sim.spec()).unwrap();
            if precision == Precision::Mixed {
                // What mixed mode changes: positions and wall geometry in `pos`, relative
                // vectors rounded into `real`.
                let snapshot = common::variant_diff(
                    &source,
                    &f64_sources[name],
                    &format!("generated_solver__solver@{name} (the f64 program)"),
                );
                let mut settings = insta::Settings::clone_current();
                settings.set_snapshot_suffix(format!("{name}_mixed"));
                settings.bind(|| insta::assert_snapshot!("solver", snapshot));
            }
            if precision == Precision::F64 {
                f64_sources.insert(name, source.to_string());
                let snapshot = if name == REFERENCE {
                    common::variant_snapshot(&source)
                } else {
                    common::variant_diff(
                        &source,
                        &reference,
                        &format!("generated_solver__solver@{REFERENCE}"),
                    )
                };
                let mut settings = insta::Settings::clone_current();
                settings.set_snapshot_suffix(name);
                settings.bind(|| insta::assert_snapshot!("solver", snapshot));
            }
            let body = code(&source);
            assert_eq!(
                body.contains("dem_remap_springs"),
                features.friction,
                "{name}"
            );
            assert_eq!(body.contains("springs_"), features.friction, "{name}");
            assert_eq!(
                body.contains("dem_remap_history"),
                features.friction && features.walls,
                "{name}"
            );
            assert_eq!(body.contains("omega"), features.rotation, "{name}");
            assert_eq!(body.contains("torque"), features.rotation, "{name}");
            assert_eq!(body.contains("wall"), features.walls, "{name}");
            assert_eq!(body.contains("mesh"), features.meshes, "{name}");
            assert_eq!(
                body.contains("PAIR_MU_ROLL]"),
                features.rolling_resistance,
                "{name}"
            );
            assert!(
                !body.contains("if (friction") && !body.contains("if (walls"),
                "{name}"
            );
            // The buffers follow the code.
            let report = sim.memory_report();
            assert_eq!(report.contains("springs_a"), features.friction, "{name}");
            assert_eq!(
                report.contains("wall_history"),
                features.friction && features.walls,
                "{name}"
            );
            assert_eq!(
                report.contains("omega_inv_inertia"),
                features.rotation,
                "{name}"
            );
            assert_eq!(report.contains("wall_geometry"), features.walls, "{name}");
            assert_eq!(
                report.contains("mesh_cell_items"),
                features.meshes,
                "{name}"
            );
            // The program built and runs.
            sim.run(20).unwrap();
            let s = sim.state().unwrap();
            assert!(s.positions.iter().flatten().all(|x| x.is_finite()));
            drop(sim);
        }
    }
}

/// The solver program reads the physics, not the search method: one build serves S1, S2 and S5
/// (each table size still builds its own contact search).
#[test]
fn one_solver_program_serves_every_table_size() {
    let device = Device::select(None).unwrap();
    let (_, scene, _) = cases().remove(0);
    let mut sims = Vec::new();
    for table in [TableSize::S1, TableSize::S2, TableSize::S5] {
        let options = SimulationOptions {
            search: SearchOptions::igm(HashFunction::Morton, table),
            ..options(Precision::F64)
        };
        sims.push(Simulation::new(&device, &scene, &options).unwrap());
    }
    assert_eq!(
        device.cached_programs(),
        1 + 3,
        "one solver and three searches"
    );
    // A different physics is another solver program.
    let (_, other, _) = cases().remove(1);
    sims.push(Simulation::new(&device, &other, &options(Precision::F64)).unwrap());
    assert_eq!(device.cached_programs(), 2 + 3);
}
