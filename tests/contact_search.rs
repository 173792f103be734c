//! Contact sets of every method, hash function, table size and precision against the O(N²)
//! brute-force reference, on scenes chosen to break grid codes: dense random boxes, sparse
//! clusters 10⁶ cell widths apart, negative coordinates, particles exactly on cell faces,
//! polydisperse radii, and a domain that would need more than 10⁹ uniform-grid cells.

mod common;

use common::*;
use dem::codegen::SearchMethod;
use dem::runtime::{
    ContactSearch, DemError, Device, HashFunction, Method, Positions, Precision, SearchOptions,
    TableSize,
};

/// Every scene has this many particles, so one program per spec serves all scenes.
const N: usize = 1728;
/// Radius of the monodisperse scenes: cell edge 0.1.
const R: f64 = 0.05;

fn dense_box() -> Cloud {
    random_box(&mut Rng::new(11), N, R, [0.0, 0.0, 0.0], 1.2)
}

/// Four dense clusters 10⁶ cell widths (10⁵ m) apart along every axis.
fn sparse_clusters() -> Cloud {
    let mut rng = Rng::new(12);
    let offsets = [
        [0.0, 0.0, 0.0],
        [1e5, 0.0, 0.0],
        [0.0, -1e5, 1e5],
        [-1e5, 1e5, -1e5],
    ];
    offsets
        .iter()
        .map(|o| random_box(&mut rng, N / 4, R, *o, 0.7))
        .reduce(join)
        .unwrap()
}

/// Half straddling the origin, half in the negative octant.
fn negative_coordinates() -> Cloud {
    let mut rng = Rng::new(13);
    join(
        random_box(&mut rng, N / 2, R, [-0.5, -0.5, -0.5], 1.0),
        random_box(&mut rng, N / 2, R, [-3.3, -2.7, -1.95], 1.0),
    )
}

/// A 12³ lattice of spacing 0.5 and radius 0.5 (cell edge 1.0): every other particle sits exactly
/// on a cell face, edge or corner, negative ones included. All values are exact in f32, so pairs
/// at exactly the contact distance (1.0) are not contacts in either precision.
fn cell_faces() -> Cloud {
    let mut centres = Vec::new();
    for i in -6..6 {
        for j in -6..6 {
            for k in -6..6 {
                centres.push([0.5 * f64::from(i), 0.5 * f64::from(j), 0.5 * f64::from(k)]);
            }
        }
    }
    Cloud {
        radii: vec![0.5; centres.len()],
        centres,
    }
}

/// Radii from 0.01 to 0.08: the cell edge is the largest diameter.
fn polydisperse() -> Cloud {
    let mut rng = Rng::new(14);
    let mut cloud = random_box(&mut rng, N, 0.0, [-0.2, 0.3, 0.1], 1.4);
    cloud.radii = (0..N).map(|_| rng.range(0.01, 0.08)).collect();
    cloud
}

/// Two clusters 2000 × 1000 × 1000 cells apart: a uniform grid would need 2·10⁹ cells.
fn huge_domain() -> Cloud {
    let mut rng = Rng::new(15);
    join(
        random_box(&mut rng, N / 2, R, [0.0, 0.0, 0.0], 1.0),
        random_box(&mut rng, N / 2, R, [199.0, 99.0, 99.0], 1.0),
    )
}

fn scenes() -> Vec<(&'static str, Cloud)> {
    vec![
        ("dense_box", dense_box()),
        ("sparse_clusters", sparse_clusters()),
        ("negative_coordinates", negative_coordinates()),
        ("cell_faces", cell_faces()),
        ("polydisperse", polydisperse()),
        ("huge_domain", huge_domain()),
    ]
}

/// Runs one search and compares it with the brute-force reference.
fn assert_matches_brute_force(device: &Device, options: &SearchOptions, name: &str, cloud: &Cloud) {
    assert_eq!(cloud.len(), N);
    let positions =
        Positions::upload(device, options.precision, &cloud.centres, &cloud.radii).unwrap();
    let mut search = ContactSearch::new(device, options, &positions).unwrap();
    search.run(&positions).unwrap();
    let lists = search.contacts().unwrap();
    let stats = search.stats().unwrap();
    let expected = brute_force_pairs(cloud, options.precision);
    assert!(!expected.is_empty(), "{name}: the scene must have contacts");
    let found = lists.pairs();
    if found != expected {
        let missing: Vec<_> = expected
            .iter()
            .filter(|p| !found.contains(p))
            .take(5)
            .collect();
        let extra: Vec<_> = found
            .iter()
            .filter(|p| !expected.contains(p))
            .take(5)
            .collect();
        panic!(
            "{name} with {:?}: {} contacts, brute force {}; missing {missing:?}, extra {extra:?}",
            search.spec(),
            found.len(),
            expected.len()
        );
    }
    assert_lists_consistent(&lists);
    assert_eq!(stats.contact_entries, 2 * expected.len() as u64, "{name}");
    assert_eq!(
        stats.potential_contacts,
        expected_potential_contacts(&search, options, cloud),
        "{name} with {:?}: candidates tested",
        search.spec()
    );
}

