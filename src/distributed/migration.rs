//! The migration of a simulation over ranks: every rank's owned particles sent, with their
//! springs and wall contacts, to the owners of their positions and as ghosts to the ranks within
//! reach; the regions rebalanced first when the counts have drifted apart; each rank's
//! simulation restored from the pieces it got (docs/design-distributed.md, step 2).
//!
//! A particle travels as a [`ParticlePiece`] of its owner's checkpoint, its contacts' partners
//! named by global id. The receiving rank orders its pieces by global id (the order of the
//! single-rank run), names the partners by their new local ids and drops the contacts with
//! particles it does not hold (they are beyond its ghost layer, out of reach of every particle
//! it owns). The restored simulation continues bit for bit as the old one would have: its state,
//! forces and springs are the owners' ([`dem_runtime::Simulation::from_checkpoint`]).

use dem_runtime::{Checkpoint, DemError, Device, ParticlePiece, Simulation, SimulationOptions};

use crate::distributed::collective::Collective;
use crate::distributed::decomposition::Decomposition;
use crate::distributed::simulation::{DistributedError, Layout, RankSimulation, agree};

/// A piece on the wire: the particle's global id, whether the receiver owns it, and the piece.
pub(crate) fn encode(id: u64, owned: bool, piece: &ParticlePiece, out: &mut Vec<u8>) {
    out.extend_from_slice(&id.to_le_bytes());
    out.push(u8::from(owned));
    piece.encode(out);
}

/// The pieces of one rank's message: (global id, owned, piece).
pub(crate) fn decode(mut bytes: &[u8]) -> Result<Vec<(u64, bool, ParticlePiece)>, DemError> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        let Some((head, rest)) = bytes.split_at_checked(9) else {
            return Err(DemError::InvalidInput {
                field: "migrated particles".into(),
                value: format!("{} bytes", bytes.len()),
                limit: "a piece starts with 9 bytes".into(),
            });
        };
        let mut id = [0u8; 8];
        id.copy_from_slice(&head[..8]);
        let (piece, rest) = ParticlePiece::decode(rest)?;
        out.push((u64::from_le_bytes(id), head[8] != 0, piece));
        bytes = rest;
    }
    Ok(out)
}

/// What a rank holds after a distribution of pieces: its restored simulation and, for each
/// local particle in global id order, its id, whether the rank owns it, and its centre.
pub(crate) struct Distributed {
    pub(crate) sim: Simulation,
    pub(crate) ids: Vec<u64>,
    pub(crate) roles: Vec<bool>,
    pub(crate) centres: Vec<[f64; 3]>,
}

/// Sends each of this rank's `pieces` (global id, piece with partners by global id) to the
/// owner of its position and as a ghost to the ranks within `reach`, and restores this rank's
/// simulation from what arrives, with `frame`'s run (materials, walls, step, ...). Collective;
/// `step` names the step in the errors.
#[allow(clippy::too_many_arguments)]
pub(crate) fn distribute(
    comm: &impl Collective,
    step: u64,
    device: &Device,
    options: &SimulationOptions,
    frame: &Checkpoint,
    decomposition: &Decomposition,
    reach: f64,
    pieces: &[(u64, ParticlePiece)],
) -> Result<Distributed, DistributedError> {
    let me = comm.rank();
    let mut outgoing = vec![Vec::new(); comm.size()];
    for (id, piece) in pieces {
        let x = piece.particle.position;
        let owner = decomposition.owner(x);
        encode(*id, true, piece, &mut outgoing[owner]);
        for q in decomposition.within_reach(x, reach, owner) {
            encode(*id, false, piece, &mut outgoing[q]);
        }
    }
    let received = comm.all_to_all(outgoing);
    let arrived: Result<Vec<_>, DemError> = received.iter().map(|bytes| decode(bytes)).collect();
    let mut arrived: Vec<(u64, bool, ParticlePiece)> =
        agree(comm, step, arrived)?.into_iter().flatten().collect();
    arrived.sort_by_key(|(id, _, _)| *id);
    let ids: Vec<u64> = arrived.iter().map(|(id, _, _)| *id).collect();
    let roles: Vec<bool> = arrived.iter().map(|(_, owned, _)| *owned).collect();
    let mut pieces: Vec<ParticlePiece> = arrived.into_iter().map(|(_, _, p)| p).collect();
    for piece in &mut pieces {
        piece
            .contacts
            .retain_mut(|c| match ids.binary_search(&c.partner) {
                Ok(local) => {
                    c.partner = local as u64;
                    true
                }
                Err(_) => false,
            });
    }
    let restored = if roles.iter().any(|&owned| owned) {
        frame
            .assemble(&pieces)
            .and_then(|assembled| Simulation::from_checkpoint(device, &assembled, options))
    } else {
        Err(DemError::InvalidInput {
            field: format!("particles of rank {me}"),
            value: "0".into(),
            limit: "every rank must own a particle (fewer ranks, or a smaller imbalance bound)"
                .into(),
        })
    };
    let sim = agree(comm, step, restored)?;
    let centres = pieces.iter().map(|p| p.particle.position).collect();
    Ok(Distributed {
        sim,
        ids,
        roles,
        centres,
    })
}

impl RankSimulation {
    /// The pieces of the particles this rank owns in `checkpoint` (its simulation's), with
    /// their global ids and their partners named by global id.
    pub(crate) fn owned_pieces(&self, checkpoint: &Checkpoint) -> Vec<(u64, ParticlePiece)> {
        checkpoint
            .pieces()
            .into_iter()
            .enumerate()
            .filter(|(i, _)| self.owned.binary_search(i).is_ok())
            .map(|(i, mut piece)| {
                for c in &mut piece.contacts {
                    c.partner = self.ids[c.partner as usize];
                }
                (self.ids[i], piece)
            })
            .collect()
    }

    /// Migrates every rank's particles (see the module's documentation), after `step`.
    /// Collective.
    pub(crate) fn migrate(
        &mut self,
        comm: &impl Collective,
        step: u64,
    ) -> Result<(), DistributedError> {
        let checkpoint = agree(comm, step, self.sim.checkpoint())?;
        let owned = self.owned_pieces(&checkpoint);
        // Rebalanced when the largest count passes the mean by the bound.
        let mut largest = [owned.len() as f64];
        comm.max_f64(&mut largest);
        let mut total = [owned.len() as u64];
        comm.sum_u64(&mut total);
        let mean = total[0] as f64 / comm.size() as f64;
        if largest[0] > (1.0 + self.max_imbalance) * mean {
            let centres: Vec<[f64; 3]> = owned.iter().map(|(_, p)| p.particle.position).collect();
            self.decomposition = Decomposition::bisect(&centres, comm);
            self.rebalances += 1;
        }
        let d = distribute(
            comm,
            step,
            &self.device,
            &self.options,
            &checkpoint,
            &self.decomposition,
            self.reach,
            &owned,
        )?;
        let layout = Layout::new(&d, &self.decomposition, self.reach, comm.rank());
        let layout = agree(comm, step, layout)?;
        self.sim = d.sim;
        self.ids = d.ids;
        self.apply(layout);
        self.migrations += 1;
        Ok(())
    }
}
