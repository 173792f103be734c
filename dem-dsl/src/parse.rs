//! Stage 1: `syn` syntax → the DSL's own small syntax tree. Everything outside the subset is
//! refused here, with a span on the offending tokens and a message that says what is allowed.
//!
//! Longer than 600 lines: one recursive descent over syn's statement and expression trees, each
//! arm refusing what the subset leaves out with its own message; the arms share no state to
//! split along.

use proc_macro2::Span;
use quote::ToTokens;
use syn::spanned::Spanned;
use syn::{Error, Result};

use crate::types::{DslType, Kind};

/// What every refusal adds: the subset in one line.
pub const ALLOWED: &str = "the DSL allows literals, variables, `let`, assignment, arithmetic, \
comparison, logical and bit operators, `as` casts, `if`/`else`, `for i in a..b`, `break`, \
`continue`, `return`, vector constructors (`Real3::new`), math and vector methods, and calls of \
other DSL functions";

/// A parameter.
#[derive(Clone)]
pub struct Param {
    pub ident: syn::Ident,
    pub ty: DslType,
    pub ty_span: Span,
    pub mutable: bool,
    /// `#[spec]`: a compile-time parameter (hash functions).
    pub spec: bool,
}

/// A parsed DSL function.
#[derive(Clone)]
pub struct Function {
    pub kind: Kind,
    pub ident: syn::Ident,
    pub params: Vec<Param>,
    pub ret: DslType,
    pub ret_span: Span,
    pub body: Block,
    /// Number of expression ids handed out.
    pub exprs: usize,
}

/// A block: statements and an optional tail expression.
#[derive(Clone)]
pub struct Block {
    pub stmts: Vec<Stmt>,
    pub tail: Option<Box<Expr>>,
}

/// A statement.
#[derive(Clone)]
pub enum Stmt {
    /// `let [mut] name[: T] [= init];`
    Let {
        /// A unique id (shared with the expression ids) for the validator's name table.
        id: usize,
        ident: syn::Ident,
        mutable: bool,
        ty: Option<(DslType, Span)>,
        init: Option<Expr>,
    },
    /// An expression statement.
    Expr(Expr),
}

/// Binary operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    And,
    Or,
    BitXor,
    BitAnd,
    BitOr,
    Shl,
    Shr,
    Eq,
    Lt,
    Le,
    Ne,
    Ge,
    Gt,
}

impl BinOp {
    /// The operator in Rust and in C (the same spelling).
    pub fn symbol(self) -> &'static str {
        match self {
            BinOp::Add => "+",
            BinOp::Sub => "-",
            BinOp::Mul => "*",
            BinOp::Div => "/",
            BinOp::Rem => "%",
            BinOp::And => "&&",
            BinOp::Or => "||",
            BinOp::BitXor => "^",
            BinOp::BitAnd => "&",
            BinOp::BitOr => "|",
            BinOp::Shl => "<<",
            BinOp::Shr => ">>",
            BinOp::Eq => "==",
            BinOp::Lt => "<",
            BinOp::Le => "<=",
            BinOp::Ne => "!=",
            BinOp::Ge => ">=",
            BinOp::Gt => ">",
        }
    }
}

/// Unary operators.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UnOp {
    Neg,
    Not,
}

/// An expression with its span and a unique id (the validator's tables are indexed by it).
#[derive(Clone)]
pub struct Expr {
    pub id: usize,
    /// The expression's tokens: errors point at all of them (first to last token).
    pub span: proc_macro2::TokenStream,
    pub kind: ExprKind,
}

