//! The [`Spec`]: every compile-time decision of a generated OpenCL program.
//!
//! A spec is `Hash + Eq` and is the key of the runtime's program cache. Everything in it is
//! rendered into the OpenCL source as a literal or a typedef; run-time values (cell size,
//! particle count, grid origin) are kernel arguments instead.

use crate::dsl::{DeviceFunction, Kind};
use crate::error::SpecError;
use crate::hash::HashFunction;

/// Floating-point precision of the particle state and of the device arithmetic on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Precision {
    /// `float` on the device.
    F32,
    /// `double` on the device; needs `cl_khr_fp64`.
    F64,
    /// `float` for the arithmetic and the state (velocities, forces, springs, radii) with
    /// `double` positions (and wall geometry): relative vectors between contact partners are
    /// formed in `double` and rounded once, so a contact far from the origin sees the overlap it
    /// would see at the origin. The contact search runs in `double`. Needs `cl_khr_fp64`.
    Mixed,
}

impl Precision {
    /// The arithmetic's precision (the prelude's `real`): f32 in mixed mode.
    pub fn real(self) -> Precision {
        match self {
            Precision::F32 | Precision::Mixed => Precision::F32,
            Precision::F64 => Precision::F64,
        }
    }

    /// The positions' precision (the prelude's `pos`): f64 in mixed mode. The contact search
    /// computes in it.
    pub fn position(self) -> Precision {
        match self {
            Precision::F32 => Precision::F32,
            Precision::F64 | Precision::Mixed => Precision::F64,
        }
    }

    /// Whether the device computes in `double` anywhere (f64, or mixed mode's positions).
    pub fn uses_double(self) -> bool {
        self.position() == Precision::F64
    }

    /// The OpenCL scalar type name of the arithmetic (`float` or `double`).
    pub fn scalar(self) -> &'static str {
        match self.real() {
            Precision::F64 => "double",
            _ => "float",
        }
    }

    /// Bytes of one scalar of the arithmetic (a position takes `self.position().bytes()`).
    pub fn bytes(self) -> u64 {
        match self.real() {
            Precision::F64 => 8,
            _ => 4,
        }
    }

    /// Short lower-case name (`f32`, `f64`, `mixed`), used in snapshot names and reports.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
            Precision::Mixed => "mixed",
        }
    }
}

/// Size of the IGM hash table: a multiple of the particle count (the paper's S1, S2, S5) or explicit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TableSize {
    /// `factor` × particle count buckets (S1 = 1, S2 = 2, S5 = 5).
    PerParticle(u32),
    /// Exactly this many buckets.
    Explicit(u32),
}

impl TableSize {
    /// The paper's S1: as many buckets as particles.
    pub const S1: TableSize = TableSize::PerParticle(1);
    /// The paper's S2: twice as many buckets as particles.
    pub const S2: TableSize = TableSize::PerParticle(2);
    /// The paper's S5: five times as many buckets as particles.
    pub const S5: TableSize = TableSize::PerParticle(5);

    /// Number of buckets for `particles` particles.
    ///
    /// # Errors
    /// [`SpecError::TableSize`] when the result is 0 or does not fit the 31-bit bucket index
    /// (the device keeps table size + 1 bucket starts as `uint`s).
    pub fn resolve(self, particles: u32) -> Result<u32, SpecError> {
        let buckets = match self {
            TableSize::PerParticle(factor) => u64::from(factor) * u64::from(particles.max(1)),
            TableSize::Explicit(size) => u64::from(size),
        };
        if buckets == 0 || buckets > MAX_TABLE_SIZE {
            return Err(SpecError::TableSize {
                requested: buckets,
                max: MAX_TABLE_SIZE,
            });
        }
        Ok(buckets as u32)
    }
}

/// Largest hash table: bucket indices, and the table size + 1 bucket starts, fit a 32-bit `uint`
/// on the device with room to spare.
pub const MAX_TABLE_SIZE: u64 = i32::MAX as u64;

