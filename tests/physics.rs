//! The contact model against closed forms: Chung & Ooi (2011) tests 1–4 (`../shared/reference/
//! verification.md`), energy and momentum of an elastic collision, and a pile coming to rest.
//! f64 with tight tolerances; f32 with the looser ones stated at each test; mixed precision (f32
//! arithmetic, f64 positions) with f64's, at the origin and 10⁶ radii from it.
//!
//! Longer than 600 lines: the cases share the impact and scene helpers at the top (a split would
//! need them in a shared module), and each names its tolerance beside its closed form.

mod common;

use common::{Rng, shifted};
use dem::runtime::probe::{self, ImpactRecord};
use dem::runtime::{
    Device, HashFunction, HertzImpact, Material, PairConstants, Particle, Precision, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, Wall,
};

const PI: f64 = std::f64::consts::PI;

/// Time steps per Hertz contact duration, as the README recommends: the elastic closed forms
/// within 0.2 % and the restitution within 0.5 % down to e = 0.2.
const STEPS_PER_CONTACT: f64 = 100.0;

fn options(dt: f64, precision: Precision) -> SimulationOptions {
    SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        dt,
    )
}

/// Runs one impact, measuring the overlap with `overlap_of(positions, radii)`.
fn record_impact(
    sim: &mut Simulation,
    overlap_of: impl Fn(&[[f64; 3]], &[f64]) -> f64,
) -> ImpactRecord {
    probe::record_impact(sim, |s| overlap_of(&s.positions, &s.radii), 200_000).unwrap()
}

/// The runs of each closed-form case (radius `r`): f64 and f32 at the origin, and mixed precision
/// at the origin and shifted by 10⁶ radii along every axis (issue 16), held to f64's tolerance.
fn runs(r: f64) -> [(Precision, [f64; 3]); 4] {
    [
        (Precision::F64, [0.0; 3]),
        (Precision::F32, [0.0; 3]),
        (Precision::Mixed, [0.0; 3]),
        (Precision::Mixed, [1e6 * r; 3]),
    ]
}

/// The tolerance of `precision`: f32's for f32, f64's otherwise.
fn tolerance(precision: Precision, f64_tolerance: f64, f32_tolerance: f64) -> f64 {
    match precision {
        Precision::F32 => f32_tolerance,
        _ => f64_tolerance,
    }
}

fn relative(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// The closed form reproduces the published δ_max, F_max and t_c within 0.2 %.
fn assert_published(closed: &HertzImpact, overlap: f64, force: f64, duration: f64) {
    assert!(
        relative(closed.max_overlap, overlap) < 2e-3,
        "{closed:?} vs {overlap}"
    );
    assert!(
        relative(closed.max_force, force) < 2e-3,
        "{closed:?} vs {force}"
    );
    assert!(
        relative(closed.duration, duration) < 2e-3,
        "{closed:?} vs {duration}"
    );
}

/// δ_max, F_max and t_c of `got` within `tolerance` (relative) of the closed form.
fn assert_matches_hertz(got: &ImpactRecord, closed: &HertzImpact, tolerance: f64, what: &str) {
    let pairs = [
        ("max overlap", got.max_overlap, closed.max_overlap),
        ("max force", got.max_force, closed.max_force),
        ("duration", got.duration, closed.duration),
    ];
    for (name, value, expected) in pairs {
        assert!(
            relative(value, expected) < tolerance,
            "{what}: {name} {value} vs {expected} ({got:?})"
        );
    }
}

fn two_sphere_scene(material: Material, radius: f64, speed: f64) -> Scene {
    let gap = radius * 1e-3;
    Scene {
        materials: vec![material],
        particles: vec![
            Particle::at([-(radius + gap), 0.0, 0.0], radius, 0).with_velocity([speed, 0.0, 0.0]),
            Particle::at([radius + gap, 0.0, 0.0], radius, 0).with_velocity([-speed, 0.0, 0.0]),
        ],
        ..Scene::default()
    }
}

fn pair_overlap(p: &[[f64; 3]], r: &[f64]) -> f64 {
    let d: f64 = (0..3)
        .map(|a| (p[1][a] - p[0][a]).powi(2))
        .sum::<f64>()
        .sqrt();
    r[0] + r[1] - d
}

/// Test 1: two identical spheres head-on at 10 m/s each (e = 1): δ_max, F_max and t_c within
/// 0.2 % of the closed form in f64 and mixed (1 % in f32), at dt = t_c / 100.
#[test]
fn chung_ooi_1_sphere_sphere() {
    let device = Device::from_env().unwrap();
    let glass = Material::elastic(48e9, 0.20, 2800.0);
    let limestone = Material::elastic(20e9, 0.25, 2500.0);
    let published = [
        (glass, 274.1e-6, 10.697e3, 40.34e-6),
        (limestone, 368.3e-6, 7.108e3, 54.20e-6),
    ];
    let r: f64 = 0.01;
    for (precision, offset) in runs(r) {
        let tolerance = tolerance(precision, 2e-3, 1e-2);
        for &(material, overlap, force, duration) in &published {
            let m = material.density * 4.0 / 3.0 * PI * r.powi(3);
            let pair = PairConstants::new(&material, &material);
            let closed = HertzImpact::new(pair.e_star, r / 2.0, m / 2.0, 20.0);
            // The closed form itself reproduces the published numbers.
            assert_published(&closed, overlap, force, duration);
            let scene = shifted(&two_sphere_scene(material, r, 10.0), offset);
            let mut sim = Simulation::new(
                &device,
                &scene,
                &options(closed.duration / STEPS_PER_CONTACT, precision),
            )
            .unwrap();
            assert!(!sim.features().friction && !sim.features().rotation && !sim.features().walls);
            let got = record_impact(&mut sim, pair_overlap);
            assert_matches_hertz(
                &got,
                &closed,
                tolerance,
                &format!("{precision:?} at {offset:?}: {got:?} vs {closed:?}"),
            );
        }
    }
}

fn wall_scene(
    sphere: Material,
    wall: Material,
    radius: f64,
    velocity: [f64; 3],
    polygon: bool,
) -> Scene {
    let gap = radius * 1e-3;
    let shape = if polygon {
        let s = 10.0 * radius;
        Wall::polygon(
            vec![[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]],
            0,
        )
    } else {
        Wall::plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0)
    };
    Scene {
        materials: vec![sphere],
        wall_materials: vec![wall],
        particles: vec![Particle::at([0.0, 0.0, radius + gap], radius, 0).with_velocity(velocity)],
        walls: vec![shape],
        ..Scene::default()
    }
}

