//! Hopper fill and discharge (paper Section 4).
//!
//! Geometry: a square hopper, 1.0 m wide and 1.0 m thick. Its cubic part is 1.0 m high (z = 0.4 …
//! 1.4 m) and stands on a 0.4 m pyramid (z = 0 … 0.4 m) that narrows to a 0.5 m × 0.5 m orifice
//! centred on the z axis at z = 0. The paper gives "height 1.0 m" with a 0.4 m pyramid, but its
//! cubic lattices (49³ spheres of 10 mm … 155³ of 3.2 mm) measure 0.98–0.99 m on each side. They
//! fit a cubic part only if the 1.0 m is the height of that part, so that is how we read it. For
//! the discharge, the orifice's gate is removed and the material falls into a box 8 m × 8 m × 0.5 m
//! inside, whose floor is at z = −0.5 m.

use crate::scenarios::SampledParticles;
use dem_runtime::{DemError, HostMemory, MAX_PARTICLES, Material, Particle, Result, Scene, Wall};

/// The paper's particle counts and radii: cubic lattices of 49³, 99³, 124³, 142³ and 155³.
pub const PAPER_SIZES: [(usize, f64); 5] = [
    (117_649, 0.0100),
    (970_299, 0.0050),
    (1_906_624, 0.0040),
    (2_863_288, 0.0035),
    (3_723_875, 0.0032),
];

/// Hopper width and thickness (m).
pub const WIDTH: f64 = 1.0;
/// Height of the pyramidal part (m).
pub const PYRAMID_HEIGHT: f64 = 0.4;
/// Height of the cubic part (m).
pub const CUBIC_HEIGHT: f64 = 1.0;
/// Orifice width (m).
pub const ORIFICE: f64 = 0.5;
/// Inward size of the discharge box: side (m) and height (m).
pub const BOX_SIDE: f64 = 8.0;
/// Height of the discharge box (m).
pub const BOX_HEIGHT: f64 = 0.5;
/// Time at which the fill's state starts the discharge (s).
pub const FILL_TIME: f64 = 0.5;

/// Particle material: density 1290 kg/m³, ν 0.2, E 2.36·10⁸ Pa, μ 0.4, e 0.5.
pub fn particle_material() -> Material {
    Material {
        friction: 0.4,
        restitution: 0.5,
        ..Material::elastic(2.36e8, 0.2, 1290.0)
    }
}

/// Wall material: ν 0.35, E 2.63·10⁹ Pa, μ 0.4. The paper gives no restitution for the walls:
/// we use the particles' 0.5.
pub fn wall_material() -> Material {
    Material {
        friction: 0.4,
        restitution: 0.5,
        ..Material::elastic(2.63e9, 0.35, 1.0)
    }
}

/// The hopper's walls: four vertical sides, four pyramid faces and, last, the orifice's gate.
pub fn hopper_walls() -> Vec<Wall> {
    let (h, o) = (WIDTH / 2.0, ORIFICE / 2.0);
    let (z0, z1, z2) = (0.0, PYRAMID_HEIGHT, PYRAMID_HEIGHT + CUBIC_HEIGHT);
    let quad = |v: [[f64; 3]; 4]| Wall::polygon(v.to_vec(), 0);
    vec![
        quad([[h, -h, z1], [h, h, z1], [h, h, z2], [h, -h, z2]]),
        quad([[-h, -h, z1], [-h, -h, z2], [-h, h, z2], [-h, h, z1]]),
        quad([[-h, h, z1], [-h, h, z2], [h, h, z2], [h, h, z1]]),
        quad([[-h, -h, z1], [h, -h, z1], [h, -h, z2], [-h, -h, z2]]),
        quad([[o, -o, z0], [h, -h, z1], [h, h, z1], [o, o, z0]]),
        quad([[-o, -o, z0], [-o, o, z0], [-h, h, z1], [-h, -h, z1]]),
        quad([[-o, o, z0], [o, o, z0], [h, h, z1], [-h, h, z1]]),
        quad([[-o, -o, z0], [-h, -h, z1], [h, -h, z1], [o, -o, z0]]),
        // The gate: removed for the discharge.
        quad([[-o, -o, z0], [o, -o, z0], [o, o, z0], [-o, o, z0]]),
    ]
}

