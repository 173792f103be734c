//! The ghost exchange of a simulation over ranks: the boundary particles' rows sent to the ranks
//! that hold them as ghosts, and the ghosts' rows that arrive. Inside a step only the forces and
//! torques travel (a ghost's position and velocities are its owner's already: its kicks and
//! drifts repeat its owner's arithmetic, on devices that compute alike); the whole states after
//! an evaluation of its own (the first, a restart's). A migration restores every ghost from its
//! owner's piece.

use dem_runtime::{DemError, ParticleForces, ParticleOverwrite};

use crate::distributed::collective::Collective;
use crate::distributed::simulation::{DistributedError, RankSimulation, agree};

/// What the exchange moves of a particle, as words on the wire (after its global id).
pub(crate) trait Row: Sized {
    /// The number of f64 words.
    const WORDS: usize;
    /// Appends the words, little-endian.
    fn encode(&self, out: &mut Vec<u8>);
    /// The row of `WORDS` words.
    fn decode(word: impl Fn(usize) -> f64) -> Self;
}

impl Row for ParticleOverwrite {
    const WORDS: usize = 15;

    fn encode(&self, out: &mut Vec<u8>) {
        for v in [
            self.position,
            self.velocity,
            self.angular_velocity,
            self.force,
            self.torque,
        ] {
            for x in v {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
    }

    fn decode(word: impl Fn(usize) -> f64) -> Self {
        let v = |k: usize| std::array::from_fn(|a| word(3 * k + a));
        ParticleOverwrite {
            position: v(0),
            velocity: v(1),
            angular_velocity: v(2),
            force: v(3),
            torque: v(4),
        }
    }
}

impl Row for ParticleForces {
    const WORDS: usize = 6;

    fn encode(&self, out: &mut Vec<u8>) {
        for x in self.force.into_iter().chain(self.torque) {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }

    fn decode(word: impl Fn(usize) -> f64) -> Self {
        ParticleForces {
            force: std::array::from_fn(&word),
            torque: std::array::from_fn(|a| word(3 + a)),
        }
    }
}

/// The first byte of every message of the exchange: whether its sender read its rows.
const SENT: u8 = 1;
const FAILED: u8 = 0;

impl RankSimulation {
    /// Sends the boundary particles' rows (`read`: one for each particle of `sets.boundary`,
    /// with what the caller keeps for after the exchange, `T`) to the ranks holding them as
    /// ghosts; returns the ghosts' rows in the order of `sets.ghosts` and the `T`, or `None`
    /// when another rank failed before the exchange (it sent no rows; its error is its own).
    /// Collective on every path: a rank whose read failed still takes part (sending nothing
    /// but that it failed) and returns its error after.
    pub(crate) fn exchange<R: Row, T>(
        &self,
        comm: &impl Collective,
        read: Result<(Vec<R>, T), DemError>,
    ) -> Result<Option<(Vec<R>, T)>, DemError> {
        let bytes_per_row = 8 + 8 * R::WORDS;
        let rows = read.as_ref().map_or(&[][..], |(r, _)| r.as_slice());
        let boundary = self.sets.boundary.ids();
        let outgoing = self
            .send
            .iter()
            .map(|sent| {
                let mut bytes = Vec::with_capacity(1 + sent.len() * bytes_per_row);
                bytes.push(if read.is_ok() { SENT } else { FAILED });
                for &row in sent.iter().filter(|_| read.is_ok()) {
                    bytes.extend_from_slice(&self.ids[boundary[row]].to_le_bytes());
                    rows[row].encode(&mut bytes);
                }
                bytes
            })
            .collect();
        let received = comm.all_to_all(outgoing);
        let (_, kept) = read?;
        if received.iter().any(|bytes| bytes.first() != Some(&SENT)) {
            return Ok(None);
        }
        let mut ghosts: Vec<Option<R>> = std::iter::repeat_with(|| None)
            .take(self.ghosts.len())
            .collect();
        for bytes in &received {
            for chunk in bytes[1..].chunks_exact(bytes_per_row) {
                let word = |k: usize| {
                    let mut w = [0u8; 8];
                    w.copy_from_slice(&chunk[8 * k..8 * k + 8]);
                    w
                };
                let id = u64::from_le_bytes(word(0));
                let local = self.ids.binary_search(&id).ok();
                if let Some(g) = local.and_then(|i| self.ghosts.binary_search(&i).ok()) {
                    ghosts[g] = Some(R::decode(|k| f64::from_le_bytes(word(1 + k))));
                }
            }
        }
        let ghosts: Option<Vec<R>> = ghosts.into_iter().collect();
        let ghosts = ghosts.ok_or_else(|| DemError::InvalidInput {
            field: "ghosts".into(),
            value: "incomplete".into(),
            limit: "every ghost's owner sends its row in every step".into(),
        })?;
        Ok(Some((ghosts, kept)))
    }

    /// Overwrites every ghost's whole state with its owner's (after an evaluation of its own:
    /// the first, a restart's whose walls changed), so that the steps' forces-only exchange
    /// starts from ghosts equal to their owners; `step` names the step in the errors. (A
    /// migration needs none: its ghosts are restored from their owners' pieces.) Collective.
    ///
    /// # Errors
    /// This rank's read or write ([`DistributedError::Dem`]), or another rank's
    /// ([`DistributedError::OtherRankFailed`]).
    pub(crate) fn sync_ghosts(
        &mut self,
        comm: &impl Collective,
        step: u64,
    ) -> Result<(), DistributedError> {
        let states = self.sim.read_set(&self.sets.boundary).map(|s| (s, ()));
        let synced = match self.exchange(comm, states) {
            Ok(Some((ghosts, ()))) => self.sim.write_set(&mut self.sets.ghosts, &ghosts).map(Some),
            other => other.map(|_| None),
        };
        let synced = agree(comm, step, synced.map_err(|e| self.named_globally(e)))?;
        synced.ok_or(DistributedError::OtherRankFailed { step })
    }
}
