//! What the run loop ([`crate::scenarios::run`]) drives: a simulation on one process
//! ([`Simulation`]) or one rank's part of a run over ranks
//! ([`RankedRun`](crate::scenarios::RankedRun)), behind one trait ([`Runnable`]).

use std::path::Path;

use dem_runtime::{DemError, Result, Simulation, VtkSeries, Wall};

use crate::distributed::{Collective, Serial};
use crate::scenarios::particles::SampledParticles;
use crate::scenarios::run::Sample;

/// The totals of one output, over every rank.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Kinetic energy of translation, J.
    pub kinetic_energy: f64,
    /// Pairs in contact, each once.
    pub contacts: u64,
    /// Candidates the contact search tested by distance (in a run over ranks: the sum of the
    /// ranks' searches, whose candidates include pairs of their ghosts).
    pub potential_contacts: u64,
    /// The scenario's measurements.
    pub sample: Sample,
    /// The largest speed, m/s.
    pub max_speed: f64,
    /// The particles' total mass, summed in the order [`SampledParticles::sum`] sums (a discharge
    /// that is complete has all of it below the orifice, to the last bit).
    pub total_mass: f64,
}

/// A simulation the run loop can drive. On one process every operation is local; over ranks
/// every one is collective (each rank calls them in the same order), and its errors are every
/// rank's: a rank's failure stops all of them at the same call.
pub trait Runnable {
    /// The error of a step or an output.
    type Error: From<DemError>;

    /// Simulated time, s.
    fn time(&self) -> f64;
    /// The time step, s.
    fn dt(&self) -> f64;
    /// Steps taken since the scene was built.
    fn steps(&self) -> u64;
    /// Particles of the whole run (all ranks').
    fn particle_count(&self) -> usize;
    /// The ranks of the run ([`Serial`] on one process): rank 0 writes the shared files (the
    /// CSV, the index, the checkpoint) and shows the progress.
    fn ranks(&self) -> &dyn Collective;
    /// One step.
    ///
    /// # Errors
    /// The step's, every rank's.
    fn step(&mut self) -> std::result::Result<(), Self::Error>;
    /// `count` steps, then the guards: the run loop's stride between outputs and checks. As
    /// [`Runnable::step`] `count` times and [`Runnable::check`], bit for bit; a
    /// [`Simulation`] fuses each step's closing half kick with the next one's kick and drift
    /// ([`Simulation::run`]), one pass over the particles fewer per step.
    ///
    /// # Errors
    /// A step's or the guards', every rank's.
    fn run(&mut self, count: u64) -> std::result::Result<(), Self::Error> {
        for _ in 0..count {
            self.step()?;
        }
        self.check()
    }
    /// The guards ([`Simulation::check`]).
    ///
    /// # Errors
    /// A raised guard, every rank's.
    fn check(&mut self) -> std::result::Result<(), Self::Error>;
    /// `result`, this rank's, as every rank's outcome: an error on any rank is an error on all.
    ///
    /// # Errors
    /// This rank's error, or that another rank failed.
    fn agree<T>(&self, result: Result<T>) -> std::result::Result<T, Self::Error>;
    /// The totals of an output, with the scenario's `sample`.
    ///
    /// # Errors
    /// A transfer failure.
    fn measure(
        &self,
        sample: &mut dyn FnMut(&SampledParticles<'_>) -> Sample,
    ) -> std::result::Result<Measured, Self::Error>;
    /// Writes the particles and walls as frame [`VtkSeries::next_frame`] of `series` (rank 0's
    /// holds the index; every rank writes its piece).
    ///
    /// # Errors
    /// A transfer failure, [`DemError::Io`].
    fn write_frame(
        &self,
        series: &mut VtkSeries,
        walls: &[Wall],
        plane_extent: f64,
    ) -> std::result::Result<(), Self::Error>;
    /// Writes the run's checkpoint to `path` (rank 0 writes the whole run's).
    ///
    /// # Errors
    /// A transfer failure, a step that failed part-way, [`DemError::Io`].
    fn write_checkpoint(&self, path: &Path) -> std::result::Result<(), Self::Error>;
    /// After `error` ended the run: writes the checkpoint to `path` when the state is still a
    /// good one (after an I/O error, say), and leaves the last good one otherwise.
    fn save_after(&mut self, error: &Self::Error, path: &Path);
    /// Rebuilds of the skin lists so far (the most of any rank).
    ///
    /// # Errors
    /// A transfer failure.
    fn rebuilds(&self) -> std::result::Result<u64, Self::Error>;
    /// Waits for the device.
    ///
    /// # Errors
    /// A device failure.
    fn finish(&self) -> std::result::Result<(), Self::Error>;
}

/// The kinetic energy and largest speed of `velocities` with `masses`, summed in order.
pub(crate) fn kinetic_and_fastest(particles: &SampledParticles<'_>) -> (f64, f64) {
    let speed2 = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    let kinetic = particles.sum(|i| 0.5 * particles.masses[i] * speed2(&particles.velocities[i]));
    let fastest = particles
        .max(|i| speed2(&particles.velocities[i]).sqrt())
        .max(0.0);
    (kinetic, fastest)
}

impl Runnable for Simulation {
    type Error = DemError;

    fn time(&self) -> f64 {
        Simulation::time(self)
    }

    fn dt(&self) -> f64 {
        Simulation::dt(self)
    }

    fn steps(&self) -> u64 {
        Simulation::steps(self)
    }

    fn particle_count(&self) -> usize {
        Simulation::particle_count(self)
    }

    fn ranks(&self) -> &dyn Collective {
        &Serial
    }

    fn step(&mut self) -> Result<()> {
        Simulation::step(self)
    }

    fn run(&mut self, count: u64) -> Result<()> {
        Simulation::run(self, count)
    }

    fn check(&mut self) -> Result<()> {
        Simulation::check(self)
    }

    fn agree<T>(&self, result: Result<T>) -> Result<T> {
        result
    }

    fn measure(&self, sample: &mut dyn FnMut(&SampledParticles<'_>) -> Sample) -> Result<Measured> {
        let state = self.state()?;
        let stats = self.search_stats()?;
        let particles =
            SampledParticles::of_one_process(&state.positions, &state.velocities, self.masses());
        let (kinetic_energy, max_speed) = kinetic_and_fastest(&particles);
        Ok(Measured {
            kinetic_energy,
            contacts: self.contact_count()?,
            potential_contacts: stats.potential_contacts,
            sample: sample(&particles),
            max_speed,
            total_mass: particles.sum(|i| particles.masses[i]),
        })
    }

    fn write_frame(&self, series: &mut VtkSeries, walls: &[Wall], plane_extent: f64) -> Result<()> {
        series.write_frame(
            self.time(),
            &self.state()?,
            walls,
            &self.wall_offsets()?,
            plane_extent,
        )
    }

    fn write_checkpoint(&self, path: &Path) -> Result<()> {
        self.checkpoint()?.write(path)
    }

    fn save_after(&mut self, _error: &DemError, path: &Path) {
        // A whole step that passes the guards (after an I/O or transfer error) is saved; an
        // unstable state is not, nor one of a step that failed part-way (`checkpoint` refuses
        // it: `DemError::IncompleteStep`).
        if Simulation::check(self).is_ok()
            && let Ok(c) = self.checkpoint()
        {
            let _ = c.write(path);
        }
    }

    fn rebuilds(&self) -> Result<u64> {
        Simulation::rebuilds(self)
    }

    fn finish(&self) -> Result<()> {
        self.device().finish()
    }
}