/// The discharge box below the orifice: floor and four sides, 8 m × 8 m × 0.5 m inside.
pub fn box_walls() -> Vec<Wall> {
    let (s, z0, z1) = (BOX_SIDE / 2.0, -BOX_HEIGHT, 0.0);
    let quad = |v: [[f64; 3]; 4]| Wall::polygon(v.to_vec(), 0);
    vec![
        quad([[-s, -s, z0], [s, -s, z0], [s, s, z0], [-s, s, z0]]),
        quad([[s, -s, z0], [s, s, z0], [s, s, z1], [s, -s, z1]]),
        quad([[-s, -s, z0], [-s, -s, z1], [-s, s, z1], [-s, s, z0]]),
        quad([[-s, s, z0], [-s, s, z1], [s, s, z1], [s, s, z0]]),
        quad([[-s, -s, z0], [s, -s, z0], [s, -s, z1], [-s, -s, z1]]),
    ]
}

/// Spheres per lattice side for `radius`: as many as fit 0.995 m (the paper's lattices), at
/// least 1 (saturating: a tiny radius gives a side too large for [`fill_scene`], which refuses it).
pub fn lattice_side(radius: f64) -> usize {
    ((0.995 / (2.0 * radius)).floor() as usize).max(1)
}

/// Particles of a lattice of `side` per axis: `side³`, when that is at most [`MAX_PARTICLES`].
pub fn lattice_count(side: usize) -> Option<usize> {
    side.checked_mul(side)
        .and_then(|sq| sq.checked_mul(side))
        .filter(|&n| n <= MAX_PARTICLES)
}

/// Particle `(i, j, k)` of the fill's lattice of `side` spheres of `radius` per axis.
fn lattice_particle(radius: f64, side: usize, [i, j, k]: [usize; 3]) -> Particle {
    let spacing = 2.0 * radius;
    let x0 = -(side as f64 - 1.0) * radius;
    let z0 = PYRAMID_HEIGHT + radius * 1.01;
    Particle::at(
        [
            x0 + spacing * i as f64,
            x0 + spacing * j as f64,
            z0 + spacing * k as f64,
        ],
        radius,
        0,
    )
}

/// The fill's scene around `particles`: materials, the hopper's walls, gravity.
fn fill_frame(particles: Vec<Particle>) -> Scene {
    Scene {
        materials: vec![particle_material()],
        wall_materials: vec![wall_material()],
        particles,
        walls: hopper_walls(),
        gravity: [0.0, 0.0, -9.81],
    }
}

/// Checks the fill's lattice: a finite positive radius, and `side³` particles, 1 ..=
/// [`MAX_PARTICLES`]. Returns the count.
fn check_lattice(radius: f64, side: usize) -> Result<usize> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(DemError::InvalidInput {
            field: "radius".into(),
            value: radius.to_string(),
            limit: dem_runtime::Limit::Positive,
        });
    }
    match lattice_count(side) {
        Some(n) if n > 0 => Ok(n),
        _ => Err(DemError::InvalidInput {
            field: "side".into(),
            value: side.to_string(),
            // side³ particles.
            limit: dem_runtime::Limit::closed(1.0, MAX_PARTICLES as f64),
        }),
    }
}

/// The fill: `side³` touching spheres of `radius` on a cubic lattice at the bottom of the cubic
/// part, at rest, under gravity, with the gate closed.
///
/// # Errors
/// [`DemError::InvalidInput`] for a radius that is not finite and positive or a lattice of more
/// than [`MAX_PARTICLES`]; [`DemError::HostMemory`] when the host cannot hold the particles
/// (checked before they are allocated).
pub fn fill_scene(radius: f64, side: usize) -> Result<Scene> {
    let n = check_lattice(radius, side)?;
    let mut particles = HostMemory::detect().vec_with_capacity(n, || {
        format!("the hopper fill's lattice of {side}³ = {n} particles")
    })?;
    for k in 0..side {
        for j in 0..side {
            for i in 0..side {
                particles.push(lattice_particle(radius, side, [i, j, k]));
            }
        }
    }
    Ok(fill_frame(particles))
}

