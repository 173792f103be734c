//! What the ranks of a distributed run do together: the few collective operations the
//! decomposition and the exchanges need, behind a trait so that the same code runs on one
//! process without MPI ([`Serial`]) and on many through MPI (`Mpi`, with the `mpi` feature).

/// The collective operations of a group of ranks. Every rank calls each operation in the same
/// order (they are collective: a rank that skips one blocks the others).
pub trait Collective {
    /// This process's rank, `0..size()`.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// `values` summed element by element over the ranks, on every rank.
    fn sum_u64(&self, values: &mut [u64]);
    /// The smallest of `values` element by element over the ranks, on every rank.
    fn min_f64(&self, values: &mut [f64]);
    /// The largest of `values` element by element over the ranks, on every rank.
    fn max_f64(&self, values: &mut [f64]);
    /// Each rank sends `send[q]` to rank `q` (`send.len()` is [`Collective::size`]) and gets
    /// back what each rank sent it, by sender.
    fn all_to_all(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>>;

    /// [`Collective::all_to_all`], with `work` done while the messages travel where the ranks
    /// can overlap them (MPI's non-blocking all-to-all: `Mpi`), else before them. `work` runs
    /// once on every path.
    fn all_to_all_overlapped(&self, send: Vec<Vec<u8>>, work: &mut dyn FnMut()) -> Vec<Vec<u8>> {
        work();
        self.all_to_all(send)
    }

    /// Whether `flag` holds on any rank.
    fn any(&self, flag: bool) -> bool {
        let mut v = [u64::from(flag)];
        self.sum_u64(&mut v);
        v[0] > 0
    }

    /// `values` summed element by element over the ranks, on every rank, in rank order: the
    /// same bits on every rank and in every rerun with as many ranks (an all-reduce may sum in
    /// any order).
    fn sum_f64(&self, values: &mut [f64]) {
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let received = self.all_to_all(vec![bytes; self.size()]);
        for (k, value) in values.iter_mut().enumerate() {
            *value = received
                .iter()
                .filter_map(|b| b.get(8 * k..8 * k + 8)?.try_into().ok())
                .map(f64::from_le_bytes)
                .fold(0.0, |sum, v| sum + v);
        }
    }

    /// Rank `root`'s `bytes` on every rank (what the other ranks pass is ignored).
    fn broadcast_from(&self, root: usize, bytes: Vec<u8>) -> Vec<u8> {
        let send = if self.rank() == root {
            vec![bytes; self.size()]
        } else {
            vec![Vec::new(); self.size()]
        };
        self.all_to_all(send)
            .into_iter()
            .nth(root)
            .unwrap_or_default()
    }

    /// Every rank's `bytes`, by rank, on rank `root` (empty elsewhere).
    fn gather_to(&self, root: usize, bytes: Vec<u8>) -> Vec<Vec<u8>> {
        let mut send = vec![Vec::new(); self.size()];
        send[root] = bytes;
        let received = self.all_to_all(send);
        if self.rank() == root {
            received
        } else {
            Vec::new()
        }
    }
}

/// One rank, no MPI: every collective operation is the identity.
#[derive(Debug, Clone, Copy, Default)]
pub struct Serial;

impl Collective for Serial {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn sum_u64(&self, _values: &mut [u64]) {}
    fn min_f64(&self, _values: &mut [f64]) {}
    fn max_f64(&self, _values: &mut [f64]) {}
    fn all_to_all(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        send
    }
}