/// Candidates the narrow phase must test, from the host twins: for IGM, every particle of the
/// buckets of the 27 neighbour cells, a bucket shared by several of them once per cell; for UGM,
/// every particle of the 27 neighbour cells inside the grid; the particle itself excluded each
/// time its own bucket or cell is visited.
fn expected_potential_contacts(
    search: &ContactSearch,
    options: &SearchOptions,
    cloud: &Cloud,
) -> u64 {
    let c = search.cell_size();
    let cell = |p: &[f64; 3]| -> [i64; 3] {
        match options.precision.position() {
            Precision::F32 => p.map(|x| dem::codegen::cell_coord_f32(x as f32, c as f32)),
            _ => p.map(|x| dem::codegen::cell_coord(x, c)),
        }
    };
    let cells: Vec<[i64; 3]> = cloud.centres.iter().map(cell).collect();
    let neighbours = |k: [i64; 3]| {
        (0..27).map(move |m| [k[0] + m % 3 - 1, k[1] + (m / 3) % 3 - 1, k[2] + m / 9 - 1])
    };
    let mut total = 0u64;
    match search.spec().method {
        SearchMethod::Igm { hash, table_size } => {
            let mut occupancy = std::collections::HashMap::new();
            for k in &cells {
                *occupancy.entry(hash.bucket(*k, table_size)).or_insert(0u64) += 1;
            }
            for k in &cells {
                let own = hash.bucket(*k, table_size);
                total += neighbours(*k)
                    .map(|n| {
                        let b = hash.bucket(n, table_size);
                        occupancy.get(&b).copied().unwrap_or(0) - u64::from(b == own)
                    })
                    .sum::<u64>();
            }
        }
        SearchMethod::Ugm { .. } => {
            let mut occupancy = std::collections::HashMap::new();
            for k in &cells {
                *occupancy.entry(*k).or_insert(0u64) += 1;
            }
            for k in &cells {
                total += neighbours(*k)
                    .map(|n| occupancy.get(&n).copied().unwrap_or(0))
                    .sum::<u64>()
                    - 1;
            }
        }
    }
    total
}

fn igm_suite(hash: HashFunction, precision: Precision) {
    let device = Device::from_env().unwrap();
    for (name, cloud) in scenes() {
        for table in [TableSize::S1, TableSize::S2, TableSize::S5] {
            let options = SearchOptions::igm(hash, table).with_precision(precision);
            assert_matches_brute_force(&device, &options, name, &cloud);
        }
    }
    // Table size is a literal of the program: three programs, each built once for all scenes.
    assert_eq!(device.cached_programs(), 3);
}

const UNIFORM: HashFunction = HashFunction::Uniform { wrap: [13, 17, 11] };

#[test]
fn igm_uniform_f32() {
    igm_suite(UNIFORM, Precision::F32);
}

#[test]
fn igm_uniform_f64() {
    igm_suite(UNIFORM, Precision::F64);
}

#[test]
fn igm_morton_f32() {
    igm_suite(HashFunction::Morton, Precision::F32);
}

#[test]
fn igm_morton_f64() {
    igm_suite(HashFunction::Morton, Precision::F64);
}

#[test]
fn igm_universal_carter_wegman_f32() {
    igm_suite(HashFunction::UniversalCarterWegman, Precision::F32);
}

#[test]
fn igm_universal_carter_wegman_f64() {
    igm_suite(HashFunction::UniversalCarterWegman, Precision::F64);
}

#[test]
fn igm_universal_teschner_f32() {
    igm_suite(HashFunction::UniversalTeschner, Precision::F32);
}

#[test]
fn igm_universal_teschner_f64() {
    igm_suite(HashFunction::UniversalTeschner, Precision::F64);
}

