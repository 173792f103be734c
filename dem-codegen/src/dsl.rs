//! The runtime side of the kernel DSL: what `#[dem::hash]`, `#[dem::body_force]`,
//! `#[dem::wall_motion]` and `#[dem::kernel]` (crate `dem-macros`) hand to the code generator.
//!
//! Each annotated function stays an ordinary Rust function (its *host twin*) and gets a companion
//! constant `<NAME>_DEVICE: &'static DeviceFunction` (the function's name in upper case) holding
//! its OpenCL C source, its OpenCL name, its kind, its signature and the DSL functions it calls.
//! The templates splice the source of a function and of everything it calls (callees first) into
//! the program and call it directly: which function runs is decided when the program is rendered,
//! never by a branch on the device.
//!
//! On the host, [`Real`] is `f64` and [`Real3`] is glam's `DVec3`; on the device they are the
//! prelude's `real` and `real3` (`float`/`double` per [`crate::Precision`]). The host twin is
//! therefore the f64 reference of the device code in both precisions. The DSL reference (the
//! subset of Rust, the types, the kinds, examples) is the documentation of `dem-macros`.

use std::fmt::Write as _;
use std::hash::{Hash, Hasher};

use crate::error::SpecError;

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
}

/// The place a DSL function plugs into.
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
    /// The attribute's name (`hash`, `body_force`, `wall_motion`, `kernel`).
    pub const fn attribute(self) -> &'static str {
        match self {
            Kind::Hash => "hash",
            Kind::BodyForce => "body_force",
            Kind::WallMotion => "wall_motion",
            Kind::Kernel => "kernel",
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

/// A compile-time parameter of a hash function (`#[spec] name: i64`): an ordinary argument of the
/// host twin, a literal on the device (`#define macro value` around the function's source).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SpecParam {
    /// The Rust name.
    pub name: &'static str,
    /// Its type (an integer type).
    pub ty: DslType,
    /// The preprocessor name the device source uses for it.
    pub macro_name: &'static str,
}

/// The host twin of a function, by kind, for callers that only hold the descriptor.
#[derive(Clone, Copy)]
pub enum HostFn {
    /// A hash without spec parameters.
    Hash(fn(i64, i64, i64) -> u64),
    /// A body force.
    BodyForce(fn(Real3, Real3, Real, Real, Real) -> Real3),
    /// A wall motion.
    WallMotion(fn(u32, Real) -> Real3),
    /// A helper, or a hash with spec parameters: call the Rust function itself.
    Other,
}

impl std::fmt::Debug for HostFn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            HostFn::Hash(_) => "Hash(..)",
            HostFn::BodyForce(_) => "BodyForce(..)",
            HostFn::WallMotion(_) => "WallMotion(..)",
            HostFn::Other => "Other",
        })
    }
}

/// What a DSL macro emits beside its function: everything the code generator needs.
///
/// Equality and hashing are by OpenCL name and source text (the source determines the program),
/// so a `&'static DeviceFunction` can sit in a [`crate::Spec`], the key of the program cache.
/// `Debug` shows the name only (specs are printed on one line into every program's header).
#[derive(Clone, Copy)]
pub struct DeviceFunction {
    /// The OpenCL function name (`dsl_` + the Rust name).
    pub name: &'static str,
    /// The Rust function name.
    pub rust_name: &'static str,
    /// Where it plugs in.
    pub kind: Kind,
    /// Compile-time parameters (hash functions only).
    pub spec_params: &'static [SpecParam],
    /// Run-time parameters, in order.
    pub params: &'static [Param],
    /// Return type ([`DslType::Unit`] for none).
    pub ret: DslType,
    /// The OpenCL C definition of this function alone.
    pub source: &'static str,
    /// The DSL functions it calls directly.
    pub dependencies: &'static [&'static DeviceFunction],
    /// The host twin.
    pub host: HostFn,
}

