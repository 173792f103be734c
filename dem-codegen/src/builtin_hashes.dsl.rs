// The built-in cell hashes, in the kernel DSL (see dem-macros' docs). Not a module: the build
// script translates this file with `dem_dsl::expand_file` (as `#[dem::hash]` would, with
// `crate = crate::dsl`) and `hash.rs` includes the result: the host twins as written here, and
// their `*_DEVICE` descriptors. Names in scope are those of `hash.rs` (`mul_hi`).

/// The uniform hash: the linear index `(wz * ny + wy) * nx + wx` of the cell wrapped into an
/// `nx × ny × nz` grid (`w = cell mod n`, Euclidean, per axis). `n` in 1 ..= 2^21.
#[hash]
pub fn uniform(#[spec] nx: i64, #[spec] ny: i64, #[spec] nz: i64, x: i64, y: i64, z: i64) -> u64 {
    let mut wx = x % nx;
    let mut wy = y % ny;
    let mut wz = z % nz;
    if wx < 0 {
        wx += nx;
    }
    if wy < 0 {
        wy += ny;
    }
    if wz < 0 {
        wz += nz;
    }
    (wz as u64 * ny as u64 + wy as u64) * nx as u64 + wx as u64
}

/// Spreads the low 21 bits of `v` so that bit `k` lands on bit `3k`.
#[kernel]
pub fn morton_spread(v: u64) -> u64 {
    let mut v = v & 0x1F_FFFF;
    v = (v | (v << 32)) & 0x001F_0000_0000_FFFF;
    v = (v | (v << 16)) & 0x001F_0000_FF00_00FF;
    v = (v | (v << 8)) & 0x100F_00F0_0F00_F00F;
    v = (v | (v << 4)) & 0x10C3_0C30_C30C_30C3;
    v = (v | (v << 2)) & 0x1249_2492_4924_9249;
    v
}

/// Morton (Z-order): bit k of the low 21 bits of each axis goes to bit 3k (+1 for y, +2 for z).
#[hash]
pub fn morton(x: i64, y: i64, z: i64) -> u64 {
    let sx: u64 = morton_spread(x as u64);
    let sy: u64 = morton_spread(y as u64);
    let sz: u64 = morton_spread(z as u64);
    sx | (sy << 1) | (sz << 2)
}

/// The low 21 bits of x, y, z packed into one 63-bit key (x lowest).
#[kernel]
pub fn packed_cell_key(x: i64, y: i64, z: i64) -> u64 {
    let m: u64 = 0x1F_FFFF;
    (x as u64 & m) | ((y as u64 & m) << 21) | ((z as u64 & m) << 42)
}

/// `(hi · 2^64 + lo) mod (2^61 − 1)` for `hi < 2^59`, without 128-bit arithmetic.
#[kernel]
pub fn mod_mersenne61(hi: u64, lo: u64) -> u64 {
    let p: u64 = 0x1FFF_FFFF_FFFF_FFFF;
    let mut s = (lo & p) + ((lo >> 61) | (hi << 3));
    s = (s & p) + (s >> 61);
    if s >= p { s - p } else { s }
}

/// Carter–Wegman universal hashing of the packed 63-bit cell key:
/// `(a · key + b) mod (2^61 − 1)`, for `1 <= a < P`, `0 <= b < P`.
#[hash]
pub fn universal_carter_wegman(#[spec] a: u64, #[spec] b: u64, x: i64, y: i64, z: i64) -> u64 {
    let p: u64 = 0x1FFF_FFFF_FFFF_FFFF;
    let key: u64 = packed_cell_key(x, y, z);
    let ak: u64 = mod_mersenne61(mul_hi(a, key), a.wrapping_mul(key));
    let r = ak + b;
    if r >= p { r - p } else { r }
}

/// Teschner et al. (2003): XOR of the coordinates times three primes, in wrapping 64-bit
/// arithmetic.
#[hash]
pub fn universal_teschner(x: i64, y: i64, z: i64) -> u64 {
    (x as u64).wrapping_mul(73_856_093)
        ^ (y as u64).wrapping_mul(19_349_663)
        ^ (z as u64).wrapping_mul(83_492_791)
}
