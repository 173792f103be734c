//! Stage 2: the signature each kind requires, and types. Every expression gets a type, every
//! binding an OpenCL name (renamed where Rust shadows a name or uses a word C reserves), every
//! call of another DSL function is recorded for the descriptor and its compile-time check.
//!
//! Longer than 600 lines: the type checker is one recursive pass (`Checker`) over statements
//! and expressions whose arms share its scope stack and expected types; split over files it
//! would be the same pass with that state threaded through modules.

use std::collections::{HashMap, HashSet};

use proc_macro2::{Span, TokenStream};
use syn::{Error, Result};

use crate::parse::{BinOp, Block, Expr, ExprKind, Function, Stmt, UnOp};
use crate::types::{DslType, Kind};

/// What the checker finds an expression to be: a value of a DSL type, or no value at all for
/// `return`, `break` and `continue` (Rust's `!`), which fit wherever a value is expected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ty {
    /// A value of this type.
    Value(DslType),
    /// The expression never has a value: it leaves (`return`, `break`, `continue`).
    Never,
}

impl From<DslType> for Ty {
    fn from(t: DslType) -> Ty {
        Ty::Value(t)
    }
}

impl Ty {
    /// The DSL type the lowering and the descriptors see (`()` for `!`, C's `void` for both).
    pub fn dsl(self) -> DslType {
        match self {
            Ty::Value(t) => t,
            Ty::Never => DslType::Unit,
        }
    }

    /// Rust spelling, for the messages.
    pub fn rust(self) -> &'static str {
        match self {
            Ty::Value(t) => t.rust_name(),
            Ty::Never => "!",
        }
    }

    /// Whether this is a value of a type with `property`.
    fn is(self, property: fn(DslType) -> bool) -> bool {
        matches!(self, Ty::Value(t) if property(t))
    }

    fn is_float(self) -> bool {
        self.is(DslType::is_float)
    }

    fn is_int(self) -> bool {
        self.is(DslType::is_int)
    }

    fn is_signed_int(self) -> bool {
        self.is(DslType::is_signed_int)
    }

    fn is_vec(self) -> bool {
        self.is(DslType::is_vec)
    }

    fn element(self) -> Option<Ty> {
        self.dsl().element().map(Ty::Value)
    }

    fn unsigned(self) -> Ty {
        match self {
            Ty::Value(t) => Ty::Value(t.unsigned()),
            Ty::Never => Ty::Never,
        }
    }
}

/// A call of another DSL function.
#[derive(Clone)]
pub struct CallSite {
    /// The callee's path as written.
    pub path: syn::Path,
    /// Argument types.
    pub args: Vec<Ty>,
    /// The result type the context gives it (`None`: the value is discarded).
    pub ret: Option<Ty>,
}

/// What the lowering needs besides the tree.
#[derive(Clone)]
pub struct Checked {
    /// Type of each expression, by id.
    pub types: Vec<Ty>,
    /// OpenCL name of each variable use (`Var` id), `let` (its id) and `for` variable (the loop's id).
    pub names: HashMap<usize, String>,
    /// OpenCL names of the parameters, in order (spec parameters: their macro names).
    pub param_names: Vec<String>,
    /// DSL calls in source order.
    pub calls: Vec<CallSite>,
}

/// The preprocessor name of spec parameter `param` of function `function`.
pub fn spec_macro(function: &str, param: &str) -> String {
    format!("DSL_{}_{}", function.to_uppercase(), param.to_uppercase())
}

/// Names the generated C uses itself (built-ins, types, keywords): a binding with one of these
/// names is renamed.
const RESERVED: &[&str] = &[
    "auto",
    "break",
    "case",
    "char",
    "const",
    "continue",
    "default",
    "do",
    "double",
    "else",
    "enum",
    "extern",
    "float",
    "for",
    "goto",
    "if",
    "inline",
    "int",
    "long",
    "register",
    "restrict",
    "return",
    "short",
    "signed",
    "sizeof",
    "static",
    "struct",
    "switch",
    "typedef",
    "union",
    "unsigned",
    "void",
    "volatile",
    "while",
    "bool",
    "true",
    "false",
    "half",
    "uchar",
    "ushort",
    "uint",
    "ulong",
    "size_t",
    "kernel",
    "global",
    "local",
    "constant",
    "private",
    "read_only",
    "write_only",
    "real",
    "real3",
    "real4",
    "float3",
    "double3",
    "sqrt",
    "sin",
    "cos",
    "tan",
    "asin",
    "acos",
    "atan",
    "atan2",
    "exp",
    "exp2",
    "log",
    "log2",
    "log10",
    "fabs",
    "floor",
    "ceil",
    "round",
    "trunc",
    "cbrt",
    "sinh",
    "cosh",
    "tanh",
    "fmin",
    "fmax",
    "pow",
    "pown",
    "hypot",
    "copysign",
    "fma",
    "clamp",
    "fmod",
    "min",
    "max",
    "abs",
    "mul_hi",
    "popcount",
    "clz",
    "dot",
    "cross",
    "length",
    "normalize",
    "distance",
    "select",
    "isfinite",
    "isnan",
];

