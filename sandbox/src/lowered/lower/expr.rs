//! Expressions: literals and constants, variables, `obs.<name>`, property and method
//! chains, indexing, `&&` / `||` / `??`, maps and arrays.

use super::value::Val;
use super::{fold, refuse, Lowerer, R};
use crate::error::EvalErrorKind;
use crate::lowered::ir::{Cmp, Step, B, F, I};
use crate::registry::VarType;
use rhai::{ASTFlags, Dynamic, Expr, FnCallExpr, Position};
use std::collections::BTreeMap;

impl<'a> Lowerer<'a> {
    /// Lowers an expression to its value, emitting the steps it needs first.
    pub(super) fn expr(&mut self, e: &'a Expr) -> R<Val> {
        self.in_expr += 1;
        let v = self.node(e);
        self.in_expr -= 1;
        v
    }

    fn node(&mut self, e: &'a Expr) -> R<Val> {
        self.work(6, e.position())?;
        Ok(match e {
            Expr::FloatConstant(f, _) => Val::F(F::Const(**f)),
            Expr::IntegerConstant(i, _) => Val::I(I::Const(*i)),
            Expr::BoolConstant(b, _) => Val::B(B::Const(*b)),
            Expr::Unit(_) => Val::Unit,
            Expr::DynamicConstant(d, pos) => constant(d, *pos)?,
            Expr::Variable(v, _, pos) => {
                let name = v.1.as_str();
                match self.env.get(name) {
                    Some(val) => val.clone(),
                    None => {
                        return Err(refuse(
                            format!(
                            "`{name}`, which is not a variable here (Rhai fails on it at run time)"
                        ),
                            *pos,
                        ))
                    }
                }
            }
            Expr::ThisPtr(pos) => match &self.env.this {
                Some(v) => v.clone(),
                None => return Err(refuse("`this` outside a method call", *pos)),
            },
            Expr::Stmt(block) => {
                let stmts = super::stmt::refs(block.statements());
                self.block(&stmts, true)?
            }
            Expr::FnCall(call, pos) => self.call(call, *pos)?,
            Expr::And(x, pos) | Expr::Or(x, pos) => {
                self.logic(x, matches!(e, Expr::And(..)), *pos)?
            }
            Expr::Coalesce(x, _) => self.coalesce(x)?,
            Expr::Array(items, pos) => {
                let items: Vec<&Expr> = items.iter().collect();
                let vals = self.operands(&items)?;
                let max = self.bounds.max_array_len;
                if max > 0 && vals.len() > max {
                    return Err(refuse(
                        format!("an array of more than {max} elements"),
                        *pos,
                    ));
                }
                self.check_nested(vals.iter(), *pos)?;
                let vals = vals.into_iter().map(|v| self.simple(v)).collect();
                Val::Array(vals)
            }
            Expr::Map(x, pos) => {
                let mut m = BTreeMap::new();
                for (key, value) in &x.0 {
                    let v = self.expr(value)?;
                    m.insert(key.name.to_string(), self.simple(v));
                }
                self.check_map(&m, *pos)?;
                Val::Map(m)
            }
            Expr::Dot(x, flags, _) | Expr::Index(x, flags, _) => {
                let link = if matches!(e, Expr::Dot(..)) {
                    Link::Dot
                } else {
                    Link::Index
                };
                if link == Link::Dot {
                    if let Some(v) = self.push(&x.lhs, &x.rhs)? {
                        return Ok(v);
                    }
                }
                // Rhai evaluates the chain's arguments (left to right), then its base,
                // then the links.
                let mut exprs = Vec::new();
                chain_arguments(link, &x.rhs, *flags, &mut exprs);
                let vals = self.operands(&exprs)?;
                let vals = vals.into_iter().map(|v| self.simple(v)).collect();
                self.pending.push(vals);
                let v = self
                    .expr(&x.lhs)
                    .and_then(|base| self.chain(base, link, &x.rhs, *flags));
                self.pending.pop();
                v?
            }
            Expr::StringConstant(_, pos) | Expr::InterpolatedString(_, pos) => {
                return Err(refuse("a string", *pos))
            }
            Expr::CharConstant(_, pos) => return Err(refuse("a character", *pos)),
            Expr::Property(_, pos) | Expr::MethodCall(_, pos) => {
                return Err(refuse("a property outside a `.` chain", *pos))
            }
            other => {
                return Err(refuse(
                    "an expression outside the lowered subset",
                    other.position(),
                ))
            }
        })
    }