fn ugm_suite(precision: Precision) {
    let device = Device::from_env().unwrap();
    for (name, cloud) in scenes() {
        let (min, max) = cloud.bounds();
        let options = SearchOptions::ugm(min, max).with_precision(precision);
        match name {
            "sparse_clusters" => {
                // 2·10⁶ cells per axis: more cells than can be addressed at all; the error states
                // the bytes for the capacity asked for.
                let positions =
                    Positions::upload(&device, precision, &cloud.centres, &cloud.radii).unwrap();
                let mut options = options;
                options.method = Method::Ugm {
                    domain_min: min,
                    domain_max: max,
                    bucket_capacity: 100,
                };
                let err = ContactSearch::new(&device, &options, &positions).unwrap_err();
                let DemError::GridTooLarge { cells, bytes, .. } = err else {
                    panic!("{name}: {err}");
                };
                assert!(cells > 8 * 10u128.pow(18), "{cells}");
                assert_eq!(bytes, cells * 101 * 4);
            }
            "huge_domain" => {
                // 2·10⁹ cells × 9 words: refused with the bytes needed, before any allocation.
                let positions =
                    Positions::upload(&device, precision, &cloud.centres, &cloud.radii).unwrap();
                let before = device.memory().live_bytes();
                let err = ContactSearch::new(&device, &options, &positions).unwrap_err();
                let DemError::DeviceMemory { total_bytes, .. } = err else {
                    panic!("{name}: expected a device-memory refusal, got {err}");
                };
                let cells = 2001u64 * 1001 * 1001;
                assert!(
                    total_bytes >= cells * 4 * 9,
                    "{total_bytes} bytes for {cells} cells"
                );
                assert_eq!(
                    device.memory().live_bytes(),
                    before,
                    "nothing was allocated"
                );
                // The same scene through the IGM works (tested in the IGM suites) with memory
                // that depends only on the particle count.
            }
            _ => assert_matches_brute_force(&device, &options, name, &cloud),
        }
    }
}

/// Tables far smaller than the neighbourhood: with 1, 7 or 13 buckets many of the 27 cells
/// around a particle share a bucket, which the narrow phase visits once per cell; every contact
/// must still be found exactly once, and every candidate tested counted.
#[test]
fn igm_tiny_tables_find_each_contact_once() {
    let device = Device::from_env().unwrap();
    for (name, cloud) in [("dense_box", dense_box()), ("cell_faces", cell_faces())] {
        for table in [1, 7, 13] {
            for hash in [
                UNIFORM,
                HashFunction::Morton,
                HashFunction::UniversalTeschner,
            ] {
                for precision in [Precision::F32, Precision::F64] {
                    let options = SearchOptions::igm(hash, TableSize::Explicit(table))
                        .with_precision(precision);
                    assert_matches_brute_force(&device, &options, name, &cloud);
                }
            }
        }
    }
}

#[test]
fn ugm_f32() {
    ugm_suite(Precision::F32);
}

#[test]
fn ugm_f64() {
    ugm_suite(Precision::F64);
}

/// The counting sort is complete and the bucket starts describe it exactly: compared with the
/// host twins' buckets, over enough particles for many work groups and tables from 7 buckets
/// (every bucket shared by many cells) to one per particle.
#[test]
fn sorted_tables_equal_host_buckets() {
    let device = Device::from_env().unwrap();
    let mut rng = Rng::new(21);
    let cloud = random_box(&mut rng, 40_000, 0.01, [-3.0, -1.0, 2.0], 4.0);
    let cases = [
        (TableSize::S1, UNIFORM, 128),
        (TableSize::S1, HashFunction::Morton, 16),
        (TableSize::S1, HashFunction::UniversalCarterWegman, 512),
        (TableSize::Explicit(1000), UNIFORM, 32),
        (TableSize::Explicit(1000), HashFunction::Morton, 256),
        (
            TableSize::Explicit(1000),
            HashFunction::UniversalCarterWegman,
            128,
        ),
        (TableSize::Explicit(7), UNIFORM, 64),
        (TableSize::Explicit(7), HashFunction::Morton, 128),
        (TableSize::Explicit(7), HashFunction::UniversalTeschner, 16),
    ];
    for (table, hash, work_group_size) in cases {
        let mut options = SearchOptions::igm(hash, table);
        options.work_group_size = work_group_size;
        let positions =
            Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
        let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
        search.run(&positions).unwrap();
        let tables = search.igm_tables().unwrap().unwrap();
        let SearchMethod::Igm { table_size, .. } = search.spec().method else {
            unreachable!()
        };
        let c = search.cell_size();
        let buckets: Vec<u32> = cloud
            .centres
            .iter()
            .map(|p| hash.bucket(p.map(|x| dem::codegen::cell_coord(x, c)), table_size))
            .collect();
        assert_eq!(tables.particle_bucket, buckets, "{hash:?} {table:?}");
        let mut members = vec![Vec::new(); table_size as usize];
        for (i, &b) in buckets.iter().enumerate() {
            members[b as usize].push(i as u32);
        }
        assert_eq!(tables.bucket_start.len(), table_size as usize + 1);
        assert_eq!(tables.bucket_start[0], 0, "{hash:?} {table:?}");
        for (b, expected) in members.iter().enumerate() {
            let (s, e) = (tables.bucket_start[b], tables.bucket_start[b + 1]);
            assert!(s <= e, "{hash:?} {table:?}: bucket {b} runs {s}..{e}");
            let mut held = tables.sorted_id[s as usize..e as usize].to_vec();
            held.sort_unstable();
            assert_eq!(&held, expected, "{hash:?} {table:?}: bucket {b}");
        }
        assert_eq!(tables.bucket_start[table_size as usize], cloud.len() as u32);
    }
}

