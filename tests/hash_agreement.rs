//! The device hash functions agree bit for bit with their host twins.
//!
//! `dem::runtime::probe::device_buckets` runs the hash code rendered from `templates/hash.cl` on the
//! device; `HashFunction::bucket` is the host twin of `dem-codegen/src/hash.rs`. Both are compared
//! exactly over about a million random cells at every coordinate scale (each axis drawn
//! independently: any `i64`, small values around 0, and values near ±2^21, ±2^31 and ±2^62), over
//! every combination of extreme coordinates per axis and over cells on the edges of the
//! Carter–Wegman reductions, for the table sizes 1, 1000, 4096 (a mask on the device), the prime
//! 1 000 003 and `i32::MAX`. Then each function must spread a block of neighbouring cells over
//! many buckets.

mod common;

use std::collections::HashSet;
use std::sync::OnceLock;

use common::Rng;
use dem::codegen::{AXIS_BITS, CARTER_WEGMAN_A, CARTER_WEGMAN_B, CARTER_WEGMAN_P, packed_key};
use dem::runtime::probe::device_buckets;
use dem::runtime::{Device, HashFunction};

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

/// Every combination per axis of the extreme coordinates, then the Carter–Wegman boundary cells.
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
        cells.extend(carter_wegman_boundary_cells());
        cells
    })
}

fn mul_mod_p(a: u64, b: u64) -> u64 {
    (u128::from(a) * u128::from(b) % u128::from(CARTER_WEGMAN_P)) as u64
}

/// Cells whose packed key puts `A * key mod P` on the edges of the device's reductions modulo
/// P = 2^61 − 1: 0 (keys that are multiples of P: the folded sum is exactly P), 1, P − 1, and
/// P − B − 1, P − B, P − B + 1 (the sum with B just below, at and above P). Each key is given
/// with every multiple of P added that still fits 63 bits, and as non-negative and as negative
/// coordinates with the same low 21 bits.
fn carter_wegman_boundary_cells() -> Vec<[i64; 3]> {
    let (a, b, p) = (CARTER_WEGMAN_A, CARTER_WEGMAN_B, CARTER_WEGMAN_P);
    // A^-1 = A^(P-2) mod P (Fermat).
    let (mut inverse, mut base, mut e) = (1u64, a, p - 2);
    while e > 0 {
        if e & 1 == 1 {
            inverse = mul_mod_p(inverse, base);
        }
        base = mul_mod_p(base, base);
        e >>= 1;
    }
    assert_eq!(mul_mod_p(a, inverse), 1, "A^-1 mod P");
    let mask = (1u64 << AXIS_BITS) - 1;
    let mut cells = Vec::new();
    for target in [0, 1, p - 1, p - b - 1, p - b, p - b + 1] {
        let mut key = mul_mod_p(target, inverse);
        while key < 1 << 63 {
            let parts = [
                key & mask,
                (key >> AXIS_BITS) & mask,
                key >> (2 * AXIS_BITS),
            ];
            let cell = parts.map(|v| v as i64);
            let negative = parts.map(|v| v as i64 - (1 << AXIS_BITS));
            for c in [cell, negative] {
                assert_eq!(packed_key(c), key, "packed key of {c:?}");
                let expected = (u128::from(target) + u128::from(b)) % u128::from(p);
                assert_eq!(
                    u128::from(HashFunction::UniversalCarterWegman.code(c)),
                    expected,
                    "host code of {c:?}"
                );
                cells.push(c);
            }
            key += p;
        }
    }
    cells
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
            if dev != host || dev >= table_size || (table_size == 1 && dev != 0) {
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

/// Every table size, over the extreme cells and the random cells.
fn check_hash(device: &Device, hash: HashFunction) {
    for table_size in TABLE_SIZES {
        assert_agrees(device, hash, table_size, extreme_cells());
        assert_agrees(device, hash, table_size, random_cells());
    }
}

#[test]
fn uniform_agrees_with_host_twin() {
    let device = device();
    // Non-powers of two, a flat wrap, a single cell, and the largest wrap (codes up to 2^63 − 1).
    for wrap in [[7, 13, 1000], [2_097_152, 1, 3], [1, 1, 1], [2_097_152; 3]] {
        check_hash(&device, HashFunction::Uniform { wrap });
    }
}

#[test]
fn morton_agrees_with_host_twin() {
    check_hash(&device(), HashFunction::Morton);
}

#[test]
fn carter_wegman_agrees_with_host_twin() {
    check_hash(&device(), HashFunction::UniversalCarterWegman);
}

#[test]
fn teschner_agrees_with_host_twin() {
    check_hash(&device(), HashFunction::UniversalTeschner);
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
    let cells_in_block = 32 * 32 * 32;
    let table = cells_in_block as u32;
    // Aligned at 0 and at -32, unaligned, and straddling 2^21 (where Morton and the packed key
    // wrap) with y at -2^31.
    let origins = [
        [0, 0, 0],
        [-32, -32, -32],
        [-16, 5, 1000],
        [(1 << 21) - 16, -(1 << 31), 7],
    ];
    // Least distinct buckets of one block. The uniform hash over a 32^3 wrap and Morton with a
    // 2^15 table (the interleaved low 5 bits of each axis) are bijections on any 32^3 block. The
    // universal hashes must do about as well as a random function (1 − 1/e ≈ 63 % of the
    // buckets): Carter–Wegman fills about 76 %, Teschner about 65 %.
    let cases = [
        (HashFunction::Uniform { wrap: [32, 32, 32] }, cells_in_block),
        (HashFunction::Morton, cells_in_block),
        (HashFunction::UniversalCarterWegman, cells_in_block * 3 / 5),
        (HashFunction::UniversalTeschner, cells_in_block / 2),
    ];
    for (hash, at_least) in cases {
        for origin in origins {
            let cells = block(origin);
            assert_agrees(&device, hash, table, &cells);
            let got = device_buckets(&device, hash, table, &cells).expect("device_buckets");
            let distinct = got.iter().copied().collect::<HashSet<u32>>().len();
            assert!(
                distinct >= at_least,
                "{hash:?}: the 32^3 block at {origin:?} fills only {distinct} of {table} \
                 buckets (at least {at_least} expected)"
            );
        }
    }
}