    /// Lowers operands left to right, as Rhai evaluates them: when one needs steps
    /// (an inlined helper, say), the operands before it are evaluated into slots
    /// first, so their faults still come first.
    pub(super) fn operands(&mut self, exprs: &[&'a Expr]) -> R<Vec<Val>> {
        let mut vals: Vec<Val> = Vec::with_capacity(exprs.len());
        for e in exprs {
            let mark = self.current().len();
            let v = self.expr(e)?;
            if self.current().len() > mark && vals.iter().any(|v| !v.is_simple()) {
                let (bound, steps) =
                    self.sub(|me| Ok(vals.drain(..).map(|v| me.simple(v)).collect()))?;
                self.current().splice(mark..mark, steps);
                vals = bound;
            }
            vals.push(v);
        }
        Ok(vals)
    }

    /// `var.push(x)` on an array variable (Rhai's in-place append; `()`), when no
    /// helper is named `push`: the array grows by the value, evaluated now. `None`
    /// for any other chain.
    fn push(&mut self, lhs: &'a Expr, rhs: &'a Expr) -> R<Option<Val>> {
        let (Expr::Variable(var, _, _), Expr::MethodCall(call, pos)) = (lhs, rhs) else {
            return Ok(None);
        };
        let name = var.1.as_str();
        if call.name.as_str() != "push"
            || call.args.len() != 1
            || self.helpers.contains_key(&("push", 1))
            || !matches!(self.env.get(name), Some(Val::Array(_)))
        {
            return Ok(None);
        }
        let v = self.expr(&call.args[0])?;
        let v = self.simple(v);
        if v == Val::Never {
            return Ok(Some(Val::Never));
        }
        if let Some(Val::Array(items)) = self.env.get(name) {
            self.check_nested(items.iter().chain([&v]), *pos)?;
        }
        let max = self.bounds.max_array_len;
        if let Some(Val::Array(items)) = self.env.get_mut(name) {
            if max > 0 && items.len() >= max {
                return Err(refuse(
                    format!("`push` past {max} elements (Rhai's array limit)"),
                    *pos,
                ));
            }
            items.push(v);
        }
        Ok(Some(Val::Unit))
    }

    /// `obs.<name>`: the registry variable, typed as the registry says.
    fn obs_read(&self, name: &str, pos: Position) -> R<Val> {
        let index = self
            .registry
            .index_of(name)
            .ok_or_else(|| refuse(format!("`obs.{name}` is not a registry variable"), pos))?;
        Ok(match self.registry.get(index).ty {
            VarType::Float => Val::F(F::Obs(index.0)),
            VarType::Int => Val::I(I::Obs(index.0)),
            VarType::Bool => Val::B(B::Obs(index.0)),
        })
    }

    /// The rest of a chain applied to `base`, in Rhai's encoding: a `.` link's right
    /// side is a property or method, or a `Dot` / `Index` whose left side is one and
    /// whose right side continues the chain; an index link's right side is the index
    /// when `BREAK` ends the chain there, else a `Dot` / `Index` whose left side is the
    /// index and whose right side continues. `?.` / `?[` (`NEGATED`) give `()` on `()`.
    fn chain(&mut self, base: Val, link: Link, rhs: &'a Expr, flags: ASTFlags) -> R<Val> {
        if flags.contains(ASTFlags::NEGATED) && base == Val::Unit {
            return Ok(Val::Unit);
        }
        if link == Link::Index && flags.contains(ASTFlags::BREAK) {
            return self.step(base, link, rhs);
        }
        match rhs {
            Expr::Dot(x, inner, _) => {
                let v = self.step(base, link, &x.lhs)?;
                self.chain(v, Link::Dot, &x.rhs, *inner)
            }
            Expr::Index(x, inner, _) => {
                let v = self.step(base, link, &x.lhs)?;
                self.chain(v, Link::Index, &x.rhs, *inner)
            }
            last => self.step(base, link, last),
        }
    }

    /// One link: `base.term` (a property or a method call) or `base[term]`.
    fn step(&mut self, base: Val, link: Link, term: &'a Expr) -> R<Val> {
        match (link, term) {
            (Link::Dot, Expr::Property(p, pos)) => self.property(base, p.2.as_str(), *pos),
            (Link::Dot, Expr::MethodCall(call, pos)) => self.method(base, call, *pos),
            (Link::Dot, other) => Err(refuse("this `.` chain", other.position())),
            (Link::Index, index) => self.index(base, index, index.position()),
        }
    }

    /// `base.name`: a map entry (`()` when absent, as in Rhai), or a property getter of
    /// Rhai's packages (`x.floor`, `n.is_even`, ...).
    fn property(&mut self, base: Val, name: &str, pos: Position) -> R<Val> {
        match base {
            Val::Obs => self.obs_read(name, pos),
            Val::Map(m) => Ok(m.get(name).cloned().unwrap_or(Val::Unit)),
            Val::Never => Ok(Val::Never),
            base @ (Val::F(_) | Val::I(_)) => self.native(name, vec![base], pos, true),
            other => Err(refuse(
                format!("property `{name}` of {}", other.type_name()),
                pos,
            )),
        }
    }

    /// `base[index]`: an array element (a constant index, or a variable one chosen
    /// among the elements), or a map entry by a string constant.
    fn index(&mut self, base: Val, index: &'a Expr, pos: Position) -> R<Val> {
        // Evaluated before the base (a literal is read here, when it is used).
        let computed = if is_literal(index) {
            None
        } else {
            Some(self.argument(index)?)
        };
        match base {
            Val::Map(m) => match index {
                Expr::StringConstant(key, _) => {
                    Ok(m.get(key.as_str()).cloned().unwrap_or(Val::Unit))
                }
                other => Err(refuse(
                    "a map indexed by something other than a string constant",
                    other.position(),
                )),
            },
            Val::Array(items) => {
                let i = match computed {
                    Some(i) => i,
                    None => self.argument(index)?,
                };
                match i {
                    Val::I(I::Const(_)) => {
                        match self.const_index(&i, items.len(), index.position())? {
                            Some(k) => Ok(items[k].clone()),
                            None => Ok(self.fail(
                                EvalErrorKind::Runtime,
                                "array index out of bounds",
                                pos,
                            )),
                        }
                    }
                    Val::I(i) => self.select(&items, i, 0, pos),
                    Val::Never => Ok(Val::Never),
                    other => Err(refuse(
                        format!("an array indexed by {}", other.type_name()),
                        index.position(),
                    )),
                }
            }
            Val::Never => Ok(Val::Never),
            other => Err(refuse(format!("indexing into {}", other.type_name()), pos)),
        }
    }

    /// `items[i]` for an int `i` known only at run time: element `k` answers to `k`
    /// and to `k - len` (Rhai counts negative indices from the end); anything else is
    /// out of bounds.
    fn select(&mut self, items: &[Val], i: I, k: usize, pos: Position) -> R<Val> {
        if k == items.len() {
            return Ok(self.fail(EvalErrorKind::Runtime, "array index out of bounds", pos));
        }
        let len = items.len() as i64;
        let hit = fold::b_or(
            fold::cmp_i(Cmp::Eq, i.clone(), I::Const(k as i64)),
            fold::cmp_i(Cmp::Eq, i.clone(), I::Const(k as i64 - len)),
        );
        let item = items[k].clone();
        self.branch(
            hit,
            true,
            pos,
            |_| Ok(item),
            |me| me.select(items, i, k + 1, pos),
        )
    }

    /// `a && b && ...` / `a || b || ...`: later operands only when they decide; an
    /// operand needing steps runs them in a branch of its own.
    fn logic(&mut self, items: &'a [Expr], and: bool, pos: Position) -> R<Val> {
        let mut acc: Option<B> = None;
        for item in items {
            let (v, steps) = self.sub(|me| me.expr(item))?;
            let b = match v {
                Val::B(b) => b,
                Val::Never => B::Const(false),
                other => {
                    return Err(refuse(
                        format!(
                            "`{}` on {}",
                            if and { "&&" } else { "||" },
                            other.type_name()
                        ),
                        item.position(),
                    ))
                }
            };
            acc = Some(match acc {
                None => {
                    self.current().extend(steps);
                    b
                }
                Some(a) if steps.is_empty() => {
                    if and {
                        fold::b_and(a, b)
                    } else {
                        fold::b_or(a, b)
                    }
                }
                Some(a) => {
                    // The operand's steps run only when it decides.
                    let slot = self.slot_b();
                    let mut run = steps;
                    run.push(Step::B(slot, b));
                    let skip = vec![Step::B(slot, B::Const(!and))];
                    let (then, other) = if and { (run, skip) } else { (skip, run) };
                    self.emit(Step::If(a, then, other));
                    B::Local(slot)
                }
            });
        }
        acc.map(Val::B)
            .ok_or_else(|| refuse("an empty `&&` / `||`", pos))
    }

    /// `a ?? b ?? ...`: the first operand that is not `()`; a typed operand is never
    /// `()`, so later ones are not evaluated.
    fn coalesce(&mut self, items: &'a [Expr]) -> R<Val> {
        for item in items {
            match self.expr(item)? {
                Val::Unit => continue,
                v => return Ok(v),
            }
        }
        Ok(Val::Unit)
    }

    /// `base.name(args)`: a helper called as a method (`this` is `base`; its arity
    /// does not count `this`), else the native function with `base` first.
    fn method(&mut self, base: Val, call: &'a FnCallExpr, pos: Position) -> R<Val> {
        let base = self.simple(base);
        let mut vals = Vec::with_capacity(call.args.len());
        for a in call.args.iter() {
            vals.push(self.argument(a)?);
        }
        let name = call.name.as_str();
        if let (Val::FnPtr(f), "call") = (&base, name) {
            if !self.helpers.contains_key(&("call", vals.len())) {
                let f = f.clone();
                return self.call_pointer(&f, vals, pos);
            }
        }
        if let Some(helper) = self.helpers.get(&(name, vals.len())) {
            return self.inline(name, helper, vals, Some(base), pos);
        }
        let mut all = vec![base];
        all.extend(vals);
        self.native(name, all, pos, false)
    }
}

impl<'a> Lowerer<'a> {
    /// A chain's argument or index: evaluated before the chain's base (see
    /// [`chain_arguments`]), or a literal, lowered here.
    fn argument(&mut self, e: &'a Expr) -> R<Val> {
        if !is_literal(e) {
            if let Some(v) = self.pending.last_mut().and_then(|q| q.pop_front()) {
                return Ok(v);
            }
        }
        let v = self.expr(e)?;
        Ok(self.simple(v))
    }
}

/// Whether `e` is a literal (a chain's literal index is read where it is used).
fn is_literal(e: &Expr) -> bool {
    e.get_literal_value(None).is_some()
}

/// The arguments of a chain's method calls and its indices that are not literals,
/// in the order Rhai evaluates them before the chain's base (its
/// `eval_dot_index_chain_arguments`): left to right, link by link.
fn chain_arguments<'a>(link: Link, rhs: &'a Expr, flags: ASTFlags, out: &mut Vec<&'a Expr>) {
    let term = |link: Link, e: &'a Expr, out: &mut Vec<&'a Expr>| match (link, e) {
        (Link::Dot, Expr::MethodCall(call, _)) => {
            out.extend(call.args.iter().filter(|a| !is_literal(a)))
        }
        (Link::Dot, _) => {}
        (Link::Index, index) if !is_literal(index) => out.push(index),
        (Link::Index, _) => {}
    };
    if link == Link::Index && flags.contains(ASTFlags::BREAK) {
        return term(link, rhs, out);
    }
    match rhs {
        Expr::Dot(x, inner, _) => {
            term(link, &x.lhs, out);
            chain_arguments(Link::Dot, &x.rhs, *inner, out);
        }
        Expr::Index(x, inner, _) => {
            term(link, &x.lhs, out);
            chain_arguments(Link::Index, &x.rhs, *inner, out);
        }
        last => term(link, last, out),
    }
}

