//! Spatial domain decomposition by recursive coordinate bisection (RCB), balanced by particle
//! count.
//!
//! The ranks `0..K` are split into two groups of `K / 2` and `K - K / 2`; the particles are cut
//! by a plane across the longest extent of their bounding box so that each group gets its share
//! of them (`count(x < cut)` as close to the share as the coordinates allow); each side is
//! split again until one rank is left. Every cut is found by bisection on the coordinate with
//! the particle counts summed over the ranks, so the ranks need not hold particles of their own
//! region (the first decomposition of a scene read on one rank works as well as a rebalance) and
//! every rank gets the same tree, bit for bit. The outer regions reach to infinity: with the
//! infinite grid a particle anywhere has an owner.
//!
//! A particle belongs to the region on whose side of each cut it lies (`x < cut`: the lower
//! side). Particles of other ranks closer than the contact reach (largest diameter plus skin)
//! to a rank's region are its ghosts ([`Decomposition::within_reach`]): every pair in reach
//! with one particle in a region has the other one owned or a ghost there.

use crate::distributed::collective::Collective;

/// Bisection steps per cut: enough for the cut to settle on a representable coordinate (a
/// coordinate range halves each step).
const CUT_STEPS: usize = 80;

/// A node of the cut tree.
#[derive(Debug, Clone, PartialEq)]
enum Node {
    /// A region of one rank.
    Leaf { rank: usize },
    /// A cut at `x[axis] = at`: the particles below it go `lower`, the rest `upper`.
    Cut {
        axis: usize,
        at: f64,
        lower: Box<Node>,
        upper: Box<Node>,
    },
}

/// An axis-aligned box, its sides possibly infinite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Region {
    /// Lowest corner (`-inf` where the region is open below).
    pub lo: [f64; 3],
    /// Highest corner (`+inf` where it is open above).
    pub hi: [f64; 3],
}

impl Region {
    /// All of space.
    pub const ALL: Region = Region {
        lo: [f64::NEG_INFINITY; 3],
        hi: [f64::INFINITY; 3],
    };

    /// Euclidean distance from `x` to the region (0 inside).
    pub fn distance(&self, x: [f64; 3]) -> f64 {
        let mut sq = 0.0;
        for ((&x, &lo), &hi) in x.iter().zip(&self.lo).zip(&self.hi) {
            let d = if x < lo {
                lo - x
            } else if x > hi {
                x - hi
            } else {
                0.0
            };
            sq += d * d;
        }
        sq.sqrt()
    }
}

/// Which rank owns which part of space: a tree of cuts with one region per rank.
#[derive(Debug, Clone, PartialEq)]
pub struct Decomposition {
    root: Node,
    regions: Vec<Region>,
}

impl Decomposition {
    /// One rank owning all of space.
    pub fn single() -> Decomposition {
        Decomposition {
            root: Node::Leaf { rank: 0 },
            regions: vec![Region::ALL],
        }
    }

    /// The decomposition of the particles at `positions` (this rank's; every rank passes its
    /// own and they are counted together) over `comm`'s ranks, by recursive coordinate
    /// bisection balanced by particle count. Collective: every rank calls it.
    pub fn bisect(positions: &[[f64; 3]], comm: &impl Collective) -> Decomposition {
        let ranks = comm.size().max(1);
        let mut regions = vec![Region::ALL; ranks];
        let all: Vec<usize> = (0..positions.len()).collect();
        let root = split(positions, &all, 0, ranks, Region::ALL, comm, &mut regions);
        Decomposition { root, regions }
    }

    /// The number of ranks (regions).
    pub fn ranks(&self) -> usize {
        self.regions.len()
    }

    /// The rank whose region holds `x`.
    pub fn owner(&self, x: [f64; 3]) -> usize {
        let mut node = &self.root;
        loop {
            match node {
                Node::Leaf { rank } => return *rank,
                Node::Cut {
                    axis,
                    at,
                    lower,
                    upper,
                } => node = if x[*axis] < *at { lower } else { upper },
            }
        }
    }

