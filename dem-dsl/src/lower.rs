//! Stage 3: the checked tree → OpenCL C 1.2 source of one function.
//!
//! Expressions become C expressions (binary operations fully parenthesised, so C's precedence
//! never differs from Rust's); `if`/`else` and blocks with a value become statements that
//! assign a temporary or return; float → integer casts saturate like Rust's `as`.

use std::fmt::Write as _;

use syn::{Error, Result};

use crate::parse::{BinOp, Block, Expr, ExprKind, Function, Stmt, UnOp};
use crate::types::DslType;
use crate::validate::{Checked, FLOAT_BINARY, FLOAT_UNARY};

/// The OpenCL name of DSL function `rust_name`.
pub fn c_function_name(rust_name: &str) -> String {
    format!("dsl_{rust_name}")
}

/// The OpenCL definition of `f`.
pub fn lower(f: &Function, c: &Checked) -> Result<String> {
    let mut l = Lower {
        c,
        out: String::new(),
        depth: 1,
    };
    let params: Vec<String> = f
        .params
        .iter()
        .zip(&c.param_names)
        .filter(|(p, _)| !p.spec)
        .map(|(p, name)| {
            let constness = if p.mutable { "" } else { "const " };
            format!("{constness}{} {name}", p.ty.c_name())
        })
        .collect();
    let params = if params.is_empty() {
        "void".to_string()
    } else {
        params.join(", ")
    };
    let mut out = format!(
        "inline {} {}({params}) {{\n",
        f.ret.c_name(),
        c_function_name(&f.ident.to_string())
    );
    let target = if f.ret == DslType::Unit {
        Target::Discard
    } else {
        Target::Return
    };
    l.block_body(&f.body, &target)?;
    out.push_str(&l.out);
    out.push_str("}\n");
    Ok(out)
}

/// Where the value of a block goes.
enum Target {
    /// Nowhere (a statement).
    Discard,
    /// `return value;`
    Return,
    /// `name = value;`
    Assign(String),
}

struct Lower<'a> {
    c: &'a Checked,
    out: String,
    depth: usize,
}

/// `(a + b)` → `a + b` where the outer parentheses enclose everything.
fn strip(s: String) -> String {
    if s.starts_with('(') && s.ends_with(')') {
        let mut depth = 0;
        for (k, ch) in s.char_indices() {
            match ch {
                '(' => depth += 1,
                ')' => {
                    depth -= 1;
                    if depth == 0 && k + 1 != s.len() {
                        return s;
                    }
                }
                _ => {}
            }
        }
        return s[1..s.len() - 1].to_string();
    }
    s
}

/// Whether the C text is one token-like operand (no parentheses needed around it).
fn atomic(s: &str) -> bool {
    s.chars()
        .all(|c| c.is_alphanumeric() || c == '_' || c == '.')
}

