//! A sphere sliding on a plane until it rolls, and spheres on an incline (rolling without slip,
//! and sliding), against the rigid-body closed forms, in f64, f32 and mixed precision; mixed also
//! 10⁶ radii from the origin (issue 16), held to f64's tolerance.
//!
//! The closed forms (uniform sphere, I = 2/5 m r², Coulomb friction μ):
//! - sliding at v₀ without spin: the friction μ m g slows it and spins it up until v = ω r at
//!   t* = 2 v₀ / (7 μ g); then it rolls at 5/7 v₀;
//! - on an incline of angle θ from rest: where tan θ < 7/2 μ it rolls without slipping at
//!   a = 5/7 g sin θ; beyond, it slides at a = g (sin θ − μ cos θ) with the spin growing at
//!   5/2 μ g cos θ / r.
//!
//! The contact is a Hertz–Mindlin spring: the sphere settles into its overlap in the first
//! milliseconds (e = 0.5) and the tangential spring takes a few of its periods to carry the
//! rolling's friction force, so the accelerations are measured between two times after that.

mod common;

use common::shifted;
use dem::runtime::{
    Device, HashFunction, Material, Particle, ParticleStates, Precision, Scene, SearchOptions,
    Simulation, SimulationOptions, TableSize, Wall, rayleigh_time,
};

const G: f64 = 9.81;
const RADIUS: f64 = 0.02;

/// A soft grain (E = 10 MPa) so that a run of 0.3 s takes about 1500 steps.
fn grain(friction: f64) -> Material {
    Material {
        friction,
        restitution: 0.5,
        ..Material::elastic(1e7, 0.2, 1000.0)
    }
}

/// The runs of each case: f64 and f32 at the origin, mixed at the origin and 10⁶ radii away along
/// every axis.
const RUNS: [(Precision, f64); 4] = [
    (Precision::F64, 0.0),
    (Precision::F32, 0.0),
    (Precision::Mixed, 0.0),
    (Precision::Mixed, 1e6 * RADIUS),
];

/// Relative tolerance: 0.5 % in f64 and mixed, 1 % in f32. Measured on PoCL, every quantity
/// is within 0.3 % in all three; the largest f64 error, 0.11 %, is the spin halfway to rolling
/// (the tangential spring's transient).
fn tolerance(precision: Precision) -> f64 {
    match precision {
        Precision::F32 => 1e-2,
        _ => 5e-3,
    }
}

/// A sphere resting on the plane through the origin with unit normal `normal` (gravity along
/// −z), moving at `velocity`; the scene moved by `offset` along every axis.
fn on_plane(normal: [f64; 3], velocity: [f64; 3], friction: f64, offset: f64) -> Scene {
    let centre = normal.map(|c| RADIUS * c);
    let scene = Scene {
        materials: vec![grain(friction)],
        wall_materials: vec![grain(friction)],
        particles: vec![Particle::at(centre, RADIUS, 0).with_velocity(velocity)],
        walls: vec![Wall::plane([0.0; 3], normal, 0)],
        gravity: [0.0, 0.0, -G],
    };
    shifted(&scene, [offset; 3])
}

