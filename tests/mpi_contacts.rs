//! Contact sets over MPI ranks (issue 17): the pairs found by the ranks together, each rank
//! searching its own particles and its ghost layer, equal the single-rank search's and the
//! brute force's, for polydisperse clouds with pairs straddling every boundary, near and far
//! from the origin.
//!
//! A program of its own (no test harness: every rank runs the same cases in the same order, as
//! MPI's collectives need), built with the `mpi` feature. `cargo xtask test` runs it on one
//! rank and under `mpirun -n 2` and `-n 4 --oversubscribe` (PoCL's CPU device for every rank).
//! Every particle starts on rank 0 (a scene read on one rank); the decomposition and the
//! migration spread them.

mod common;

use common::{Cloud, Rng, brute_force_pairs, join, random_box};
use dem::distributed::{Collective, Decomposition, Mpi, Record, contact_pairs, ghosts, migrate};
use dem::runtime::{
    ContactSearch, Device, HashFunction, Positions, Precision, SearchOptions, TableSize,
};

/// A polydisperse cloud of about `n` grains in `origin + [0, edge)^3` (edge for the density of
/// 1500 in a 0.25 m box): radii of 0.6–1.4 cm and a twenty-fifth of grains of 2 cm among them.
fn cloud(seed: u64, origin: [f64; 3], n: usize) -> Cloud {
    let mut rng = Rng::new(seed);
    let edge = 0.25 * (n as f64 / 1500.0).cbrt();
    let mut small = random_box(&mut rng, n, 0.01, origin, edge);
    for r in &mut small.radii {
        *r *= rng.range(0.6, 1.4);
    }
    let big = random_box(&mut rng, n / 25, 0.02, origin, edge);
    join(small, big)
}

fn records(cloud: &Cloud) -> Vec<Record> {
    cloud
        .centres
        .iter()
        .zip(&cloud.radii)
        .enumerate()
        .map(|(i, (&position, &radius))| Record {
            id: i as u64,
            material: 0,
            position,
            radius,
            velocity: [0.0; 3],
            angular_velocity: [0.0; 3],
        })
        .collect()
}

fn options(precision: Precision) -> SearchOptions {
    let mut o = SearchOptions::igm(HashFunction::Morton, TableSize::S2);
    o.precision = precision;
    o
}

/// The pairs of the whole cloud by one search over every particle, by id.
fn single_rank_pairs(device: &Device, cloud: &Cloud, precision: Precision) -> Vec<(u64, u64)> {
    let positions =
        Positions::upload(device, precision, &cloud.centres, &cloud.radii).expect("upload");
    let mut search = ContactSearch::new(device, &options(precision), &positions).expect("search");
    search.run(&positions).expect("run");
    search.check().expect("guards");
    let lists = search.contacts().expect("lists");
    let mut pairs = Vec::new();
    for i in 0..cloud.len() {
        for &j in lists.of(i) {
            if (i as u32) < j {
                pairs.push((i as u64, u64::from(j)));
            }
        }
    }
    pairs
}