    /// The region of `rank`.
    pub fn region(&self, rank: usize) -> Region {
        self.regions[rank]
    }

    /// The ranks other than `owner` whose regions are closer than `reach` to `x`: those that
    /// need a particle at `x` owned by `owner` as a ghost.
    pub fn within_reach(&self, x: [f64; 3], reach: f64, owner: usize) -> Vec<usize> {
        (0..self.ranks())
            .filter(|&q| q != owner && self.regions[q].distance(x) < reach)
            .collect()
    }
}

/// The subtree for ranks `first..first + ranks` over the particles `subset` (indices into
/// `positions`, this rank's share of the node's particles) in `region`.
fn split(
    positions: &[[f64; 3]],
    subset: &[usize],
    first: usize,
    ranks: usize,
    region: Region,
    comm: &impl Collective,
    regions: &mut [Region],
) -> Node {
    if ranks == 1 {
        regions[first] = region;
        return Node::Leaf { rank: first };
    }
    let lower_ranks = ranks / 2;
    // The node's bounding box and count over all ranks.
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for &i in subset {
        for a in 0..3 {
            lo[a] = lo[a].min(positions[i][a]);
            hi[a] = hi[a].max(positions[i][a]);
        }
    }
    comm.min_f64(&mut lo);
    comm.max_f64(&mut hi);
    let mut total = [subset.len() as u64];
    comm.sum_u64(&mut total);
    let total = total[0];
    let (axis, at) = if total == 0 {
        // No particles: any cut; through the region's middle where it is finite.
        (0, finite_middle(region, 0))
    } else {
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .unwrap_or(0);
        // The smallest cut with at least the lower group's share below it.
        let share = total * lower_ranks as u64 / ranks as u64;
        let below = |cut: f64| -> u64 {
            let mut n = [subset.iter().filter(|&&i| positions[i][axis] < cut).count() as u64];
            comm.sum_u64(&mut n);
            n[0]
        };
        let (mut a, mut b) = (lo[axis], hi[axis]);
        if below(b) < share {
            // Every particle but those at the largest coordinate is below: cut just above.
            b = next_up(b);
        }
        for _ in 0..CUT_STEPS {
            let mid = a + 0.5 * (b - a);
            if mid <= a || mid >= b {
                break;
            }
            if below(mid) >= share {
                b = mid;
            } else {
                a = mid;
            }
        }
        (axis, b)
    };
    let (lower_subset, upper_subset): (Vec<usize>, Vec<usize>) =
        subset.iter().partition(|&&i| positions[i][axis] < at);
    let mut lower_region = region;
    lower_region.hi[axis] = at;
    let mut upper_region = region;
    upper_region.lo[axis] = at;
    let lower = split(
        positions,
        &lower_subset,
        first,
        lower_ranks,
        lower_region,
        comm,
        regions,
    );
    let upper = split(
        positions,
        &upper_subset,
        first + lower_ranks,
        ranks - lower_ranks,
        upper_region,
        comm,
        regions,
    );
    Node::Cut {
        axis,
        at,
        lower: Box::new(lower),
        upper: Box::new(upper),
    }
}

/// The middle of `region` along `axis`, or 0 (or its finite side) where it is infinite.
fn finite_middle(region: Region, axis: usize) -> f64 {
    let (lo, hi) = (region.lo[axis], region.hi[axis]);
    match (lo.is_finite(), hi.is_finite()) {
        (true, true) => lo + 0.5 * (hi - lo),
        (true, false) => lo,
        (false, true) => hi,
        (false, false) => 0.0,
    }
}

