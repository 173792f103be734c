//! Scenes and a driver for the stability stress runs, shared by `tests/stability.rs` (the CI
//! cases and, with `--ignored`, the whole table of `docs/stability.md`).

pub use crate::common::shifted;
use dem::runtime::{
    DemError, Device, HashFunction, Material, Particle, Precision, Scene, SearchOptions,
    Simulation, SimulationOptions, TableSize, TimeStepPolicy, Wall, rayleigh_time,
};

/// Particle radius of the stress scenes (m).
pub const RADIUS: f64 = 0.01;

/// The hopper's grain: E = 2.36·10⁸ Pa, ν = 0.2, ρ = 1290 kg/m³, μ = 0.4, e = 0.5.
pub fn grain() -> Material {
    Material {
        friction: 0.4,
        restitution: 0.5,
        ..Material::elastic(2.36e8, 0.2, 1290.0)
    }
}

/// The hopper's steel walls: E = 2.63·10⁹ Pa, ν = 0.35, μ = 0.4, e = 0.5.
pub fn steel() -> Material {
    Material {
        friction: 0.4,
        restitution: 0.5,
        ..Material::elastic(2.63e9, 0.35, 1.0)
    }
}

/// Rayleigh time of the stress scenes' particles (s).
pub fn rayleigh() -> f64 {
    rayleigh_time(&grain(), RADIUS)
}

/// A deterministic pseudo-random number in [−1, 1) (splitmix64 of `k`).
pub fn noise(k: u64) -> f64 {
    let mut z = k.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

/// Dense packing: `side³` spheres on a cubic lattice compressed to 1 % overlap of the radius,
/// inside a box of six planes pressing them by the same 1 %, with random velocities up to
/// 0.1 m/s, under gravity.
pub fn dense_packing(side: usize) -> Scene {
    let r = RADIUS;
    let spacing = 2.0 * r * (1.0 - 0.005);
    let mut particles = Vec::new();
    for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                let id = particles.len() as u64;
                let p = [i, j, k].map(|a| a as f64 * spacing);
                let v = [0, 1, 2].map(|a| 0.1 * noise(3 * id + a));
                particles.push(Particle::at(p, r, 0).with_velocity(v));
            }
        }
    }
    let lo = -(r * (1.0 - 0.01));
    let hi = (side - 1) as f64 * spacing + r * (1.0 - 0.01);
    let walls = (0..3)
        .flat_map(|a| {
            let mut n = [0.0; 3];
            n[a] = 1.0;
            let mut p_lo = [0.0; 3];
            p_lo[a] = lo;
            let mut p_hi = [0.0; 3];
            p_hi[a] = hi;
            [
                Wall::plane(p_lo, n, 0),
                Wall::plane(p_hi, n.map(|x: f64| -x), 0),
            ]
        })
        .collect();
    Scene {
        materials: vec![grain()],
        wall_materials: vec![steel()],
        particles,
        walls,
        gravity: [0.0, 0.0, -9.81],
    }
}

/// High-speed impact: a 3 × 3 × 3 block of touching spheres at 20 m/s onto a plane half a
/// radius below it, under gravity.
pub fn impact(speed: f64) -> Scene {
    let r = RADIUS;
    let mut particles = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                let p = [i, j, k].map(|a| f64::from(a) * 2.0 * r);
                particles.push(Particle::at(p, r, 0).with_velocity([0.0, 0.0, -speed]));
            }
        }
    }
    Scene {
        materials: vec![grain()],
        wall_materials: vec![steel()],
        particles,
        walls: vec![Wall::plane([0.0, 0.0, -1.5 * r], [0.0, 0.0, 1.0], 0)],
        gravity: [0.0, 0.0, -9.81],
    }
}

/// Options at `fraction` of the Rayleigh time: the time-step policy warns instead of refusing.
pub fn options(precision: Precision, fraction: f64) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        fraction * rayleigh(),
    );
    o.time_step_policy = TimeStepPolicy::Warn;
    o
}

