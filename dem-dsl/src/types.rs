//! The DSL's types, its kinds and the signature each kind requires: defined here once, for the
//! translator (which checks annotated functions against them) and for the code generator (which
//! reads them from the descriptors).

use std::fmt;

/// The precision alias on the host: `f64`. On the device it is `real` (float or double per spec).
pub type Real = f64;
/// Three reals on the host: glam's `DVec3`. On the device it is `real3`.
pub type Real3 = glam::DVec3;
pub use glam::{DVec3, Vec3};

/// The high 64 bits of the 128-bit product `a * b` (OpenCL `mul_hi`): a DSL built-in.
pub const fn mul_hi(a: u64, b: u64) -> u64 {
    ((a as u128 * b as u128) >> 64) as u64
}

/// The types of the DSL.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DslType {
    /// `f32` → `float`.
    F32,
    /// `f64` → `double` (needs an f64 spec or `cl_khr_fp64`).
    F64,
    /// `Real` → `real`.
    Real,
    /// `i32` → `int`.
    I32,
    /// `u32` → `uint`.
    U32,
    /// `i64` → `long`.
    I64,
    /// `u64` → `ulong`.
    U64,
    /// `bool` → `bool`.
    Bool,
    /// glam `Vec3` → `float3`.
    Vec3,
    /// glam `DVec3` → `double3`.
    DVec3,
    /// `Real3` → `real3`.
    Real3,
    /// No value (a function without a return type) → `void`.
    Unit,
}

impl DslType {
    /// Every DSL type.
    pub const ALL: [DslType; 12] = [
        DslType::F32,
        DslType::F64,
        DslType::Real,
        DslType::I32,
        DslType::U32,
        DslType::I64,
        DslType::U64,
        DslType::Bool,
        DslType::Vec3,
        DslType::DVec3,
        DslType::Real3,
        DslType::Unit,
    ];

    /// The OpenCL C type name.
    pub const fn c_name(self) -> &'static str {
        match self {
            DslType::F32 => "float",
            DslType::F64 => "double",
            DslType::Real => "real",
            DslType::I32 => "int",
            DslType::U32 => "uint",
            DslType::I64 => "long",
            DslType::U64 => "ulong",
            DslType::Bool => "bool",
            DslType::Vec3 => "float3",
            DslType::DVec3 => "double3",
            DslType::Real3 => "real3",
            DslType::Unit => "void",
        }
    }

    /// The Rust spelling in DSL source.
    pub const fn rust_name(self) -> &'static str {
        match self {
            DslType::F32 => "f32",
            DslType::F64 => "f64",
            DslType::Real => "Real",
            DslType::I32 => "i32",
            DslType::U32 => "u32",
            DslType::I64 => "i64",
            DslType::U64 => "u64",
            DslType::Bool => "bool",
            DslType::Vec3 => "Vec3",
            DslType::DVec3 => "DVec3",
            DslType::Real3 => "Real3",
            DslType::Unit => "()",
        }
    }

    /// The type spelled `name` in DSL source (`"u64"`, `"Real3"`; the last segment of a path).
    pub fn from_rust_name(name: &str) -> Option<DslType> {
        DslType::ALL.into_iter().find(|t| t.rust_name() == name)
    }

    /// `f32`, `f64`, `Real`.
    pub const fn is_float(self) -> bool {
        matches!(self, DslType::F32 | DslType::F64 | DslType::Real)
    }

    /// The integer types.
    pub const fn is_int(self) -> bool {
        matches!(
            self,
            DslType::I32 | DslType::U32 | DslType::I64 | DslType::U64
        )
    }

    /// `i32`, `i64`.
    pub const fn is_signed_int(self) -> bool {
        matches!(self, DslType::I32 | DslType::I64)
    }

    /// The three-vectors.
    pub const fn is_vec(self) -> bool {
        matches!(self, DslType::Vec3 | DslType::DVec3 | DslType::Real3)
    }

    /// The scalar of a vector (`None` for the other types).
    pub const fn element(self) -> Option<DslType> {
        match self {
            DslType::Vec3 => Some(DslType::F32),
            DslType::DVec3 => Some(DslType::F64),
            DslType::Real3 => Some(DslType::Real),
            _ => None,
        }
    }

    /// The unsigned type of the same width for a signed integer (wrapping arithmetic), the type
    /// itself for the others.
    pub const fn unsigned(self) -> DslType {
        match self {
            DslType::I32 => DslType::U32,
            DslType::I64 => DslType::U64,
            other => other,
        }
    }
}