/// How one step of a chain reaches into its base.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Link {
    /// `base.term`
    Dot,
    /// `base[term]`
    Index,
}

/// A constant the optimiser folded, as a value.
fn constant(d: &Dynamic, pos: Position) -> R<Val> {
    if let Ok(f) = d.as_float() {
        return Ok(Val::F(F::Const(f)));
    }
    if let Ok(i) = d.as_int() {
        return Ok(Val::I(I::Const(i)));
    }
    if let Ok(b) = d.as_bool() {
        return Ok(Val::B(B::Const(b)));
    }
    if d.is_unit() {
        return Ok(Val::Unit);
    }
    if let Some(f) = d.read_lock::<rhai::FnPtr>() {
        if f.curry().is_empty() && !f.fn_name().starts_with("anon$") {
            return Ok(Val::FnPtr(f.fn_name().to_string()));
        }
        return Err(refuse("a closure or a curried function pointer", pos));
    }
    if let Some(a) = d.read_lock::<rhai::Array>() {
        return a
            .iter()
            .map(|v| constant(v, pos))
            .collect::<R<_>>()
            .map(Val::Array);
    }
    if let Some(m) = d.read_lock::<rhai::Map>() {
        return m
            .iter()
            .map(|(k, v)| Ok((k.to_string(), constant(v, pos)?)))
            .collect::<R<_>>()
            .map(Val::Map);
    }
    // Never a Rust path in a message: the optimiser's folded ranges by their syntax.
    let name = d.type_name();
    let what = if name.contains("StepRange") {
        "a stepped range `range(a, b, step)` used as a value (only `for x in range(a, b, step)` is lowered)".to_string()
    } else if name.contains("Range") {
        "a range used as a value (only `for x in a..b` is lowered)".to_string()
    } else {
        format!(
            "a constant of type `{}`",
            name.rsplit("::").next().unwrap_or(name)
        )
    };
    Err(refuse(what, pos))
}