/// The overlap of sphere 0 with the wall z = 0 of [`wall_scene`] moved by `offset`.
fn wall_overlap(offset: [f64; 3]) -> impl Fn(&[[f64; 3]], &[f64]) -> f64 {
    move |p, r| r[0] - (p[0][2] - offset[2])
}

/// Test 2: a sphere on a rigid plane (and on a rigid quad, face contact) at 0.2 m/s: within 0.2 %
/// in f64 and mixed (1 % in f32).
#[test]
fn chung_ooi_2_sphere_wall() {
    let device = Device::from_env().unwrap();
    let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
    let aluminium = Material::elastic(70e9, 0.30, 2699.0);
    let magnesium = Material::elastic(40e9, 0.35, 1800.0);
    let published = [
        (aluminium, 49.72e-6, 11.370e3, 731.7e-6),
        (magnesium, 52.12e-6, 7.233e3, 767.1e-6),
    ];
    let r: f64 = 0.1;
    for (precision, offset) in runs(r) {
        let tolerance = tolerance(precision, 2e-3, 1e-2);
        for polygon in [false, true] {
            for &(material, overlap, force, duration) in &published {
                let m = material.density * 4.0 / 3.0 * PI * r.powi(3);
                let closed =
                    HertzImpact::new(PairConstants::new(&material, &rigid).e_star, r, m, 0.2);
                assert_published(&closed, overlap, force, duration);
                let scene = wall_scene(material, rigid, r, [0.0, 0.0, -0.2], polygon);
                let mut sim = Simulation::new(
                    &device,
                    &shifted(&scene, offset),
                    &options(closed.duration / STEPS_PER_CONTACT, precision),
                )
                .unwrap();
                let got = record_impact(&mut sim, wall_overlap(offset));
                let what =
                    format!("{precision:?} at {offset:?} polygon={polygon} {got:?} vs {closed:?}");
                assert_matches_hertz(&got, &closed, tolerance, &what);
                assert!(
                    relative(got.velocity[2], 0.2) < tolerance,
                    "elastic rebound: {what}"
                );
            }
        }
    }
}

/// Test 3: realised restitution on a wall and between two spheres within 0.5 % of the input,
/// e = 0.2 … 1.0, for aluminium oxide and cast iron (f64 and mixed; 1 % in f32). The total normal force is
/// not clipped at zero.
#[test]
fn chung_ooi_3_restitution() {
    let device = Device::from_env().unwrap();
    let alumina = Material::elastic(380e9, 0.23, 4000.0);
    let cast_iron = Material::elastic(100e9, 0.25, 7000.0);
    let r: f64 = 2.5e-3;
    for (precision, offset) in runs(r) {
        let tolerance = tolerance(precision, 5e-3, 1e-2);
        for base in [alumina, cast_iron] {
            for e in [0.2, 0.4, 0.6, 0.8, 1.0] {
                let material = Material {
                    restitution: e,
                    ..base
                };
                let m = material.density * 4.0 / 3.0 * PI * r.powi(3);
                let wall = Material {
                    restitution: e,
                    ..Material::elastic(f64::INFINITY, 0.3, 1.0)
                };
                let closed =
                    HertzImpact::new(PairConstants::new(&material, &wall).e_star, r, m, 3.9);
                let scene = wall_scene(material, wall, r, [0.0, 0.0, -3.9], false);
                let mut sim = Simulation::new(
                    &device,
                    &shifted(&scene, offset),
                    &options(closed.duration / STEPS_PER_CONTACT, precision),
                )
                .unwrap();
                let got = record_impact(&mut sim, wall_overlap(offset));
                let realised = got.velocity[2] / 3.9;
                assert!(
                    (realised - e).abs() < tolerance * e,
                    "{precision:?} at {offset:?} wall e = {e}: realised {realised}"
                );

                let scene = shifted(&two_sphere_scene(material, r, 3.9 / 2.0), offset);
                let closed = HertzImpact::new(
                    PairConstants::new(&material, &material).e_star,
                    r / 2.0,
                    m / 2.0,
                    3.9,
                );
                let mut sim = Simulation::new(
                    &device,
                    &scene,
                    &options(closed.duration / STEPS_PER_CONTACT, precision),
                )
                .unwrap();
                let got = record_impact(&mut sim, pair_overlap);
                let realised = -got.velocity[0] / (3.9 / 2.0);
                assert!(
                    (realised - e).abs() < tolerance * e,
                    "{precision:?} at {offset:?} pair e = {e}: realised {realised}"
                );
            }
        }
    }
}