/// Same input, same device: bit-identical lists and counters, for both methods.
#[test]
fn repeated_searches_are_identical() {
    let device = Device::from_env().unwrap();
    let cloud = dense_box();
    let (min, max) = cloud.bounds();
    for options in [
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        SearchOptions::ugm(min, max),
    ] {
        let positions =
            Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
        let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
        search.run(&positions).unwrap();
        let first = (search.contacts().unwrap(), search.stats().unwrap());
        search.run(&positions).unwrap();
        let second = (search.contacts().unwrap(), search.stats().unwrap());
        assert_eq!(first, second);
    }
}

/// More contacts than the per-particle capacity: a typed error naming the lowest such particle
/// and the largest count, never a silently truncated list.
#[test]
fn contact_overflow_names_the_particle() {
    let device = Device::from_env().unwrap();
    let cloud = cell_faces(); // 26 contacts for interior particles
    let expected = brute_force_pairs(&cloud, Precision::F64);
    let mut counts = vec![0u32; cloud.len()];
    for &(i, j) in &expected {
        counts[i as usize] += 1;
        counts[j as usize] += 1;
    }
    let capacity = 20;
    let first = counts.iter().position(|&c| c > capacity).unwrap() as u32;
    let most = *counts.iter().max().unwrap();
    let (min, max) = cloud.bounds();
    for mut options in [
        SearchOptions::igm(HashFunction::UniversalTeschner, TableSize::S1),
        SearchOptions::ugm(min, max),
    ] {
        options.contact_capacity = capacity;
        let positions =
            Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
        let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
        search.run(&positions).unwrap();
        match search.contacts() {
            Err(DemError::ContactOverflow {
                particle,
                count,
                capacity: cap,
            }) => {
                assert_eq!((particle, count, cap), (first, most, capacity));
            }
            other => panic!("expected a contact overflow, got {other:?}"),
        }
        // Nothing computed is lost: the positions are still on the device, unchanged.
        let back = positions.read(&device).unwrap();
        assert_eq!(back[5][..3], cloud.centres[5]);
    }
}

/// A UGM domain exactly as large as the particles' centres: particles on the domain's faces
/// (including the lower ones, whose cells must be the device's exact floors) are inside.
#[test]
fn ugm_domain_faces_are_inside() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F64, Precision::F32] {
        // Centres 0.5 + 0.08 k, radius 0.05 (cell edge 0.1): 0.5 / 0.1 rounds up to 5 but its
        // exact floor is 4, so a host floor of the rounded quotient would put 0.5 outside.
        let mut centres = Vec::new();
        for i in 0..6 {
            for j in 0..6 {
                for k in 0..6 {
                    centres.push([i, j, k].map(|n: i32| 0.5 + 0.08 * f64::from(n)));
                }
            }
        }
        let max = centres.iter().fold([f64::MIN; 3], |m, c| {
            std::array::from_fn(|a| m[a].max(c[a]))
        });
        let cloud = Cloud {
            radii: vec![0.05; centres.len()],
            centres,
        };
        let options = SearchOptions::ugm([0.5; 3], max).with_precision(precision);
        let positions =
            Positions::upload(&device, precision, &cloud.centres, &cloud.radii).unwrap();
        let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
        search.run(&positions).unwrap();
        let lists = search.contacts().unwrap();
        assert_eq!(
            lists.pairs(),
            brute_force_pairs(&cloud, precision),
            "{precision:?}"
        );
    }
}

