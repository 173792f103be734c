//! Recording a single impact: the measurements of the Chung & Ooi benchmark tests.

use crate::error::{DemError, Result};
use crate::model::particles::ParticleStates;
use crate::solver::Simulation;

/// What one impact looks like from particle 0.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImpactRecord {
    /// Largest overlap.
    pub max_overlap: f64,
    /// Largest magnitude of the force on particle 0 while in contact.
    pub max_force: f64,
    /// From the first touch to the separation, both interpolated linearly between steps.
    pub duration: f64,
    /// Velocity of particle 0 after separation.
    pub velocity: [f64; 3],
    /// Angular velocity of particle 0 after separation.
    pub angular_velocity: [f64; 3],
    /// Steps taken until separation.
    pub steps: u64,
}

/// Steps until a contact has begun and ended, reading the state back every step and
/// measuring `overlap(state)` (positive in contact). The run must start apart.
///
/// # Errors
/// [`DemError::InvalidInput`] when the run starts in contact or the contact does not end
/// within `max_steps`; device errors and overflows.
pub fn record_impact(
    sim: &mut Simulation,
    overlap: impl Fn(&ParticleStates) -> f64,
    max_steps: u64,
) -> Result<ImpactRecord> {
    let mut record = ImpactRecord::default();
    let mut previous = (sim.time(), overlap(&sim.state()?));
    if previous.1 >= 0.0 {
        return Err(DemError::InvalidInput {
            field: "overlap at the start".into(),
            value: previous.1.to_string(),
            limit: "an impact must start apart (overlap < 0)".into(),
        });
    }
    let mut start = None;
    for step in 1..=max_steps {
        sim.step()?;
        let s = sim.state()?;
        let now = overlap(&s);
        let t = sim.time();
        if now > 0.0 {
            let f = sim.forces()?[0];
            record.max_overlap = record.max_overlap.max(now);
            record.max_force = record
                .max_force
                .max((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt());
            if start.is_none() {
                start = Some(previous.0 + (t - previous.0) * (-previous.1) / (now - previous.1));
            }
        } else if let Some(t0) = start {
            let t1 = previous.0 + (t - previous.0) * previous.1 / (previous.1 - now);
            record.duration = t1 - t0;
            record.velocity = s.velocities[0];
            record.angular_velocity = s.angular_velocities[0];
            record.steps = step;
            sim.check()?;
            return Ok(record);
        }
        previous = (t, now);
    }
    Err(DemError::InvalidInput {
        field: "max_steps".into(),
        value: max_steps.to_string(),
        limit: "the contact did not begin and end within this many steps".into(),
    })
}