/// A stability guard, as [`DemError::Unstable`]'s `quantity` names it (the host renders it from
/// the kind bits of `dem-codegen/src/guards.rs`, `UnstableKind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Guard {
    /// A non-finite position, velocity, angular velocity, force or torque.
    NonFinite,
    /// An overlap beyond `max_overlap` with another particle.
    ParticleOverlap,
    /// An overlap beyond `max_overlap` with a wall.
    WallOverlap,
    /// Overlaps beyond `max_overlap` with particles and walls (the largest of either).
    ParticleOrWallOverlap,
    /// A speed beyond the bound.
    Speed,
}

/// The guards an `Unstable` quantity lists, each with the first step it was seen, in the order
/// listed (first seen first; kinds seen at the same step in the order non-finite, overlap,
/// speed). Panics on a quantity it does not recognise.
#[allow(dead_code)] // not every test binary that includes this file uses it
pub fn guard_kinds(quantity: &str) -> Vec<(Guard, u64)> {
    quantity
        .split("; then ")
        .map(|part| {
            let guard = if part.starts_with("a non-finite") {
                Guard::NonFinite
            } else if part.starts_with("a speed of") {
                Guard::Speed
            } else if part.starts_with("an overlap of") {
                if part.contains("with another particle") {
                    Guard::ParticleOverlap
                } else if part.contains("with a wall") {
                    Guard::WallOverlap
                } else if part.contains("with a particle or a wall") {
                    Guard::ParticleOrWallOverlap
                } else {
                    panic!("overlap with what? {part:?}")
                }
            } else {
                panic!("unknown guard in {part:?}")
            };
            let step = part
                .split("(from step ")
                .nth(1)
                .and_then(|rest| rest.split(')').next())
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("no first step in {part:?}"));
            (guard, step)
        })
        .collect()
}

/// What one stress run did.
#[derive(Debug)]
pub struct Outcome {
    /// Steps asked for.
    pub steps: u64,
    /// Steps per Hertz contact at the scene's impact speed.
    pub steps_per_contact: f64,
    /// The guard's error, if one stopped the run.
    pub error: Option<DemError>,
    /// Largest overlap seen at the samples, as a fraction of the radius (particles and walls).
    pub max_overlap: f64,
    /// Largest speed seen at the samples (m/s).
    pub max_speed: f64,
    /// The speed guard's bound (m/s).
    pub speed_bound: f64,
    /// Kinetic energy at the last good sample over the largest seen (J/J).
    pub final_kinetic: f64,
    /// Whether every sampled state was finite.
    pub finite: bool,
}

/// Largest overlap, as a fraction of the radius, among the particles and with the planes.
pub fn max_overlap(scene: &Scene, positions: &[[f64; 3]], radii: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let d = (0..3)
                .map(|a| (positions[j][a] - positions[i][a]).powi(2))
                .sum::<f64>()
                .sqrt();
            worst = worst.max((radii[i] + radii[j] - d) / radii[i].min(radii[j]));
        }
        for w in &scene.walls {
            if let dem::runtime::WallShape::Plane { point, normal } = &w.shape {
                let d: f64 = (0..3)
                    .map(|a| (positions[i][a] - point[a]) * normal[a])
                    .sum();
                worst = worst.max((radii[i] - d) / radii[i]);
            }
        }
    }
    worst
}