/// Float methods with no argument: Rust name → OpenCL function.
pub const FLOAT_UNARY: &[(&str, &str)] = &[
    ("sqrt", "sqrt"),
    ("sin", "sin"),
    ("cos", "cos"),
    ("tan", "tan"),
    ("asin", "asin"),
    ("acos", "acos"),
    ("atan", "atan"),
    ("exp", "exp"),
    ("exp2", "exp2"),
    ("ln", "log"),
    ("log2", "log2"),
    ("log10", "log10"),
    ("abs", "fabs"),
    ("floor", "floor"),
    ("ceil", "ceil"),
    ("round", "round"),
    ("trunc", "trunc"),
    ("cbrt", "cbrt"),
    ("sinh", "sinh"),
    ("cosh", "cosh"),
    ("tanh", "tanh"),
];

/// Float methods with one argument of the same type.
pub const FLOAT_BINARY: &[(&str, &str)] = &[
    ("min", "fmin"),
    ("max", "fmax"),
    ("powf", "pow"),
    ("atan2", "atan2"),
    ("hypot", "hypot"),
    ("copysign", "copysign"),
];

const FLOAT_METHODS: &str = "float methods in the DSL: sqrt, sin, cos, tan, asin, acos, atan, \
exp, exp2, ln, log2, log10, abs, floor, ceil, round, trunc, cbrt, sinh, cosh, tanh, recip, \
min, max, powf, atan2, hypot, copysign, powi(i32), mul_add(a, b), clamp(lo, hi)";
const INT_METHODS: &str = "integer methods in the DSL: wrapping_add, wrapping_sub, \
wrapping_mul, min, max, abs and unsigned_abs (signed), count_ones, leading_zeros";
const VEC_METHODS: &str = "vector methods in the DSL: dot, cross, length, length_squared, \
normalize, distance, abs, min, max (and the fields .x, .y, .z)";

/// Checks the signature of `f` for its kind, then its body's types.
pub fn validate(f: &Function) -> Result<Checked> {
    check_signature(f)?;
    let mut c = Checker {
        types: vec![Ty::Value(DslType::Unit); f.exprs],
        names: HashMap::new(),
        scopes: vec![HashMap::new()],
        used: HashSet::new(),
        calls: Vec::new(),
        ret: f.ret.into(),
        loops: 0,
    };
    let mut param_names = Vec::new();
    for p in &f.params {
        let name = if p.spec {
            spec_macro(&f.ident.to_string(), &p.ident.to_string())
        } else {
            c.fresh(&p.ident.to_string())
        };
        param_names.push(name.clone());
        c.scopes[0].insert(
            p.ident.to_string(),
            Var {
                c_name: name,
                ty: p.ty.into(),
                mutable: p.mutable && !p.spec,
                spec: p.spec,
            },
        );
    }
    let body_ty = c.block(&f.body, Some(f.ret.into()))?;
    if f.ret != DslType::Unit && body_ty == Ty::Value(DslType::Unit) && !ends_with_return(&f.body) {
        return Err(Error::new(
            f.ret_span,
            format!(
                "the function must end with a value of type {} (a tail expression or `return`)",
                f.ret.rust_name()
            ),
        ));
    }
    Ok(Checked {
        types: c.types,
        names: c.names,
        param_names,
        calls: c.calls,
    })
}

fn ends_with_return(b: &Block) -> bool {
    matches!(
        b.stmts.last(),
        Some(Stmt::Expr(Expr {
            kind: ExprKind::Return(_),
            ..
        }))
    ) && b.tail.is_none()
}

/// The signature a kind requires, as the messages spell it.
fn signature_text(kind: Kind) -> String {
    match kind.signature() {
        Some(signature) if kind == Kind::Hash => {
            format!("{signature} (after any `#[spec]` parameters)")
        }
        Some(signature) => signature.to_string(),
        None => "any DSL parameter and return types".into(),
    }
}

