//! What an annotated function hands to the code generator: its [`DeviceFunction`] descriptor,
//! and the rendering of a descriptor with its callees.
//!
//! Each annotated function stays an ordinary Rust function (its *host twin*) and gets a companion
//! constant `<NAME>_DEVICE: &'static DeviceFunction` (the function's name in upper case) holding
//! its OpenCL C source, its OpenCL name, its kind, its signature and the DSL functions it calls.
//! The templates splice the source of a function and of everything it calls (callees first) into
//! the program and call it directly: which function runs is decided when the program is rendered,
//! never by a branch on the device.

use std::fmt::Write as _;
use std::hash::{Hash, Hasher};

use crate::types::{DslType, Kind, Param, Real, Real3};

/// A DSL function that does not fit where it is used (wrong kind or signature, spec values that
/// do not fit, a call cycle, two functions of one device name). dem-codegen turns it into its
/// `SpecError::Dsl`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DslError {
    /// The Rust name of the function.
    pub function: &'static str,
    /// What is wrong.
    pub problem: String,
}

impl std::fmt::Display for DslError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "DSL function {}: {}", self.function, self.problem)
    }
}

impl std::error::Error for DslError {}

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
/// so a `&'static DeviceFunction` can sit in dem-codegen's `Spec`, the key of the program cache.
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
    /// [`DslError`] naming the function and the problem.
    pub fn validate_as(&self, kind: Kind, spec_values: usize) -> Result<(), DslError> {
        let problem = if self.kind != kind {
            Some(format!(
                "is a #[dem::{}] function, not #[dem::{}]",
                self.kind.attribute(),
                kind.attribute()
            ))
        } else if let Some(required) = kind.signature()
            && (self.ret != required.ret
                || !self
                    .params
                    .iter()
                    .map(|p| p.ty)
                    .eq(required.params.iter().map(|p| p.ty)))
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
            Some(problem) => Err(DslError {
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
    /// [`DslError`] when two different functions share an OpenCL name, when a callee has
    /// spec parameters (only the function the pipeline calls may have them) or when the calls
    /// form a cycle (OpenCL C has no recursion).
    pub fn with_dependencies(&'static self) -> Result<Vec<&'static DeviceFunction>, DslError> {
        let mut order = Vec::new();
        let mut stack = Vec::new();
        visit(self, &mut order, &mut stack)?;
        Ok(order)
    }

    /// The OpenCL source of this function and of everything it calls (callees first), with its
    /// spec parameters defined as literals around its own definition.
    ///
    /// # Errors
    /// As [`DeviceFunction::with_dependencies`], or [`DslError`] for a wrong number of
    /// spec values or a value outside its parameter's type.
    pub fn render(&'static self, spec_values: &[i128]) -> Result<String, DslError> {
        let err = |problem: String| DslError {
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
) -> Result<(), DslError> {
    if let Some(seen) = order.iter().find(|g| g.name == f.name) {
        if seen.source != f.source {
            return Err(DslError {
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
        return Err(DslError {
            function: f.rust_name,
            problem: format!("calls itself (through {}): no recursion", stack.join(" → ")),
        });
    }
    stack.push(f.name);
    for &d in f.dependencies {
        if !d.spec_params.is_empty() {
            return Err(DslError {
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