/// The next representable value above the finite `x`.
fn next_up(x: f64) -> f64 {
    if x == 0.0 {
        return f64::from_bits(1);
    }
    let bits = x.to_bits();
    f64::from_bits(if x > 0.0 { bits + 1 } else { bits - 1 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::distributed::collective::Serial;

    fn lattice(n: usize, spacing: f64, origin: [f64; 3]) -> Vec<[f64; 3]> {
        let mut v = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    v.push([
                        origin[0] + i as f64 * spacing * 2.0,
                        origin[1] + j as f64 * spacing,
                        origin[2] + k as f64 * spacing * 0.5,
                    ]);
                }
            }
        }
        v
    }

    /// A serial stand-in with `size` ranks whose sums are those of one rank holding every
    /// particle (the counts are sums, so the tree is the one K ranks would build).
    struct Pretend(usize);
    impl Collective for Pretend {
        fn rank(&self) -> usize {
            0
        }
        fn size(&self) -> usize {
            self.0
        }
        fn sum_u64(&self, _: &mut [u64]) {}
        fn min_f64(&self, _: &mut [f64]) {}
        fn max_f64(&self, _: &mut [f64]) {}
        fn all_to_all(&self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
            send
        }
    }

    #[test]
    fn bisection_balances_the_counts_for_any_rank_count() {
        let points = lattice(12, 0.01, [5.0e4, -3.0, 0.0]);
        for ranks in 1..=9 {
            let d = Decomposition::bisect(&points, &Pretend(ranks));
            let mut counts = vec![0usize; ranks];
            for &p in &points {
                counts[d.owner(p)] += 1;
            }
            let ideal = points.len() as f64 / ranks as f64;
            // A lattice plane holds 144 or 72 points: a cut can miss the share by one plane.
            for (r, &c) in counts.iter().enumerate() {
                assert!(
                    (c as f64 - ideal).abs() <= 144.0 * 1.01,
                    "{ranks} ranks: rank {r} owns {c}, ideal {ideal}"
                );
            }
            assert_eq!(counts.iter().sum::<usize>(), points.len());
        }
    }

    #[test]
    fn regions_tile_space_and_agree_with_the_owner() {
        let points = lattice(8, 0.1, [0.0; 3]);
        let d = Decomposition::bisect(&points, &Pretend(6));
        for &p in &points {
            let inside: Vec<usize> = (0..6)
                .filter(|&r| {
                    let g = d.region(r);
                    (0..3).all(|a| g.lo[a] <= p[a] && p[a] < g.hi[a])
                })
                .collect();
            assert_eq!(inside, vec![d.owner(p)], "{p:?}");
        }
        // Far from every particle there is still an owner, in an open region.
        let far = [1.0e12, -1.0e12, 3.0];
        let g = d.region(d.owner(far));
        assert!(g.distance(far) == 0.0);
    }

    #[test]
    fn ghosts_are_the_particles_in_reach_of_another_region() {
        let points = lattice(10, 0.01, [0.0; 3]);
        let d = Decomposition::bisect(&points, &Pretend(4));
        let reach = 0.025;
        // Every pair closer than the reach has each particle owned or a ghost on the other's rank.
        for (i, &a) in points.iter().enumerate() {
            let (ra, ghosts_a) = (d.owner(a), d.within_reach(a, reach, d.owner(a)));
            for &b in &points[i + 1..] {
                let dist =
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
                let rb = d.owner(b);
                if dist < reach && ra != rb {
                    assert!(ghosts_a.contains(&rb), "{a:?} is not a ghost on rank {rb}");
                }
            }
        }
        assert_eq!(Decomposition::single().owner([1.0, 2.0, 3.0]), 0);
        assert_eq!(Decomposition::bisect(&points, &Serial).ranks(), 1);
    }

    #[test]
    fn no_particles_still_gives_every_rank_a_region() {
        let d = Decomposition::bisect(&[], &Pretend(3));
        assert_eq!(d.ranks(), 3);
        let owners: std::collections::BTreeSet<usize> = [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
            .iter()
            .map(|&p| d.owner(p))
            .collect();
        assert!(!owners.is_empty());
    }
}
