//! Conditions that end a scenario run before its end time ([`Until`]), checked at every output,
//! and what the run's summary says of the one that ended it ([`Stopped`]).

use dem_runtime::{DemError, Limit, Result};

use crate::scenarios::Sample;

/// A condition that ends a run before its end time, which stays the run's cap
/// ([`RunConfig::until`](crate::scenarios::RunConfig::until)). It is checked at every output
/// (each row of the CSV time series, the run's first row included), on that row's values; once
/// one is met, that row, its frame and a checkpoint are the run's last, as at the end time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Until {
    /// At rest: the particles' root-mean-square speed, sqrt(2 · kinetic energy / total mass)
    /// (the CSV's translational kinetic energy), is below `speed`.
    ///
    /// It counts only once the series has moved, once an earlier row of it (of this run, or of
    /// the run it resumes) had that speed at or above `speed`: a fill starts from rest, and a
    /// discharge from a fill at rest, and neither is to stop at its start. A series that never
    /// reaches `speed` runs to its end time.
    Rest {
        /// The speed, in m/s (finite and > 0).
        speed: f64,
    },
    /// Discharged: the sample's discharged mass ([`Sample::discharged_mass`], the hopper's mass
    /// below the orifice) is at least `fraction` of the total particle mass. Never met where the
    /// sample has no discharged mass.
    Discharged {
        /// The fraction of the total particle mass, in (0, 1].
        fraction: f64,
    },
}

/// A row of the CSV time series: time, kinetic energy, contacts, potential contacts, sample,
/// largest speed ([`RunSummary::rows`](crate::scenarios::RunSummary::rows)).
type Row = (f64, f64, u64, u64, Sample, f64);

impl Until {
    /// Checks the condition's value: [`Until::Rest`]'s speed finite and > 0,
    /// [`Until::Discharged`]'s fraction in (0, 1].
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] naming the field and its limit.
    pub fn check(&self) -> Result<()> {
        let (field, value, limit, ok) = match *self {
            Until::Rest { speed } => (
                "Until::Rest speed (m/s)",
                speed,
                Limit::Positive,
                speed > 0.0 && speed.is_finite(),
            ),
            Until::Discharged { fraction } => (
                "Until::Discharged fraction",
                fraction,
                Limit::Interval {
                    min: 0.0,
                    min_open: true,
                    max: 1.0,
                    max_open: false,
                },
                fraction > 0.0 && fraction <= 1.0,
            ),
        };
        if ok {
            Ok(())
        } else {
            Err(DemError::InvalidInput {
                field: field.into(),
                value: value.to_string(),
                limit,
            })
        }
    }

    /// The value measured at the last of `rows` when the condition is met there (`None` when it
    /// is not), for particles of `total_mass` kg: the root-mean-square speed in m/s, or the
    /// discharged fraction of the total mass.
    fn met(&self, rows: &[Row], total_mass: f64) -> Option<f64> {
        let (last, earlier) = rows.split_last()?;
        let total = total_mass;
        if total.is_nan() || total <= 0.0 {
            return None;
        }
        let rms = |row: &Row| (2.0 * row.1 / total).max(0.0).sqrt();
        match *self {
            Until::Rest { speed } => {
                let now = rms(last);
                (now < speed && earlier.iter().any(|r| rms(r) >= speed)).then_some(now)
            }
            Until::Discharged { fraction } => {
                let mass = last.4.discharged_mass?;
                (mass >= fraction * total).then_some(mass / total)
            }
        }
    }
}

/// The first of `until` met at the last of `rows` (particles of `total_mass` kg), as the run's
/// summary reports it.
pub(crate) fn first_met(until: &[Until], rows: &[Row], total_mass: f64) -> Option<Stopped> {
    let time = rows.last()?.0;
    until.iter().find_map(|u| {
        u.met(rows, total_mass).map(|measured| Stopped {
            until: *u,
            time,
            measured,
        })
    })
}

/// The stop condition that ended a run ([`RunSummary::stopped_by`]), where and with what value.
///
/// [`RunSummary::stopped_by`]: crate::scenarios::RunSummary::stopped_by
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stopped {
    /// The condition met (the first of the run's conditions met at that output).
    pub until: Until,
    /// Simulated time of the output where it was met, in s: the time of the run's last CSV
    /// row, frame and checkpoint.
    pub time: f64,
    /// What was measured there: the root-mean-square speed in m/s for [`Until::Rest`], the
    /// discharged fraction of the total particle mass for [`Until::Discharged`].
    pub measured: f64,
}

impl std::fmt::Display for Stopped {
    /// "at rest at t = 1.4943 s: root-mean-square speed 4.861e-2 m/s, below 0.05 m/s", or
    /// "discharged at t = 0.4010 s: 6.24 % of the particle mass below the orifice, a fraction of
    /// at least 0.05".
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.until {
            Until::Rest { speed } => write!(
                f,
                "at rest at t = {:.4} s: root-mean-square speed {:.3e} m/s, below {speed} m/s",
                self.time, self.measured
            ),
            Until::Discharged { fraction } => write!(
                f,
                "discharged at t = {:.4} s: {:.2} % of the particle mass below the orifice, a \
                 fraction of at least {fraction}",
                self.time,
                100.0 * self.measured
            ),
        }
    }
}