impl Lower<'_> {
    fn line(&mut self, text: &str) {
        for _ in 0..self.depth {
            self.out.push_str("    ");
        }
        self.out.push_str(text);
        self.out.push('\n');
    }

    fn ty(&self, e: &Expr) -> DslType {
        self.c.types[e.id].dsl()
    }

    fn name(&self, id: usize) -> String {
        self.c
            .names
            .get(&id)
            .cloned()
            .unwrap_or_else(|| format!("v{id}"))
    }

    fn block_body(&mut self, b: &Block, target: &Target) -> Result<()> {
        for s in &b.stmts {
            self.stmt(s)?;
        }
        if let Some(tail) = &b.tail {
            self.send_to(tail, target)?;
        }
        Ok(())
    }

    fn braced(&mut self, b: &Block, target: &Target) -> Result<()> {
        self.depth += 1;
        let r = self.block_body(b, target);
        self.depth -= 1;
        r
    }

    fn stmt(&mut self, s: &Stmt) -> Result<()> {
        match s {
            Stmt::Let {
                id,
                mutable,
                ty,
                init,
                ..
            } => {
                let name = self.name(*id);
                let t = match (ty, init) {
                    (Some((t, _)), _) => *t,
                    (None, Some(e)) => self.ty(e),
                    (None, None) => DslType::Unit,
                };
                match init {
                    Some(e) if self.needs_statements(e) => {
                        self.line(&format!("{} {name};", t.c_name()));
                        self.send_to(e, &Target::Assign(name))?;
                    }
                    Some(e) => {
                        let value = strip(self.expr(e)?);
                        let constness = if *mutable { "" } else { "const " };
                        self.line(&format!("{constness}{} {name} = {value};", t.c_name()));
                    }
                    None => self.line(&format!("{} {name};", t.c_name())),
                }
                Ok(())
            }
            Stmt::Expr(e) => self.send_to(e, &Target::Discard),
        }
    }

    /// Whether `e` must be lowered as statements (an `if` or block whose branches have
    /// statements).
    fn needs_statements(&self, e: &Expr) -> bool {
        match &e.kind {
            ExprKind::If(_, then, els) => {
                !then.stmts.is_empty()
                    || then.tail.as_ref().is_none_or(|t| self.needs_statements(t))
                    || els.as_ref().is_none_or(|e| self.needs_statements(e))
            }
            ExprKind::Block(b) => {
                !b.stmts.is_empty() || b.tail.as_ref().is_none_or(|t| self.needs_statements(t))
            }
            ExprKind::Paren(inner) => self.needs_statements(inner),
            ExprKind::Return(_)
            | ExprKind::Break
            | ExprKind::Continue
            | ExprKind::For { .. }
            | ExprKind::Assign(..) => true,
            _ => false,
        }
    }

    /// Lowers `e` as statements that send its value to `target`.
    fn send_to(&mut self, e: &Expr, target: &Target) -> Result<()> {
        match &e.kind {
            ExprKind::Paren(inner) => self.send_to(inner, target),
            ExprKind::If(cond, then, els) => {
                let cond = strip(self.expr(cond)?);
                self.line(&format!("if ({cond}) {{"));
                self.braced(then, target)?;
                let mut els = els.as_deref();
                while let Some(e) = els {
                    match &e.kind {
                        ExprKind::If(c2, t2, e2) => {
                            let c2 = strip(self.expr(c2)?);
                            self.line(&format!("}} else if ({c2}) {{"));
                            self.braced(t2, target)?;
                            els = e2.as_deref();
                        }
                        ExprKind::Block(b) => {
                            self.line("} else {");
                            self.braced(b, target)?;
                            els = None;
                        }
                        _ => {
                            self.line("} else {");
                            self.depth += 1;
                            self.send_to(e, target)?;
                            self.depth -= 1;
                            els = None;
                        }
                    }
                }
                self.line("}");
                Ok(())
            }
            ExprKind::Block(b) => {
                self.line("{");
                self.braced(b, target)?;
                self.line("}");
                Ok(())
            }
            ExprKind::For {
                start,
                end,
                inclusive,
                body,
                ..
            } => {
                let var = self.name(e.id);
                let t = self.ty(start);
                let start = strip(self.expr(start)?);
                let end = strip(self.expr(end)?);
                // The end is evaluated once, before the loop, as Rust does. An inclusive range
                // stops at its end without stepping past it, so `a..=MAX` ends too, and
                // `continue` still reaches the increment.
                let c = t.c_name();
                if *inclusive {
                    self.line(&format!(
                        "for ({c} {var} = {start}, {var}__end = {end}, {var}__go = ({c})({var} <= {var}__end); \
                         {var}__go; {var}__go = ({c})({var} != {var}__end), {var} += {var}__go) {{"
                    ));
                } else {
                    self.line(&format!(
                        "for ({c} {var} = {start}, {var}__end = {end}; {var} < {var}__end; ++{var}) {{"
                    ));
                }
                self.braced(body, &Target::Discard)?;
                self.line("}");
                Ok(())
            }
            ExprKind::Return(value) => {
                match value {
                    Some(v) => self.send_to(v, &Target::Return)?,
                    None => self.line("return;"),
                }
                Ok(())
            }
            ExprKind::Break => {
                self.line("break;");
                Ok(())
            }
            ExprKind::Continue => {
                self.line("continue;");
                Ok(())
            }
            ExprKind::Assign(place, op, value) => {
                let p = strip(self.expr(place)?);
                let v = strip(self.expr(value)?);
                let t = self.ty(place);
                let line = match op {
                    None => format!("{p} = {v};"),
                    Some(BinOp::Rem) if t.is_float() => format!("{p} = fmod({p}, {v});"),
                    Some(BinOp::Shl) if t.is_signed_int() => {
                        let u = t.unsigned().c_name();
                        format!("{p} = ({})(({u}){p} << {});", t.c_name(), paren_raw(&v))
                    }
                    Some(op) => format!("{p} {}= {v};", op.symbol()),
                };
                self.line(&line);
                Ok(())
            }
            _ => {
                let v = strip(self.expr(e)?);
                match target {
                    Target::Discard => {
                        if !matches!(e.kind, ExprKind::Call(..)) {
                            // A value computed for nothing: keep it visible as a statement.
                            self.line(&format!("(void)({v});"));
                        } else {
                            self.line(&format!("{v};"));
                        }
                    }
                    Target::Return => self.line(&format!("return {v};")),
                    Target::Assign(name) => self.line(&format!("{name} = {v};")),
                }
                Ok(())
            }
        }
    }

    /// A pure C expression.
    fn expr(&mut self, e: &Expr) -> Result<String> {
        let t = self.ty(e);
        Ok(match &e.kind {
            ExprKind::Int(value, _, hex) => int_literal(*value, t, *hex),
            ExprKind::Float(digits, _) => match t {
                DslType::F32 => format!("{digits}f"),
                DslType::Real => format!("(real){digits}"),
                _ => digits.clone(),
            },
            ExprKind::Bool(b) => b.to_string(),
            ExprKind::Var(_) => self.name(e.id),
            ExprKind::Paren(inner) => self.expr(inner)?,
            ExprKind::Binary(op, l, r) => {
                let lt = self.ty(l);
                let a = self.expr(l)?;
                let b = self.expr(r)?;
                if *op == BinOp::Rem && lt.is_float() {
                    format!("fmod({}, {})", strip(a), strip(b))
                } else if *op == BinOp::Shl && lt.is_signed_int() {
                    // A negative value shifted left is undefined in C: shift it unsigned.
                    format!(
                        "(({})(({}){a} << {b}))",
                        lt.c_name(),
                        lt.unsigned().c_name()
                    )
                } else {
                    format!("({a} {} {b})", op.symbol())
                }
            }
            ExprKind::Unary(UnOp::Neg, inner)
                if matches!(inner.kind, ExprKind::Int(v, _, _)
                    if (t == DslType::I64 && v == i64::MAX as u128 + 1)
                        || (t == DslType::I32 && v == i32::MAX as u128 + 1)) =>
            {
                int_literal(u128::MAX, t, false)
            }
            ExprKind::Unary(op, inner) => {
                let a = self.expr(inner)?;
                let sym = match op {
                    UnOp::Neg => "-",
                    UnOp::Not if self.ty(inner) == DslType::Bool => "!",
                    UnOp::Not => "~",
                };
                format!("({sym}{a})")
            }
            ExprKind::Cast(inner, target) => {
                let from = self.ty(inner);
                let a = self.expr(inner)?;
                if from == *target {
                    a
                } else if from.is_float() && target.is_int() {
                    // Rust's `as` saturates and maps NaN to 0: so does convert_T_sat_rtz.
                    format!("convert_{}_sat_rtz({})", target.c_name(), strip(a))
                } else if atomic(&a) {
                    format!("({}){a}", target.c_name())
                } else {
                    format!("({})({})", target.c_name(), strip(a))
                }
            }
            ExprKind::If(cond, then, els) => {
                let (Some(tt), Some(other)) = (&then.tail, els) else {
                    return Err(Error::new_spanned(
                        &e.span,
                        "an `if` used as a value needs an `else`",
                    ));
                };
                if self.needs_statements(e) {
                    return Err(Error::new_spanned(
                        &e.span,
                        "an `if` with statements in its branches can be a statement, a `let` \
                         value or the function's result, but not part of a larger expression",
                    ));
                }
                let c = self.expr(cond)?;
                let a = self.expr(tt)?;
                let b = self.expr(other)?;
                format!("({c} ? {a} : {b})")
            }
            ExprKind::Block(b) => match (&b.tail, b.stmts.is_empty()) {
                (Some(t), true) => self.expr(t)?,
                _ => {
                    return Err(Error::new_spanned(
                        &e.span,
                        "a block with statements can be a statement, a `let` value or the \
                         function's result, but not part of a larger expression",
                    ));
                }
            },
            ExprKind::Call(path, args) => {
                let name = path
                    .segments
                    .last()
                    .map(|s| s.ident.to_string())
                    .unwrap_or_default();
                let args = self.args(args)?;
                format!("{}({args})", c_function_name(&name))
            }
            ExprKind::MulHi(a, b) => {
                let a = strip(self.expr(a)?);
                let b = strip(self.expr(b)?);
                format!("mul_hi({a}, {b})")
            }
            ExprKind::Method(recv, method, args) => self.method(recv, method, args)?,
            ExprKind::Field(base, axis) => {
                let b = self.expr(base)?;
                format!("{b}.{axis}")
            }
            ExprKind::VecNew(ty, args) => format!("({})({})", ty.c_name(), self.args(args)?),
            ExprKind::VecSplat(ty, a) => format!("({})({})", ty.c_name(), strip(self.expr(a)?)),
            ExprKind::For { .. }
            | ExprKind::Return(_)
            | ExprKind::Break
            | ExprKind::Continue
            | ExprKind::Assign(..) => {
                return Err(Error::new_spanned(
                    &e.span,
                    "loops, `return`, `break`, `continue` and assignments are statements in the \
                     DSL, not values",
                ));
            }
        })
    }

    fn args(&mut self, args: &[Expr]) -> Result<String> {
        let mut out = String::new();
        for (k, a) in args.iter().enumerate() {
            if k > 0 {
                out.push_str(", ");
            }
            let _ = write!(out, "{}", strip(self.expr(a)?));
        }
        Ok(out)
    }

    fn method(&mut self, recv: &Expr, method: &syn::Ident, args: &[Expr]) -> Result<String> {
        let t = self.ty(recv);
        // Raw operands (binary operations keep their parentheses) for the operator forms.
        let raw = self.expr(recv)?;
        let raw_arg = match args.first() {
            Some(a) => self.expr(a)?,
            None => String::new(),
        };
        let r = strip(raw.clone());
        let name = method.to_string();
        let a = self.args(args)?;
        let call = |f: &str| {
            if a.is_empty() {
                format!("{f}({r})")
            } else {
                format!("{f}({r}, {a})")
            }
        };
        if t.is_float() {
            if let Some((_, f)) = FLOAT_UNARY
                .iter()
                .chain(FLOAT_BINARY)
                .find(|(m, _)| *m == name)
            {
                return Ok(call(f));
            }
            return Ok(match name.as_str() {
                "recip" => format!("(({})1 / {raw})", t.c_name()),
                "powi" => call("pown"),
                "mul_add" => call("fma"),
                _ => call("clamp"),
            });
        }
        if t.is_int() {
            return Ok(match name.as_str() {
                "wrapping_add" | "wrapping_sub" | "wrapping_mul" => {
                    let sym = match name.as_str() {
                        "wrapping_add" => "+",
                        "wrapping_sub" => "-",
                        _ => "*",
                    };
                    if t.is_signed_int() {
                        // Signed overflow is undefined in C: compute in the unsigned type.
                        let u = t.unsigned().c_name();
                        format!("(({})(({u}){raw} {sym} ({u}){raw_arg}))", t.c_name())
                    } else {
                        format!("({raw} {sym} {raw_arg})")
                    }
                }
                "abs" => format!("(({})abs({r}))", t.c_name()),
                // OpenCL's abs of a signed integer is already the unsigned magnitude.
                "unsigned_abs" => format!("abs({r})"),
                "count_ones" => format!("((uint)popcount({r}))"),
                "leading_zeros" => format!("((uint)clz({r}))"),
                other => call(other),
            });
        }
        Ok(match name.as_str() {
            "length_squared" => format!("dot({r}, {r})"),
            "abs" => call("fabs"),
            "min" => call("fmin"),
            "max" => call("fmax"),
            other => call(other),
        })
    }
}

/// `s` in parentheses unless it is one operand already.
fn paren_raw(s: &str) -> String {
    if atomic(s) {
        s.to_string()
    } else {
        format!("({s})")
    }
}

fn int_literal(value: u128, t: DslType, hex: bool) -> String {
    let digits = if hex {
        format!("0x{value:X}")
    } else {
        value.to_string()
    };
    match t {
        DslType::U32 => format!("{digits}u"),
        DslType::I64 => {
            if value > i64::MAX as u128 {
                // -2^63 cannot be written as a literal in C: its magnitude does not fit.
                "(-9223372036854775807L - 1L)".to_string()
            } else {
                format!("{digits}L")
            }
        }
        DslType::U64 => format!("{digits}UL"),
        DslType::I32 if value > i32::MAX as u128 => "(-2147483647 - 1)".to_string(),
        _ => digits,
    }
}