/// Expression forms of the DSL.
#[derive(Clone)]
pub enum ExprKind {
    /// An integer literal: its value and its suffix type, if any.
    Int(u128, Option<DslType>, bool),
    /// A float literal: its digits (C-compatible) and its suffix type, if any.
    Float(String, Option<DslType>),
    Bool(bool),
    Var(syn::Ident),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Unary(UnOp, Box<Expr>),
    Cast(Box<Expr>, DslType),
    If(Box<Expr>, Block, Option<Box<Expr>>),
    Block(Block),
    For {
        var: syn::Ident,
        start: Box<Expr>,
        end: Box<Expr>,
        inclusive: bool,
        body: Block,
    },
    Return(Option<Box<Expr>>),
    Break,
    Continue,
    /// `place = value` or `place op= value`.
    Assign(Box<Expr>, Option<BinOp>, Box<Expr>),
    /// A call of another DSL function: its path (for the descriptor) and arguments.
    Call(syn::Path, Vec<Expr>),
    /// `mul_hi(a, b)`.
    MulHi(Box<Expr>, Box<Expr>),
    Method(Box<Expr>, syn::Ident, Vec<Expr>),
    /// `.x`, `.y`, `.z`.
    Field(Box<Expr>, char),
    /// `Real3::new(a, b, c)` and the like.
    VecNew(DslType, Vec<Expr>),
    /// `Real3::splat(a)`.
    VecSplat(DslType, Box<Expr>),
    Paren(Box<Expr>),
}

/// Parses a type of the DSL.
pub fn parse_type(ty: &syn::Type) -> Result<DslType> {
    match ty {
        syn::Type::Path(p) if p.qself.is_none() => {
            let last = p
                .path
                .segments
                .last()
                .ok_or_else(|| Error::new_spanned(ty, "empty type path"))?;
            if !last.arguments.is_none() {
                return Err(Error::new_spanned(ty, TYPES));
            }
            named_type(&last.ident.to_string()).ok_or_else(|| Error::new_spanned(ty, TYPES))
        }
        syn::Type::Tuple(t) if t.elems.is_empty() => Ok(DslType::Unit),
        syn::Type::Reference(_) | syn::Type::Ptr(_) => Err(Error::new_spanned(
            ty,
            format!("references and pointers are not in the DSL: pass values; {TYPES}"),
        )),
        syn::Type::Paren(p) => parse_type(&p.elem),
        syn::Type::Group(g) => parse_type(&g.elem),
        _ => Err(Error::new_spanned(ty, TYPES)),
    }
}

const TYPES: &str = "unsupported type: the DSL's types are f32, f64, Real, i32, u32, i64, u64, \
bool, Vec3, DVec3 and Real3";

fn named_type(name: &str) -> Option<DslType> {
    DslType::from_rust_name(name).filter(|&t| t != DslType::Unit)
}

/// Parses an annotated function.
pub fn parse_function(kind: Kind, item: &syn::ItemFn) -> Result<Function> {
    let sig = &item.sig;
    if let Some(c) = &sig.constness {
        return Err(Error::new_spanned(c, "DSL functions cannot be `const fn`"));
    }
    if let Some(a) = &sig.asyncness {
        return Err(Error::new_spanned(a, "DSL functions cannot be `async`"));
    }
    if !matches!(sig.safety, syn::Safety::Default) {
        return Err(Error::new(
            sig.fn_token.span(),
            "DSL functions cannot be `unsafe` or `safe`",
        ));
    }
    if let Some(abi) = &sig.abi {
        return Err(Error::new_spanned(abi, "DSL functions cannot have an ABI"));
    }
    if !sig.generics.params.is_empty() || sig.generics.where_clause.is_some() {
        return Err(Error::new_spanned(
            &sig.generics,
            "generic parameters are not in the DSL; a hash function takes compile-time values \
             as `#[spec] name: u64` parameters",
        ));
    }
    if let Some(v) = &sig.variadic {
        return Err(Error::new_spanned(
            v,
            "variadic parameters are not in the DSL",
        ));
    }
    let mut params = Vec::new();
    for arg in &sig.inputs {
        let syn::FnArg::Typed(pt) = arg else {
            return Err(Error::new_spanned(
                arg,
                "`self` is not in the DSL: DSL functions are free functions",
            ));
        };
        let mut spec = false;
        for attr in &pt.attrs {
            if attr.path().is_ident("spec") && matches!(attr.meta, syn::Meta::Path(_)) {
                spec = true;
            } else {
                return Err(Error::new_spanned(
                    attr,
                    "the only attribute on a DSL parameter is `#[spec]` (a compile-time value \
                     of a hash function)",
                ));
            }
        }
        let (ident, mutable) = binding(&pt.pat)?;
        params.push(Param {
            ident,
            ty: parse_type(&pt.ty)?,
            ty_span: pt.ty.span(),
            mutable,
            spec,
        });
    }
    let (ret, ret_span) = match &sig.output {
        syn::ReturnType::Default => (DslType::Unit, sig.ident.span()),
        syn::ReturnType::Type(_, t) => (parse_type(t)?, t.span()),
    };
    let mut p = Parser { next: 0 };
    let body = p.block(&item.block)?;
    Ok(Function {
        kind,
        ident: sig.ident.clone(),
        params,
        ret,
        ret_span,
        body,
        exprs: p.next,
    })
}

