//! A scene: materials, particles, walls and gravity, validated, with the physics it needs.

use dem_codegen::{Features, Precision};

use crate::error::{DemError, Limit, Result};
use crate::model::materials::{Material, PairConstants, hertz_contact_time, rayleigh_time};
use crate::model::particles::{Particle, validate_particles};
#[cfg(doc)]
use crate::model::time_step::TimeStepPolicy;
use crate::model::time_step::TimeStepReport;
use crate::model::walls::{Wall, WallElements, WallShape, wall_elements};

/// Everything that is simulated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scene {
    /// Particle materials.
    pub materials: Vec<Material>,
    /// Wall materials (density unused).
    pub wall_materials: Vec<Material>,
    /// Particles.
    pub particles: Vec<Particle>,
    /// Walls.
    pub walls: Vec<Wall>,
    /// Gravity in m/s².
    pub gravity: [f64; 3],
}

impl Scene {
    /// Checks materials, particles and walls.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] naming the field and the limit.
    pub fn validate(&self) -> Result<()> {
        self.validated_wall_elements(Some(0.0), None).map(drop)
    }

    /// Validates the scene ([`Scene::validate`]) and the skin of its simulation (`None`: the
    /// scene's [`Scene::default_skin`]), and lays its walls out for the device (which validates
    /// them; mesh triangles are registered in the cells within the largest radius plus the
    /// skin): what a simulation plan needs, computed once. Returns the skin too.
    ///
    /// `max_skin`: an adaptive skin's largest ([`crate::AdaptiveSkin::max_skin`]), which must
    /// be at least the skin, itself above 0; the walls are laid out for it. Returns the skin
    /// and the largest skin (the skin without `max_skin`).
    pub(crate) fn validated_wall_elements(
        &self,
        skin: Option<f64>,
        max_skin: Option<f64>,
    ) -> Result<(WallElements, f64, f64)> {
        self.check_materials_and_particles()?;
        let skin = skin.unwrap_or_else(|| self.default_skin());
        let least = MIN_SKIN_OVER_RADIUS * self.min_radius();
        if !(skin.is_finite() && (skin == 0.0 || skin >= least)) {
            return Err(DemError::InvalidInput {
                field: "search.skin".into(),
                value: skin.to_string(),
                limit: format!(
                    "must be 0 (rebuild every step) or finite and at least {least:e} m \
                     ({MIN_SKIN_OVER_RADIUS} x the smallest radius: a thinner skin is lost in \
                     the rounding of the positions)"
                )
                .into(),
            });
        }
        let largest = match max_skin {
            None => skin,
            Some(max) if skin > 0.0 && max.is_finite() && max >= skin => max,
            Some(max) => {
                return Err(DemError::InvalidInput {
                    field: "adaptive_skin.max_skin".into(),
                    value: max.to_string(),
                    limit: if skin > 0.0 {
                        format!("must be finite and at least the starting skin, {skin:e} m").into()
                    } else {
                        "an adaptive skin needs a starting skin above 0 (search.skin is 0)".into()
                    },
                });
            }
        };
        let elements = wall_elements(
            &self.walls,
            self.wall_materials.len(),
            self.max_radius() + largest,
        )?;
        Ok((elements, skin, largest))
    }

    /// The skin a simulation of this scene keeps by default: 0.2 × the smallest radius (a tenth
    /// of the smallest diameter). The lists then hold the pairs closer than `r_i + r_j + skin`
    /// and stand until a particle has moved about a tenth of the smallest radius; a settled bed
    /// rebuilds rarely, a fast flow every few steps. Larger skins rebuild less often and list
    /// more pairs (the bench reports both).
    pub fn default_skin(&self) -> f64 {
        DEFAULT_SKIN_OVER_RADIUS * self.min_radius()
    }

