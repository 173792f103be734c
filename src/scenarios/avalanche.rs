//! An artificial avalanche (paper Section 4; the paper's figure of the geometry is not available,
//! so this geometry is our design, drawn in `docs/avalanche-geometry.png`).
//!
//! A block of particles (about 10 m wide, 1 m deep, and as long as the particle count needs: about
//! 44 m³ at every paper size) is released at the top of a chute. The chute is 40 m long, inclined
//! at 35°, 12 m wide, with 2 m side walls. At its foot a flat runout zone (40 m × 30 m) holds five
//! braking mounds (square pyramids 4 m wide and 2 m high, staggered) and, 25 m from the foot, a dam
//! 15 m high (above the splash of a 17 m/s flow) and 30 m wide across it; side walls, an end wall
//! and a back wall beside the chute's mouth, as high, close the runout. The domain a uniform grid must cover:
//! 5·10⁹ cells of 22 mm for the finest size, nearly all of them empty (the domain is
//! 73.8 m × 30 m × 27.9 m).
//!
//! Coordinates: x runs down the slope and along the runout (the chute's top edge is at x = 0, its
//! foot at x = 40 cos 35°), y across, z up (the runout floor is z = 0).

use crate::scenarios::SampledParticles;
use dem_runtime::{DemError, HostMemory, MAX_PARTICLES, Material, Particle, Result, Scene, Wall};

/// The paper's particle counts and radii.
pub const PAPER_SIZES: [(usize, f64); 6] = [
    (108_640, 0.037),
    (963_600, 0.018),
    (1_649_520, 0.015),
    (2_053_430, 0.014),
    (3_237_300, 0.012),
    (4_241_517, 0.011),
];

/// Slope length along the incline (m).
pub const SLOPE_LENGTH: f64 = 40.0;
/// Slope angle (degrees).
pub const SLOPE_DEGREES: f64 = 35.0;
/// Chute width (m).
pub const CHUTE_WIDTH: f64 = 12.0;
/// Chute side wall height (m).
pub const SIDE_WALL: f64 = 2.0;
/// Runout length and width (m).
pub const RUNOUT_LENGTH: f64 = 40.0;
/// Runout width (m).
pub const RUNOUT_WIDTH: f64 = 30.0;
/// Distance of the dam from the slope's foot (m), and its height (m).
pub const DAM_DISTANCE: f64 = 25.0;
/// Dam height (m).
pub const DAM_HEIGHT: f64 = 15.0;
/// Released block: width across the chute and depth normal to the slope (m).
pub const BLOCK_WIDTH: f64 = 10.0;
/// Released block depth (m).
pub const BLOCK_DEPTH: f64 = 1.0;

/// Particle material: density 920 kg/m³, ν 0.3, E 9.33·10⁶ Pa, μ 0.05, e 0.5.
pub fn particle_material() -> Material {
    Material {
        friction: 0.05,
        restitution: 0.5,
        ..Material::elastic(9.33e6, 0.3, 920.0)
    }
}

/// Wall material: rigid, with the particles' friction and restitution (the paper gives none).
pub fn wall_material() -> Material {
    Material {
        friction: 0.05,
        restitution: 0.5,
        ..Material::elastic(f64::INFINITY, 0.3, 1.0)
    }
}

fn slope() -> (f64, f64, f64) {
    let theta = SLOPE_DEGREES.to_radians();
    (
        theta,
        SLOPE_LENGTH * theta.cos(),
        SLOPE_LENGTH * theta.sin(),
    )
}

/// x of the slope's foot (m).
pub fn foot() -> f64 {
    slope().1
}