/// The fill's scene with only the corners of its lattice (1 to 8 particles): its walls,
/// materials, physics, largest radius and extent, without the memory. With
/// [`dem_runtime::SimulationPlan::for_particle_count`] it plans the full scene before that is
/// built.
///
/// # Errors
/// As [`fill_scene`], but for the memory.
pub fn fill_template(radius: f64, side: usize) -> Result<Scene> {
    check_lattice(radius, side)?;
    let ends = if side > 1 { vec![0, side - 1] } else { vec![0] };
    let mut corners = Vec::new();
    for &k in &ends {
        for &j in &ends {
            for &i in &ends {
                corners.push(lattice_particle(radius, side, [i, j, k]));
            }
        }
    }
    Ok(fill_frame(corners))
}

/// The discharge scene from the fill's scene: the gate removed, the box added.
pub fn discharge_walls() -> Vec<Wall> {
    let mut walls = hopper_walls();
    walls.pop();
    walls.extend(box_walls());
    walls
}

/// Mass of the particles below the orifice (z < 0).
pub fn discharged_mass(positions: &[[f64; 3]], masses: &[f64]) -> f64 {
    discharged_mass_of(&SampledParticles::of_one_process(positions, &[], masses))
}

/// Mass of the particles below the orifice (z < 0) over every rank (collective in a run over
/// ranks).
pub fn discharged_mass_of(particles: &SampledParticles<'_>) -> f64 {
    particles.sum(|i| match particles.positions[i][2] < 0.0 {
        true => particles.masses[i],
        false => 0.0,
    })
}

/// The domain a uniform grid must cover: the hopper for the fill, the box and hopper for the
/// discharge.
pub fn domain(discharge: bool) -> ([f64; 3], [f64; 3]) {
    let top = PYRAMID_HEIGHT + CUBIC_HEIGHT;
    if discharge {
        let s = BOX_SIDE / 2.0;
        ([-s, -s, -BOX_HEIGHT], [s, s, top])
    } else {
        let h = WIDTH / 2.0;
        ([-h, -h, 0.0], [h, h, top])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sizes_are_the_lattices() {
        for (count, radius) in PAPER_SIZES {
            let side = lattice_side(radius);
            assert_eq!(side * side * side, count, "radius {radius}");
            let scene = fill_scene(radius, side).unwrap();
            assert_eq!(scene.particles.len(), count);
            let top = scene
                .particles
                .iter()
                .map(|p| p.position[2] + radius)
                .fold(0.0, f64::max);
            assert!(top < PYRAMID_HEIGHT + CUBIC_HEIGHT, "{top}");
        }
    }

    #[test]
    fn walls_are_valid_and_the_lattice_starts_clear_of_them() {
        let scene = fill_scene(0.02, lattice_side(0.02)).unwrap();
        scene.validate().unwrap();
        let h = WIDTH / 2.0;
        for p in &scene.particles {
            assert!(p.position[0].abs() + p.radius < h && p.position[1].abs() + p.radius < h);
            assert!(p.position[2] - p.radius > PYRAMID_HEIGHT);
        }
        let mut discharge = scene.clone();
        discharge.walls = discharge_walls();
        discharge.validate().unwrap();
        assert_eq!(discharge.walls.len(), 8 + 5);
    }

    #[test]
    fn the_template_holds_the_lattice_corners_and_bad_lattices_are_refused() {
        let (r, side) = (0.04, lattice_side(0.04));
        let full = fill_scene(r, side).unwrap();
        let corners = fill_template(r, side).unwrap();
        assert_eq!(corners.particles.len(), 8);
        for c in &corners.particles {
            assert!(full.particles.contains(c), "{c:?}");
        }
        let top = |s: &Scene| {
            s.particles
                .iter()
                .map(|p| p.position[2])
                .fold(0.0, f64::max)
        };
        assert_eq!(top(&full), top(&corners));
        assert_eq!(fill_template(0.1, 1).unwrap().particles.len(), 1);
        for (radius, side) in [(0.0, 2), (f64::NAN, 2), (-1.0, 2), (0.01, 0), (0.01, 1291)] {
            assert!(
                matches!(fill_scene(radius, side), Err(DemError::InvalidInput { .. })),
                "{radius} {side}"
            );
        }
        // A saturated side: no overflow, a typed error.
        assert_eq!(lattice_side(1e-300), usize::MAX);
        assert!(fill_scene(1e-300, lattice_side(1e-300)).is_err());
    }
}