    fn check_materials_and_particles(&self) -> Result<()> {
        if self.materials.is_empty() {
            return Err(DemError::InvalidInput {
                field: "materials".into(),
                value: "[]".into(),
                limit: "a scene needs at least one particle material".into(),
            });
        }
        for (k, m) in self.materials.iter().enumerate() {
            m.validate(&format!("materials[{k}]"))?;
            if !m.youngs_modulus.is_finite() {
                return Err(DemError::InvalidInput {
                    field: format!("materials[{k}].youngs_modulus"),
                    value: m.youngs_modulus.to_string(),
                    limit: "particles must have a finite modulus (only walls may be rigid)".into(),
                });
            }
        }
        for (k, m) in self.wall_materials.iter().enumerate() {
            m.validate(&format!("wall_materials[{k}]"))?;
        }
        if self.gravity.iter().any(|g| !g.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "gravity".into(),
                value: format!("{:?}", self.gravity),
                limit: Limit::Finite,
            });
        }
        let centres: Vec<[f64; 3]> = self.particles.iter().map(|p| p.position).collect();
        let radii: Vec<f64> = self.particles.iter().map(|p| p.radius).collect();
        validate_particles(&centres, &radii)?;
        for (i, p) in self.particles.iter().enumerate() {
            if p.material >= self.materials.len() {
                return Err(DemError::InvalidInput {
                    field: format!("particles[{i}].material"),
                    value: p.material.to_string(),
                    limit: Limit::Index {
                        count: self.materials.len(),
                        of: "materials",
                    },
                });
            }
            for (field, v) in [
                ("velocity", p.velocity),
                ("angular_velocity", p.angular_velocity),
            ] {
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(DemError::InvalidInput {
                        field: format!("particles[{i}].{field}"),
                        value: format!("{v:?}"),
                        limit: Limit::Finite,
                    });
                }
            }
        }
        Ok(())
    }

    /// The physics the scene needs: friction when any particle or particle–wall pair has μ > 0,
    /// rotation with friction, rolling friction or initial spin, walls when there are any.
    pub fn features(&self) -> Features {
        let walls = !self.walls.is_empty();
        let pairs = || {
            let particle_pairs = self
                .materials
                .iter()
                .flat_map(|a| self.materials.iter().map(move |b| PairConstants::new(a, b)));
            let wall_pairs = self
                .materials
                .iter()
                .flat_map(|a| {
                    self.wall_materials
                        .iter()
                        .map(move |b| PairConstants::new(a, b))
                })
                .filter(move |_| walls);
            particle_pairs.chain(wall_pairs)
        };
        let friction = pairs().any(|p| p.friction > 0.0);
        let rolling_resistance = pairs().any(|p| p.rolling_friction > 0.0);
        let spin = self
            .particles
            .iter()
            .any(|p| p.angular_velocity.iter().any(|&w| w != 0.0));
        Features {
            friction,
            rotation: friction || rolling_resistance || spin,
            walls,
            rolling_resistance,
            meshes: self
                .walls
                .iter()
                .any(|w| matches!(w.shape, crate::model::walls::WallShape::Mesh { .. })),
            // From the simulation options, not the scene.
            body_force: None,
            wall_motion: None,
        }
    }

    /// Largest particle radius (0 without particles).
    pub fn max_radius(&self) -> f64 {
        self.particles.iter().map(|p| p.radius).fold(0.0, f64::max)
    }

    /// Smallest particle radius (0 without particles).
    pub fn min_radius(&self) -> f64 {
        let least = self
            .particles
            .iter()
            .map(|p| p.radius)
            .fold(f64::INFINITY, f64::min);
        if least.is_finite() { least } else { 0.0 }
    }

    /// Height the scene spans along gravity: the extent, along the unit vector of `gravity`, of
    /// the particle centres, the polygon and mesh vertices and the planes' points (0 without
    /// gravity).
    pub fn drop_height(&self) -> f64 {
        let g = self.gravity;
        let norm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        if norm == 0.0 || !norm.is_finite() {
            return 0.0;
        }
        let along = |p: &[f64; 3]| (p[0] * g[0] + p[1] * g[1] + p[2] * g[2]) / norm;
        let mut points: Vec<f64> = self.particles.iter().map(|p| along(&p.position)).collect();
        for w in &self.walls {
            match &w.shape {
                WallShape::Plane { point, .. } => points.push(along(point)),
                WallShape::Polygon { vertices } => points.extend(vertices.iter().map(along)),
                WallShape::Mesh { triangles } => {
                    points.extend(triangles.iter().flatten().map(along));
                }
            }
        }
        let lo = points.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = points.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if hi > lo { hi - lo } else { 0.0 }
    }

    /// The smallest radius of the particles of material `material`, if it has any.
    fn smallest_radius(&self, material: usize) -> Option<f64> {
        self.particles
            .iter()
            .filter(|p| p.material == material)
            .map(|p| p.radius)
            .reduce(f64::min)
    }

    /// The largest initial particle speed and the largest wall speed.
    fn largest_speeds(&self) -> (f64, f64) {
        let fastest = self.particles.iter().map(|p| norm(p.velocity));
        let wall = self.walls.iter().map(|w| norm(w.velocity));
        (fastest.fold(0.0, f64::max), wall.fold(0.0, f64::max))
    }

    /// The default bound of the speed guard ([`crate::SimulationOptions::max_speed`]), in m/s:
    /// [`SPEED_BOUND_SAFETY`] × (largest initial particle speed + largest wall speed +
    /// `√(2 |g| H)` + `v_el`), at least [`MIN_SPEED_BOUND`]. `H` is [`Scene::drop_height`], so
    /// `√(2 |g| H)` is the speed of a fall through the whole scene. `v_el` is the speed the
    /// elastic energy of the initial overlaps could give the smallest particle: 12 Hertz contacts
    /// of overlap `initial_overlap` × its radius with the stiffest partner,
    /// `E = 12 · 8/15 E* √R δ^{5/2}`, `v_el = √(2E/m)`. No particle can be faster without energy
    /// the scene does not have: a faster one means the integration is adding energy (the time
    /// step is too large). Scenes whose particles can fall farther than their extent (an endless
    /// slope without walls) need their own bound.
    pub fn speed_bound(&self, initial_overlap: f64) -> f64 {
        let (fastest, wall) = self.largest_speeds();
        let fall = (2.0 * norm(self.gravity) * self.drop_height()).sqrt();
        let mut elastic: f64 = 0.0;
        if initial_overlap > 0.0 {
            for (k, m) in self.materials.iter().enumerate() {
                let Some(r) = self.smallest_radius(k) else {
                    continue;
                };
                let partners = self.materials.iter().chain(
                    self.wall_materials
                        .iter()
                        .filter(|_| !self.walls.is_empty()),
                );
                let e_star = partners
                    .map(|b| PairConstants::new(m, b).e_star)
                    .fold(0.0, f64::max);
                let delta = initial_overlap * r;
                let energy = 12.0 * 8.0 / 15.0 * e_star * r.sqrt() * delta.powf(2.5);
                let mass = m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
                elastic = elastic.max((2.0 * energy / mass).sqrt());
            }
        }
        let bound = SPEED_BOUND_SAFETY * (fastest + wall + fall + elastic);
        if bound.is_finite() {
            bound.max(MIN_SPEED_BOUND)
        } else {
            f64::INFINITY
        }
    }

    /// Refuses particles too far from the origin for the precision to resolve their contacts:
    /// `|coordinate| ≤ limit × radius` with `limit`, by default that of
    /// [`max_coordinate_over_radius`].
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] naming the particle's coordinate and the limit.
    pub fn check_precision(&self, precision: Precision, limit: Option<f64>) -> Result<()> {
        let limit = limit.unwrap_or(max_coordinate_over_radius(precision));
        for (i, p) in self.particles.iter().enumerate() {
            for (axis, &x) in p.position.iter().enumerate() {
                if x.abs() > limit * p.radius {
                    return Err(DemError::InvalidInput {
                        field: format!("particles[{i}].position[{axis}]"),
                        value: x.to_string(),
                        limit: format!(
                            "|coordinate| must be at most {limit:e} radii ({:e} m for radius {}) in {}: \
                             farther out the precision cannot resolve the contacts (see docs/stability.md); \
                             move the scene's origin{}",
                            limit * p.radius,
                            p.radius,
                            precision.name(),
                            if precision == Precision::F32 {
                                ", or use mixed precision (f32 arithmetic, f64 positions) or f64"
                            } else {
                                ""
                            }
                        ).into(),
                    });
                }
            }
        }
        Ok(())
    }
}