/// A UGM cell with more particles than its capacity, and a particle outside the UGM domain.
#[test]
fn ugm_bucket_overflow_and_outside_particles_are_reported() {
    let device = Device::from_env().unwrap();
    let cloud = cell_faces(); // 8 particles per cell of edge 1.0
    let (min, max) = cloud.bounds();
    let mut options = SearchOptions::ugm(min, max);
    options.method = Method::Ugm {
        domain_min: min,
        domain_max: max,
        bucket_capacity: 5,
    };
    let positions =
        Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
    let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
    search.run(&positions).unwrap();
    match search.check() {
        Err(DemError::BucketOverflow {
            particle,
            occupancy,
            capacity,
        }) => {
            assert_eq!((occupancy, capacity), (8, 5));
            assert!((particle as usize) < cloud.len());
        }
        other => panic!("expected a bucket overflow, got {other:?}"),
    }

    let mut moved = cloud.clone();
    moved.centres[100] = [max[0] + 10.0, 0.0, 0.0];
    let options = SearchOptions::ugm(min, max);
    let mut positions =
        Positions::upload(&device, options.precision, &cloud.centres, &cloud.radii).unwrap();
    let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
    positions
        .update(&device, &moved.centres, &moved.radii)
        .unwrap();
    search.run(&positions).unwrap();
    match search.check() {
        Err(DemError::OutsideGrid { particle, .. }) => assert_eq!(particle, 100),
        other => panic!("expected an outside-grid error, got {other:?}"),
    }
}

/// With a skin the search lists the pairs closer than `r_i + r_j + skin` (the list the solver's
/// skin lists will keep between rebuilds), equal to brute force for every method and precision,
/// on the dense box and the polydisperse set; the cell edge grows by the skin.
#[test]
fn a_skin_lists_the_pairs_within_reach() {
    let device = Device::from_env().unwrap();
    for precision in [Precision::F32, Precision::F64] {
        for (name, cloud) in scenes() {
            if !matches!(name, "dense_box" | "polydisperse" | "negative_coordinates") {
                continue;
            }
            let max_radius = cloud.radii.iter().copied().fold(0.0, f64::max);
            let skin = 0.3 * max_radius;
            let (min, max) = cloud.bounds();
            for mut options in [
                SearchOptions::igm(HashFunction::Morton, TableSize::S2),
                SearchOptions::igm(HashFunction::UniversalTeschner, TableSize::S1),
                SearchOptions {
                    // Cells widened by the skin hold more particles.
                    method: Method::Ugm {
                        domain_min: min,
                        domain_max: max,
                        bucket_capacity: 32,
                    },
                    ..SearchOptions::ugm(min, max)
                },
            ] {
                options.precision = precision;
                options.skin = Some(skin);
                let positions =
                    Positions::upload(&device, precision, &cloud.centres, &cloud.radii).unwrap();
                let mut search = ContactSearch::new(&device, &options, &positions).unwrap();
                assert!(search.cell_size() >= 2.0 * max_radius + skin);
                search.run(&positions).unwrap();
                let found = search.contacts().unwrap().pairs();
                let expected = common::brute_force_pairs_within(&cloud, skin, precision);
                let touching = brute_force_pairs(&cloud, precision);
                assert!(
                    expected.len() > touching.len(),
                    "{name}: the skin must add pairs ({} within reach, {} touching)",
                    expected.len(),
                    touching.len()
                );
                assert_eq!(found, expected, "{name} {precision:?} {:?}", search.spec());
            }
        }
    }
    // A skin is a length: negative or not finite is refused, naming it.
    let cloud = dense_box();
    let positions =
        Positions::upload(&device, Precision::F64, &cloud.centres, &cloud.radii).unwrap();
    for bad in [-1e-3, f64::NAN, f64::INFINITY] {
        let mut options = SearchOptions::igm(HashFunction::Morton, TableSize::S1);
        options.skin = Some(bad);
        let err = ContactSearch::new(&device, &options, &positions).unwrap_err();
        assert!(
            matches!(&err, DemError::InvalidInput { field, .. } if field == "skin"),
            "{err}"
        );
    }
}
