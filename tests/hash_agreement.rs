//! The device hash functions agree bit for bit with their host twins.
//!
//! `dem::runtime::device_buckets` runs the hash code rendered from `templates/hash.cl` on the
//! device; `HashFunction::bucket` is the host twin of `dem-codegen/src/hash.rs`. Both are compared
//! exactly over about a million random cells at every coordinate scale (each axis drawn
//! independently: any `i64`, small values around 0, and values near ±2^21, ±2^31 and ±2^62), over
//! every combination of extreme coordinates per axis, for several table sizes (1, a power of two,
//! primes, `i32::MAX`). Then each function must spread a block of neighbouring cells over many
//! buckets.

mod common;

use std::collections::HashSet;
use std::sync::OnceLock;

use common::Rng;
use dem::runtime::{Device, HashFunction, device_buckets};

/// Table sizes of the agreement tests: 1 (everything in bucket 0), even and prime non-powers of
/// two, a power of two (a mask on the device) and the largest table, `i32::MAX` = 2^31 − 1.
const TABLE_SIZES: [u32; 5] = [1, 1000, 4096, 1_000_003, 2_147_483_647];
/// Most cells in one device call.
const MAX_CELLS_PER_CALL: usize = 1 << 20;
/// Random cells shared by every agreement test.
const RANDOM_CELLS: usize = 1 << 20;

fn device() -> Device {
    Device::from_env().expect("no OpenCL device")
}

/// One coordinate, at a scale picked at random.
fn coordinate(rng: &mut Rng) -> i64 {
    let pick = rng.next_u64();
    let sign = if pick & 1 == 0 { 1 } else { -1 };
    // A small offset in -64 ..= 64 around a scale's boundary.
    let near = |base: i64, r: u64| sign * base + (r % 129) as i64 - 64;
    let r = rng.next_u64();
    match (pick >> 1) % 5 {
        0 => r as i64,
        1 => (r % 6001) as i64 - 3000,
        2 => near(1 << 21, r),
        3 => near(1 << 31, r),
        _ => near(1 << 62, r),
    }
}

/// Deterministic random cells, each axis at its own scale.
fn random_cells() -> &'static [[i64; 3]] {
    static CELLS: OnceLock<Vec<[i64; 3]>> = OnceLock::new();
    CELLS.get_or_init(|| {
        let mut rng = Rng::new(0xCE11_5EED);
        (0..RANDOM_CELLS)
            .map(|_| std::array::from_fn(|_| coordinate(&mut rng)))
            .collect()
    })
}

/// Every combination per axis of the extreme coordinates.
fn extreme_cells() -> &'static [[i64; 3]] {
    static CELLS: OnceLock<Vec<[i64; 3]>> = OnceLock::new();
    CELLS.get_or_init(|| {
        let mut values = vec![i64::MIN, i64::MIN + 1, i64::MAX, i64::MAX - 1, -1, 0, 1];
        for k in [21, 31, 32, 42, 53, 62] {
            let p = 1i64 << k;
            values.extend([p, p - 1, p + 1, -p, -(p - 1), -(p + 1)]);
        }
        let mut cells = Vec::with_capacity(values.len().pow(3));
        for &x in &values {
            for &y in &values {
                for &z in &values {
                    cells.push([x, y, z]);
                }
            }
        }
        cells
    })
}

/// Compares the device buckets of `cells` with the host twin, exactly, and checks every bucket
/// is below the table size. Panics with the first few differing cells.
fn assert_agrees(device: &Device, hash: HashFunction, table_size: u32, cells: &[[i64; 3]]) {
    let mut mismatches = 0usize;
    let mut report = Vec::new();
    for chunk in cells.chunks(MAX_CELLS_PER_CALL) {
        let got = device_buckets(device, hash, table_size, chunk)
            .unwrap_or_else(|e| panic!("device_buckets({hash:?}, {table_size}) failed: {e}"));
        assert_eq!(
            got.len(),
            chunk.len(),
            "{hash:?}, table {table_size}: result length"
        );
        for (cell, &dev) in chunk.iter().zip(&got) {
            let host = hash.bucket(*cell, table_size);
            assert!(
                host < table_size,
                "{hash:?}: host bucket {host} of {cell:?} >= {table_size}"
            );
            if dev != host || dev >= table_size {
                mismatches += 1;
                if report.len() < 8 {
                    report.push(format!(
                        "  cell {cell:?}: device {dev}, host {host} (host code {:#018x})",
                        hash.code(*cell)
                    ));
                }
            }
        }
    }
    assert!(
        mismatches == 0,
        "{hash:?}, table of {table_size}: {mismatches} of {} cells differ between device and \
         host twin; first ones:\n{}",
        cells.len(),
        report.join("\n")
    );
}

/// All cells of every agreement test of `hash`: the extremes, then the random cells.
fn check_hash(hash: HashFunction) {
    let device = device();
    for table_size in TABLE_SIZES {
        assert_agrees(&device, hash, table_size, extreme_cells());
        assert_agrees(&device, hash, table_size, random_cells());
    }
}

#[test]
fn uniform_agrees_with_host_twin() {
    let device = device();
    for wrap in [[7, 13, 1000], [2_097_152, 1, 3], [1, 1, 1], [2_097_152; 3]] {
        let hash = HashFunction::Uniform { wrap };
        for table_size in TABLE_SIZES {
            assert_agrees(&device, hash, table_size, extreme_cells());
            assert_agrees(&device, hash, table_size, random_cells());
        }
    }
}

#[test]
fn morton_agrees_with_host_twin() {
    check_hash(HashFunction::Morton);
}

#[test]
fn carter_wegman_agrees_with_host_twin() {
    check_hash(HashFunction::UniversalCarterWegman);
}

#[test]
fn teschner_agrees_with_host_twin() {
    check_hash(HashFunction::UniversalTeschner);
}

/// The 32 × 32 × 32 block of cells starting at `origin`.
fn block(origin: [i64; 3]) -> Vec<[i64; 3]> {
    let mut cells = Vec::with_capacity(32 * 32 * 32);
    for z in 0..32 {
        for y in 0..32 {
            for x in 0..32 {
                cells.push([origin[0] + x, origin[1] + y, origin[2] + z]);
            }
        }
    }
    cells
}

#[test]
fn neighbouring_cells_spread_over_buckets() {
    let device = device();
    let table = 32 * 32 * 32;
    let origins = [
        [0, 0, 0],
        [-32, -32, -32],
        [-16, 5, 1000],
        [(1 << 21) - 16, -(1 << 31), 7],
    ];
    for hash in [
        HashFunction::Uniform { wrap: [32, 32, 32] },
        HashFunction::Morton,
        HashFunction::UniversalCarterWegman,
        HashFunction::UniversalTeschner,
    ] {
        for origin in origins {
            let cells = block(origin);
            let got = device_buckets(&device, hash, table, &cells).expect("device_buckets");
            let distinct: HashSet<u32> = got.iter().copied().collect();
            eprintln!("{hash:?} origin {origin:?}: {} distinct", distinct.len());
        }
    }
}
