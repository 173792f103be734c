//! Cell hash functions of the infinite grid method, with their host implementations.
//!
//! Cell coordinates are 64-bit signed integers, so the grid is unbounded in every direction. Each
//! function maps a cell to a bucket in `0 .. table_size`; the device versions are rendered from
//! `templates/hash.cl` and must agree bit for bit with [`HashFunction::bucket`] (tested on the
//! device over millions of random and extreme cells).

use crate::dsl::{DeviceFunction, HostFn, Kind, mul_hi};
use crate::error::SpecError;

/// Multiplier of the Carter–Wegman hash, `1 <= A < P`.
pub const CARTER_WEGMAN_A: u64 = 0x0E37_79B9_7F4A_7C15;
/// Offset of the Carter–Wegman hash, `0 <= B < P`.
pub const CARTER_WEGMAN_B: u64 = 0x0C13_FA9A_902A_6328;
/// The Mersenne prime 2^61 − 1, modulus of the Carter–Wegman hash.
pub const CARTER_WEGMAN_P: u64 = (1 << 61) - 1;
/// Teschner et al. (2003) primes for x, y, z.
pub const TESCHNER_PRIMES: [u64; 3] = [73_856_093, 19_349_663, 83_492_791];
/// Bits of each axis kept by Morton interleaving and by the packed cell key.
pub const AXIS_BITS: u32 = 21;
/// Largest cells-per-axis of the uniform hash's wrapping grid.
pub const MAX_UNIFORM_WRAP: u32 = 1 << AXIS_BITS;

/// A cell hash function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum HashFunction {
    /// Linear index `(z * ny + y) * nx + x` of the cell coordinates wrapped into a virtual grid of
    /// `wrap = [nx, ny, nz]` cells, then modulo the table size.
    Uniform {
        /// Cells per axis of the wrapping grid (each 1 ..= 2^21).
        wrap: [u32; 3],
    },
    /// Z-order: the low 21 bits of x, y, z interleaved into a 63-bit code, then modulo the table size.
    Morton,
    /// Carter–Wegman universal hashing of the packed 63-bit cell key:
    /// `((A * key + B) mod (2^61 − 1)) mod table_size`.
    UniversalCarterWegman,
    /// Teschner et al. (2003): `((x * 73856093) ^ (y * 19349663) ^ (z * 83492791)) mod table_size`,
    /// in wrapping 64-bit arithmetic.
    UniversalTeschner,
    /// A user's `#[dem::hash]` function (without spec parameters), e.g.
    /// `HashFunction::Custom(MY_HASH_DEVICE)`.
    Custom(&'static DeviceFunction),
}

impl HashFunction {
    /// Short lower-case name used in variant names and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            HashFunction::Uniform { .. } => "uniform",
            HashFunction::Morton => "morton",
            HashFunction::UniversalCarterWegman => "universal_cw",
            HashFunction::UniversalTeschner => "universal_teschner",
            HashFunction::Custom(f) => f.rust_name,
        }
    }

    /// Checks parameters.
    ///
    /// # Errors
    /// [`SpecError::OutOfRange`] for a wrap dimension outside 1 ..= 2^21, [`SpecError::Dsl`]
    /// for a custom function that is not a `#[dem::hash]` without spec parameters.
    pub fn validate(&self) -> Result<(), SpecError> {
        if let HashFunction::Custom(f) = self {
            f.validate_as(Kind::Hash, 0)?;
            if !matches!(f.host, HostFn::Hash(_)) {
                return Err(SpecError::Dsl {
                    function: f.rust_name,
                    problem: "has no host twin of the hash signature".into(),
                });
            }
            f.with_dependencies()?;
        }
        if let HashFunction::Uniform { wrap } = self {
            for (field, &n) in ["uniform.wrap.x", "uniform.wrap.y", "uniform.wrap.z"]
                .iter()
                .zip(wrap)
            {
                if n == 0 || n > MAX_UNIFORM_WRAP {
                    return Err(SpecError::OutOfRange {
                        field,
                        value: u64::from(n),
                        min: 1,
                        max: u64::from(MAX_UNIFORM_WRAP),
                    });
                }
            }
        }
        Ok(())
    }

    /// The bucket of `cell` in a table of `table_size` buckets: the host twin of the device code.
    /// (A table size or wrap dimension of 0, which [`HashFunction::validate`] and
    /// [`crate::Spec::validate`] refuse, is taken as 1 here rather than dividing by zero.)
    pub fn bucket(&self, cell: [i64; 3], table_size: u32) -> u32 {
        let code = self.code(cell);
        (code % u64::from(table_size.max(1))) as u32
    }

    /// The 64-bit hash code before reduction modulo the table size: the host twin of the DSL
    /// function the device runs ([`HashFunction::device_function`]).
    pub fn code(&self, [x, y, z]: [i64; 3]) -> u64 {
        match *self {
            HashFunction::Uniform { wrap: [nx, ny, nz] } => {
                let [nx, ny, nz] = [nx, ny, nz].map(|n| i64::from(n.max(1)));
                uniform(nx, ny, nz, x, y, z)
            }
            HashFunction::Morton => morton(x, y, z),
            HashFunction::UniversalCarterWegman => {
                universal_carter_wegman(CARTER_WEGMAN_A, CARTER_WEGMAN_B, x, y, z)
            }
            HashFunction::UniversalTeschner => universal_teschner(x, y, z),
            HashFunction::Custom(f) => match f.host {
                HostFn::Hash(host) => host(x, y, z),
                // Refused by `validate`; no host twin to call.
                _ => 0,
            },
        }
    }

    /// The DSL function the device runs and the values of its spec parameters.
    pub fn device_function(&self) -> (&'static DeviceFunction, Vec<i128>) {
        match *self {
            HashFunction::Uniform { wrap } => (UNIFORM_DEVICE, wrap.map(i128::from).to_vec()),
            HashFunction::Morton => (MORTON_DEVICE, Vec::new()),
            HashFunction::UniversalCarterWegman => (
                UNIVERSAL_CARTER_WEGMAN_DEVICE,
                vec![i128::from(CARTER_WEGMAN_A), i128::from(CARTER_WEGMAN_B)],
            ),
            HashFunction::UniversalTeschner => (UNIVERSAL_TESCHNER_DEVICE, Vec::new()),
            HashFunction::Custom(f) => (f, Vec::new()),
        }
    }
}