fn check_signature(f: &Function) -> Result<()> {
    let wrong = |span: Span, what: &str| {
        Error::new(
            span,
            format!(
                "{what}: a #[dem::{}] function has the signature {}",
                f.kind.attribute(),
                signature_text(f.kind)
            ),
        )
    };
    let mut seen_runtime = false;
    for p in &f.params {
        if p.spec {
            if f.kind != Kind::Hash {
                return Err(Error::new(
                    p.ident.span(),
                    "`#[spec]` parameters are only allowed on #[dem::hash] functions",
                ));
            }
            if seen_runtime {
                return Err(Error::new(
                    p.ident.span(),
                    "`#[spec]` parameters come before the cell coordinates",
                ));
            }
            if !p.ty.is_int() {
                return Err(Error::new(
                    p.ty_span,
                    "a `#[spec]` parameter has an integer type (i32, u32, i64, u64)",
                ));
            }
        } else {
            seen_runtime = true;
        }
    }
    let Some(want) = f.kind.signature() else {
        return Ok(());
    };
    let runtime: Vec<_> = f.params.iter().filter(|p| !p.spec).collect();
    if runtime.len() != want.params.len() {
        return Err(wrong(
            f.ident.span(),
            &format!(
                "{} parameters, {} expected",
                runtime.len(),
                want.params.len()
            ),
        ));
    }
    for (p, w) in runtime.iter().zip(want.params) {
        if p.ty != w.ty {
            return Err(wrong(
                p.ty_span,
                &format!(
                    "parameter `{}` is {}, {} expected",
                    p.ident,
                    p.ty.rust_name(),
                    w.ty.rust_name()
                ),
            ));
        }
    }
    if f.ret != want.ret {
        return Err(wrong(
            f.ret_span,
            &format!(
                "returns {}, {} expected",
                f.ret.rust_name(),
                want.ret.rust_name()
            ),
        ));
    }
    Ok(())
}

#[derive(Clone)]
struct Var {
    c_name: String,
    ty: Ty,
    mutable: bool,
    spec: bool,
}

struct Checker {
    types: Vec<Ty>,
    names: HashMap<usize, String>,
    scopes: Vec<HashMap<String, Var>>,
    used: HashSet<String>,
    calls: Vec<CallSite>,
    ret: Ty,
    loops: usize,
}

/// Whether `e` is a literal without a suffix (its type comes from the context).
fn untyped(e: &Expr) -> bool {
    match &e.kind {
        ExprKind::Int(_, None, _) | ExprKind::Float(_, None) => true,
        ExprKind::Unary(UnOp::Neg, inner) | ExprKind::Paren(inner) => untyped(inner),
        // `4.0 / 3.0`: its type, too, comes from where it is used.
        ExprKind::Binary(BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div | BinOp::Rem, l, r) => {
            untyped(l) && untyped(r)
        }
        _ => false,
    }
}

fn call_needs_type(at: &TokenStream) -> Error {
    Error::new_spanned(
        at,
        "the DSL cannot see a callee's return type: give the result a type, e.g. `let h: u64 = f(x);`",
    )
}

fn mismatch(at: &TokenStream, found: Ty, expected: Ty) -> Error {
    Error::new_spanned(
        at,
        format!(
            "mismatched types: expected {}, found {}; the DSL converts only with `as`",
            expected.rust(),
            found.rust()
        ),
    )
}

impl Checker {
    /// A unique OpenCL name for a binding called `name`.
    fn fresh(&mut self, name: &str) -> String {
        let clashes = |n: &str, used: &HashSet<String>| {
            used.contains(n)
                || RESERVED.contains(&n)
                || n.starts_with("dsl_")
                || n.starts_with("DSL_")
                || n.starts_with("dem_")
                || n.starts_with("DEM_")
                || n.starts_with("__")
                || n.contains("__")
                // The prelude's and OpenCL's macros (INFINITY, M_PI, INT_MAX, GUARD_*, ...)
                // are all capitals: a binding spelled so is renamed, whatever it is.
                || (n.chars().any(|c| c.is_ascii_uppercase())
                    && !n.chars().any(|c| c.is_ascii_lowercase()))
        };
        let mut c_name = name.to_string();
        let mut k = 1;
        // A name in a reserved pattern gets a base with a lower-case letter and no `__`, so
        // that the numbered forms leave the pattern and the loop ends.
        let patterned = name.contains("__") || !name.chars().any(|c| c.is_ascii_lowercase());
        let base = if patterned {
            format!(
                "v_{}",
                name.to_ascii_lowercase()
                    .replace("__", "_")
                    .trim_start_matches('_')
            )
        } else {
            name.to_string()
        };
        while clashes(&c_name, &self.used) {
            c_name = format!("{base}_{k}");
            k += 1;
        }
        self.used.insert(c_name.clone());
        c_name
    }