/// `name` or `mut name`.
fn binding(pat: &syn::Pat) -> Result<(syn::Ident, bool)> {
    match pat {
        syn::Pat::Ident(p) if p.by_ref.is_none() && p.subpat.is_none() => {
            Ok((p.ident.clone(), p.mutability.is_some()))
        }
        _ => Err(Error::new_spanned(
            pat,
            "patterns are not in the DSL: bind a plain name (`x` or `mut x`)",
        )),
    }
}

struct Parser {
    next: usize,
}

fn unsupported(tokens: impl quote::ToTokens, what: &str) -> Error {
    Error::new_spanned(tokens, format!("{what} not in the DSL; {ALLOWED}"))
}

impl Parser {
    fn expr_node(&mut self, span: proc_macro2::TokenStream, kind: ExprKind) -> Expr {
        self.next += 1;
        Expr {
            id: self.next - 1,
            span,
            kind,
        }
    }

    fn block(&mut self, block: &syn::Block) -> Result<Block> {
        let mut stmts = Vec::new();
        let mut tail = None;
        let n = block.stmts.len();
        for (k, stmt) in block.stmts.iter().enumerate() {
            match stmt {
                syn::Stmt::Local(local) => {
                    if !local.attrs.is_empty() {
                        return Err(unsupported(&local.attrs[0], "attributes are"));
                    }
                    let (pat, ty) = match &local.pat {
                        syn::Pat::Type(pt) => (&*pt.pat, Some((parse_type(&pt.ty)?, pt.ty.span()))),
                        other => (other, None),
                    };
                    let (ident, mutable) = binding(pat)?;
                    let init = match &local.init {
                        Some(init) => {
                            if let Some((else_token, _)) = &init.diverge {
                                return Err(unsupported(else_token, "`let ... else` is"));
                            }
                            Some(self.expr(&init.expr)?)
                        }
                        None => None,
                    };
                    self.next += 1;
                    stmts.push(Stmt::Let {
                        id: self.next - 1,
                        ident,
                        mutable,
                        ty,
                        init,
                    });
                }
                syn::Stmt::Item(item) => {
                    return Err(unsupported(item, "items (fn, struct, const, use, ...) are"));
                }
                syn::Stmt::Macro(m) => return Err(unsupported(&m.mac, "macros are")),
                syn::Stmt::Expr(e, semi) => {
                    let e = self.expr(e)?;
                    if semi.is_none() && k + 1 == n {
                        tail = Some(Box::new(e));
                    } else {
                        stmts.push(Stmt::Expr(e));
                    }
                }
            }
        }
        Ok(Block { stmts, tail })
    }