impl std::fmt::Debug for DeviceFunction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.name)
    }
}

// Equality (and the hash) take the name, the source and which functions it calls: two functions
// with the same name and body that call different helpers of the same name (in two modules)
// render different programs, so they must not share an entry of the program cache. The callees
// are compared by address (each is a `static`): cheap, and safe even for call cycles, which the
// renderer refuses later.
impl PartialEq for DeviceFunction {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
            && self.source == other.source
            && self.dependencies.len() == other.dependencies.len()
            && self
                .dependencies
                .iter()
                .zip(other.dependencies)
                .all(|(a, b)| std::ptr::eq(*a, *b))
    }
}

impl Eq for DeviceFunction {}

impl Hash for DeviceFunction {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.name.hash(state);
        self.source.hash(state);
        for d in self.dependencies {
            (*d as *const DeviceFunction).hash(state);
        }
    }
}

/// The signature `kind` requires: run-time parameter types and return type (`None` for
/// [`Kind::Kernel`], which takes any).
pub const fn required_signature(kind: Kind) -> Option<(&'static [DslType], DslType)> {
    match kind {
        Kind::Hash => Some((&[DslType::I64, DslType::I64, DslType::I64], DslType::U64)),
        Kind::BodyForce => Some((
            &[
                DslType::Real3,
                DslType::Real3,
                DslType::Real,
                DslType::Real,
                DslType::Real,
            ],
            DslType::Real3,
        )),
        Kind::WallMotion => Some((&[DslType::U32, DslType::Real], DslType::Real3)),
        Kind::Kernel => None,
    }
}

/// Whether a call with these argument types (and, where the caller gives it one, this result
/// type) matches `f`: the macros' compile-time check of each call of another DSL function (a
/// `const` assertion, so a call that does not match its callee fails to compile).
pub const fn call_matches(f: &DeviceFunction, args: &[DslType], ret: Option<DslType>) -> bool {
    if f.params.len() != args.len() || !f.spec_params.is_empty() {
        return false;
    }
    if let Some(r) = ret
        && r as u8 != f.ret as u8
    {
        return false;
    }
    let mut k = 0;
    while k < args.len() {
        if f.params[k].ty as u8 != args[k] as u8 {
            return false;
        }
        k += 1;
    }
    true
}

impl DeviceFunction {
    /// Checks that this function can be used as `kind` with `spec_values` for its spec
    /// parameters.
    ///
    /// # Errors
    /// [`SpecError::Dsl`] naming the function and the problem.
    pub fn validate_as(&self, kind: Kind, spec_values: usize) -> Result<(), SpecError> {
        let problem = if self.kind != kind {
            Some(format!(
                "is a #[dem::{}] function, not #[dem::{}]",
                self.kind.attribute(),
                kind.attribute()
            ))
        } else if let Some((params, ret)) = required_signature(kind)
            && (self.ret != ret || !self.params.iter().map(|p| p.ty).eq(params.iter().copied()))
        {
            Some(format!(
                "does not have the signature of a #[dem::{}] function",
                kind.attribute()
            ))
        } else if self.spec_params.len() != spec_values {
            Some(format!(
                "has {} spec parameters, {} values given",
                self.spec_params.len(),
                spec_values
            ))
        } else {
            None
        };
        match problem {
            Some(problem) => Err(SpecError::Dsl {
                function: self.rust_name,
                problem,
            }),
            None => Ok(()),
        }
    }

    /// Whether this function or a function it calls computes in `double` (`f64`, `DVec3`).
    pub fn uses_double(&self) -> bool {
        fn visit(f: &DeviceFunction, depth: usize) -> bool {
            // Call cycles are refused when rendering; the depth bound keeps this total anyway.
            f.source.contains("double")
                || (depth < 64 && f.dependencies.iter().any(|d| visit(d, depth + 1)))
        }
        visit(self, 0)
    }

