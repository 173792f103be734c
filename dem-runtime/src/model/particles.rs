//! Particles on the host: a particle of a scene, their validation, and a state read back.

use crate::error::{DemError, Limit, Result};

/// One spherical particle at time 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Centre in m.
    pub position: [f64; 3],
    /// Velocity in m/s.
    pub velocity: [f64; 3],
    /// Angular velocity in rad/s.
    pub angular_velocity: [f64; 3],
    /// Radius in m (> 0).
    pub radius: f64,
    /// Index into [`Scene::materials`](crate::Scene::materials).
    pub material: usize,
}

impl Particle {
    /// A particle at rest.
    pub fn at(position: [f64; 3], radius: f64, material: usize) -> Particle {
        Particle {
            position,
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
            radius,
            material,
        }
    }

    /// The same particle with a velocity.
    pub fn with_velocity(mut self, velocity: [f64; 3]) -> Particle {
        self.velocity = velocity;
        self
    }

    /// Mass for the given material density.
    pub fn mass(&self, density: f64) -> f64 {
        density * 4.0 / 3.0 * std::f64::consts::PI * self.radius.powi(3)
    }
}

/// Particle state read back from the device.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleStates {
    /// Centres.
    pub positions: Vec<[f64; 3]>,
    /// Radii.
    pub radii: Vec<f64>,
    /// Velocities.
    pub velocities: Vec<[f64; 3]>,
    /// Angular velocities (zero when the scene has no rotation).
    pub angular_velocities: Vec<[f64; 3]>,
}

/// Largest particle count: particle ids are non-negative `int`s in the device's guard words.
pub const MAX_PARTICLES: usize = i32::MAX as usize;

/// Checks positions and radii: equal lengths, 1 ..= [`MAX_PARTICLES`] particles, finite
/// coordinates, finite positive radii. Returns the largest radius.
///
/// # Errors
/// [`DemError::InvalidInput`] naming the field, the particle and the limit.
pub fn validate_particles(centres: &[[f64; 3]], radii: &[f64]) -> Result<f64> {
    if centres.len() != radii.len() {
        return Err(DemError::InvalidInput {
            field: "radii.len()".into(),
            value: radii.len().to_string(),
            limit: format!("must equal positions.len() = {}", centres.len()).into(),
        });
    }
    if centres.is_empty() || centres.len() > MAX_PARTICLES {
        return Err(DemError::InvalidInput {
            field: "positions.len()".into(),
            value: centres.len().to_string(),
            limit: Limit::closed(1.0, MAX_PARTICLES as f64),
        });
    }
    let mut max_radius: f64 = 0.0;
    for (i, (c, &r)) in centres.iter().zip(radii).enumerate() {
        if let Some(axis) = c.iter().position(|v| !v.is_finite()) {
            return Err(DemError::InvalidInput {
                field: format!("positions[{i}][{axis}]"),
                value: c[axis].to_string(),
                limit: Limit::Finite,
            });
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(DemError::InvalidInput {
                field: format!("radii[{i}]"),
                value: r.to_string(),
                limit: Limit::Positive,
            });
        }
        max_radius = max_radius.max(r);
    }
    Ok(max_radius)
}
