//! The run loop over ranks: [`RankedRun`], one rank's [`RankSimulation`] with its ranks, as
//! the loop drives it. Totals are reduced over the ranks, each rank writes its own particles as
//! a piece of every ParaView frame (one `.pvtp` per frame names the pieces, and the `.pvd`
//! series opens them all), rank 0 writes the CSV, the index and the gathered checkpoint, and
//! shows the one progress line.

use std::path::Path;

use dem_runtime::{DemError, VtkSeries, Wall, farthest_and_smallest, write_particles_piece};

use crate::distributed::simulation::agree;
use crate::distributed::{Collective, DistributedError, RankSimulation};
use crate::scenarios::particles::SampledParticles;
use crate::scenarios::run::Sample;
use crate::scenarios::runnable::{Measured, Runnable, kinetic_and_fastest};

/// One rank's part of a run over ranks, as [`crate::scenarios::run`] drives it: every rank calls
/// `run` with its own `RankedRun` and the same configuration.
pub struct RankedRun<'a, C: Collective> {
    sim: &'a mut RankSimulation,
    comm: &'a C,
    particles: usize,
}

impl<C: Collective> std::fmt::Debug for RankedRun<'_, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RankedRun")
            .field("rank", &self.comm.rank())
            .field("particles", &self.particles)
            .finish()
    }
}

impl<'a, C: Collective> RankedRun<'a, C> {
    /// `sim` on the ranks of `comm`. Collective.
    pub fn new(sim: &'a mut RankSimulation, comm: &'a C) -> RankedRun<'a, C> {
        let mut count = [sim.owned_count() as u64];
        comm.sum_u64(&mut count);
        RankedRun {
            sim,
            comm,
            particles: count[0] as usize,
        }
    }

    /// This rank's local simulation (its owned particles and ghosts).
    pub fn simulation(&self) -> &dem_runtime::Simulation {
        self.sim.simulation()
    }

    fn agreed<T>(&self, result: Result<T, DemError>) -> Result<T, DistributedError> {
        agree(self.comm, self.sim.simulation().steps(), result)
    }
}

impl<C: Collective> Runnable for RankedRun<'_, C> {
    type Error = DistributedError;

    fn time(&self) -> f64 {
        self.sim.simulation().time()
    }

    fn dt(&self) -> f64 {
        self.sim.simulation().dt()
    }

    fn steps(&self) -> u64 {
        self.sim.simulation().steps()
    }

    fn particle_count(&self) -> usize {
        self.particles
    }

    fn ranks(&self) -> &dyn Collective {
        self.comm
    }

    fn step(&mut self) -> Result<(), DistributedError> {
        self.sim.step(self.comm)
    }

    fn check(&mut self) -> Result<(), DistributedError> {
        self.sim.check(self.comm)
    }

    fn agree<T>(&self, result: Result<T, DemError>) -> Result<T, DistributedError> {
        self.agreed(result)
    }

    fn measure(
        &self,
        sample: &mut dyn FnMut(&SampledParticles<'_>) -> Sample,
    ) -> Result<Measured, DistributedError> {
        let owned = self.agreed(self.sim.owned_particles())?;
        let stats = self.agreed(self.sim.simulation().search_stats())?;
        let contacts = self.sim.contact_count(self.comm)?;
        let mut potential = [stats.potential_contacts];
        self.comm.sum_u64(&mut potential);
        let particles = SampledParticles::of_rank(
            &owned.state.positions,
            &owned.state.velocities,
            &owned.masses,
            self.comm,
        );
        let (kinetic_energy, max_speed) = kinetic_and_fastest(&particles);
        Ok(Measured {
            kinetic_energy,
            contacts,
            potential_contacts: potential[0],
            sample: sample(&particles),
            max_speed,
            total_mass: particles.sum(|i| particles.masses[i]),
        })
    }

    fn write_frame(
        &self,
        series: &mut VtkSeries,
        walls: &[Wall],
        plane_extent: f64,
    ) -> Result<(), DistributedError> {
        let root = self.comm.rank() == 0;
        // The frame's number is rank 0's (it holds the index of a resumed series).
        let mut frame = [if root { series.next_frame() as u64 } else { 0 }];
        self.comm.sum_u64(&mut frame);
        let owned = self.agreed(self.sim.owned_particles())?;
        // Every piece's points in one precision: the whole run's extent decides.
        let (farthest, smallest) = farthest_and_smallest(&owned.state);
        let mut extent = [farthest, -smallest];
        self.comm.max_f64(&mut extent);
        let float64 = dem_runtime::points_need_float64(extent[0], -extent[1]);
        let ids: Vec<u32> = owned
            .ids
            .iter()
            .map(|&id| u32::try_from(id).unwrap_or(u32::MAX))
            .collect();
        let path = series.piece_path(frame[0] as usize, self.comm.rank());
        self.agreed(write_particles_piece(&path, &owned.state, &ids, float64))?;
        let index = match root {
            true => self.sim.simulation().wall_offsets().and_then(|offsets| {
                series.write_pieces_frame(
                    self.time(),
                    self.comm.size(),
                    float64,
                    walls,
                    &offsets,
                    plane_extent,
                )
            }),
            false => Ok(()),
        };
        self.agreed(index)
    }

    fn write_checkpoint(&self, path: &Path) -> Result<(), DistributedError> {
        let whole = self.sim.checkpoint(self.comm)?;
        self.agreed(whole.map_or(Ok(()), |c| c.write(path)))
    }

    fn save_after(&mut self, error: &DistributedError, path: &Path) {
        // Only an output's failure leaves a state that is the run's; a failed or outrun step
        // does not. Every rank comes here with the error (its own, or that another failed)
        // and decides the same.
        let output_failed = matches!(
            error,
            DistributedError::Dem(DemError::Io { .. }) | DistributedError::OtherRankFailed { .. }
        );
        if !self.comm.any(!output_failed) && self.check().is_ok() {
            let _ = self.write_checkpoint(path);
        }
    }

    fn rebuilds(&self) -> Result<u64, DistributedError> {
        let rebuilds = self.agreed(self.sim.simulation().rebuilds())?;
        let mut most = [rebuilds as f64];
        self.comm.max_f64(&mut most);
        Ok(most[0] as u64)
    }

    fn finish(&self) -> Result<(), DistributedError> {
        self.agreed(self.sim.simulation().device().finish())
    }
}