// The built-in hashes are written in the kernel DSL in `builtin_hashes.dsl.rs`; the build script
// translates them: `uniform`, `morton_spread`, `morton`, `packed_cell_key`, `mod_mersenne61`,
// `universal_carter_wegman`, `universal_teschner` and their `*_DEVICE` descriptors.
include!(concat!(env!("OUT_DIR"), "/builtin_hashes.rs"));

/// The low 21 bits of x, y, z packed into one 63-bit key (x lowest).
pub fn packed_key([x, y, z]: [i64; 3]) -> u64 {
    packed_cell_key(x, y, z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_interleaves_bits() {
        assert_eq!(morton_spread(0b1), 0b1);
        assert_eq!(morton_spread(0b11), 0b1001);
        assert_eq!(morton_spread(0x1F_FFFF), 0x1249_2492_4924_9249);
        // Only the low 21 bits count: -1 wraps to the all-ones pattern.
        assert_eq!(morton_spread(u64::MAX), 0x1249_2492_4924_9249);
        assert_eq!(HashFunction::Morton.code([1, 0, 0]), 1);
        assert_eq!(HashFunction::Morton.code([0, 1, 0]), 2);
        assert_eq!(HashFunction::Morton.code([0, 0, 1]), 4);
        assert_eq!(HashFunction::Morton.code([3, 3, 3]), 0b111_111);
    }

    #[test]
    fn uniform_wraps_negative_cells() {
        let h = HashFunction::Uniform { wrap: [4, 5, 6] };
        assert_eq!(h.code([-1, 0, 0]), 3);
        assert_eq!(h.code([0, -1, 0]), 4 * 4);
        assert_eq!(h.code([4, 5, 6]), 0);
        assert_eq!(h.code([3, 4, 5]), 4 * 5 * 6 - 1);
    }

    #[test]
    fn carter_wegman_matches_its_definition() {
        let h = HashFunction::UniversalCarterWegman;
        assert_eq!(h.code([0, 0, 0]), CARTER_WEGMAN_B);
        assert_eq!(
            h.code([1, 0, 0]),
            (CARTER_WEGMAN_A + CARTER_WEGMAN_B) % CARTER_WEGMAN_P
        );
        // x = 2^21 wraps to the same packed key as x = 0.
        assert_eq!(h.code([1 << 21, 0, 0]), h.code([0, 0, 0]));
        assert!(h.code([-1, -1, -1]) < CARTER_WEGMAN_P);
    }

    /// The definitions the DSL functions replaced, written independently (128-bit arithmetic,
    /// `rem_euclid`, a bit loop): the DSL host twins must equal them on random and extreme cells.
    fn reference_code(h: HashFunction, [x, y, z]: [i64; 3]) -> u64 {
        match h {
            HashFunction::Uniform { wrap: [nx, ny, nz] } => {
                let w = |c: i64, n: u32| c.rem_euclid(i64::from(n)) as u64;
                (w(z, nz) * u64::from(ny) + w(y, ny)) * u64::from(nx) + w(x, nx)
            }
            HashFunction::Morton => {
                let mut code = 0u64;
                for bit in 0..AXIS_BITS {
                    for (axis, c) in [x, y, z].into_iter().enumerate() {
                        code |= ((c as u64 >> bit) & 1) << (3 * bit + axis as u32);
                    }
                }
                code
            }
            HashFunction::UniversalCarterWegman => {
                let m = (1u64 << AXIS_BITS) - 1;
                let key = (x as u64 & m) | ((y as u64 & m) << 21) | ((z as u64 & m) << 42);
                let p = u128::from(CARTER_WEGMAN_P);
                ((u128::from(CARTER_WEGMAN_A) * u128::from(key) + u128::from(CARTER_WEGMAN_B)) % p)
                    as u64
            }
            HashFunction::UniversalTeschner => {
                (x as u64).wrapping_mul(TESCHNER_PRIMES[0])
                    ^ (y as u64).wrapping_mul(TESCHNER_PRIMES[1])
                    ^ (z as u64).wrapping_mul(TESCHNER_PRIMES[2])
            }
            HashFunction::Custom(_) => unreachable!("no reference for custom hashes"),
        }
    }

    #[test]
    fn dsl_host_twins_equal_the_reference_definitions() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let extremes = [
            i64::MIN,
            i64::MIN + 1,
            -1,
            0,
            1,
            (1 << 21) - 1,
            1 << 21,
            i64::MAX,
        ];
        let hashes = [
            HashFunction::Uniform {
                wrap: [7, 13, 1000],
            },
            HashFunction::Uniform {
                wrap: [MAX_UNIFORM_WRAP; 3],
            },
            HashFunction::Morton,
            HashFunction::UniversalCarterWegman,
            HashFunction::UniversalTeschner,
        ];
        for h in hashes {
            for k in 0..200_000 {
                let cell = if k < 512 {
                    [extremes[k % 8], extremes[(k / 8) % 8], extremes[k / 64]]
                } else {
                    let r = next();
                    // Mix full-range and small coordinates.
                    std::array::from_fn(|a| {
                        let v = next() as i64;
                        if (r >> a) & 1 == 0 { v } else { v % 5000 }
                    })
                };
                assert_eq!(h.code(cell), reference_code(h, cell), "{h:?} at {cell:?}");
            }
        }
    }

    #[test]
    fn custom_hashes_flow_through_and_are_checked() {
        // `plain`: `(x as u64) ^ ((y as u64) << 1) ^ ((z as u64) << 2)`.
        use crate::test_functions::PLAIN_DEVICE;
        let h = HashFunction::Custom(PLAIN_DEVICE);
        assert_eq!(h.validate(), Ok(()));
        assert_eq!(h.code([1, 1, 1]), 1 ^ 2 ^ 4);
        assert_eq!(h.name(), "plain");
        // A spec-parameter hash cannot be used as a custom hash: its values would be missing.
        assert!(HashFunction::Custom(UNIFORM_DEVICE).validate().is_err());
        assert!(
            HashFunction::Custom(MORTON_SPREAD_DEVICE)
                .validate()
                .is_err()
        );
        // The Morton source brings its helper first.
        let (f, values) = HashFunction::Morton.device_function();
        let src = f.render(&values).unwrap();
        let helper = src.find("inline ulong dsl_morton_spread(").unwrap();
        let main = src.find("inline ulong dsl_morton(").unwrap();
        assert!(helper < main, "{src}");
    }

    #[test]
    fn teschner_is_xor_of_prime_products() {
        let h = HashFunction::UniversalTeschner;
        assert_eq!(h.code([1, 1, 1]), 73_856_093 ^ 19_349_663 ^ 83_492_791);
        assert_eq!(h.bucket([2, 0, 0], 1000), (2 * 73_856_093 % 1000) as u32);
    }
}