    fn lookup(&self, name: &str) -> Option<&Var> {
        self.scopes.iter().rev().find_map(|s| s.get(name))
    }

    fn bind(&mut self, id: usize, ident: &syn::Ident, ty: Ty, mutable: bool) -> Result<()> {
        let name = ident.to_string();
        if self.lookup(&name).is_some_and(|v| v.spec) {
            return Err(Error::new(
                ident.span(),
                "a binding cannot shadow a `#[spec]` parameter",
            ));
        }
        let c_name = self.fresh(&name);
        self.names.insert(id, c_name.clone());
        if let Some(scope) = self.scopes.last_mut() {
            scope.insert(
                name,
                Var {
                    c_name,
                    ty,
                    mutable,
                    spec: false,
                },
            );
        }
        Ok(())
    }

    fn set(&mut self, e: &Expr, ty: Ty) -> Ty {
        self.types[e.id] = ty;
        ty
    }

    fn block(&mut self, b: &Block, expected: Option<Ty>) -> Result<Ty> {
        self.scopes.push(HashMap::new());
        let result = self.block_inner(b, expected);
        self.scopes.pop();
        result
    }

    fn block_inner(&mut self, b: &Block, expected: Option<Ty>) -> Result<Ty> {
        let mut diverges = false;
        for s in &b.stmts {
            match s {
                Stmt::Let {
                    id,
                    ident,
                    mutable,
                    ty,
                    init,
                } => {
                    let t = match (ty, init) {
                        (Some((t, _)), Some(e)) => {
                            let t = Ty::from(*t);
                            let found = self.expr(e, Some(t))?;
                            self.expect(e, found, t)?;
                            t
                        }
                        (None, Some(e)) => {
                            if matches!(e.kind, ExprKind::Call(..)) {
                                return Err(call_needs_type(&e.span));
                            }
                            let t = self.expr(e, None)?;
                            if matches!(t, Ty::Value(DslType::Unit) | Ty::Never) {
                                return Err(Error::new_spanned(
                                    &e.span,
                                    "a `let` needs a value (this expression has none)",
                                ));
                            }
                            t
                        }
                        (Some((t, _)), None) => Ty::from(*t),
                        (None, None) => {
                            return Err(Error::new(
                                ident.span(),
                                "a `let` without a value needs a type: `let x: Real;`",
                            ));
                        }
                    };
                    self.bind(*id, ident, t, *mutable)?;
                }
                Stmt::Expr(e) => {
                    let t = self.expr(e, None)?;
                    diverges |= t == Ty::Never;
                }
            }
        }
        match &b.tail {
            Some(e) => self.expr(e, expected),
            None if diverges => Ok(Ty::Never),
            None => Ok(Ty::Value(DslType::Unit)),
        }
    }

    fn expect(&self, e: &Expr, found: Ty, expected: Ty) -> Result<()> {
        if found == expected || found == Ty::Never {
            Ok(())
        } else {
            Err(mismatch(&e.span, found, expected))
        }
    }

    fn expr(&mut self, e: &Expr, expected: Option<Ty>) -> Result<Ty> {
        let t = self.expr_inner(e, expected)?;
        Ok(self.set(e, t))
    }

