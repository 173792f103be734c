//! The time step against a scene's characteristic times (the report is built by
//! `TimeStepReport::new` in [`super::scene`]), and what to do when it is too large.

/// What to do when the time step is too large for the scene's materials.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeStepPolicy {
    /// Refuse to build the simulation (`DemError::TimeStep`).
    Refuse,
    /// Print a warning with the numbers to standard error and go on.
    Warn,
}

/// The time step against the scene's characteristic times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeStepReport {
    /// The time step.
    pub dt: f64,
    /// Smallest Rayleigh time of any particle.
    pub rayleigh_time: f64,
    /// Shortest Hertz contact duration at the characteristic impact speed.
    pub contact_time: f64,
    /// The impact speed used for the contact time.
    pub impact_speed: f64,
}

impl TimeStepReport {
    /// `dt` as a fraction of the Rayleigh time.
    pub fn rayleigh_fraction(&self) -> f64 {
        self.dt / self.rayleigh_time
    }

    /// Time steps per contact duration.
    pub fn steps_per_contact(&self) -> f64 {
        self.contact_time / self.dt
    }

    /// Checks `dt ≤ max_rayleigh_fraction × t_R` and at least `min_steps_per_contact` steps per
    /// contact; returns a description of the first violated rule.
    pub fn violation(
        &self,
        max_rayleigh_fraction: f64,
        min_steps_per_contact: f64,
    ) -> Option<String> {
        if self.rayleigh_fraction() > max_rayleigh_fraction {
            return Some(format!(
                "dt = {:.4e} s is {:.1} % of the Rayleigh time {:.4e} s (limit {:.1} %)",
                self.dt,
                100.0 * self.rayleigh_fraction(),
                self.rayleigh_time,
                100.0 * max_rayleigh_fraction
            ));
        }
        if self.steps_per_contact() < min_steps_per_contact {
            return Some(format!(
                "dt = {:.4e} s gives {:.1} steps per Hertz contact of {:.4e} s at {:.3} m/s (limit {min_steps_per_contact})",
                self.dt,
                self.steps_per_contact(),
                self.contact_time,
                self.impact_speed
            ));
        }
        None
    }
}