/// One case: the cloud decomposed over the ranks, its pairs found by the ranks and collected on
/// rank 0, compared there.
fn case(comm: &Mpi, device: &Device, name: &str, cloud: &Cloud, precision: Precision) {
    let mine = if comm.rank() == 0 {
        records(cloud)
    } else {
        Vec::new()
    };
    let positions: Vec<[f64; 3]> = mine.iter().map(|r| r.position).collect();
    let decomposition = Decomposition::bisect(&positions, comm);
    let owned = migrate(&mine, &decomposition, comm);
    // Every particle owned once, each in its rank's region, the counts balanced.
    assert!(
        owned
            .iter()
            .all(|r| decomposition.owner(r.position) == comm.rank())
    );
    let mut count = [owned.len() as u64];
    comm.sum_u64(&mut count);
    assert_eq!(
        count[0],
        cloud.len() as u64,
        "{name}: particles lost or doubled"
    );
    let ideal = cloud.len() as f64 / comm.size() as f64;
    assert!(
        (owned.len() as f64 - ideal).abs() <= 0.01 * ideal + 1.0,
        "{name}: rank {} owns {} of {} (ideal {ideal})",
        comm.rank(),
        owned.len(),
        cloud.len()
    );
    let reach = 2.0 * cloud.radii.iter().copied().fold(0.0, f64::max);
    let ghost_layer = ghosts(&owned, &decomposition, reach, comm);
    let pairs = contact_pairs(&owned, &ghost_layer, device, &options(precision)).expect("pairs");
    let bytes: Vec<u8> = pairs
        .iter()
        .flat_map(|&(a, b)| [a.to_le_bytes(), b.to_le_bytes()])
        .flatten()
        .collect();
    let gathered = comm.gather_to(0, bytes);
    if comm.rank() != 0 {
        return;
    }
    let mut all: Vec<(u64, u64)> = gathered
        .iter()
        .flat_map(|b| {
            b.chunks_exact(16).map(|c| {
                let word = |k: usize| u64::from_le_bytes(c[k..k + 8].try_into().expect("8 bytes"));
                (word(0), word(8))
            })
        })
        .collect();
    let found = all.len();
    all.sort_unstable();
    all.dedup();
    assert_eq!(all.len(), found, "{name}: a pair found on two ranks");
    let brute: Vec<(u64, u64)> = brute_force_pairs(cloud, precision)
        .into_iter()
        .map(|(a, b)| (u64::from(a), u64::from(b)))
        .collect();
    assert!(
        brute.len() > cloud.len(),
        "{name}: too few contacts to test ({})",
        brute.len()
    );
    assert_eq!(
        all, brute,
        "{name}: the ranks' pairs differ from the brute force"
    );
    assert_eq!(
        all,
        single_rank_pairs(device, cloud, precision),
        "{name}: differ from one rank"
    );
    // Pairs straddling a boundary: their particles owned by different ranks.
    let straddling = all
        .iter()
        .filter(|&&(a, b)| {
            decomposition.owner(cloud.centres[a as usize])
                != decomposition.owner(cloud.centres[b as usize])
        })
        .count();
    if comm.size() > 1 {
        assert!(
            straddling > 10,
            "{name}: only {straddling} pairs straddle a boundary"
        );
    }
    println!(
        "{name}: {} ranks, {} pairs ({straddling} straddling), equal to the brute force and one rank",
        comm.size(),
        all.len()
    );
}

/// The overlapped all-to-all (the ghost exchange's) delivers what the blocking one does, in one
/// round and in many, and runs its work once.
fn overlapped_exchange_case(comm: &Mpi) {
    let me = comm.rank();
    let send: Vec<Vec<u8>> = (0..comm.size())
        .map(|q| {
            (0..(300 * (me + 1) + q))
                .map(|k| (k * 7 + me * 13 + q) as u8)
                .collect()
        })
        .collect();
    let blocking = comm.all_to_all(send.clone());
    let mut ran = 0;
    let overlapped = comm.all_to_all_overlapped(send, &mut || ran += 1);
    assert_eq!(overlapped, blocking);
    assert_eq!(ran, 1, "the work runs once");
    for (q, bytes) in blocking.iter().enumerate() {
        assert_eq!(bytes.len(), 300 * (q + 1) + me, "from rank {q}");
    }
}

fn main() {
    let mut comm = Mpi::initialize().expect("MPI initialised once");
    overlapped_exchange_case(&comm);
    let device = Device::from_env().expect("an OpenCL device");
    case(
        &comm,
        &device,
        "near the origin, f64",
        &cloud(0xD157_0001, [0.0; 3], 1500),
        Precision::F64,
    );
    case(
        &comm,
        &device,
        "near the origin, f32",
        &cloud(0xD157_0002, [-0.1, 0.2, 0.0], 1500),
        Precision::F32,
    );
    case(
        &comm,
        &device,
        "10 km from the origin, mixed",
        &cloud(0xD157_0003, [1.0e4, -2.0e4, 5.0e3], 1500),
        Precision::Mixed,
    );
    // Fewer particles per rank: the ghost layers are most of each rank's set. Exchanged in
    // rounds of 1000 bytes, as messages beyond MPI's 2^31-byte counts are.
    comm.set_round_bytes(1000);
    overlapped_exchange_case(&comm);
    case(
        &comm,
        &device,
        "a small cloud, f64",
        &cloud(0xD157_0004, [0.0; 3], 300),
        Precision::F64,
    );
    if comm.rank() == 0 {
        println!("mpi_contacts: every case passed on {} ranks", comm.size());
    }
}