/// The state of `scene` at each of `times` (seconds, ascending).
fn states_at(
    device: &Device,
    scene: &Scene,
    precision: Precision,
    times: &[f64],
) -> Vec<ParticleStates> {
    let dt = 0.2 * rayleigh_time(&scene.materials[0], RADIUS);
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision);
    let mut options = SimulationOptions::new(search, dt);
    // The plane is infinite: the sphere gains more speed than the scene's height would give.
    options.max_speed = Some(10.0);
    let mut sim = Simulation::new(device, scene, &options).unwrap();
    times
        .iter()
        .map(|&t| {
            let steps = (t / dt).round() as u64 - sim.steps();
            sim.run(steps).unwrap();
            sim.state().unwrap()
        })
        .collect()
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn relative(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

/// Sliding at 1 m/s on a horizontal plane (μ = 0.3): halfway to t* the speed is v₀ − μ g t*/2
/// and the spin μ g t*/2 · 5/(2r); after 2 t* it rolls at 5/7 v₀ with ω r = v.
#[test]
fn a_sliding_sphere_rolls_at_five_sevenths() {
    let device = Device::from_env().unwrap();
    let (v0, mu) = (1.0, 0.3);
    let t_roll = 2.0 * v0 / (7.0 * mu * G);
    for (precision, offset) in RUNS {
        let scene = on_plane([0.0, 0.0, 1.0], [v0, 0.0, 0.0], mu, offset);
        let s = states_at(&device, &scene, precision, &[0.5 * t_roll, 2.0 * t_roll]);
        let tol = tolerance(precision);
        let what = format!("{precision:?} at {offset} m");
        let (v_half, w_half) = (s[0].velocities[0][0], s[0].angular_velocities[0][1]);
        let expected = v0 - mu * G * 0.5 * t_roll;
        assert!(
            relative(v_half, expected) < tol,
            "{what}: v(t*/2) {v_half} vs {expected}"
        );
        let spin = 2.5 * mu * G * 0.5 * t_roll / RADIUS;
        assert!(
            relative(w_half, spin) < tol,
            "{what}: ω(t*/2) {w_half} vs {spin}"
        );
        let (v, w) = (s[1].velocities[0][0], s[1].angular_velocities[0][1]);
        assert!(
            relative(v, 5.0 / 7.0 * v0) < tol,
            "{what}: v(2t*) {v} vs 5/7 v0"
        );
        assert!(
            relative(w * RADIUS, v) < tol,
            "{what}: ω r {} vs v {v}",
            w * RADIUS
        );
    }
}

/// From rest on an incline of `angle_deg` with friction μ: the velocity gained down the slope
/// between 0.1 s and 0.3 s, as an acceleration, and the spin gained, as an angular one.
fn incline(
    device: &Device,
    angle_deg: f64,
    mu: f64,
    precision: Precision,
    offset: f64,
) -> (f64, f64) {
    let theta = angle_deg.to_radians();
    let normal = [-theta.sin(), 0.0, theta.cos()];
    let down = [-theta.cos(), 0.0, -theta.sin()];
    let scene = on_plane(normal, [0.0; 3], mu, offset);
    let (t1, t2) = (0.1, 0.3);
    let s = states_at(device, &scene, precision, &[t1, t2]);
    let along = |k: usize| dot(s[k].velocities[0], down);
    // Rolling down the slope (towards −x) spins the sphere about −y.
    let spin = |k: usize| -s[k].angular_velocities[0][1];
    (
        (along(1) - along(0)) / (t2 - t1),
        (spin(1) - spin(0)) / (t2 - t1),
    )
}

/// 20° with μ = 0.5 (tan θ = 0.36 < 7/2 μ): rolls without slipping at 5/7 g sin θ.
#[test]
fn a_sphere_rolls_down_an_incline_at_five_sevenths_g_sin_theta() {
    let device = Device::from_env().unwrap();
    let theta = 20f64.to_radians();
    let expected = 5.0 / 7.0 * G * theta.sin();
    for (precision, offset) in RUNS {
        let (a, alpha) = incline(&device, 20.0, 0.5, precision, offset);
        let tol = tolerance(precision);
        let what = format!("{precision:?} at {offset} m");
        assert!(relative(a, expected) < tol, "{what}: a {a} vs {expected}");
        assert!(
            relative(alpha * RADIUS, a) < tol,
            "{what}: α r {} vs a {a}",
            alpha * RADIUS
        );
    }
}

/// 40° with μ = 0.1 (tan θ = 0.84 > 7/2 μ): slides at g (sin θ − μ cos θ), spinning up at
/// 5/2 μ g cos θ / r.
#[test]
fn a_sphere_slides_down_a_steep_incline() {
    let device = Device::from_env().unwrap();
    let (theta, mu) = (40f64.to_radians(), 0.1);
    let expected = G * (theta.sin() - mu * theta.cos());
    let spin_up = 2.5 * mu * G * theta.cos() / RADIUS;
    for (precision, offset) in RUNS {
        let (a, alpha) = incline(&device, 40.0, mu, precision, offset);
        let tol = tolerance(precision);
        let what = format!("{precision:?} at {offset} m");
        assert!(relative(a, expected) < tol, "{what}: a {a} vs {expected}");
        assert!(
            relative(alpha, spin_up) < tol,
            "{what}: α {alpha} vs {spin_up}"
        );
    }
}