/// The lattice of the released block: cells along the slope, across and deep, with
/// `along × across × deep` within 1 % of `count`, the block's cross-section as close as possible
/// to the nominal 10 m × 1 m (searched around it), and the count as close as possible after that.
/// Defined for every input: a radius that is not finite and positive gives `(count.max(1), 1,
/// 1)`, and the cells per axis saturate (check [`block_fits`] and [`block_count`]).
pub fn block_lattice(count: usize, radius: f64) -> (usize, usize, usize) {
    let d = 2.0 * radius;
    if !(d.is_finite() && d > 0.0) {
        return (count.max(1), 1, 1);
    }
    // Cells across and deep: at most 2^40 each, so that every product below fits an i128.
    let cells = |extent: f64| (extent / d).round().clamp(1.0, (1u64 << 40) as f64) as i128;
    let (across0, deep0) = (cells(BLOCK_WIDTH), cells(BLOCK_DEPTH));
    let count = count as i128;
    type Rank = (bool, i128, i128);
    let mut best: Option<(Rank, (i128, i128, i128))> = None;
    for across in (across0 - 8).max(1)..=across0 + 8 {
        for deep in (deep0 - 2).max(1)..=deep0 + 2 {
            let area = across * deep;
            // Rounded to the nearest, at least 1.
            let along = ((count + area / 2) / area).max(1);
            let n = along * across * deep;
            let error = (n - count).abs();
            let within = error * 100 <= count;
            // Ranked: within 1 % first, then the shape closest to nominal, then the count.
            let rank = (
                !within,
                (deep - deep0).abs() * 100 + (across - across0).abs(),
                error,
            );
            if best.is_none_or(|(b, _)| rank < b) {
                best = Some((rank, (along, across, deep)));
            }
        }
    }
    let size = |v: i128| usize::try_from(v).unwrap_or(usize::MAX);
    best.map_or((size(count).max(1), 1, 1), |(_, (a, b, c))| {
        (size(a), size(b), size(c))
    })
}

/// Particles of the block of [`block_lattice`]`(count, radius)`, when at most [`MAX_PARTICLES`].
pub fn block_count(count: usize, radius: f64) -> Option<usize> {
    let (along, across, deep) = block_lattice(count, radius);
    along
        .checked_mul(across)
        .and_then(|n| n.checked_mul(deep))
        .filter(|&n| n <= MAX_PARTICLES)
}

/// The chute, runout, mounds and dam as walls (convex polygons).
pub fn walls() -> Vec<Wall> {
    let (_, xf, h) = slope();
    let (w, s) = (CHUTE_WIDTH / 2.0, SIDE_WALL);
    let (rw, xe) = (RUNOUT_WIDTH / 2.0, xf + RUNOUT_LENGTH);
    let p = |v: [[f64; 3]; 4]| Wall::polygon(v.to_vec(), 0);
    let mut walls = vec![
        // The chute floor, its side walls and a back wall at the top.
        p([[0.0, -w, h], [0.0, w, h], [xf, w, 0.0], [xf, -w, 0.0]]),
        p([[0.0, -w, h], [xf, -w, 0.0], [xf, -w, s], [0.0, -w, h + s]]),
        p([[0.0, w, h], [0.0, w, h + s], [xf, w, s], [xf, w, 0.0]]),
        p([[0.0, -w, h], [0.0, -w, h + s], [0.0, w, h + s], [0.0, w, h]]),
        // The runout: the ground (an infinite plane), closed by side walls and an end wall as
        // high as the dam, so that every particle stays inside the domain.
        Wall::plane([xf, 0.0, 0.0], [0.0, 0.0, 1.0], 0),
        p([
            [xf, -rw, 0.0],
            [xe, -rw, 0.0],
            [xe, -rw, DAM_HEIGHT],
            [xf, -rw, DAM_HEIGHT],
        ]),
        p([
            [xf, rw, 0.0],
            [xf, rw, DAM_HEIGHT],
            [xe, rw, DAM_HEIGHT],
            [xe, rw, 0.0],
        ]),
        p([
            [xe, -rw, 0.0],
            [xe, rw, 0.0],
            [xe, rw, DAM_HEIGHT],
            [xe, -rw, DAM_HEIGHT],
        ]),
        // The runout's back wall beside the chute's mouth.
        p([
            [xf, -rw, 0.0],
            [xf, -rw, DAM_HEIGHT],
            [xf, -w, DAM_HEIGHT],
            [xf, -w, 0.0],
        ]),
        p([
            [xf, w, 0.0],
            [xf, w, DAM_HEIGHT],
            [xf, rw, DAM_HEIGHT],
            [xf, rw, 0.0],
        ]),
        // The dam, across the runout.
        p([
            [xf + DAM_DISTANCE, -rw, 0.0],
            [xf + DAM_DISTANCE, -rw, DAM_HEIGHT],
            [xf + DAM_DISTANCE, rw, DAM_HEIGHT],
            [xf + DAM_DISTANCE, rw, 0.0],
        ]),
    ];
    // Five braking mounds: square pyramids, base 4 m, height 2 m, staggered.
    for (dx, y) in [
        (6.0, -4.0),
        (6.0, 4.0),
        (12.0, -8.0),
        (12.0, 0.0),
        (12.0, 8.0),
    ] {
        let (cx, half, top) = (xf + dx, 2.0, 2.0);
        let apex = [cx, y, top];
        let base = [
            [cx - half, y - half, 0.0],
            [cx + half, y - half, 0.0],
            [cx + half, y + half, 0.0],
            [cx - half, y + half, 0.0],
        ];
        for k in 0..4 {
            walls.push(Wall::polygon(vec![base[k], base[(k + 1) % 4], apex], 0));
        }
    }
    walls
}