/// Rebound of an oblique impact on the wall: (spin about the y axis, tangential restitution).
fn oblique_rebound(
    device: &Device,
    angle_deg: f64,
    precision: Precision,
    offset: [f64; 3],
) -> (f64, f64) {
    let alumina = Material {
        friction: 0.092,
        restitution: 0.98,
        ..Material::elastic(380e9, 0.23, 4000.0)
    };
    let aluminium = Material {
        friction: 0.092,
        restitution: 0.98,
        ..Material::elastic(70e9, 0.33, 2700.0)
    };
    let r: f64 = 2.5e-3;
    let theta = angle_deg.to_radians();
    let (vt, vn) = (3.9 * theta.sin(), 3.9 * theta.cos());
    let m = alumina.density * 4.0 / 3.0 * PI * r.powi(3);
    let closed = HertzImpact::new(PairConstants::new(&alumina, &aluminium).e_star, r, m, vn);
    let scene = wall_scene(alumina, aluminium, r, [vt, 0.0, -vn], false);
    let mut sim = Simulation::new(
        &device.clone(),
        &shifted(&scene, offset),
        &options(closed.duration / STEPS_PER_CONTACT, precision),
    )
    .unwrap();
    assert!(sim.features().friction && sim.features().rotation);
    let got = record_impact(&mut sim, wall_overlap(offset));
    (got.angular_velocity[1], got.velocity[0] / vt)
}

/// Test 4: oblique impacts; in gross sliding (tan θ ≥ 3.5 μ (1+e)) the rebound spin is
/// 2.5 μ (1+e) v_n / R and the tangential restitution 1 − μ (1+e) / tan θ, within 1 % (f64, f32
/// and mixed, this one also 10⁶ radii from the origin).
#[test]
fn chung_ooi_4_oblique_gross_sliding() {
    let device = Device::from_env().unwrap();
    let (mu, e, r) = (0.092, 0.98, 2.5e-3);
    for (precision, offset) in runs(r) {
        for angle in [40.0, 50.0, 60.0, 70.0, 80.0f64] {
            let theta = angle.to_radians();
            assert!(theta.tan() >= 3.5 * mu * (1.0 + e));
            let vn = 3.9 * theta.cos();
            let spin = 2.5 * mu * (1.0 + e) * vn / r;
            let et = 1.0 - mu * (1.0 + e) / theta.tan();
            let (got_spin, got_et) = oblique_rebound(&device, angle, precision, offset);
            // The sphere moves in +x over a wall below it: friction spins it about +y.
            assert!(
                relative(got_spin, spin) < 1e-2,
                "{precision:?} at {offset:?} {angle}°: spin {got_spin} vs {spin}"
            );
            assert!(
                relative(got_et, et) < 1e-2,
                "{precision:?} at {offset:?} {angle}°: e_t {got_et} vs {et}"
            );
        }
    }
    // The published example at 50°: 456.7 rad/s and 0.847.
    let theta = 50f64.to_radians();
    assert!(relative(2.5 * mu * (1.0 + e) * 3.9 * theta.cos() / r, 456.7) < 1e-3);
    assert!(relative(1.0 - mu * (1.0 + e) / theta.tan(), 0.847) < 1e-3);
}

/// e = 1, μ = 0: kinetic energy after a collision within 1e-4, momentum conserved to round-off
/// (spheres of different sizes and speeds, off-centre).
#[test]
fn elastic_collision_conserves_energy_and_momentum() {
    let device = Device::from_env().unwrap();
    let steel = Material::elastic(200e9, 0.3, 7800.0);
    let scene = Scene {
        materials: vec![steel],
        particles: vec![
            Particle::at([0.0, 0.0, 0.0], 0.01, 0).with_velocity([3.0, 0.5, 0.0]),
            Particle::at([0.0301, 0.004, 0.001], 0.02, 0).with_velocity([-1.0, 0.0, 0.2]),
        ],
        ..Scene::default()
    };
    let m = 7800.0 * 4.0 / 3.0 * PI * 0.01f64.powi(3);
    let closed = HertzImpact::new(
        PairConstants::new(&steel, &steel).e_star,
        0.02 / 3.0,
        m * 8.0 / 9.0,
        4.0,
    );
    let mut sim = Simulation::new(
        &device,
        &scene,
        &options(closed.duration / 200.0, Precision::F64),
    )
    .unwrap();
    let e0 = sim.kinetic_energy().unwrap();
    let p0 = sim.momentum().unwrap();
    let got = record_impact(&mut sim, pair_overlap);
    assert!(got.max_overlap > 0.0);
    let e1 = sim.kinetic_energy().unwrap();
    let p1 = sim.momentum().unwrap();
    assert!(relative(e1, e0) < 1e-4, "energy {e0} -> {e1}");
    let scale = p0.iter().map(|v| v.abs()).fold(0.0, f64::max);
    for a in 0..3 {
        assert!(
            (p1[a] - p0[a]).abs() < 1e-12 * scale,
            "momentum {p0:?} -> {p1:?}"
        );
    }
}