/// Host twin of the device's `dem_cell_coord` in f64: exactly `floor(x / c)` of the stored
/// values, the quotient's estimate corrected with fused multiply-adds.
pub fn cell_coord(x: f64, c: f64) -> i64 {
    let mut q = (x / c).floor();
    if (-q).mul_add(c, x) < 0.0 {
        q -= 1.0;
    } else if (-(q + 1.0)).mul_add(c, x) >= 0.0 {
        q += 1.0;
    }
    q as i64
}

/// Host twin of the device's `dem_cell_coord` in f32.
pub fn cell_coord_f32(x: f32, c: f32) -> i64 {
    let mut q = (x / c).floor();
    if (-q).mul_add(c, x) < 0.0 {
        q -= 1.0;
    } else if (-(q + 1.0)).mul_add(c, x) >= 0.0 {
        q += 1.0;
    }
    q as i64
}

#[cfg(test)]
mod cell_tests {
    use super::*;

    #[test]
    fn cells_are_exact_floors_on_faces_and_below_zero() {
        assert_eq!(cell_coord(0.0, 0.1), 0);
        assert_eq!(cell_coord(-1e-300, 0.1), -1);
        assert_eq!(cell_coord(3.0, 1.0), 3);
        assert_eq!(cell_coord(-3.0, 1.0), -3);
        assert_eq!(cell_coord(-2.5, 0.5), -5);
        // The stored 0.3 is slightly below 3 × (the stored 0.1), so the exact floor is 2.
        assert_eq!(cell_coord(0.3, 0.1), 2);
        assert_eq!(
            cell_coord_f32(1e5, 0.1),
            (1e5f32 as f64 / 0.1f32 as f64).floor() as i64
        );
        assert_eq!(cell_coord_f32(-0.75, 0.25), -3);
    }
}