    fn expr_inner(&mut self, e: &Expr, expected: Option<Ty>) -> Result<Ty> {
        match &e.kind {
            ExprKind::Int(value, suffix, _) => {
                let t = match (suffix, expected) {
                    (Some(t), _) => Ty::from(*t),
                    (None, Some(t)) if t.is_int() => t,
                    (None, Some(t)) if t.is_float() || t.is_vec() => {
                        return Err(Error::new_spanned(
                            &e.span,
                            format!(
                                "an integer literal where {} is expected: write it with a decimal point (`2.0`)",
                                t.rust()
                            ),
                        ));
                    }
                    _ => Ty::Value(DslType::I32),
                };
                let max: u128 = match t {
                    Ty::Value(DslType::I32) => i32::MAX as u128 + 1,
                    Ty::Value(DslType::U32) => u32::MAX.into(),
                    Ty::Value(DslType::I64) => i64::MAX as u128 + 1,
                    _ => u64::MAX.into(),
                };
                if *value > max {
                    return Err(Error::new_spanned(
                        &e.span,
                        format!("literal out of range for {}", t.rust()),
                    ));
                }
                Ok(t)
            }
            ExprKind::Float(_, suffix) => Ok(match (suffix, expected) {
                (Some(t), _) => Ty::from(*t),
                (None, Some(t)) if t.is_float() => t,
                (None, Some(t)) if t.is_vec() => t.element().unwrap_or(Ty::Value(DslType::F64)),
                (None, Some(t)) if t.is_int() => {
                    return Err(Error::new_spanned(
                        &e.span,
                        format!("a float literal where {} is expected", t.rust()),
                    ));
                }
                // Without a context: the precision alias (f64 on the host, like Rust's
                // fallback; never a `double` in an f32 program).
                _ => Ty::Value(DslType::Real),
            }),
            ExprKind::Bool(_) => Ok(Ty::Value(DslType::Bool)),
            ExprKind::Var(ident) => {
                let Some(v) = self.lookup(&ident.to_string()).cloned() else {
                    return Err(Error::new(
                        ident.span(),
                        format!(
                            "unknown variable `{ident}`: a DSL function sees only its parameters and its own `let`s"
                        ),
                    ));
                };
                self.names.insert(e.id, v.c_name);
                Ok(v.ty)
            }
            ExprKind::Paren(inner) => self.expr(inner, expected),
            ExprKind::Binary(op, l, r) => self.binary(e, *op, l, r, expected),
            ExprKind::Unary(op, inner) => {
                let t = self.expr(inner, expected)?;
                match op {
                    UnOp::Neg if t.is_float() || t.is_signed_int() || t.is_vec() => Ok(t),
                    UnOp::Neg => Err(Error::new_spanned(
                        &e.span,
                        format!(
                            "cannot negate {}: `-` needs a signed integer, a float or a vector",
                            t.rust()
                        ),
                    )),
                    UnOp::Not if t == Ty::Value(DslType::Bool) || t.is_int() => Ok(t),
                    UnOp::Not => Err(Error::new_spanned(
                        &e.span,
                        format!(
                            "cannot apply `!` to {}: it needs bool or an integer",
                            t.rust()
                        ),
                    )),
                }
            }
            ExprKind::Cast(inner, target) => {
                let target = Ty::from(*target);
                let t = self.expr(inner, None)?;
                let numeric = |t: Ty| t.is_int() || t.is_float();
                if numeric(target) && (numeric(t) || t == Ty::Value(DslType::Bool)) {
                    Ok(target)
                } else {
                    Err(Error::new_spanned(
                        &e.span,
                        format!(
                            "cannot cast {} as {}: `as` converts between the scalar number types (and from bool)",
                            t.rust(),
                            target.rust()
                        ),
                    ))
                }
            }
            ExprKind::If(cond, then, els) => {
                let c = self.expr(cond, Some(Ty::Value(DslType::Bool)))?;
                self.expect(cond, c, Ty::Value(DslType::Bool))?;
                let tt = self.block(then, expected)?;
                match els {
                    None => {
                        if !matches!(tt, Ty::Value(DslType::Unit) | Ty::Never) {
                            return Err(Error::new_spanned(
                                &e.span,
                                format!(
                                    "an `if` without `else` has no value, but its branch gives {}",
                                    tt.rust()
                                ),
                            ));
                        }
                        Ok(Ty::Value(DslType::Unit))
                    }
                    Some(other) => {
                        let hint = if tt == Ty::Never { expected } else { Some(tt) };
                        let et = self.expr(other, hint)?;
                        if tt == Ty::Never {
                            Ok(et)
                        } else if et == Ty::Never || et == tt {
                            Ok(tt)
                        } else {
                            Err(Error::new_spanned(
                                &other.span,
                                format!(
                                    "`if` and `else` have different types: {} and {}",
                                    tt.rust(),
                                    et.rust()
                                ),
                            ))
                        }
                    }
                }
            }
            ExprKind::Block(b) => self.block(b, expected),
            ExprKind::For {
                var,
                start,
                end,
                body,
                ..
            } => {
                let (ts, te) = if untyped(start) && !untyped(end) {
                    let te = self.expr(end, None)?;
                    (self.expr(start, Some(te))?, te)
                } else {
                    let ts = self.expr(start, None)?;
                    (ts, self.expr(end, Some(ts))?)
                };
                if !ts.is_int() {
                    return Err(Error::new_spanned(
                        &start.span,
                        "a `for` range is over an integer type",
                    ));
                }
                self.expect(end, te, ts)?;
                self.scopes.push(HashMap::new());
                self.bind(e.id, var, ts, false)?;
                self.loops += 1;
                let bt = self.block(body, Some(Ty::Value(DslType::Unit)));
                self.loops -= 1;
                self.scopes.pop();
                let bt = bt?;
                if !matches!(bt, Ty::Value(DslType::Unit) | Ty::Never) {
                    return Err(Error::new_spanned(
                        &e.span,
                        "the body of a `for` has no value",
                    ));
                }
                Ok(Ty::Value(DslType::Unit))
            }
            ExprKind::Return(value) => {
                match value {
                    Some(v) => {
                        let t = self.expr(v, Some(self.ret))?;
                        self.expect(v, t, self.ret)?;
                    }
                    None if self.ret != Ty::Value(DslType::Unit) => {
                        return Err(Error::new_spanned(
                            &e.span,
                            format!("`return` needs a value of type {}", self.ret.rust()),
                        ));
                    }
                    None => {}
                }
                Ok(Ty::Never)
            }
            ExprKind::Break | ExprKind::Continue => {
                if self.loops == 0 {
                    return Err(Error::new_spanned(
                        &e.span,
                        "`break` and `continue` belong in a `for` loop",
                    ));
                }
                Ok(Ty::Never)
            }
            ExprKind::Assign(place, op, value) => {
                let pt = self.place(place)?;
                let vt = match op {
                    Some(BinOp::Shl | BinOp::Shr) => {
                        let vt = self.expr(value, Some(Ty::Value(DslType::U32)))?;
                        if !pt.is_int() || !vt.is_int() {
                            return Err(Error::new_spanned(&e.span, "shifts are on integers"));
                        }
                        return Ok(Ty::Value(DslType::Unit));
                    }
                    Some(BinOp::Mul | BinOp::Div) if pt.is_vec() => {
                        let vt = self.expr(value, pt.element())?;
                        if vt != pt && Some(vt) != pt.element() {
                            return Err(mismatch(&value.span, vt, pt));
                        }
                        return Ok(Ty::Value(DslType::Unit));
                    }
                    _ => self.expr(value, Some(pt))?,
                };
                self.expect(value, vt, pt)?;
                if let Some(op) = op {
                    self.operator_allowed(&e.span, *op, pt)?;
                }
                Ok(Ty::Value(DslType::Unit))
            }
            ExprKind::Call(path, args) => {
                let mut types = Vec::new();
                for a in args {
                    if untyped(a) {
                        return Err(Error::new_spanned(
                            &a.span,
                            "a literal passed to a DSL function needs its type: a suffix (`1u32`, `2.0f64`) or a cast (`0.5 as Real`)",
                        ));
                    }
                    types.push(self.expr(a, None)?);
                }
                let ret = expected.filter(|t| !matches!(t, Ty::Value(DslType::Unit) | Ty::Never));
                self.calls.push(CallSite {
                    path: path.clone(),
                    args: types,
                    ret,
                });
                Ok(ret.unwrap_or(Ty::Value(DslType::Unit)))
            }
            ExprKind::MulHi(a, b) => {
                for x in [a, b] {
                    let t = self.expr(x, Some(Ty::Value(DslType::U64)))?;
                    self.expect(x, t, Ty::Value(DslType::U64))?;
                }
                Ok(Ty::Value(DslType::U64))
            }
            ExprKind::Method(recv, method, args) => self.method(e, recv, method, args),
            ExprKind::Field(base, _) => {
                let t = self.expr(base, None)?;
                t.element().ok_or_else(|| {
                    Error::new_spanned(
                        &e.span,
                        format!("{} has no fields; vectors have .x, .y, .z", t.rust()),
                    )
                })
            }
            ExprKind::VecNew(ty, args) => {
                let ty = Ty::from(*ty);
                let elem = ty.element().unwrap_or(Ty::Value(DslType::F64));
                for a in args {
                    let t = self.expr(a, Some(elem))?;
                    self.expect(a, t, elem)?;
                }
                Ok(ty)
            }
            ExprKind::VecSplat(ty, a) => {
                let ty = Ty::from(*ty);
                let elem = ty.element().unwrap_or(Ty::Value(DslType::F64));
                let t = self.expr(a, Some(elem))?;
                self.expect(a, t, elem)?;
                Ok(ty)
            }
        }
    }

