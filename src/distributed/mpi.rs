//! [`Collective`] over MPI (cargo feature `mpi`): one rank per process under `mpirun`, through
//! the `mpi` crate on the system's MPI (Open MPI on Debian: `openmpi-bin libopenmpi-dev`).

use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::{Communicator, CommunicatorCollectives};

use crate::distributed::collective::Collective;

/// The world communicator of this process's MPI universe (finalised when dropped).
pub struct Mpi {
    // The universe finalises MPI when dropped: it is kept, and dropped after the world.
    world: SimpleCommunicator,
    /// The most bytes per destination of one round of [`Collective::all_to_all`].
    round_bytes: usize,
    _universe: Universe,
}

impl std::fmt::Debug for Mpi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpi")
            .field("rank", &self.rank())
            .field("size", &self.size())
            .finish()
    }
}

impl Mpi {
    /// Initialises MPI (once per process: `None` when it already was, or when it fails), and
    /// makes a panic on any rank end every rank (`MPI_Abort` after the panic's message), so that
    /// a rank that fails never leaves the others waiting in a collective.
    pub fn initialize() -> Option<Mpi> {
        let universe = mpi::initialize()?;
        let report = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            report(info);
            SimpleCommunicator::world().abort(101);
        }));
        let world = universe.world();
        let round_bytes = most_round_bytes(world.size() as usize);
        Some(Mpi {
            world,
            round_bytes,
            _universe: universe,
        })
    }

    /// Exchanges at most `bytes` per destination in each round of [`Collective::all_to_all`]
    /// from now on (at least 1; at most the default, which keeps MPI's `int` counts in range):
    /// small rounds let a test take the path of huge messages. Every rank must set the same.
    pub fn set_round_bytes(&mut self, bytes: usize) {
        self.round_bytes = bytes.clamp(1, most_round_bytes(self.size()));
    }
}

/// The most bytes per destination of one all-to-all round over `ranks` ranks: a rank's total
/// then stays below 2^30, so MPI's `int` counts and displacements hold it.
fn most_round_bytes(ranks: usize) -> usize {
    (i32::MAX as usize / 2 / ranks.max(1)).max(1)
}

impl Collective for Mpi {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn sum_u64(&self, values: &mut [u64]) {
        let send = values.to_vec();
        self.world
            .all_reduce_into(&send[..], values, SystemOperation::sum());
    }

    fn min_f64(&self, values: &mut [f64]) {
        let send = values.to_vec();
        self.world
            .all_reduce_into(&send[..], values, SystemOperation::min());
    }

    fn max_f64(&self, values: &mut [f64]) {
        let send = values.to_vec();
        self.world
            .all_reduce_into(&send[..], values, SystemOperation::max());
    }

    fn all_to_all(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        self.all_to_all_overlapped(send, &mut || {})
    }

    fn all_to_all_overlapped(&self, send: Vec<Vec<u8>>, work: &mut dyn FnMut()) -> Vec<Vec<u8>> {
        // MPI's counts and displacements are `int`s: in rounds of at most `chunk` bytes per
        // destination, a rank's total stays below 2^30 (a migration of a whole scene from one
        // rank moves 96 bytes per particle: 2^31 at about 22 M particles).
        let size = self.size().max(1);
        let chunk = self.round_bytes;
        // The longest buffer of any rank (lengths are exact in f64 below 2^53).
        let mut longest = [send.iter().map(Vec::len).max().unwrap_or(0) as f64];
        self.max_f64(&mut longest);
        let rounds = (longest[0] as usize).div_ceil(chunk).max(1);
        let mut received = vec![Vec::new(); size];
        // The work overlaps the first round (the only one of a ghost exchange).
        let mut work = Some(work);
        for round in 0..rounds {
            let pieces: Vec<&[u8]> = send
                .iter()
                .map(|v| &v[(round * chunk).min(v.len())..((round + 1) * chunk).min(v.len())])
                .collect();
            let got = self.all_to_all_round(&pieces, work.take());
            for (all, piece) in received.iter_mut().zip(got) {
                all.extend_from_slice(&piece);
            }
        }
        received
    }
}

impl Mpi {
    /// One round of [`Collective::all_to_all`]: `send[q]` to rank `q`, each at most
    /// `i32::MAX / 2 / size` bytes (so every count and displacement fits an `int`), with `work`
    /// done while the data travels (a non-blocking all-to-all, waited for after it).
    fn all_to_all_round(&self, send: &[&[u8]], work: Option<&mut dyn FnMut()>) -> Vec<Vec<u8>> {
        let size = self.size();
        // Below i32::MAX by the caller's chunking.
        let send_counts: Vec<i32> = send.iter().map(|v| v.len() as i32).collect();
        let mut recv_counts = vec![0i32; size];
        self.world
            .all_to_all_into(&send_counts[..], &mut recv_counts[..]);
        let displacements = |counts: &[i32]| -> Vec<i32> {
            counts
                .iter()
                .scan(0i32, |at, &c| {
                    let d = *at;
                    *at += c;
                    Some(d)
                })
                .collect()
        };
        let send_displs = displacements(&send_counts);
        let recv_displs = displacements(&recv_counts);
        // A byte past the data on either side: Open MPI refuses the dangling pointer of an
        // empty buffer (MPI_ERR_ARG) even where every count is 0.
        let mut flat: Vec<u8> = send.concat();
        flat.push(0);
        let total: usize = recv_counts.iter().map(|&c| c as usize).sum();
        let mut received = vec![0u8; total + 1];
        {
            let outgoing = Partition::new(&flat[..], &send_counts[..], &send_displs[..]);
            let mut incoming =
                PartitionMut::new(&mut received[..], &recv_counts[..], &recv_displs[..]);
            match work {
                None => self
                    .world
                    .all_to_all_varcount_into(&outgoing, &mut incoming),
                Some(work) => mpi::request::scope(|scope| {
                    let request = self.world.immediate_all_to_all_varcount_into(
                        scope,
                        &outgoing,
                        &mut incoming,
                    );
                    work();
                    request.wait();
                }),
            }
        }
        recv_counts
            .iter()
            .zip(&recv_displs)
            .map(|(&c, &d)| received[d as usize..(d + c) as usize].to_vec())
            .collect()
    }
}