    fn exprs<'a>(&mut self, args: impl IntoIterator<Item = &'a syn::Expr>) -> Result<Vec<Expr>> {
        args.into_iter().map(|a| self.expr(a)).collect()
    }

    fn expr(&mut self, e: &syn::Expr) -> Result<Expr> {
        let span = e.to_token_stream();
        let kind = match e {
            syn::Expr::Lit(l) => self.lit(&l.lit)?,
            syn::Expr::Path(p) => return self.path_expr(p),
            syn::Expr::Binary(b) => {
                let (op, assign) = bin_op(&b.op)?;
                let l = Box::new(self.expr(&b.left)?);
                let r = Box::new(self.expr(&b.right)?);
                if assign {
                    ExprKind::Assign(l, Some(op), r)
                } else {
                    ExprKind::Binary(op, l, r)
                }
            }
            syn::Expr::Assign(a) => ExprKind::Assign(
                Box::new(self.expr(&a.left)?),
                None,
                Box::new(self.expr(&a.right)?),
            ),
            syn::Expr::Unary(u) => {
                let op = match u.op {
                    syn::UnOp::Neg(_) => UnOp::Neg,
                    syn::UnOp::Not(_) => UnOp::Not,
                    _ => return Err(unsupported(u.op, "dereferencing is")),
                };
                ExprKind::Unary(op, Box::new(self.expr(&u.expr)?))
            }
            syn::Expr::Cast(c) => ExprKind::Cast(Box::new(self.expr(&c.expr)?), parse_type(&c.ty)?),
            syn::Expr::Paren(p) => ExprKind::Paren(Box::new(self.expr(&p.expr)?)),
            syn::Expr::Group(g) => return self.expr(&g.expr),
            syn::Expr::If(i) => {
                if let syn::Expr::Let(l) = &*i.cond {
                    return Err(unsupported(l, "`if let` is"));
                }
                let cond = Box::new(self.expr(&i.cond)?);
                let then = self.block(&i.then_branch)?;
                let els = match &i.else_branch {
                    Some((_, e)) => Some(Box::new(self.expr(e)?)),
                    None => None,
                };
                ExprKind::If(cond, then, els)
            }
            syn::Expr::Block(b) => {
                if let Some(l) = &b.label {
                    return Err(unsupported(l, "labels are"));
                }
                ExprKind::Block(self.block(&b.block)?)
            }
            syn::Expr::ForLoop(f) => {
                if let Some(l) = &f.label {
                    return Err(unsupported(l, "labels are"));
                }
                let (var, mutable) = binding(&f.pat)?;
                if mutable {
                    return Err(Error::new_spanned(
                        &f.pat,
                        "the loop variable of a DSL `for` cannot be `mut`",
                    ));
                }
                let syn::Expr::Range(r) = &*f.expr else {
                    return Err(Error::new_spanned(
                        &f.expr,
                        "a DSL `for` loops over a range only: `for i in a..b` or `a..=b`",
                    ));
                };
                let (Some(start), Some(end)) = (&r.start, &r.end) else {
                    return Err(Error::new_spanned(
                        r,
                        "a DSL `for` range needs both ends: `a..b` or `a..=b`",
                    ));
                };
                ExprKind::For {
                    var,
                    start: Box::new(self.expr(start)?),
                    end: Box::new(self.expr(end)?),
                    inclusive: matches!(r.limits, syn::RangeLimits::Closed(_)),
                    body: self.block(&f.body)?,
                }
            }
            syn::Expr::Return(r) => ExprKind::Return(match &r.expr {
                Some(e) => Some(Box::new(self.expr(e)?)),
                None => None,
            }),
            syn::Expr::Break(b) => {
                if b.label.is_some() || b.expr.is_some() {
                    return Err(unsupported(b, "`break` with a label or a value is"));
                }
                ExprKind::Break
            }
            syn::Expr::Continue(c) => {
                if c.label.is_some() {
                    return Err(unsupported(c, "`continue` with a label is"));
                }
                ExprKind::Continue
            }
            syn::Expr::Call(c) => return self.call(c),
            syn::Expr::MethodCall(m) => {
                if let Some(t) = &m.turbofish {
                    return Err(unsupported(t, "turbofish (`::<T>`) is"));
                }
                ExprKind::Method(
                    Box::new(self.expr(&m.receiver)?),
                    m.method.clone(),
                    self.exprs(&m.args)?,
                )
            }
            syn::Expr::Field(f) => {
                let axis = match &f.member {
                    syn::Member::Named(n) if n == "x" => 'x',
                    syn::Member::Named(n) if n == "y" => 'y',
                    syn::Member::Named(n) if n == "z" => 'z',
                    m => {
                        return Err(Error::new_spanned(
                            m,
                            "the only fields in the DSL are the vector components `.x`, `.y`, `.z`",
                        ));
                    }
                };
                ExprKind::Field(Box::new(self.expr(&f.base)?), axis)
            }
            syn::Expr::Closure(c) => return Err(unsupported(c, "closures are")),
            syn::Expr::While(w) => {
                return Err(Error::new_spanned(
                    w,
                    "`while` is not in the DSL: the only loop is `for i in a..b` (with `break`)",
                ));
            }
            syn::Expr::Loop(l) => {
                return Err(Error::new_spanned(
                    l,
                    "`loop` is not in the DSL: the only loop is `for i in a..b` (with `break`)",
                ));
            }
            syn::Expr::Reference(r) => return Err(unsupported(r, "references are")),
            syn::Expr::Macro(m) => return Err(unsupported(&m.mac, "macros are")),
            syn::Expr::Struct(s) => return Err(unsupported(s, "struct expressions are")),
            syn::Expr::Match(m) => {
                return Err(Error::new_spanned(
                    m,
                    format!("`match` is not in the DSL: use `if`/`else`; {ALLOWED}"),
                ));
            }
            syn::Expr::Index(i) => return Err(unsupported(i, "indexing is")),
            syn::Expr::Array(a) => return Err(unsupported(a, "arrays are")),
            syn::Expr::Repeat(a) => return Err(unsupported(a, "arrays are")),
            syn::Expr::Tuple(t) => return Err(unsupported(t, "tuples are")),
            syn::Expr::Range(r) => {
                return Err(Error::new_spanned(
                    r,
                    "ranges are only allowed as the iterator of a `for` loop",
                ));
            }
            syn::Expr::Try(t) => return Err(unsupported(t, "the `?` operator is")),
            syn::Expr::Unsafe(u) => return Err(unsupported(u, "`unsafe` blocks are")),
            syn::Expr::Async(a) => return Err(unsupported(a, "`async` blocks are")),
            syn::Expr::Await(a) => return Err(unsupported(a, "`.await` is")),
            other => return Err(unsupported(other, "this expression is")),
        };
        Ok(self.expr_node(span, kind))
    }

    fn lit(&mut self, lit: &syn::Lit) -> Result<ExprKind> {
        match lit {
            syn::Lit::Int(i) => {
                let suffix = i.suffix();
                let digits = i.base10_digits();
                let ty = match suffix {
                    "" => None,
                    "f32" | "f64" => {
                        let t = named_type(suffix);
                        return Ok(ExprKind::Float(format!("{digits}.0"), t));
                    }
                    s => match named_type(s) {
                        Some(t) if t.is_int() => Some(t),
                        _ => {
                            return Err(Error::new_spanned(
                                i,
                                "integer literal suffixes in the DSL: i32, u32, i64, u64 (or f32, f64)",
                            ));
                        }
                    },
                };
                let value: u128 = digits
                    .parse()
                    .map_err(|_| Error::new_spanned(i, "integer literal too large"))?;
                let text = i.token().to_string();
                let hex =
                    text.starts_with("0x") || text.starts_with("0b") || text.starts_with("0o");
                Ok(ExprKind::Int(value, ty, hex))
            }
            syn::Lit::Float(f) => {
                let ty = match f.suffix() {
                    "" => None,
                    "f32" => Some(DslType::F32),
                    "f64" => Some(DslType::F64),
                    _ => return Err(Error::new_spanned(f, "float literal suffixes: f32, f64")),
                };
                let mut digits = f.base10_digits().to_string();
                if !digits.contains(['.', 'e', 'E']) {
                    digits.push_str(".0");
                }
                Ok(ExprKind::Float(digits, ty))
            }
            syn::Lit::Bool(b) => Ok(ExprKind::Bool(b.value)),
            other => Err(unsupported(
                other,
                "string, character and byte literals are",
            )),
        }
    }

    fn path_expr(&mut self, p: &syn::ExprPath) -> Result<Expr> {
        let span = p.to_token_stream();
        if p.qself.is_some() {
            return Err(unsupported(p, "qualified paths are"));
        }
        let segs = segment_names(&p.path);
        if p.path.segments.iter().any(|s| !s.arguments.is_none()) {
            return Err(unsupported(p, "generic arguments are"));
        }
        if segs.len() == 1 && p.path.leading_colon.is_none() {
            let ident = p.path.segments[0].ident.clone();
            return Ok(self.expr_node(span, ExprKind::Var(ident)));
        }
        let last = segs.last().map(String::as_str).unwrap_or_default();
        // Vector constants.
        if segs.len() >= 2 {
            let ty_name = &segs[segs.len() - 2];
            if let Some(ty) = named_type(ty_name).filter(|t| t.is_vec()) {
                let one = match last {
                    "ZERO" => Some("0.0"),
                    "ONE" => Some("1.0"),
                    _ => None,
                };
                if let Some(v) = one {
                    let elem = ty.element().unwrap_or(DslType::F64);
                    let lit = self.expr_node(span.clone(), ExprKind::Float(v.into(), Some(elem)));
                    return Ok(self.expr_node(span, ExprKind::VecSplat(ty, Box::new(lit))));
                }
            }
            // Float constants: f64::consts::PI, std::f32::consts::E, ...
            if segs.len() >= 3 && segs[segs.len() - 2] == "consts" {
                let ty = match segs[segs.len() - 3].as_str() {
                    "f32" => Some(DslType::F32),
                    "f64" => Some(DslType::F64),
                    _ => None,
                };
                let value = match last {
                    "PI" => Some(std::f64::consts::PI),
                    "TAU" => Some(std::f64::consts::TAU),
                    "E" => Some(std::f64::consts::E),
                    "FRAC_PI_2" => Some(std::f64::consts::FRAC_PI_2),
                    "SQRT_2" => Some(std::f64::consts::SQRT_2),
                    "LN_2" => Some(std::f64::consts::LN_2),
                    _ => None,
                };
                if let (Some(ty), Some(v)) = (ty, value) {
                    let digits = if ty == DslType::F32 {
                        format!("{:e}", v as f32)
                    } else {
                        format!("{v:e}")
                    };
                    return Ok(self.expr_node(span, ExprKind::Float(digits, Some(ty))));
                }
            }
        }
        Err(Error::new_spanned(
            p,
            "unknown path: the DSL knows local variables, `Real3::ZERO`/`ONE` (and Vec3, DVec3), \
             and `f64::consts::PI`, `TAU`, `E`, `FRAC_PI_2`, `SQRT_2`, `LN_2` (and f32)",
        ))
    }

    fn call(&mut self, c: &syn::ExprCall) -> Result<Expr> {
        let span = c.to_token_stream();
        let syn::Expr::Path(p) = &*c.func else {
            return Err(unsupported(&c.func, "calling a computed value is"));
        };
        if p.qself.is_some() || p.path.segments.iter().any(|s| !s.arguments.is_none()) {
            return Err(unsupported(p, "generic or qualified calls are"));
        }
        let segs = segment_names(&p.path);
        let last = segs.last().cloned().unwrap_or_default();
        let args = self.exprs(&c.args)?;
        let arity = |n: usize, what: &str| -> Result<()> {
            if args.len() == n {
                Ok(())
            } else {
                Err(Error::new_spanned(c, format!("{what} takes {n} arguments")))
            }
        };
        if segs.len() >= 2 {
            let owner = &segs[segs.len() - 2];
            if let Some(ty) = named_type(owner).filter(|t| t.is_vec()) {
                return match last.as_str() {
                    "new" => {
                        arity(3, "new")?;
                        Ok(self.expr_node(span, ExprKind::VecNew(ty, args)))
                    }
                    "splat" => {
                        arity(1, "splat")?;
                        let mut args = args;
                        let a = args.remove(0);
                        Ok(self.expr_node(span, ExprKind::VecSplat(ty, Box::new(a))))
                    }
                    _ => Err(Error::new_spanned(
                        p,
                        format!(
                            "`{owner}::{last}` is not in the DSL: vectors are built with `{owner}::new(x, y, z)` or `{owner}::splat(v)`"
                        ),
                    )),
                };
            }
            if named_type(owner).is_some() {
                return Err(Error::new_spanned(
                    p,
                    format!(
                        "`{owner}::{last}(..)` is not in the DSL: call math as methods, e.g. `x.{last}()`"
                    ),
                ));
            }
        }
        if last == "mul_hi" {
            arity(2, "mul_hi")?;
            let mut args = args.into_iter();
            let (Some(a), Some(b)) = (args.next(), args.next()) else {
                return Err(Error::new_spanned(c, "mul_hi takes 2 arguments"));
            };
            return Ok(self.expr_node(span, ExprKind::MulHi(Box::new(a), Box::new(b))));
        }
        if last.chars().next().is_some_and(|ch| ch.is_uppercase()) {
            return Err(unsupported(p, "tuple structs and enum variants are"));
        }
        Ok(self.expr_node(span, ExprKind::Call(p.path.clone(), args)))
    }
}