/// Whether a block of `count` particles of `radius` fits the chute: no wider than the chute and
/// no longer than half the slope.
pub fn block_fits(count: usize, radius: f64) -> bool {
    let (along, across, _) = block_lattice(count, radius);
    let d = 2.0 * radius;
    (across as f64) * d < CHUTE_WIDTH && (along as f64) * d < SLOPE_LENGTH / 2.0
}

/// Particle `(i, j, k)` (along, across, deep) of a block of `across` cells across, at rest on
/// the slope just below the back wall.
fn block_particle(radius: f64, across: usize, [i, j, k]: [usize; 3]) -> Particle {
    let (theta, _, h) = slope();
    let d = 2.0 * radius;
    // Unit vectors down the slope and normal to it.
    let (ux, uz) = (theta.cos(), -theta.sin());
    let (nx, nz) = (theta.sin(), theta.cos());
    let s = radius * 1.01 + d * i as f64; // along the slope from the back wall
    let n = radius * 1.01 + d * k as f64; // above the slope
    let y = -(across as f64 - 1.0) * radius + d * j as f64;
    Particle::at([s * ux + n * nx, y, h + s * uz + n * nz], radius, 0)
}

/// The avalanche's scene around `particles`: materials, walls, gravity.
fn frame(particles: Vec<Particle>) -> Scene {
    Scene {
        materials: vec![particle_material()],
        wall_materials: vec![wall_material()],
        particles,
        walls: walls(),
        gravity: [0.0, 0.0, -9.81],
    }
}

/// Checks the block: a finite positive radius, at least one particle, a block that fits the
/// chute and has at most [`MAX_PARTICLES`]. Returns its lattice and count.
fn check_block(count: usize, radius: f64) -> Result<((usize, usize, usize), usize)> {
    if !(radius.is_finite() && radius > 0.0) {
        return Err(DemError::InvalidInput {
            field: "radius".into(),
            value: radius.to_string(),
            limit: dem_runtime::Limit::Positive,
        });
    }
    let invalid = |limit: String| DemError::InvalidInput {
        field: "count".into(),
        value: count.to_string(),
        limit: limit.into(),
    };
    if count == 0 {
        return Err(invalid("must be at least 1".into()));
    }
    if !block_fits(count, radius) {
        return Err(invalid(format!(
            "the block of particles of radius {radius} m must fit the chute (at most {CHUTE_WIDTH} m \
             wide and {} m long)",
            SLOPE_LENGTH / 2.0
        )));
    }
    let n = block_count(count, radius).ok_or_else(|| {
        invalid(format!(
            "the block must hold at most {MAX_PARTICLES} particles"
        ))
    })?;
    Ok((block_lattice(count, radius), n))
}

/// The avalanche: `count` particles (within 1 %) of `radius` on a lattice aligned with the slope,
/// resting on it just below the back wall, under gravity.
///
/// # Errors
/// [`DemError::InvalidInput`] for a radius that is not finite and positive, no particles, a
/// block that does not fit the chute ([`block_fits`]) or holds more than [`MAX_PARTICLES`];
/// [`DemError::HostMemory`] when the host cannot hold the particles (checked before they are
/// allocated).
pub fn scene(count: usize, radius: f64) -> Result<Scene> {
    let ((along, across, deep), n) = check_block(count, radius)?;
    let mut particles = HostMemory::detect().vec_with_capacity(n, || {
        format!("the avalanche's block of {along} × {across} × {deep} = {n} particles")
    })?;
    for k in 0..deep {
        for j in 0..across {
            for i in 0..along {
                particles.push(block_particle(radius, across, [i, j, k]));
            }
        }
    }
    Ok(frame(particles))
}