/// The solver contracts a*b+c into fma and evaluates each pair from both sides: the two sides
/// must still be exact negations, so that a pair's forces cancel to the last bit. Pairs of
/// frictional, spinning spheres of different sizes and masses, in contact at random angles with
/// random velocities (no gravity): after every one of 60 steps the force on one is the
/// negation of the force on the other, bit for bit, in f64 and f32.
#[test]
fn pair_forces_cancel_to_the_last_bit() {
    let device = Device::from_env().unwrap();
    let mut rng = Rng::new(0x0DD5_1DE5);
    let mut unit = move || rng.unit();
    let grain = Material {
        friction: 0.5,
        restitution: 0.6,
        ..Material::elastic(5e7, 0.3, 2500.0)
    };
    let heavy = Material {
        density: 7800.0,
        ..grain
    };
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        // Mixed precision 10 km (over 10⁶ radii) from the origin: the partners' relative vectors
        // are exact negations there too.
        let far = if precision == Precision::Mixed {
            1e4
        } else {
            0.0
        };
        for case in 0..4 {
            let (r0, r1) = (0.004 + 0.004 * unit(), 0.004 + 0.004 * unit());
            let dir = [unit() - 0.5, unit() - 0.5, unit() - 0.5];
            let len = dir.iter().map(|d| d * d).sum::<f64>().sqrt();
            let gap = (r0 + r1) * (1.0 - 0.002);
            let centre = [
                far + 0.01 * unit(),
                far + 0.01 * unit(),
                far + 0.01 * unit(),
            ];
            let other = [0, 1, 2].map(|a| centre[a] + gap * dir[a] / len);
            let v = |unit: &mut dyn FnMut() -> f64| [0; 3].map(|_| unit() - 0.5);
            let mut a = Particle::at(centre, r0, 0).with_velocity(v(&mut unit));
            let mut b = Particle::at(other, r1, 1).with_velocity(v(&mut unit));
            a.angular_velocity = v(&mut unit).map(|w| 200.0 * w);
            b.angular_velocity = v(&mut unit).map(|w| 200.0 * w);
            let scene = Scene {
                materials: vec![grain, heavy],
                particles: vec![a, b],
                gravity: [0.0; 3],
                ..Scene::default()
            };
            let mut sim = Simulation::new(&device, &scene, &options(2e-7, precision)).unwrap();
            let mut touching = 0;
            for step in 0..60 {
                sim.step().unwrap();
                let f = sim.forces().unwrap();
                if f[0] != [0.0; 3] {
                    touching += 1;
                }
                assert_eq!(
                    f[0].map(|x| -x),
                    f[1],
                    "{precision:?}, case {case}, step {step}: the pair's forces do not cancel"
                );
            }
            assert!(
                touching > 10,
                "{precision:?}, case {case}: in contact {touching} steps"
            );
        }
    }
}