/// Runs `scene` for `duration` seconds at `fraction` of the Rayleigh time, sampling the state
/// `samples` times; the guards are read at each sample.
pub fn stress(
    device: &Device,
    scene: &Scene,
    precision: Precision,
    fraction: f64,
    duration: f64,
    samples: u64,
) -> Outcome {
    let sim = Simulation::new(device, scene, &options(precision, fraction));
    let mut sim = match sim {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    let steps = (duration / sim.dt()).round() as u64;
    let chunk = (steps / samples).max(1);
    let mut outcome = Outcome {
        steps,
        steps_per_contact: sim.time_step().steps_per_contact(),
        error: None,
        max_overlap: 0.0,
        max_speed: 0.0,
        speed_bound: sim.speed_bound(),
        final_kinetic: 0.0,
        finite: true,
    };
    let mut peak_kinetic: f64 = 0.0;
    let mut done = 0;
    while done < steps {
        let n = chunk.min(steps - done);
        if let Err(e) = sim.run(n) {
            outcome.error = Some(e);
            break;
        }
        done += n;
        let s = sim.state().expect("state");
        outcome.finite &= s
            .positions
            .iter()
            .chain(&s.velocities)
            .flatten()
            .all(|v| v.is_finite());
        outcome.max_overlap = outcome
            .max_overlap
            .max(max_overlap(scene, &s.positions, &s.radii));
        let speed = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        outcome.max_speed = s
            .velocities
            .iter()
            .map(speed)
            .fold(outcome.max_speed, f64::max);
        let kinetic = sim.kinetic_energy().expect("kinetic energy");
        peak_kinetic = peak_kinetic.max(kinetic);
        outcome.final_kinetic = kinetic / peak_kinetic.max(f64::MIN_POSITIVE);
    }
    outcome
}

/// The block of [`impact`] at 1 m/s, shifted by `offset` along (1, 1, 1), after `steps` steps at
/// 20 % of the Rayleigh time: the largest difference of a particle's position (less the offset)
/// from the unshifted run's, as a fraction of the radius, and of its velocity, in m/s. `None`
/// when the unshifted and shifted runs cannot both be built (refused).
pub fn far_from_origin(
    device: &Device,
    precision: Precision,
    offset: f64,
    steps: u64,
    limit: Option<f64>,
) -> Result<(f64, f64), DemError> {
    let base = impact(1.0);
    let mut o = options(precision, 0.2);
    o.max_coordinate_over_radius = limit;
    let run = |scene: &Scene| -> Result<dem::runtime::ParticleStates, DemError> {
        let mut sim = Simulation::new(device, scene, &o)?;
        sim.run(steps)?;
        sim.state()
    };
    let reference = run(&base)?;
    let far = run(&shifted(&base, [offset; 3]))?;
    let mut dx: f64 = 0.0;
    let mut dv: f64 = 0.0;
    for i in 0..reference.positions.len() {
        for a in 0..3 {
            dx = dx.max((far.positions[i][a] - offset - reference.positions[i][a]).abs() / RADIUS);
            dv = dv.max((far.velocities[i][a] - reference.velocities[i][a]).abs());
        }
    }
    Ok((dx, dv))
}

/// A packed bed: `nx × nx × nz` spheres of [`RADIUS`] on a lattice of 2.1 radii with random
/// offsets of up to 0.05 radii, in a box of four planes and a floor, at rest, under gravity,
/// with rolling resistance μ_r = 0.02.
pub fn bed(nx: usize, nz: usize) -> Scene {
    let r = RADIUS;
    let spacing = 2.1 * r;
    let mut particles = Vec::new();
    for k in 0..nz {
        for j in 0..nx {
            for i in 0..nx {
                let id = particles.len() as u64;
                let p = [i, j, k].map(|a| a as f64 * spacing + 1.05 * r);
                let p = [0, 1, 2].map(|a| p[a] + 0.05 * r * noise(7 * id + a as u64));
                particles.push(Particle::at(p, r, 0));
            }
        }
    }
    let side = nx as f64 * spacing + 0.1 * r;
    // Rolling resistance: without it a rattler on the floor rolls for ever.
    let rolling = |m: Material| Material {
        rolling_friction: 0.02,
        ..m
    };
    Scene {
        materials: vec![rolling(grain())],
        wall_materials: vec![rolling(steel())],
        particles,
        walls: vec![
            Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0),
            Wall::plane([0.0; 3], [1.0, 0.0, 0.0], 0),
            Wall::plane([0.0; 3], [0.0, 1.0, 0.0], 0),
            Wall::plane([side, 0.0, 0.0], [-1.0, 0.0, 0.0], 0),
            Wall::plane([0.0, side, 0.0], [0.0, -1.0, 0.0], 0),
        ],
        gravity: [0.0, 0.0, -9.81],
    }
}

