//! Checkpoints over ranks: the whole run gathered on rank 0 into one ordinary [`Checkpoint`],
//! and a run over any number of ranks restored from one (docs/design-distributed.md, step 5).
//!
//! The gathered checkpoint holds every particle in global id order with its exact device state,
//! its springs and its wall contacts, as [`ParticlePiece`]s of the owners' checkpoints. It is
//! the file a single-rank run would have written at that step, as far as the state goes: the
//! run over ranks is the single-rank run with `reorder_interval` 0, bit for bit. Its skin lists
//! are the owners' (each rank rebuilds its lists on its own; the lists' extra entries, pairs
//! within the skin that do not touch, carry zero springs and change no result). So it restarts
//! on one rank ([`dem_runtime::Simulation::from_checkpoint`]) or on any number
//! ([`RankSimulation::from_checkpoint`]), and both continue as the single-rank run would have,
//! bit for bit. Rank 0 holds the whole system while it gathers or restores (host memory).

use std::path::Path;

use dem_runtime::{Checkpoint, DemError, Device, ParticlePiece, SimulationOptions};

use crate::distributed::collective::Collective;
use crate::distributed::decomposition::Decomposition;
use crate::distributed::migration::{decode, distribute, encode};
use crate::distributed::simulation::{
    DistributedError, RankSimulation, agree, local_options, skin_and_reach,
};

/// The whole checkpoint from every rank's owned pieces (partners by global id): the pieces in
/// id order, which must be the ids `0..n`, each once.
fn assemble_gathered(frame: &Checkpoint, gathered: &[Vec<u8>]) -> Result<Checkpoint, DemError> {
    let mut all = Vec::new();
    for bytes in gathered {
        all.extend(decode(bytes)?);
    }
    all.sort_by_key(|(id, _, _)| *id);
    if let Some((k, (id, _, _))) = all
        .iter()
        .enumerate()
        .find(|(k, (id, _, _))| *id != *k as u64)
    {
        return Err(DemError::InvalidInput {
            field: "gathered particles".into(),
            value: format!("id {id} in place {k}"),
            limit: "every global id from 0 once, from its owner".into(),
        });
    }
    let pieces: Vec<ParticlePiece> = all.into_iter().map(|(_, _, piece)| piece).collect();
    frame.assemble(&pieces)
}

impl RankSimulation {
    /// The whole run's checkpoint on rank 0 (`None` on the other ranks): every particle in
    /// global id order with its state, springs and wall contacts (see the module's
    /// documentation). Write it with [`Checkpoint::write`]; one rank or any number restart from
    /// it. Collective.
    ///
    /// # Errors
    /// A rank's checkpoint or the assembly ([`DistributedError::Dem`]), or another rank's.
    pub fn checkpoint(
        &self,
        comm: &impl Collective,
    ) -> Result<Option<Checkpoint>, DistributedError> {
        let step = self.sim.steps();
        let local = agree(comm, step, self.sim.checkpoint())?;
        let mut bytes = Vec::new();
        for (id, piece) in self.owned_pieces(&local) {
            encode(id, true, &piece, &mut bytes);
        }
        let gathered = comm.gather_to(0, bytes);
        let whole = match comm.rank() {
            0 => assemble_gathered(&local, &gathered).map(Some),
            _ => Ok(None),
        };
        agree(comm, step, whole)
    }

    /// A run over the ranks restored from `checkpoint`, which rank 0 passes (the other ranks
    /// pass `None`): a checkpoint of one rank or of [`RankSimulation::checkpoint`], written by
    /// any number of ranks. The particles are decomposed afresh and sent to their owners and as
    /// ghosts with their springs and wall contacts; the run continues as the single-rank run
    /// with `reorder_interval` 0 continues from the checkpoint, bit for bit (a checkpoint of a
    /// renumbered run restores in id order: the same state, another summation order from then
    /// on). `options` as for [`RankSimulation::new`]. Collective.
    ///
    /// # Errors
    /// A checkpoint that does not restore with these options ([`DistributedError::Dem`]), or
    /// another rank's error.
    pub fn from_checkpoint(
        device: &Device,
        checkpoint: Option<&Checkpoint>,
        options: &SimulationOptions,
        comm: &impl Collective,
    ) -> Result<RankSimulation, DistributedError> {
        let me = comm.rank();
        let mine = checkpoint.filter(|_| me == 0);
        // The run without its particles, from rank 0 to every rank.
        let frame = match mine {
            Some(c) => c.frame_to_bytes(),
            None if me == 0 => Err(DemError::InvalidInput {
                field: "checkpoint".into(),
                value: "None on rank 0".into(),
                limit: "rank 0 passes the checkpoint to restore".into(),
            }),
            None => Ok(Vec::new()),
        };
        let frame = agree(comm, 0, frame)?;
        let sent = comm.all_to_all(match me {
            0 => vec![frame; comm.size()],
            _ => vec![Vec::new(); comm.size()],
        });
        let frame = sent.first().map_or(&[][..], Vec::as_slice);
        let frame = Checkpoint::frame_from_bytes(frame, Path::new("<rank 0's checkpoint>"));
        let frame = agree(comm, 0, frame)?;
        let step = frame.steps;
        let pieces: Vec<(u64, ParticlePiece)> =
            mine.map_or_else(Vec::new, |c| (0u64..).zip(c.pieces()).collect());
        let radii = pieces.iter().map(|(_, p)| p.particle.radius);
        let (skin, reach) = skin_and_reach(radii, options, comm);
        let centres: Vec<[f64; 3]> = pieces.iter().map(|(_, p)| p.particle.position).collect();
        let decomposition = Decomposition::bisect(&centres, comm);
        let part = distribute(
            comm,
            step,
            device,
            &local_options(options, skin),
            &frame,
            &decomposition,
            reach,
            &pieces,
        )?;
        let mut ranked = RankSimulation::from_part(
            comm,
            device,
            part,
            options,
            decomposition,
            (skin, reach),
            frame.scene.gravity,
        )?;
        // A restart whose walls changed evaluated the forces afresh, the ghosts' without their
        // contacts beyond the layer: their owners' replace them before the first kick.
        ranked.sync_ghosts(comm, step)?;
        Ok(ranked)
    }
}