    fn place(&mut self, place: &Expr) -> Result<Ty> {
        let (ident, field) = match &place.kind {
            ExprKind::Var(i) => (i, false),
            ExprKind::Field(base, _) => match &base.kind {
                ExprKind::Var(i) => (i, true),
                _ => {
                    return Err(Error::new_spanned(
                        &place.span,
                        "the DSL assigns to variables and their vector components only",
                    ));
                }
            },
            ExprKind::Paren(inner) => return self.place(inner),
            _ => {
                return Err(Error::new_spanned(
                    &place.span,
                    "the DSL assigns to variables and their vector components only",
                ));
            }
        };
        let Some(v) = self.lookup(&ident.to_string()).cloned() else {
            return Err(Error::new(
                ident.span(),
                format!("unknown variable `{ident}`"),
            ));
        };
        if !v.mutable {
            return Err(Error::new(
                ident.span(),
                format!("cannot assign to `{ident}`: declare it `let mut {ident}`"),
            ));
        }
        let t = self.expr(place, None)?;
        if field && !v.ty.is_vec() {
            return Err(Error::new_spanned(&place.span, "only vectors have fields"));
        }
        Ok(t)
    }

    fn operator_allowed(&self, at: &TokenStream, op: BinOp, t: Ty) -> Result<()> {
        let ok = match op {
            BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div => {
                t.is_int() || t.is_float() || t.is_vec()
            }
            BinOp::Rem => t.is_int() || t.is_float(),
            BinOp::BitAnd | BinOp::BitOr | BinOp::BitXor => {
                t.is_int() || t == Ty::Value(DslType::Bool)
            }
            BinOp::Shl | BinOp::Shr => t.is_int(),
            BinOp::And | BinOp::Or => t == Ty::Value(DslType::Bool),
            BinOp::Eq | BinOp::Ne => t.is_int() || t.is_float() || t == Ty::Value(DslType::Bool),
            BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge => t.is_int() || t.is_float(),
        };
        if ok {
            Ok(())
        } else {
            Err(Error::new_spanned(
                at,
                format!(
                    "operator `{}` is not defined for {} in the DSL",
                    op.symbol(),
                    t.rust()
                ),
            ))
        }
    }

