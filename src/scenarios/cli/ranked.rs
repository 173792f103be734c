//! A prepared run over ranks: every rank prepares the same command line, takes its own device,
//! builds its part of the simulation and runs the same loop; rank 0 prints, writes the shared
//! files and the picture.

use dem_runtime::{Device, Result, Wall};

use super::execute::{Outcome, Picture, eye, report, sample, time_step_line};
use super::prepare::{Prepared, Source};
use crate::distributed::simulation::agree;
use crate::distributed::{Collective, DistributedError, RankSimulation};
use crate::scenarios::{RankedRun, Runnable, avalanche, hopper, run};

/// Environment variables that MPI launchers set to a process's rank among those of its node
/// (Open MPI, MPICH and Intel MPI, Slurm), first found first.
pub const LOCAL_RANK_ENV: [&str; 3] = [
    "OMPI_COMM_WORLD_LOCAL_RANK",
    "MPI_LOCALRANKID",
    "SLURM_LOCALID",
];

/// This process's rank among the ranks of its node, from the launcher's environment
/// ([`LOCAL_RANK_ENV`]), else `rank`.
pub fn local_rank(rank: usize) -> usize {
    LOCAL_RANK_ENV
        .iter()
        .find_map(|name| std::env::var(name).ok()?.trim().parse().ok())
        .unwrap_or(rank)
}

impl Prepared {
    /// The device of local rank `local` (see [`local_rank`]) in a run over ranks: the one of
    /// `--device` (else `DEM_DEVICE`) on every rank where one is given; otherwise the node's
    /// GPUs in turn (local rank `k` takes GPU `k mod GPUs`: one rank per GPU), else the first
    /// device (PoCL's CPU device, shared by the ranks).
    ///
    /// # Errors
    /// Those of [`Prepared::device`].
    pub fn rank_device(&self, local: usize) -> Result<Device> {
        let chosen = self.device.is_some() || std::env::var(dem_runtime::DEVICE_ENV).is_ok();
        if chosen {
            return self.device();
        }
        let gpus: Vec<_> = dem_runtime::list_devices()?
            .into_iter()
            .map(|(info, _)| info)
            .filter(|info| info.is_gpu)
            .collect();
        match gpus.get(local % gpus.len().max(1)) {
            Some(gpu) => Device::select(Some(&format!(
                "{}:{}",
                gpu.platform_index, gpu.device_index
            ))),
            None => self.device(),
        }
    }

    /// Wraps a runtime error of this rank caused by the options in the options that caused it.
    fn in_options_ranked(&self, e: DistributedError) -> DistributedError {
        match e {
            DistributedError::Dem(e) => DistributedError::Dem(self.in_options(e)),
            other => other,
        }
    }

    /// This rank's part of the simulation on `device` (the scene's particles built on rank 0,
    /// its walls, materials and physics on every rank; or the checkpoint, restored from rank
    /// 0's) with the scene's walls. Collective.
    ///
    /// # Errors
    /// The scene's and the simulation's errors on any rank.
    pub fn ranked_simulation(
        &self,
        device: &Device,
        comm: &impl Collective,
    ) -> std::result::Result<(RankSimulation, Vec<Wall>), DistributedError> {
        let root = comm.rank() == 0;
        let scene = match &self.source {
            Source::Checkpoint(c) => {
                let ranked =
                    RankSimulation::from_checkpoint(device, root.then_some(c), &self.options, comm);
                let ranked = ranked.map_err(|e| self.in_options_ranked(e))?;
                return Ok((ranked, c.scene.walls.clone()));
            }
            // Rank 0 builds the particles; the others only the walls, materials and physics.
            Source::Fill { radius, side } if root => hopper::fill_scene(*radius, *side),
            Source::Fill { radius, side } => hopper::fill_template(*radius, *side),
            Source::Avalanche { count, radius } if root => avalanche::scene(*count, *radius),
            Source::Avalanche { count, radius } => avalanche::template(*count, *radius),
        };
        let mut scene = agree(comm, 0, scene.map_err(|e| self.in_options(e)))?;
        if !root {
            scene.particles = Vec::new();
        }
        let ranked = RankSimulation::new(device, &scene, &self.options, comm)
            .map_err(|e| self.in_options_ranked(e))?;
        Ok((ranked, scene.walls))
    }

    /// Runs the whole thing over the ranks of `comm`, as [`Prepared::execute`] on one process:
    /// each rank on its device ([`Prepared::rank_device`]); the totals, the frames' pieces and
    /// the checkpoint of every rank (`crate::scenarios::RankedRun`); rank 0 prints the notes,
    /// the run, the one progress line, the picture (of the state gathered on it) and the
    /// report. The whole plan is checked against the device on one rank only (over several,
    /// each rank holds a part). Collective.
    ///
    /// # Errors
    /// Those of [`Prepared::execute`] on any rank (the rank's own, or
    /// [`DistributedError::OtherRankFailed`]), and those of stepping over ranks.
    pub fn execute_ranked(
        self,
        comm: &impl Collective,
    ) -> std::result::Result<Outcome, DistributedError> {
        let root = comm.rank() == 0;
        if root {
            for note in &self.notes {
                say!("{note}");
            }
        }
        let device = agree(comm, 0, self.rank_device(local_rank(comm.rank())))?;
        if comm.size() == 1 {
            agree(comm, 0, self.check_device(&device))?;
        }
        let (mut ranked, walls) = self.ranked_simulation(&device, comm)?;
        let scenario = self.scenario;
        let mut this_rank = RankedRun::new(&mut ranked, comm);
        let particles = this_rank.particle_count();
        if root {
            say!(
                "{} over {} ranks (rank 0 on {})",
                self.headline(particles),
                comm.size(),
                device.info()
            );
            say!("{}", time_step_line(this_rank.simulation()));
        }
        let summary = run(&mut this_rank, &walls, &self.config, |p| {
            sample(scenario, p)
        })?;
        let png = match self.png {
            true => self.write_ranked_png(&ranked, &walls, comm)?,
            false => None,
        };
        let time = ranked.simulation().time();
        if root {
            report(time, particles, scenario, &summary);
        }
        Ok(Outcome {
            summary,
            particles,
            png,
        })
    }

    /// The picture of the state gathered on rank 0, written there (its path on rank 0, `None`
    /// elsewhere). Collective.
    fn write_ranked_png(
        &self,
        ranked: &RankSimulation,
        walls: &[Wall],
        comm: &impl Collective,
    ) -> std::result::Result<Option<std::path::PathBuf>, DistributedError> {
        let state = ranked.gathered_state(comm)?;
        let sim = ranked.simulation();
        let written = state.map(|state| -> Result<std::path::PathBuf> {
            let picture = Picture {
                walls,
                offsets: &sim.wall_offsets()?,
                time: sim.time(),
                domain: self.scenario.domain(),
                eye: eye(self.scenario),
            };
            let path = self
                .config
                .out
                .join(format!("{}.png", self.scenario.name()));
            let path = picture.write(&state, &path)?;
            say!("wrote {}", path.display());
            Ok(path)
        });
        agree(comm, sim.steps(), written.transpose())
    }
}

/// The first rank whose own error ended the run over `comm` (not only that another failed):
/// the one that reports it. Collective.
pub fn reporting_rank(error: &DistributedError, comm: &impl Collective) -> usize {
    let own = !matches!(error, DistributedError::OtherRankFailed { .. });
    let mut first = [if own {
        comm.rank() as f64
    } else {
        f64::INFINITY
    }];
    comm.min_f64(&mut first);
    if first[0].is_finite() {
        first[0] as usize
    } else {
        0
    }
}
