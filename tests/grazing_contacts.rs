//! A grazing contact's force in mixed precision: two spheres pressed together by 10⁻⁷ to 10⁻⁵ of
//! the sum of their radii. Mixed precision forms the overlap from the gap of the squares in
//! double (`dem_overlap`, templates/prelude.cl), so its force is f64's to f32 rounding, at the
//! origin and 10⁶ radii away; `r_i + r_j - dist` in f32 would carry a few ulp of the radii, as
//! much as the overlap itself (on NVIDIA, whose f32 sqrt is not correctly rounded, that biased
//! the 4.24 M avalanche: docs/benchmarks.md, session 16).

use dem::runtime::{
    Device, HashFunction, Material, Particle, Precision, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize, TimeStepPolicy,
};

const RADIUS: f64 = 0.011;

/// The force on the first of two spheres of [`RADIUS`] overlapping by `overlap` (m) about
/// `centre`, along a skewed axis, at time 0 (at rest, no gravity), in `precision`.
fn pair_force(centre: [f64; 3], overlap: f64, precision: Precision) -> [f64; 3] {
    let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
    let norm = 14f64.sqrt();
    let axis = [1.0 / norm, 2.0 / norm, 3.0 / norm];
    let half = 0.5 * (2.0 * RADIUS - overlap);
    let at = |sign: f64| [0, 1, 2].map(|k| centre[k] + sign * half * axis[k]);
    let scene = Scene {
        materials: vec![Material::elastic(1e7, 0.3, 2500.0)],
        particles: vec![
            Particle::at(at(-1.0), RADIUS, 0),
            Particle::at(at(1.0), RADIUS, 0),
        ],
        ..Scene::default()
    };
    let search = SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision);
    let mut options = SimulationOptions::new(search, 1e-6);
    options.time_step_policy = TimeStepPolicy::Warn;
    options.impact_speed = Some(0.01);
    let sim = Simulation::new(&device, &scene, &options).unwrap();
    sim.forces().unwrap()[0]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[test]
fn a_grazing_contact_in_mixed_precision_has_f64_s_force() {
    // Hertz: 4/3 E* sqrt(R*) δ^1.5, E* = E / (2 (1 - ν²)), R* = r / 2.
    let e_star = 1e7 / (2.0 * (1.0 - 0.09));
    for fraction in [1e-7, 1e-6, 1e-5] {
        let overlap = fraction * 2.0 * RADIUS;
        let hertz = 4.0 / 3.0 * e_star * (0.5 * RADIUS).sqrt() * overlap.powf(1.5);
        for offset in [0.0, 1e6 * RADIUS] {
            let centre = [0.1 + offset, 0.2 + offset, 0.3 + offset];
            let f64_force = pair_force(centre, overlap, Precision::F64);
            let mixed = pair_force(centre, overlap, Precision::Mixed);
            let apart = norm([0, 1, 2].map(|k| mixed[k] - f64_force[k])) / norm(f64_force);
            assert!(
                apart < 1e-5,
                "overlap {fraction:e} of 2r, {offset} m out: mixed {mixed:?}, f64 {f64_force:?}"
            );
            if offset == 0.0 {
                // The positions resolve the overlap at the origin: f64 is Hertz's.
                let error = (norm(f64_force) - hertz).abs() / hertz;
                assert!(
                    error < 1e-6,
                    "overlap {fraction:e}: f64 {f64_force:?}, Hertz {hertz}"
                );
            }
        }
    }
}