/// What a packed bed did over its measured phase.
#[derive(Debug)]
#[allow(dead_code)] // some fields are only printed (Debug)
pub struct BedReport {
    /// Kinetic energy at the start of the measured phase (J).
    pub kinetic_start: f64,
    /// Largest kinetic energy sampled during the measured phase (J).
    pub kinetic_max: f64,
    /// Kinetic energy at the end (J).
    pub kinetic_end: f64,
    /// `M g r`: the energy of lifting the bed by one radius (J), the scale of the bound.
    pub energy_scale: f64,
    /// Drift of the centre of mass over the measured phase, in radii.
    pub centre_drift: f64,
    /// Largest displacement of a particle over the measured phase, in radii.
    pub max_displacement: f64,
    /// Steps of the measured phase.
    pub steps: u64,
    /// Wall-clock seconds of the measured phase.
    pub seconds: f64,
    /// Per sample: steps into the measured phase, kinetic energy (J), centre-of-mass drift and
    /// largest displacement so far (radii).
    pub trace: Vec<(u64, f64, f64, f64)>,
}

/// Settles `scene` for `settle` steps at 20 % of the Rayleigh time, then runs `steps` more,
/// sampling the kinetic energy `samples` times.
pub fn packed_bed(
    device: &Device,
    scene: &Scene,
    precision: Precision,
    settle: u64,
    steps: u64,
    samples: u64,
) -> BedReport {
    let o = options(precision, 0.2);
    let mut sim = Simulation::new(device, scene, &o).expect("bed");
    sim.run(settle).expect("settling");
    let start = sim.state().expect("state");
    let masses = sim.masses().to_vec();
    let total: f64 = masses.iter().sum();
    let centre = |p: &[[f64; 3]]| -> [f64; 3] {
        let mut c = [0.0; 3];
        for (x, m) in p.iter().zip(&masses) {
            for a in 0..3 {
                c[a] += m * x[a] / total;
            }
        }
        c
    };
    let kinetic_start = sim.kinetic_energy().expect("kinetic energy");
    let mut kinetic_max = kinetic_start;
    let dist = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    let c0 = centre(&start.positions);
    let clock = std::time::Instant::now();
    let chunk = (steps / samples).max(1);
    let mut done = 0;
    let mut trace = Vec::new();
    while done < steps {
        let n = chunk.min(steps - done);
        sim.run(n).expect("bed run");
        done += n;
        let kinetic = sim.kinetic_energy().expect("kinetic energy");
        kinetic_max = kinetic_max.max(kinetic);
        let now = sim.state().expect("state");
        let moved = start
            .positions
            .iter()
            .zip(&now.positions)
            .map(|(a, b)| dist(a, b))
            .fold(0.0, f64::max);
        trace.push((
            done,
            kinetic,
            dist(&c0, &centre(&now.positions)) / RADIUS,
            moved / RADIUS,
        ));
    }
    let seconds = clock.elapsed().as_secs_f64();
    let end = sim.state().expect("state");
    let c1 = centre(&end.positions);
    BedReport {
        kinetic_start,
        kinetic_max,
        kinetic_end: sim.kinetic_energy().expect("kinetic energy"),
        energy_scale: total * 9.81 * RADIUS,
        centre_drift: dist(&c0, &c1) / RADIUS,
        max_displacement: start
            .positions
            .iter()
            .zip(&end.positions)
            .map(|(a, b)| dist(a, b))
            .fold(0.0, f64::max)
            / RADIUS,
        steps,
        seconds,
        trace,
    }
}
