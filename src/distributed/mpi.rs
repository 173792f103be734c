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
        Some(Mpi {
            world,
            _universe: universe,
        })
    }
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
        let size = self.size();
        // Counts first, then the bytes with their displacements.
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
            self.world
                .all_to_all_varcount_into(&outgoing, &mut incoming);
        }
        recv_counts
            .iter()
            .zip(&recv_displs)
            .map(|(&c, &d)| received[d as usize..(d + c) as usize].to_vec())
            .collect()
    }
}