/// 125 frictional spheres poured into a box of five planes come to rest, all inside.
#[test]
fn pile_in_a_box_comes_to_rest() {
    let device = Device::from_env().unwrap();
    let grain = Material {
        friction: 0.5,
        restitution: 0.3,
        ..Material::elastic(5e6, 0.3, 2500.0)
    };
    let wall = Material {
        friction: 0.5,
        restitution: 0.3,
        ..Material::elastic(5e7, 0.3, 1.0)
    };
    let r = 0.005;
    let half = 0.04;
    let mut particles = Vec::new();
    for i in 0..5 {
        for j in 0..5 {
            for k in 0..5 {
                let jitter = 1e-4 * ((i * 7 + j * 3 + k) % 5) as f64;
                particles.push(Particle::at(
                    [
                        -0.024 + 0.012 * i as f64 + jitter,
                        -0.024 + 0.012 * j as f64,
                        0.01 + 0.012 * k as f64,
                    ],
                    r,
                    0,
                ));
            }
        }
    }
    let walls = vec![
        Wall::plane([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0),
        Wall::plane([-half, 0.0, 0.0], [1.0, 0.0, 0.0], 0),
        Wall::plane([half, 0.0, 0.0], [-1.0, 0.0, 0.0], 0),
        Wall::plane([0.0, -half, 0.0], [0.0, 1.0, 0.0], 0),
        Wall::plane([0.0, half, 0.0], [0.0, -1.0, 0.0], 0),
    ];
    let scene = Scene {
        materials: vec![grain],
        wall_materials: vec![wall],
        particles,
        walls,
        gravity: [0.0, 0.0, -9.81],
    };
    let m = scene.particles[0].mass(2500.0);
    let potential: f64 = scene
        .particles
        .iter()
        .map(|p| m * 9.81 * (p.position[2] - r))
        .sum();
    let mut options = options(1e-4, Precision::F64);
    options.impact_speed = Some(1.0);
    let mut sim = Simulation::new(&device, &scene, &options).unwrap();
    assert!(sim.time_step().rayleigh_fraction() < 0.4);
    let mut peak: f64 = 0.0;
    for _ in 0..20 {
        sim.run(500).unwrap();
        peak = peak.max(sim.kinetic_energy().unwrap());
    }
    let ke = sim.kinetic_energy().unwrap();
    assert!(
        peak > 0.1 * potential,
        "the pile fell: peak kinetic energy {peak} J of {potential} J"
    );
    assert!(
        ke < 1e-6 * potential,
        "at rest after {} s: kinetic energy {ke} J",
        sim.time()
    );
    let s = sim.state().unwrap();
    for (i, p) in s.positions.iter().enumerate() {
        assert!(
            p[2] > 0.0 && p[0].abs() < half && p[1].abs() < half,
            "particle {i} outside: {p:?}"
        );
        // Overlap with the floor stays a small fraction of the radius.
        assert!(p[2] > 0.95 * r, "particle {i} sank into the floor: {p:?}");
    }
}

/// A flat square mesh of `n × n` squares (two triangles each) of side `side`, at z = 0.
fn flat_mesh(n: usize, side: f64) -> Vec<[[f64; 3]; 3]> {
    let h = side / n as f64;
    let p = |a: usize, b: usize| [a as f64 * h - side / 2.0, b as f64 * h - side / 2.0, 0.0];
    let mut t = Vec::new();
    for i in 0..n {
        for j in 0..n {
            t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
            t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
        }
    }
    t
}

/// Test 2 on a rigid triangle mesh of 800 triangles: landing inside a triangle, on an edge shared
/// by two triangles and on a vertex shared by six gives the plane's closed form (one contact, not
/// one per triangle), within 0.2 % in f64.
#[test]
fn sphere_on_a_mesh_counts_shared_edges_and_vertices_once() {
    let device = Device::from_env().unwrap();
    let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
    let aluminium = Material::elastic(70e9, 0.30, 2699.0);
    let r: f64 = 0.1;
    let m = aluminium.density * 4.0 / 3.0 * PI * r.powi(3);
    let closed = HertzImpact::new(PairConstants::new(&aluminium, &rigid).e_star, r, m, 0.2);
    let mesh = flat_mesh(20, 2.0); // squares of 0.1 m; vertices at multiples of 0.1
    for (what, x, y) in [
        ("face", 0.07, 0.02),
        ("edge", 0.05, 0.05),
        ("vertex", 0.0, 0.0),
    ] {
        let scene = Scene {
            materials: vec![aluminium],
            wall_materials: vec![rigid],
            particles: vec![Particle::at([x, y, r * 1.001], r, 0).with_velocity([0.0, 0.0, -0.2])],
            walls: vec![Wall::mesh(mesh.clone(), 0)],
            ..Scene::default()
        };
        let mut sim = Simulation::new(
            &device,
            &scene,
            &options(closed.duration / STEPS_PER_CONTACT, Precision::F64),
        )
        .unwrap();
        assert!(sim.features().meshes);
        let got = record_impact(&mut sim, wall_overlap([0.0; 3]));
        let how = format!("{what}: {got:?} vs {closed:?}");
        assert_matches_hertz(&got, &closed, 2e-3, &how);
        assert!(relative(got.velocity[2], 0.2) < 2e-3, "{how}");
    }
}

/// Edge and vertex contact of a bounded polygon: a sphere moving in the polygon's plane onto its
/// corner, and onto one of its edges, rebounds as from a plane (Hertz with R* = R), within 0.2 %.
#[test]
fn polygon_edges_and_vertices_are_contacts() {
    let device = Device::from_env().unwrap();
    let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
    let aluminium = Material::elastic(70e9, 0.30, 2699.0);
    let r: f64 = 0.1;
    let m = aluminium.density * 4.0 / 3.0 * PI * r.powi(3);
    let closed = HertzImpact::new(PairConstants::new(&aluminium, &rigid).e_star, r, m, 0.2);
    let s = 0.2 / 2f64.sqrt(); // 0.2 m/s along the diagonal
    let cases = [
        ("vertex", [-r * 1.001 / 2f64.sqrt(); 2], [s, s]),
        ("edge", [0.5, -r * 1.001], [0.0, 0.2]),
    ];
    for (what, [x, y], [vx, vy]) in cases {
        let scene = Scene {
            materials: vec![aluminium],
            wall_materials: vec![rigid],
            particles: vec![Particle::at([x, y, 0.0], r, 0).with_velocity([vx, vy, 0.0])],
            walls: vec![Wall::polygon(
                vec![
                    [0.0, 0.0, 0.0],
                    [1.0, 0.0, 0.0],
                    [1.0, 1.0, 0.0],
                    [0.0, 1.0, 0.0],
                ],
                0,
            )],
            ..Scene::default()
        };
        let corner_overlap = move |p: &[[f64; 3]], radius: &[f64]| {
            let q = if what == "vertex" {
                [0.0, 0.0]
            } else {
                [p[0][0], 0.0]
            };
            radius[0]
                - ((p[0][0] - q[0]).powi(2) + (p[0][1] - q[1]).powi(2) + p[0][2].powi(2)).sqrt()
        };
        let mut sim = Simulation::new(
            &device,
            &scene,
            &options(closed.duration / STEPS_PER_CONTACT, Precision::F64),
        )
        .unwrap();
        let got = record_impact(&mut sim, corner_overlap);
        let how = format!("{what}: {got:?} vs {closed:?}");
        assert_matches_hertz(&got, &closed, 2e-3, &how);
        // Elastic rebound straight back.
        for (v, v_in) in [(got.velocity[0], vx), (got.velocity[1], vy)] {
            assert!((v + v_in).abs() < 2e-3 * 0.2, "{how}");
        }
    }
}

/// A plane moving at 0.3 m/s hits a resting sphere (e = 1): the sphere leaves at twice the wall's
/// speed, as from an infinitely heavy wall.
#[test]
fn a_moving_wall_pushes_with_its_velocity() {
    let device = Device::from_env().unwrap();
    let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
    let steel = Material::elastic(200e9, 0.3, 7800.0);
    let r: f64 = 0.01;
    let m = steel.density * 4.0 / 3.0 * PI * r.powi(3);
    let closed = HertzImpact::new(PairConstants::new(&steel, &rigid).e_star, r, m, 0.3);
    let scene = Scene {
        materials: vec![steel],
        wall_materials: vec![rigid],
        particles: vec![Particle::at([0.0, 0.0, r * 1.01], r, 0)],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0).moving([0.0, 0.0, 0.3])],
        ..Scene::default()
    };
    let mut sim = Simulation::new(
        &device,
        &scene,
        &options(closed.duration / STEPS_PER_CONTACT, Precision::F64),
    )
    .unwrap();
    // The gap closes after 1e-4 m / 0.3 m/s = 3.3e-4 s (about 2400 steps); the contact lasts 500.
    sim.run(4000).unwrap();
    let offset = sim.wall_offsets().unwrap()[0][2];
    assert!((offset - 0.3 * sim.time()).abs() < 1e-12, "{offset}");
    let s = sim.state().unwrap();
    assert!(s.positions[0][2] - r > offset, "separated");
    assert!(
        relative(s.velocities[0][2], 0.6) < 2e-3,
        "sphere speed {}",
        s.velocities[0][2]
    );
}