/// One parameter of a DSL function.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Param {
    /// The Rust name.
    pub name: &'static str,
    /// Its type.
    pub ty: DslType,
}

/// The run-time parameters and the result that a kind requires.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Signature {
    /// The parameters in order, with the names the pipeline's templates and the messages use
    /// (a DSL function may name its own freely).
    pub params: &'static [Param],
    /// The result.
    pub ret: DslType,
}

impl fmt::Display for Signature {
    /// `fn(x: i64, y: i64, z: i64) -> u64`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("fn(")?;
        for (k, p) in self.params.iter().enumerate() {
            if k > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{}: {}", p.name, p.ty.rust_name())?;
        }
        write!(f, ") -> {}", self.ret.rust_name())
    }
}

/// The place a DSL function plugs into: one attribute macro each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    /// `#[dem::hash]`: `fn(x: i64, y: i64, z: i64) -> u64`, cell → 64-bit hash code.
    Hash,
    /// `#[dem::body_force]`:
    /// `fn(position: Real3, velocity: Real3, mass: Real, radius: Real, time: Real) -> Real3`.
    BodyForce,
    /// `#[dem::wall_motion]`: `fn(body: u32, time: Real) -> Real3`, the velocity of a wall body.
    WallMotion,
    /// `#[dem::kernel]`: a device helper the other kinds call.
    Kernel,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 4] = [Kind::Hash, Kind::BodyForce, Kind::WallMotion, Kind::Kernel];

    /// The attribute's name (`hash`, `body_force`, `wall_motion`, `kernel`).
    pub const fn attribute(self) -> &'static str {
        match self {
            Kind::Hash => "hash",
            Kind::BodyForce => "body_force",
            Kind::WallMotion => "wall_motion",
            Kind::Kernel => "kernel",
        }
    }

    /// The kind of attribute `name` (the inverse of [`Kind::attribute`]).
    pub fn from_attribute(name: &str) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.attribute() == name)
    }

    /// The signature this kind requires of its run-time parameters (a hash may have `#[spec]`
    /// parameters before them); `None` for [`Kind::Kernel`], which takes any.
    pub const fn signature(self) -> Option<Signature> {
        match self {
            Kind::Hash => Some(HASH),
            Kind::BodyForce => Some(BODY_FORCE),
            Kind::WallMotion => Some(WALL_MOTION),
            Kind::Kernel => None,
        }
    }
}

const fn param(name: &'static str, ty: DslType) -> Param {
    Param { name, ty }
}

const HASH: Signature = Signature {
    params: &[
        param("x", DslType::I64),
        param("y", DslType::I64),
        param("z", DslType::I64),
    ],
    ret: DslType::U64,
};

const BODY_FORCE: Signature = Signature {
    params: &[
        param("position", DslType::Real3),
        param("velocity", DslType::Real3),
        param("mass", DslType::Real),
        param("radius", DslType::Real),
        param("time", DslType::Real),
    ],
    ret: DslType::Real3,
};

const WALL_MOTION: Signature = Signature {
    params: &[param("body", DslType::U32), param("time", DslType::Real)],
    ret: DslType::Real3,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for t in DslType::ALL {
            if t != DslType::Unit {
                assert_eq!(DslType::from_rust_name(t.rust_name()), Some(t));
            }
        }
        for k in Kind::ALL {
            assert_eq!(Kind::from_attribute(k.attribute()), Some(k));
        }
        assert_eq!(DslType::from_rust_name("u128"), None);
    }

    #[test]
    fn signatures_print_as_rust() {
        let text = |k: Kind| k.signature().map(|s| s.to_string());
        assert_eq!(
            text(Kind::Hash).as_deref(),
            Some("fn(x: i64, y: i64, z: i64) -> u64")
        );
        assert_eq!(
            text(Kind::BodyForce).as_deref(),
            Some(
                "fn(position: Real3, velocity: Real3, mass: Real, radius: Real, time: Real) -> Real3"
            )
        );
        assert_eq!(
            text(Kind::WallMotion).as_deref(),
            Some("fn(body: u32, time: Real) -> Real3")
        );
        assert_eq!(text(Kind::Kernel), None);
    }
}