fn bin_op(op: &syn::BinOp) -> Result<(BinOp, bool)> {
    use syn::BinOp as B;
    Ok(match op {
        B::Add(_) => (BinOp::Add, false),
        B::Sub(_) => (BinOp::Sub, false),
        B::Mul(_) => (BinOp::Mul, false),
        B::Div(_) => (BinOp::Div, false),
        B::Rem(_) => (BinOp::Rem, false),
        B::And(_) => (BinOp::And, false),
        B::Or(_) => (BinOp::Or, false),
        B::BitXor(_) => (BinOp::BitXor, false),
        B::BitAnd(_) => (BinOp::BitAnd, false),
        B::BitOr(_) => (BinOp::BitOr, false),
        B::Shl(_) => (BinOp::Shl, false),
        B::Shr(_) => (BinOp::Shr, false),
        B::Eq(_) => (BinOp::Eq, false),
        B::Lt(_) => (BinOp::Lt, false),
        B::Le(_) => (BinOp::Le, false),
        B::Ne(_) => (BinOp::Ne, false),
        B::Ge(_) => (BinOp::Ge, false),
        B::Gt(_) => (BinOp::Gt, false),
        B::AddAssign(_) => (BinOp::Add, true),
        B::SubAssign(_) => (BinOp::Sub, true),
        B::MulAssign(_) => (BinOp::Mul, true),
        B::DivAssign(_) => (BinOp::Div, true),
        B::RemAssign(_) => (BinOp::Rem, true),
        B::BitXorAssign(_) => (BinOp::BitXor, true),
        B::BitAndAssign(_) => (BinOp::BitAnd, true),
        B::BitOrAssign(_) => (BinOp::BitOr, true),
        B::ShlAssign(_) => (BinOp::Shl, true),
        B::ShrAssign(_) => (BinOp::Shr, true),
        other => return Err(unsupported(other, "this operator is")),
    })
}

/// The identifiers of a path's segments (`f64::consts::PI` → `["f64", "consts", "PI"]`).
fn segment_names(path: &syn::Path) -> Vec<String> {
    path.segments.iter().map(|s| s.ident.to_string()).collect()
}