/// Safety factor of the default speed bound ([`Scene::speed_bound`]): 3, i.e. 9 times the
/// kinetic energy the scene can supply to a particle.
pub const SPEED_BOUND_SAFETY: f64 = 3.0;

/// The default skin of a simulation as a fraction of the smallest radius
/// ([`Scene::default_skin`]).
pub const DEFAULT_SKIN_OVER_RADIUS: f64 = 0.2;

/// The thinnest skin a simulation accepts (other than 0), as a fraction of the smallest radius:
/// the rebuild test keeps a margin of 2 % of the skin for the rounding of positions, which at
/// f32's coordinate limit (500 radii) is about 6·10⁻⁵ radii.
pub const MIN_SKIN_OVER_RADIUS: f64 = 0.01;

/// Smallest default speed bound, m/s (scenes at rest without gravity).
pub const MIN_SPEED_BOUND: f64 = 1.0;

/// Largest `|coordinate| / radius` a solver run accepts in `precision`: 500 in f32, 10⁹ in f64
/// and in mixed mode (whose positions are f64 and whose f32 arithmetic sees only relative
/// vectors).
///
/// Measured (docs/stability.md, `tests/stability.rs`): a 27-sphere block landing at 1 m/s, run
/// 800 steps at 20 % of the Rayleigh time, shifted by `d` along (1, 1, 1); the largest position
/// difference from the unshifted run must stay below 1 % of the radius. In f32 it is 0.47 % at
/// 500 radii and 2.1 % at 1000; in f64 it is 1.2·10⁻⁵ radii at 10⁹ radii. (The contact search
/// itself is exact for the stored values at any distance: its cells are 64-bit integers.)
pub fn max_coordinate_over_radius(precision: Precision) -> f64 {
    match precision.position() {
        Precision::F32 => F32_MAX_COORDINATE_OVER_RADIUS,
        _ => F64_MAX_COORDINATE_OVER_RADIUS,
    }
}