    fn binary(
        &mut self,
        e: &Expr,
        op: BinOp,
        l: &Expr,
        r: &Expr,
        expected: Option<Ty>,
    ) -> Result<Ty> {
        let comparison = matches!(
            op,
            BinOp::Eq | BinOp::Ne | BinOp::Lt | BinOp::Le | BinOp::Gt | BinOp::Ge
        );
        let logical = matches!(op, BinOp::And | BinOp::Or);
        if logical {
            for x in [l, r] {
                let t = self.expr(x, Some(Ty::Value(DslType::Bool)))?;
                self.expect(x, t, Ty::Value(DslType::Bool))?;
            }
            return Ok(Ty::Value(DslType::Bool));
        }
        if matches!(op, BinOp::Shl | BinOp::Shr) {
            let lt = self.expr(l, expected.filter(|t| t.is_int()))?;
            let rt = self.expr(r, Some(Ty::Value(DslType::U32)))?;
            if !lt.is_int() || !rt.is_int() {
                return Err(Error::new_spanned(
                    &e.span,
                    format!("`{}` shifts integers", op.symbol()),
                ));
            }
            return Ok(lt);
        }
        // Scalar results pass their expected type to the operands; comparisons do not.
        let hint = if comparison {
            None
        } else {
            expected.filter(|t| !t.is_vec())
        };
        let partner = |t: Ty| {
            if t.is_vec() && matches!(op, BinOp::Mul | BinOp::Div) {
                t.element()
            } else {
                Some(t)
            }
        };
        let later = |x: &Expr| untyped(x) || matches!(x.kind, ExprKind::Call(..));
        if matches!(l.kind, ExprKind::Call(..)) && later(r) && hint.is_none() {
            return Err(call_needs_type(&e.span));
        }
        let (lt, rt) = if later(l) && !later(r) {
            let rt = self.expr(r, hint)?;
            let lt = self.expr(l, partner(rt))?;
            (lt, rt)
        } else {
            let lt = self.expr(l, hint)?;
            let rt = self.expr(r, partner(lt))?;
            (lt, rt)
        };
        let scaled =
            lt.is_vec() && Some(rt) == lt.element() && matches!(op, BinOp::Mul | BinOp::Div);
        let result = if lt == rt || scaled {
            lt
        } else if rt.is_vec() && Some(lt) == rt.element() && op == BinOp::Mul {
            rt
        } else {
            return Err(Error::new_spanned(
                &e.span,
                format!(
                    "mismatched types: {} {} {}; both operands must have the same type (a vector may be scaled by its scalar type); convert with `as`",
                    lt.rust(),
                    op.symbol(),
                    rt.rust()
                ),
            ));
        };
        if lt.is_vec() && rt.is_vec() && op == BinOp::Rem {
            return Err(Error::new_spanned(
                &e.span,
                "`%` is not defined for vectors",
            ));
        }
        if !(lt.is_vec() || rt.is_vec()) {
            self.operator_allowed(&e.span, op, result)?;
        } else if comparison || !matches!(op, BinOp::Add | BinOp::Sub | BinOp::Mul | BinOp::Div) {
            return Err(Error::new_spanned(
                &e.span,
                format!(
                    "operator `{}` is not defined for vectors in the DSL",
                    op.symbol()
                ),
            ));
        }
        Ok(if comparison {
            Ty::Value(DslType::Bool)
        } else {
            result
        })
    }