/// The contact-search method of a program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SearchMethod {
    /// Infinite grid method: cells hashed into a fixed-size table, sorted by hash (paper Section 3).
    Igm {
        /// The cell hash function, rendered inline.
        hash: HashFunction,
        /// Number of buckets, rendered as a literal (a mask when it is a power of two).
        table_size: u32,
    },
    /// Uniform grid method: a dense grid over the domain with fixed-capacity buckets (the baseline).
    Ugm {
        /// Cells per axis of the dense grid.
        dims: [u32; 3],
        /// Particles one cell can hold; more is a detected overflow.
        bucket_capacity: u32,
    },
}

/// Physics present in a scene; absent physics is not generated.
///
/// The contact-search program is the same for every feature set; the solver's templates use
/// these to leave out tangential history, rotation and wall code. `Debug` leaves out absent DSL
/// functions.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Features {
    /// Coulomb friction with incremental tangential history.
    pub friction: bool,
    /// Angular velocity and torque integration.
    pub rotation: bool,
    /// Particle–wall contacts.
    pub walls: bool,
    /// Rolling resistance torque (needs `rotation`).
    pub rolling_resistance: bool,
    /// Triangle-mesh walls: their spatial grid and the shared-edge rule (needs `walls`).
    pub meshes: bool,
    /// A `#[dem::body_force]` added to every particle's force (absent: no code).
    pub body_force: Option<&'static DeviceFunction>,
    /// A `#[dem::wall_motion]` prescribing the wall bodies' velocities over time (needs `walls`;
    /// absent: constant velocities from the host).
    pub wall_motion: Option<&'static DeviceFunction>,
}

impl std::fmt::Debug for Features {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("Features");
        d.field("friction", &self.friction)
            .field("rotation", &self.rotation)
            .field("walls", &self.walls)
            .field("rolling_resistance", &self.rolling_resistance)
            .field("meshes", &self.meshes);
        if let Some(b) = self.body_force {
            d.field("body_force", b);
        }
        if let Some(w) = self.wall_motion {
            d.field("wall_motion", w);
        }
        d.finish()
    }
}

/// Every compile-time decision of one generated program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Spec {
    /// IGM (with its hash function and table size) or UGM (with its grid).
    pub method: SearchMethod,
    /// Precision of positions and arithmetic.
    pub precision: Precision,
    /// Physics present in the scene.
    pub features: Features,
    /// Work-group size of every kernel (a power of two, 16 ..= 512).
    pub work_group_size: u32,
    /// Contacts stored per particle; more is a detected overflow.
    pub contact_capacity: u32,
    /// Wall contacts stored per particle (solver programs with walls); more is a detected overflow.
    pub wall_contact_capacity: u32,
}

/// What the solver program reads of a [`Spec`]: everything but the contact-search method, so
/// one solver program serves every hash function and table size (the runtime's cache key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SolverSpec {
    /// Precision of positions and arithmetic.
    pub precision: Precision,
    /// Physics present in the scene.
    pub features: Features,
    /// Work-group size of every kernel.
    pub work_group_size: u32,
    /// Contacts stored per particle.
    pub contact_capacity: u32,
    /// Wall contacts stored per particle.
    pub wall_contact_capacity: u32,
}

/// Smallest work-group size accepted.
pub const MIN_WORK_GROUP_SIZE: u32 = 16;
/// Largest work-group size accepted.
pub const MAX_WORK_GROUP_SIZE: u32 = 512;
/// Largest per-particle contact capacity accepted.
pub const MAX_CONTACT_CAPACITY: u32 = 1024;
/// Largest UGM grid, in 32-bit words (cells × (1 + capacity)): indices stay far from 2^63.
pub const MAX_UGM_WORDS: u64 = 1 << 62;
/// Largest UGM bucket capacity accepted.
pub const MAX_BUCKET_CAPACITY: u32 = 1024;

impl SolverSpec {
    /// Whether the solver program computes in `double`: in f64, or in an f32 program whose DSL
    /// body force or wall motion (or their callees) use `f64`/`DVec3`.
    pub fn needs_fp64(&self) -> bool {
        self.precision.uses_double()
            || [self.features.body_force, self.features.wall_motion]
                .into_iter()
                .flatten()
                .any(crate::dsl::DeviceFunction::uses_double)
    }
}