/// See [`max_coordinate_over_radius`].
const F32_MAX_COORDINATE_OVER_RADIUS: f64 = 500.0;
/// See [`max_coordinate_over_radius`].
const F64_MAX_COORDINATE_OVER_RADIUS: f64 = 1e9;

impl TimeStepReport {
    /// The report for `scene` at time step `dt`; the impact speed is `impact_speed` when given,
    /// else twice the largest particle speed plus the largest wall speed, at least 1 m/s.
    pub fn new(scene: &Scene, dt: f64, impact_speed: Option<f64>) -> TimeStepReport {
        let (fastest, wall) = scene.largest_speeds();
        let impact_speed = impact_speed.unwrap_or((2.0 * fastest + wall).max(1.0));
        let mut rayleigh = f64::INFINITY;
        let mut contact = f64::INFINITY;
        // The smallest particle of each material gives its shortest times.
        for (k, m) in scene.materials.iter().enumerate() {
            let Some(r) = scene.smallest_radius(k) else {
                continue;
            };
            let mass = m.density * 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
            rayleigh = rayleigh.min(rayleigh_time(m, r));
            let own = PairConstants::new(m, m);
            contact = contact.min(hertz_contact_time(
                own.e_star,
                r / 2.0,
                mass / 2.0,
                impact_speed,
            ));
            if !scene.walls.is_empty() {
                for w in &scene.wall_materials {
                    let pair = PairConstants::new(m, w);
                    contact = contact.min(hertz_contact_time(pair.e_star, r, mass, impact_speed));
                }
            }
        }
        TimeStepReport {
            dt,
            rayleigh_time: rayleigh,
            contact_time: contact,
            impact_speed,
        }
    }
}

/// Euclidean length.
fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(velocity: [f64; 3], gravity: [f64; 3]) -> Scene {
        Scene {
            materials: vec![Material::elastic(1e7, 0.3, 2000.0)],
            wall_materials: vec![Material::elastic(1e9, 0.3, 1.0)],
            particles: vec![Particle::at([0.0, 0.0, 1.0], 0.01, 0).with_velocity(velocity)],
            walls: vec![Wall::plane([0.0, 0.0, -0.5], [0.0, 0.0, 1.0], 0).moving([0.5, 0.0, 0.0])],
            gravity,
        }
    }

    #[test]
    fn the_speed_bound_is_the_energy_the_scene_can_supply() {
        let s = scene([2.0, 0.0, 0.0], [0.0, 0.0, -9.81]);
        assert_eq!(s.drop_height(), 1.5);
        let expected = SPEED_BOUND_SAFETY * (2.0 + 0.5 + (2.0 * 9.81 * 1.5f64).sqrt());
        assert!((s.speed_bound(0.0) - expected).abs() < 1e-12);
        // Initial overlaps store elastic energy: a higher bound.
        assert!(s.speed_bound(0.05) > s.speed_bound(0.0));
        // At rest without gravity: the floor.
        let mut still = scene([0.0; 3], [0.0; 3]);
        still.walls[0].velocity = [0.0; 3];
        assert_eq!(still.drop_height(), 0.0);
        assert_eq!(still.speed_bound(0.0), MIN_SPEED_BOUND);
    }

    #[test]
    fn far_particles_are_refused_per_precision() {
        let mut s = scene([0.0; 3], [0.0; 3]);
        s.particles[0].position = [4.9, 0.0, 0.0];
        assert!(s.check_precision(Precision::F32, None).is_ok());
        s.particles[0].position = [0.0, -5.1, 0.0];
        let err = s
            .check_precision(Precision::F32, None)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("particles[0].position[1]") && err.contains("5e2 radii"),
            "{err}"
        );
        assert!(s.check_precision(Precision::F64, None).is_ok());
        assert!(s.check_precision(Precision::F32, Some(1e3)).is_ok());
        // Mixed precision keeps f64's limit: 10⁹ radii.
        assert!(s.check_precision(Precision::Mixed, None).is_ok());
        s.particles[0].position = [0.0, 0.0, 1.1e7];
        let err = s.check_precision(Precision::Mixed, None).unwrap_err();
        assert!(err.to_string().contains("1e9 radii"), "{err}");
    }
}