    /// This function and everything it calls, callees before callers, each once.
    ///
    /// # Errors
    /// [`SpecError::Dsl`] when two different functions share an OpenCL name, when a callee has
    /// spec parameters (only the function the pipeline calls may have them) or when the calls
    /// form a cycle (OpenCL C has no recursion).
    pub fn with_dependencies(&'static self) -> Result<Vec<&'static DeviceFunction>, SpecError> {
        let mut order = Vec::new();
        let mut stack = Vec::new();
        visit(self, &mut order, &mut stack)?;
        Ok(order)
    }

    /// The OpenCL source of this function and of everything it calls (callees first), with its
    /// spec parameters defined as literals around its own definition.
    ///
    /// # Errors
    /// As [`DeviceFunction::with_dependencies`], or [`SpecError::Dsl`] for a wrong number of
    /// spec values or a value outside its parameter's type.
    pub fn render(&'static self, spec_values: &[i128]) -> Result<String, SpecError> {
        let err = |problem: String| SpecError::Dsl {
            function: self.rust_name,
            problem,
        };
        if spec_values.len() != self.spec_params.len() {
            return Err(err(format!(
                "{} spec values for {} spec parameters",
                spec_values.len(),
                self.spec_params.len()
            )));
        }
        let mut out = String::new();
        for f in self.with_dependencies()? {
            if !std::ptr::eq(f, self) {
                out.push_str(f.source);
                out.push('\n');
            }
        }
        for (p, &v) in self.spec_params.iter().zip(spec_values) {
            let _ = writeln!(
                out,
                "#define {} {}",
                p.macro_name,
                literal(p, v).map_err(err)?
            );
        }
        out.push_str(self.source);
        for p in self.spec_params {
            let _ = writeln!(out, "#undef {}", p.macro_name);
        }
        Ok(out)
    }
}

/// `v` as an OpenCL literal of `p`'s type.
fn literal(p: &SpecParam, v: i128) -> Result<String, String> {
    let (min, max, suffix) = match p.ty {
        DslType::I32 => (i128::from(i32::MIN), i128::from(i32::MAX), ""),
        DslType::U32 => (0, i128::from(u32::MAX), "u"),
        DslType::I64 => (i128::from(i64::MIN) + 1, i128::from(i64::MAX), "L"),
        DslType::U64 => (0, i128::from(u64::MAX), "UL"),
        other => {
            return Err(format!(
                "spec parameter {} has type {}; only integer types are allowed",
                p.name,
                other.rust_name()
            ));
        }
    };
    if !(min..=max).contains(&v) {
        return Err(format!(
            "spec parameter {} = {v} is outside {min} ..= {max}",
            p.name
        ));
    }
    Ok(if p.ty == DslType::U64 {
        format!("0x{v:016X}{suffix}")
    } else {
        format!("{v}{suffix}")
    })
}

fn visit(
    f: &'static DeviceFunction,
    order: &mut Vec<&'static DeviceFunction>,
    stack: &mut Vec<&'static str>,
) -> Result<(), SpecError> {
    if let Some(seen) = order.iter().find(|g| g.name == f.name) {
        if seen.source != f.source {
            return Err(SpecError::Dsl {
                function: f.rust_name,
                problem: format!(
                    "two different functions are both named {} on the device",
                    f.name
                ),
            });
        }
        return Ok(());
    }
    if stack.contains(&f.name) {
        return Err(SpecError::Dsl {
            function: f.rust_name,
            problem: format!("calls itself (through {}): no recursion", stack.join(" → ")),
        });
    }
    stack.push(f.name);
    for &d in f.dependencies {
        if !d.spec_params.is_empty() {
            return Err(SpecError::Dsl {
                function: f.rust_name,
                problem: format!("calls {}, which has spec parameters", d.rust_name),
            });
        }
        visit(d, order, stack)?;
    }
    stack.pop();
    order.push(f);
    Ok(())
}