    fn method(&mut self, e: &Expr, recv: &Expr, method: &syn::Ident, args: &[Expr]) -> Result<Ty> {
        if matches!(recv.kind, ExprKind::Call(..)) {
            return Err(call_needs_type(&recv.span));
        }
        let t = self.expr(recv, None)?;
        let name = method.to_string();
        let arity = |n: usize| -> Result<()> {
            if args.len() == n {
                Ok(())
            } else {
                Err(Error::new_spanned(
                    &e.span,
                    format!("`{name}` takes {n} argument(s)"),
                ))
            }
        };
        let same = |c: &mut Checker, n: usize, ty: Ty| -> Result<()> {
            arity(n)?;
            for a in args {
                let at = c.expr(a, Some(ty))?;
                c.expect(a, at, ty)?;
            }
            Ok(())
        };
        if t.is_float() {
            if FLOAT_UNARY.iter().any(|(m, _)| *m == name) || name == "recip" {
                same(self, 0, t)?;
                return Ok(t);
            }
            if FLOAT_BINARY.iter().any(|(m, _)| *m == name) {
                same(self, 1, t)?;
                return Ok(t);
            }
            match name.as_str() {
                "powi" => {
                    same(self, 1, Ty::Value(DslType::I32))?;
                    return Ok(t);
                }
                "mul_add" | "clamp" => {
                    same(self, 2, t)?;
                    return Ok(t);
                }
                _ => {}
            }
            return Err(Error::new(
                method.span(),
                format!("unknown method `{name}` on {}; {FLOAT_METHODS}", t.rust()),
            ));
        }
        if t.is_int() {
            match name.as_str() {
                "wrapping_add" | "wrapping_sub" | "wrapping_mul" | "min" | "max" => {
                    same(self, 1, t)?;
                    return Ok(t);
                }
                "abs" if t.is_signed_int() => {
                    same(self, 0, t)?;
                    return Ok(t);
                }
                "unsigned_abs" if t.is_signed_int() => {
                    same(self, 0, t)?;
                    return Ok(t.unsigned());
                }
                "count_ones" | "leading_zeros" => {
                    same(self, 0, t)?;
                    return Ok(Ty::Value(DslType::U32));
                }
                _ => {}
            }
            return Err(Error::new(
                method.span(),
                format!("unknown method `{name}` on {}; {INT_METHODS}", t.rust()),
            ));
        }
        if t.is_vec() {
            let elem = t.element().unwrap_or(Ty::Value(DslType::F64));
            match name.as_str() {
                "dot" | "distance" => {
                    same(self, 1, t)?;
                    return Ok(elem);
                }
                "cross" | "min" | "max" => {
                    same(self, 1, t)?;
                    return Ok(t);
                }
                "length" | "length_squared" => {
                    same(self, 0, t)?;
                    return Ok(elem);
                }
                "normalize" | "abs" => {
                    same(self, 0, t)?;
                    return Ok(t);
                }
                _ => {}
            }
            return Err(Error::new(
                method.span(),
                format!("unknown method `{name}` on {}; {VEC_METHODS}", t.rust()),
            ));
        }
        Err(Error::new(
            method.span(),
            format!("{} has no methods in the DSL", t.rust()),
        ))
    }
}