/// The avalanche's scene with only the corners of its block (1 to 8 particles): its walls,
/// materials, physics, largest radius and extent, without the memory (see
/// [`dem_runtime::SimulationPlan::for_particle_count`]).
///
/// # Errors
/// As [`scene`], but for the memory.
pub fn template(count: usize, radius: f64) -> Result<Scene> {
    let ((along, across, deep), _) = check_block(count, radius)?;
    let ends = |n: usize| if n > 1 { vec![0, n - 1] } else { vec![0] };
    let mut corners = Vec::new();
    for &k in &ends(deep) {
        for &j in &ends(across) {
            for &i in &ends(along) {
                corners.push(block_particle(radius, across, [i, j, k]));
            }
        }
    }
    Ok(frame(corners))
}

/// The domain a uniform grid must cover.
pub fn domain() -> ([f64; 3], [f64; 3]) {
    let (_, xf, h) = slope();
    (
        [-1.0, -RUNOUT_WIDTH / 2.0, -0.5],
        [
            xf + RUNOUT_LENGTH,
            RUNOUT_WIDTH / 2.0,
            h + SIDE_WALL + BLOCK_DEPTH + 2.0,
        ],
    )
}

/// The front: the 99th percentile of the particles' x (robust to the few that jump the dam).
pub fn front_position(positions: &[[f64; 3]]) -> f64 {
    front_position_of(&SampledParticles::of_one_process(positions, &[], &[]))
}

/// The front over every rank ([`front_position`]; collective in a run over ranks).
pub fn front_position_of(particles: &SampledParticles<'_>) -> f64 {
    particles.quantile(0.99, |i| particles.positions[i][0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_counts_within_one_percent() {
        for (count, radius) in PAPER_SIZES {
            let (a, b, c) = block_lattice(count, radius);
            let n = a * b * c;
            assert!(
                n.abs_diff(count) as f64 <= 0.01 * count as f64,
                "{count} at {radius}: {n}"
            );
            // The block fits the chute and keeps its nominal cross-section.
            assert!(b as f64 * 2.0 * radius < CHUTE_WIDTH);
            assert!(
                (c as f64 * 2.0 * radius - BLOCK_DEPTH).abs() < 4.0 * radius,
                "{c} deep"
            );
            assert!((a as f64) * 2.0 * radius < SLOPE_LENGTH / 2.0, "{a} along");
        }
    }

    #[test]
    fn the_scene_is_valid_and_starts_above_the_slope() {
        let s = scene(2000, 0.1).unwrap();
        s.validate().unwrap();
        let (theta, _, h) = slope();
        for p in &s.particles {
            // Height above the slope plane, measured along its normal.
            let above = (p.position[2] - (h - p.position[0] * theta.tan())) * theta.cos();
            assert!(above > p.radius, "{p:?}");
            assert!(p.position[1].abs() + p.radius < CHUTE_WIDTH / 2.0);
        }
        let ((lo, hi), fine) = (domain(), 2.0 * PAPER_SIZES[5].1);
        let cells: f64 = (0..3).map(|a| (hi[a] - lo[a]) / fine).product();
        assert!(cells > 1e9, "{cells}");
        assert_eq!(front_position(&[[1.0, 0.0, 0.0], [3.0, 0.0, 0.0]]), 3.0);
        let corners = template(2000, 0.1).unwrap();
        assert_eq!(corners.particles.len(), 8);
        assert!(corners.particles.iter().all(|c| s.particles.contains(c)));
    }

    #[test]
    fn any_count_and_radius_give_a_lattice_or_a_typed_error() {
        for radius in [
            0.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            1e-300,
            5e-324,
            1e-5,
            0.1,
            1e300,
        ] {
            for count in [0, 1, 5000, 1 << 40, usize::MAX] {
                let (a, b, c) = block_lattice(count, radius);
                assert!(a >= 1 && b >= 1 && c >= 1);
                let _ = block_fits(count, radius);
                let _ = block_count(count, radius);
                if let Err(e) = template(count, radius) {
                    assert!(matches!(e, DemError::InvalidInput { .. }), "{e}");
                }
            }
        }
        assert!(scene(1 << 40, 1e-5).is_err(), "beyond MAX_PARTICLES");
    }
}