impl Spec {
    /// What the solver program reads of the spec.
    pub fn solver(&self) -> SolverSpec {
        SolverSpec {
            precision: self.precision,
            features: self.features,
            work_group_size: self.work_group_size,
            contact_capacity: self.contact_capacity,
            wall_contact_capacity: self.wall_contact_capacity,
        }
    }

    /// Whether the program computes in `double`: in f64, or in an f32 program whose DSL functions
    /// (or their callees) use `f64`/`DVec3`. Such a program enables `cl_khr_fp64` and needs it.
    pub fn needs_fp64(&self) -> bool {
        if self.precision.uses_double() {
            return true;
        }
        let hash = match self.method {
            SearchMethod::Igm {
                hash: HashFunction::Custom(f),
                ..
            } => Some(f),
            _ => None,
        };
        [hash, self.features.body_force, self.features.wall_motion]
            .into_iter()
            .flatten()
            .any(crate::dsl::DeviceFunction::uses_double)
    }

    /// Checks the spec's limits.
    ///
    /// # Errors
    /// A [`SpecError`] naming the field and its limit.
    pub fn validate(&self) -> Result<(), SpecError> {
        let wg = self.work_group_size;
        if !wg.is_power_of_two() || !(MIN_WORK_GROUP_SIZE..=MAX_WORK_GROUP_SIZE).contains(&wg) {
            return Err(SpecError::WorkGroupSize {
                value: wg,
                min: MIN_WORK_GROUP_SIZE,
                max: MAX_WORK_GROUP_SIZE,
            });
        }
        if self.contact_capacity == 0 || self.contact_capacity > MAX_CONTACT_CAPACITY {
            return Err(SpecError::OutOfRange {
                field: "contact_capacity",
                value: u64::from(self.contact_capacity),
                min: 1,
                max: u64::from(MAX_CONTACT_CAPACITY),
            });
        }
        if self.wall_contact_capacity == 0 || self.wall_contact_capacity > MAX_CONTACT_CAPACITY {
            return Err(SpecError::OutOfRange {
                field: "wall_contact_capacity",
                value: u64::from(self.wall_contact_capacity),
                min: 1,
                max: u64::from(MAX_CONTACT_CAPACITY),
            });
        }
        if self.features.meshes && !self.features.walls {
            return Err(SpecError::OutOfRange {
                field: "features.meshes (needs features.walls)",
                value: 1,
                min: 0,
                max: 0,
            });
        }
        if let Some(f) = self.features.body_force {
            f.validate_as(Kind::BodyForce, 0)?;
            f.with_dependencies()?;
        }
        if let Some(f) = self.features.wall_motion {
            f.validate_as(Kind::WallMotion, 0)?;
            f.with_dependencies()?;
            if !self.features.walls {
                return Err(SpecError::OutOfRange {
                    field: "features.wall_motion (needs features.walls)",
                    value: 1,
                    min: 0,
                    max: 0,
                });
            }
        }
        if self.features.rolling_resistance && !self.features.rotation {
            return Err(SpecError::OutOfRange {
                field: "features.rolling_resistance (needs features.rotation)",
                value: 1,
                min: 0,
                max: 0,
            });
        }
        match self.method {
            SearchMethod::Igm { hash, table_size } => {
                if table_size == 0 || u64::from(table_size) > MAX_TABLE_SIZE {
                    return Err(SpecError::TableSize {
                        requested: u64::from(table_size),
                        max: MAX_TABLE_SIZE,
                    });
                }
                hash.validate()?;
            }
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => {
                if bucket_capacity == 0 || bucket_capacity > MAX_BUCKET_CAPACITY {
                    return Err(SpecError::OutOfRange {
                        field: "bucket_capacity",
                        value: u64::from(bucket_capacity),
                        min: 1,
                        max: u64::from(MAX_BUCKET_CAPACITY),
                    });
                }
                for (axis, &d) in ["dims.x", "dims.y", "dims.z"].iter().zip(&dims) {
                    if d == 0 {
                        return Err(SpecError::OutOfRange {
                            field: axis,
                            value: 0,
                            min: 1,
                            max: u64::from(u32::MAX),
                        });
                    }
                }
                // Slot indices are 64-bit signed on the device.
                let words = dims.iter().map(|&d| u128::from(d)).product::<u128>()
                    * (1 + u128::from(bucket_capacity));
                if words > u128::from(MAX_UGM_WORDS) {
                    return Err(SpecError::OutOfRange {
                        field: "ugm cells × (1 + bucket_capacity)",
                        value: u64::try_from(words).unwrap_or(u64::MAX),
                        min: 1,
                        max: MAX_UGM_WORDS,
                    });
                }
            }
        }
        Ok(())
    }

