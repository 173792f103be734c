//! What a scenario's measurement sees at an output ([`SampledParticles`]): this process's particles,
//! with sums, maxima and quantiles over every rank of a run over ranks.

use crate::distributed::{Collective, Serial};

/// The particles a scenario's measurement ([`crate::scenarios::run`]'s `sample`) sees at an
/// output: all of them in a run on one process, the particles a rank owns in a run over ranks.
/// Its reductions ([`SampledParticles::sum`], [`SampledParticles::max`], [`SampledParticles::quantile`]) are over
/// every rank's particles and give every rank the same value; in a run over ranks they are
/// collective (every rank calls them in the same order).
pub struct SampledParticles<'a> {
    /// Centres, m.
    pub positions: &'a [[f64; 3]],
    /// Velocities, m/s.
    pub velocities: &'a [[f64; 3]],
    /// Masses, kg.
    pub masses: &'a [f64],
    ranks: &'a dyn Collective,
}

impl<'a> SampledParticles<'a> {
    /// The particles of a run on one process.
    pub fn of_one_process(
        positions: &'a [[f64; 3]],
        velocities: &'a [[f64; 3]],
        masses: &'a [f64],
    ) -> SampledParticles<'a> {
        SampledParticles::of_rank(positions, velocities, masses, &Serial)
    }

    /// The particles a rank of `ranks` owns.
    pub fn of_rank(
        positions: &'a [[f64; 3]],
        velocities: &'a [[f64; 3]],
        masses: &'a [f64],
        ranks: &'a dyn Collective,
    ) -> SampledParticles<'a> {
        SampledParticles {
            positions,
            velocities,
            masses,
            ranks,
        }
    }

    /// The number of particles on every rank together.
    pub fn count(&self) -> u64 {
        let mut n = [self.positions.len() as u64];
        self.ranks.sum_u64(&mut n);
        n[0]
    }

    /// The sum of `value(i)` over the particles `i` of every rank: each rank's in order, then
    /// the ranks' in rank order (the same bits in every rerun with as many ranks).
    pub fn sum(&self, value: impl Fn(usize) -> f64) -> f64 {
        let mut sum = [(0..self.positions.len()).map(value).sum::<f64>()];
        self.ranks.sum_f64(&mut sum);
        sum[0]
    }

    /// The largest `value(i)` over the particles of every rank (`-inf` for none).
    pub fn max(&self, value: impl Fn(usize) -> f64) -> f64 {
        let mut max = [(0..self.positions.len())
            .map(value)
            .fold(f64::NEG_INFINITY, f64::max)];
        self.ranks.max_f64(&mut max);
        max[0]
    }

    /// The `q`-quantile of `value(i)` over the particles of every rank: the value of rank
    /// `floor(q n)` (at most `n − 1`) in the ascending order of all `n` values, exactly (by
    /// [`f64::total_cmp`]); 0 when there are no particles. Over ranks it is found by bisection
    /// on the values' bits, 64 counts summed over the ranks.
    pub fn quantile(&self, q: f64, value: impl Fn(usize) -> f64) -> f64 {
        let mut values: Vec<f64> = (0..self.positions.len()).map(value).collect();
        let n = self.count();
        if n == 0 {
            return 0.0;
        }
        let k = (((n as f64) * q).floor().max(0.0) as u64).min(n - 1);
        if self.ranks.size() == 1 {
            let (_, kth, _) = values.select_nth_unstable_by(k as usize, f64::total_cmp);
            return *kth;
        }
        // The smallest key with more than k values at or below it is the k-th value's.
        let keys: Vec<u64> = values.iter().map(|&v| ordered(v)).collect();
        let (mut low, mut high) = (0u64, u64::MAX);
        while low < high {
            let mid = low + (high - low) / 2;
            let mut at_or_below = [keys.iter().filter(|&&key| key <= mid).count() as u64];
            self.ranks.sum_u64(&mut at_or_below);
            if at_or_below[0] > k {
                high = mid;
            } else {
                low = mid + 1;
            }
        }
        from_ordered(low)
    }
}

/// `v`'s bits as a key whose unsigned order is [`f64::total_cmp`]'s.
fn ordered(v: f64) -> u64 {
    let bits = v.to_bits();
    if bits >> 63 == 1 {
        !bits
    } else {
        bits | 1 << 63
    }
}

/// The value of key `key` ([`ordered`]).
fn from_ordered(key: u64) -> f64 {
    f64::from_bits(if key >> 63 == 1 {
        key & !(1 << 63)
    } else {
        !key
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two ranks holding the same particles (one process plays both): counts and sums double.
    struct Mirrored;

    impl Collective for Mirrored {
        fn rank(&self) -> usize {
            0
        }
        fn size(&self) -> usize {
            2
        }
        fn sum_u64(&self, values: &mut [u64]) {
            values.iter_mut().for_each(|v| *v *= 2);
        }
        fn min_f64(&self, _values: &mut [f64]) {}
        fn max_f64(&self, _values: &mut [f64]) {}
        fn all_to_all(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
            send
        }
    }

    #[test]
    fn keys_order_as_total_cmp() {
        let values = [
            f64::NEG_INFINITY,
            -3.5,
            -0.0,
            0.0,
            1e-300,
            2.0,
            f64::INFINITY,
        ];
        for pair in values.windows(2) {
            assert!(ordered(pair[0]) < ordered(pair[1]), "{pair:?}");
        }
        for v in values {
            assert_eq!(from_ordered(ordered(v)).to_bits(), v.to_bits());
        }
    }

    #[test]
    fn quantiles_over_ranks_are_the_sorted_values() {
        let positions: Vec<[f64; 3]> = (0..101)
            .map(|i| [((i * 37) % 101) as f64 * 0.013 - 0.4, 0.0, 0.0])
            .collect();
        let masses = vec![1.0; positions.len()];
        let mut both: Vec<f64> = positions.iter().flat_map(|p| [p[0], p[0]]).collect();
        both.sort_by(f64::total_cmp);
        let ranked = SampledParticles::of_rank(&positions, &[], &masses, &Mirrored);
        let local = SampledParticles::of_one_process(&positions, &[], &masses);
        let mut alone: Vec<f64> = positions.iter().map(|p| p[0]).collect();
        alone.sort_by(f64::total_cmp);
        for q in [0.0, 0.1, 0.5, 0.99, 1.0] {
            let k = ((both.len() as f64 * q) as usize).min(both.len() - 1);
            assert_eq!(ranked.quantile(q, |i| positions[i][0]), both[k], "q = {q}");
            let k = ((alone.len() as f64 * q) as usize).min(alone.len() - 1);
            assert_eq!(local.quantile(q, |i| positions[i][0]), alone[k], "q = {q}");
        }
        let none = SampledParticles::of_one_process(&[], &[], &[]);
        assert_eq!(none.quantile(0.99, |_| 1.0), 0.0);
    }
}