/// Too large a time step is refused with the numbers; with the warning policy the run is built.
#[test]
fn time_step_check_refuses_or_warns() {
    let device = Device::from_env().unwrap();
    let glass = Material::elastic(48e9, 0.20, 2800.0);
    let scene = two_sphere_scene(glass, 0.01, 10.0);
    let mut o = options(5e-6, Precision::F64); // ~39 % of the Rayleigh time, 8 steps per contact
    match Simulation::new(&device, &scene, &o) {
        Err(dem::runtime::DemError::TimeStep { problem, report }) => {
            assert!(problem.contains("steps per Hertz contact"), "{problem}");
            assert!(report.steps_per_contact() < 10.0 && report.rayleigh_fraction() < 0.4);
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    o.dt = 2e-5; // above the Rayleigh limit
    match Simulation::new(&device, &scene, &o) {
        Err(dem::runtime::DemError::TimeStep { problem, .. }) => {
            assert!(problem.contains("% of the Rayleigh time"), "{problem}")
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    o.time_step_policy = dem::runtime::TimeStepPolicy::Warn;
    assert!(Simulation::new(&device, &scene, &o).is_ok());
}

/// Rolling resistance: a sphere rolling on a plane slows at μ_r g / 1.4 (constant torque
/// μ_r R F_n on a rolling sphere: a = μ_r R m g / (R (m + I/R²))), within 3 %.
#[test]
fn rolling_resistance_slows_a_rolling_sphere() {
    let device = Device::from_env().unwrap();
    let mu_r = 0.05;
    let ball = Material {
        friction: 0.8,
        rolling_friction: mu_r,
        restitution: 0.5,
        ..Material::elastic(1e8, 0.3, 2000.0)
    };
    let r: f64 = 0.01;
    let (g, v0) = (9.81, 0.5);
    let m = ball.density * 4.0 / 3.0 * PI * r.powi(3);
    // Resting overlap m g = 4/3 E* √R δ^{3/2}.
    let e_star = PairConstants::new(&ball, &ball).e_star;
    let delta = (m * g / (4.0 / 3.0 * e_star * r.sqrt())).powf(2.0 / 3.0);
    let scene = Scene {
        materials: vec![ball],
        wall_materials: vec![ball],
        particles: vec![Particle {
            position: [0.0, 0.0, r - delta],
            velocity: [v0, 0.0, 0.0],
            angular_velocity: [0.0, v0 / r, 0.0],
            radius: r,
            material: 0,
        }],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        gravity: [0.0, 0.0, -g],
    };
    let mut o = options(1e-5, Precision::F64);
    o.impact_speed = Some(0.05);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    assert!(sim.features().rolling_resistance);
    sim.run(4000).unwrap(); // 0.04 s
    let s = sim.state().unwrap();
    let expected = v0 - mu_r * g / 1.4 * sim.time();
    let v = s.velocities[0][0];
    assert!(
        relative(v0 - v, v0 - expected) < 3e-2,
        "speed {v}, expected {expected}"
    );
    // Still rolling, not sliding.
    assert!(relative(s.angular_velocities[0][1] * r, v) < 1e-2);
}

/// Forces at time 0 of one resting sphere (no gravity, e = 1) against `walls`, in `precision`,
/// and its wall contacts as `contact_counts` reports them.
fn static_force(
    device: &Device,
    walls: Vec<Wall>,
    centre: [f64; 3],
    r: f64,
    precision: Precision,
) -> ([f64; 3], u64) {
    let ball = Material::elastic(1e8, 0.3, 2000.0);
    let scene = Scene {
        materials: vec![ball],
        wall_materials: vec![Material::elastic(f64::INFINITY, 0.3, 1.0)],
        particles: vec![Particle::at(centre, r, 0)],
        walls,
        ..Scene::default()
    };
    let mut o = options(1e-7, precision);
    o.impact_speed = Some(0.01);
    // The sphere is placed pressed into the walls on purpose (up to 6 % of its radius).
    o.max_initial_overlap = 0.1;
    // One force evaluation, no dynamics: the seam test below goes to 500 radii from the origin
    // in f32, at the limit that runs accept.
    o.max_coordinate_over_radius = Some(1e3);
    let sim = Simulation::new(device, &scene, &o).unwrap();
    (
        sim.forces().unwrap()[0],
        sim.contact_counts().unwrap().wall_contacts,
    )
}

/// Hertz force on a sphere of radius `r` pressed `delta` into a rigid wall.
fn hertz(r: f64, delta: f64) -> f64 {
    let e_star = 1e8 / (1.0 - 0.09);
    4.0 / 3.0 * e_star * r.sqrt() * delta.powf(1.5)
}

/// A step of height h on a floor (x ≥ 0 raised): a sphere touching the floor and the step's
/// convex edge feels both; a sphere over the seam of a flat floor feels one face. The same for a
/// mesh and for separate polygons, in f64 and f32; `contact_counts` reports the contacts the
/// forces count (two at the step, one over the seam), not the elements touched.
#[test]
fn shared_edges_count_once_and_convex_edges_count() {
    let device = Device::from_env().unwrap();
    let (r, h) = (0.01, 0.005);
    let quad = |v: [[f64; 3]; 4]| v.to_vec();
    let floor = quad([
        [-0.05, -0.05, 0.0],
        [0.0, -0.05, 0.0],
        [0.0, 0.05, 0.0],
        [-0.05, 0.05, 0.0],
    ]);
    let face = quad([
        [0.0, -0.05, 0.0],
        [0.0, -0.05, h],
        [0.0, 0.05, h],
        [0.0, 0.05, 0.0],
    ]);
    let top = quad([
        [0.0, -0.05, h],
        [0.05, -0.05, h],
        [0.05, 0.05, h],
        [0.0, 0.05, h],
    ]);
    let triangles = |q: &Vec<[f64; 3]>| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]];
    let mesh: Vec<[[f64; 3]; 3]> = [&floor, &face, &top]
        .iter()
        .flat_map(|q| triangles(q))
        .collect();
    let polygons: Vec<Wall> = [&floor, &face, &top]
        .iter()
        .map(|q| Wall::polygon((*q).clone(), 0))
        .collect();
    // Touching the floor (0.1 mm) and the step's top edge at (0, 1 mm, h).
    let centre = [-0.008, 0.001, r - 1e-4];
    let edge = [0.0 - centre[0], 0.0, h - centre[2]];
    let dist = (edge[0] * edge[0] + edge[2] * edge[2]).sqrt();
    let f_edge = hertz(r, r - dist);
    let expected = [
        -f_edge * edge[0] / dist,
        0.0,
        hertz(r, 1e-4) - f_edge * edge[2] / dist,
    ];
    for precision in [Precision::F64, Precision::F32] {
        let tolerance = if precision == Precision::F64 {
            1e-6
        } else {
            2e-3
        };
        for (what, walls) in [
            ("mesh", vec![Wall::mesh(mesh.clone(), 0)]),
            ("polygons", polygons.clone()),
        ] {
            let (f, contacts) = static_force(&device, walls, centre, r, precision);
            assert_eq!(contacts, 2, "{what} {precision:?}: floor and edge");
            for a in [0, 2] {
                assert!(
                    (f[a] - expected[a]).abs() < tolerance * expected[2].abs(),
                    "{what} {precision:?}: {f:?} vs {expected:?}"
                );
            }
        }
        // The seam between two coplanar quads, far from the origin in f32.
        let o = [5.0, 3.0, 1.0];
        let shifted =
            |q: [[f64; 3]; 4]| q.map(|v| [v[0] + o[0], v[1] + o[1], v[2] + o[2]]).to_vec();
        let left = shifted([
            [-0.05, -0.05, 0.0],
            [0.0, -0.05, 0.0],
            [0.0, 0.05, 0.0],
            [-0.05, 0.05, 0.0],
        ]);
        let right = shifted([
            [0.0, -0.05, 0.0],
            [0.05, -0.05, 0.0],
            [0.05, 0.05, 0.0],
            [0.0, 0.05, 0.0],
        ]);
        let seam_mesh: Vec<[[f64; 3]; 3]> =
            [&left, &right].iter().flat_map(|q| triangles(q)).collect();
        for (what, walls) in [
            (
                "seam polygons",
                vec![
                    Wall::polygon(left.clone(), 0),
                    Wall::polygon(right.clone(), 0),
                ],
            ),
            ("seam mesh", vec![Wall::mesh(seam_mesh, 0)]),
        ] {
            for x in [0.0, 1e-3, -2e-4] {
                let (f, contacts) = static_force(
                    &device,
                    walls.clone(),
                    [o[0] + x, o[1] + 0.002, o[2] + r - 1e-4],
                    r,
                    precision,
                );
                assert_eq!(contacts, 1, "{what} {precision:?} at {x}: one face");
                let tolerance = if precision == Precision::F64 {
                    1e-6
                } else {
                    5e-2
                };
                assert!(
                    (f[2] / hertz(r, 1e-4) - 1.0).abs() < tolerance,
                    "{what} {precision:?} at {x}: {f:?}"
                );
            }
        }
    }
}

/// Forces at time 0 do not move the tangential springs: a sphere sliding on a frictional plane
/// (e = 1) has no tangential force before its first step.
#[test]
fn no_spring_increment_at_time_zero() {
    let device = Device::from_env().unwrap();
    let ball = Material {
        friction: 0.5,
        ..Material::elastic(1e8, 0.3, 2000.0)
    };
    let scene = Scene {
        materials: vec![ball],
        wall_materials: vec![ball],
        particles: vec![
            Particle::at([0.0, 0.0, 0.01 - 1e-5], 0.01, 0).with_velocity([0.01, 0.0, 0.0]),
        ],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        ..Scene::default()
    };
    let mut o = options(1e-6, Precision::F64);
    o.impact_speed = Some(0.01);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    assert!(sim.features().friction);
    let f0 = sim.forces().unwrap()[0];
    assert!(f0[2] > 0.0);
    assert_eq!(f0[0], 0.0, "{f0:?}");
    sim.step().unwrap();
    assert!(
        sim.forces().unwrap()[0][0] < 0.0,
        "friction opposes the sliding after a step"
    );
}

/// An overflow in the middle of a run is reported by the run, even when the last step has none.
#[test]
fn overflows_between_checks_are_reported() {
    let device = Device::from_env().unwrap();
    let soft = Material::elastic(1e6, 0.3, 1000.0);
    let r = 0.01;
    // A sphere shooting between two resting ones touches both at once for a moment.
    let scene = Scene {
        materials: vec![soft],
        particles: vec![
            Particle::at([-0.05, 0.0, 0.0], r, 0).with_velocity([1.0, 0.0, 0.0]),
            Particle::at([0.0, 0.019, 0.0], r, 0),
            Particle::at([0.0, -0.019, 0.0], r, 0),
        ],
        ..Scene::default()
    };
    let mut o = options(2e-6, Precision::F64);
    o.search.contact_capacity = 1;
    o.impact_speed = Some(1.0);
    o.time_step_policy = dem::runtime::TimeStepPolicy::Warn;
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    // 0.1 s: the shooter passes at t ≈ 0.05 s and is far away at the end.
    match sim.run(50_000) {
        Err(dem::runtime::DemError::ContactOverflow {
            particle,
            count,
            capacity,
        }) => {
            assert_eq!((particle, count, capacity), (0, 2, 1));
        }
        other => panic!("expected an overflow, got {other:?}"),
    }
    let s = sim.state().unwrap();
    assert!(
        s.positions[0][0] > 0.03,
        "the shooter went on: {:?}",
        s.positions[0]
    );
    // The guards were read: the next steps start clean.
    sim.run(10).unwrap();
}

/// A time step far too large (accepted with the warning policy): the spheres pass into each
/// other, and the run stops with a typed error naming the particle, the step and the overlap,
/// instead of going on with nonsense.
#[test]
fn instability_is_detected_and_named() {
    let device = Device::from_env().unwrap();
    let glass = Material::elastic(48e9, 0.20, 2800.0);
    let scene = two_sphere_scene(glass, 0.01, 10.0);
    let mut o = options(1e-3, Precision::F64); // 80 × the Rayleigh time: a radius per step
    o.time_step_policy = dem::runtime::TimeStepPolicy::Warn;
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    match sim.run(20) {
        Err(dem::runtime::DemError::Unstable {
            particle,
            step,
            quantity,
        }) => {
            assert_eq!(particle, 0);
            assert!((1..=20).contains(&step), "{step}");
            assert!(quantity.contains("overlap"), "{quantity}");
        }
        other => panic!("expected an instability, got {other:?}"),
    }
    // A stable run of the same scene is not flagged.
    let o = options(4e-8, Precision::F64);
    let mut sim = Simulation::new(&device, &scene, &o).unwrap();
    sim.run(2000).unwrap();
}