    /// A short, stable, file-name-safe name of the variant, e.g. `igm_morton_t2000_f64`.
    pub fn variant_name(&self) -> String {
        match self.method {
            SearchMethod::Igm { hash, table_size } => {
                format!(
                    "igm_{}_t{}_{}",
                    hash.name(),
                    table_size,
                    self.precision.name()
                )
            }
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => format!(
                "ugm_{}x{}x{}_c{}_{}",
                dims[0],
                dims[1],
                dims[2],
                bucket_capacity,
                self.precision.name()
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // `still` returns zero; `in_double` computes in `f64`.
    use crate::test_functions::{IN_DOUBLE_DEVICE, STILL_DEVICE};

    #[test]
    fn f32_programs_with_double_dsl_functions_need_fp64() {
        let spec = |force| Spec {
            method: SearchMethod::Igm {
                hash: HashFunction::Morton,
                table_size: 64,
            },
            precision: Precision::F32,
            features: Features {
                body_force: Some(force),
                ..Features::default()
            },
            work_group_size: 64,
            contact_capacity: 8,
            wall_contact_capacity: 8,
        };
        assert!(!spec(STILL_DEVICE).needs_fp64());
        assert!(spec(IN_DOUBLE_DEVICE).needs_fp64());
        let source = crate::render_solver(&spec(IN_DOUBLE_DEVICE)).unwrap();
        assert!(source.contains("#pragma OPENCL EXTENSION cl_khr_fp64 : enable"));
        let source = crate::render_solver(&spec(STILL_DEVICE)).unwrap();
        assert!(!source.contains("cl_khr_fp64"));
    }

    #[test]
    fn dsl_functions_in_a_spec_are_checked() {
        let spec = |features| Spec {
            method: SearchMethod::Igm {
                hash: HashFunction::Morton,
                table_size: 64,
            },
            precision: Precision::F64,
            features,
            work_group_size: 64,
            contact_capacity: 8,
            wall_contact_capacity: 8,
        };
        let ok = Features {
            body_force: Some(STILL_DEVICE),
            ..Features::default()
        };
        assert_eq!(spec(ok).validate(), Ok(()));
        // A body force where a wall motion belongs, and a wall motion without walls.
        let wrong_kind = Features {
            walls: true,
            wall_motion: Some(STILL_DEVICE),
            ..Features::default()
        };
        assert!(matches!(
            spec(wrong_kind).validate(),
            Err(SpecError::Dsl { .. })
        ));
        let not_a_force = Features {
            body_force: Some(crate::MORTON_DEVICE),
            ..Features::default()
        };
        assert!(matches!(
            spec(not_a_force).validate(),
            Err(SpecError::Dsl { .. })
        ));
        // Specs differ by their DSL functions (the program cache keeps them apart), and the
        // spec's one-line summary names them without their source.
        assert_ne!(spec(ok), spec(Features::default()));
        let summary = format!("{:?}", spec(ok));
        assert!(summary.contains("body_force: dsl_still"), "{summary}");
        assert!(!summary.contains('\n'));
    }

    #[test]
    fn table_sizes_resolve_and_reject_bad_sizes() {
        assert_eq!(TableSize::S5.resolve(1000), Ok(5000));
        assert_eq!(TableSize::Explicit(77).resolve(1000), Ok(77));
        assert!(matches!(
            TableSize::Explicit(0).resolve(10),
            Err(SpecError::TableSize { requested: 0, .. })
        ));
        assert!(TableSize::PerParticle(5).resolve(u32::MAX).is_err());
    }
}
