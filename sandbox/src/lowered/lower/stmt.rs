//! Statements: blocks, bindings and assignments, `if`, `switch`, unrolled `for`
//! loops, and function bodies with early returns.

use super::value::Val;
use super::{fold, refuse, Lowerer, Ret, MAX_TRIPS, R};
use crate::analysis::line_col;
use crate::error::EvalErrorKind;
use crate::lowered::ir::{Cmp, Step, B, I};
use rhai::{
    ASTFlags, ASTNode, BinaryExpr, Dynamic, Expr, FlowControl, Ident, OpAssignment, Position,
};
use rhai::{RangeCase, Stmt, SwitchCasesCollection};
use std::hash::{BuildHasher, Hash, Hasher};

/// The statements of a block, as references.
pub(super) fn refs(stmts: &[Stmt]) -> Vec<&Stmt> {
    stmts.iter().collect()
}

/// Whether `s` holds a `return` (not a `throw`) anywhere inside.
fn has_return(s: &Stmt) -> bool {
    let mut found = false;
    s.walk(&mut Vec::new(), &mut |path: &[ASTNode]| {
        if let Some(ASTNode::Stmt(Stmt::Return(_, flags, _))) = path.last() {
            found |= !flags.contains(ASTFlags::BREAK);
        }
        !found
    });
    found
}

/// The rest of a block, for lowering what follows an `if` that may return.
#[derive(Clone)]
struct Frame<'a> {
    stmts: Vec<&'a Stmt>,
    next: usize,
}

impl<'a> Lowerer<'a> {
    /// A block: its statements in a scope of their own; its value is the last one's
    /// (computed only when `want`).
    pub(super) fn block(&mut self, stmts: &[&'a Stmt], want: bool) -> R<Val> {
        self.env.push();
        let result = self.statements(stmts, want);
        self.env.pop();
        result
    }

    /// Statements in the current scope. After one that may have run `continue`,
    /// `break` or `return` (a flag now true on some path), the rest runs only on the
    /// paths where none did.
    fn statements(&mut self, stmts: &[&'a Stmt], want: bool) -> R<Val> {
        let mut last = Val::Unit;
        for (k, s) in stmts.iter().enumerate() {
            let is_last = k + 1 == stmts.len();
            last = self.stmt(s, want && is_last)?;
            if is_last {
                break;
            }
            match self.flags(&[CONTINUED, BROKEN, RETURNED]) {
                None => {}
                Some(B::Const(true)) => return Ok(if want { Val::Never } else { Val::Unit }),
                Some(_) if want => return Err(refuse(
                    "`continue`, `break` or `return` on some paths of a block whose value is used",
                    s.position(),
                )),
                Some(skip) => {
                    let rest = &stmts[k + 1..];
                    self.branch(
                        fold::b_not(skip),
                        false,
                        s.position(),
                        |me| {
                            me.clear(&[CONTINUED, BROKEN, RETURNED]);
                            me.env.push();
                            let r = me.statements(rest, false);
                            me.env.pop();
                            r
                        },
                        |_| Ok(Val::Unit),
                    )?;
                    return Ok(Val::Unit);
                }
            }
        }
        Ok(last)
    }

    /// The disjunction of the control flags `names` (innermost binding of each) that
    /// may be true here; `None` when all are false.
    fn flags(&self, names: &[&str]) -> Option<B> {
        let mut acc: Option<B> = None;
        for name in names {
            if let Some(Val::B(b)) = self.env.get(name) {
                if *b != B::Const(false) {
                    acc = Some(match acc {
                        None => b.clone(),
                        Some(a) => fold::b_or(a, b.clone()),
                    });
                }
            }
        }
        acc
    }

    /// Clears control flags: on a path where they are known to be false.
    fn clear(&mut self, names: &[&str]) {
        for name in names {
            if let Some(v @ Val::B(_)) = self.env.get_mut(name) {
                *v = Val::B(B::Const(false));
            }
        }
    }

    /// Sets a control flag (on this path).
    fn raise(&mut self, name: &str) {
        if let Some(v) = self.env.get_mut(name) {
            *v = Val::B(B::Const(true));
        }
    }

    /// A value whose statement's value is not used: evaluated now, for its faults.
    fn discard(&mut self, v: Val, want: bool) -> Val {
        if want {
            v
        } else {
            self.simple(v);
            Val::Unit
        }
    }

    /// One statement without a `return` inside; its value when `want`.
    pub(super) fn stmt(&mut self, s: &'a Stmt, want: bool) -> R<Val> {
        self.work(2, s.position())?;
        Ok(match s {
            Stmt::Noop(_) => Val::Unit,
            Stmt::Var(x, _, pos) => {
                let (name, e, _) = &**x;
                let v = self.expr(e)?;
                let v = self.simple(v);
                self.check_variables(*pos)?;
                self.env.bind(name.name.as_str(), v);
                Val::Unit
            }
            Stmt::Assignment(x) => {
                let (op, BinaryExpr { lhs, rhs }) = &**x;
                self.assign(op, lhs, rhs)?;
                Val::Unit
            }
            Stmt::FnCall(call, pos) => {
                let v = self.call(call, *pos)?;
                self.discard(v, want)
            }
            Stmt::Expr(e) => match e.as_ref() {
                Expr::Stmt(b) if !want => self.block(&refs(b.statements()), false)?,
                e => {
                    let v = self.expr(e)?;
                    self.discard(v, want)
                }
            },
            Stmt::Block(b) => self.block(&refs(b.statements()), want)?,
            Stmt::If(flow, pos) => self.if_stmt(flow, want, *pos)?,
            Stmt::Switch(x, pos) => self.switch(&x.0, &x.1, want, *pos)?,
            Stmt::For(x, pos) => {
                let (var, counter, flow) = &**x;
                self.for_loop(var, counter.as_ref(), flow, *pos)?;
                Val::Unit
            }
            Stmt::While(x, pos) => {
                self.while_loop(x, *pos)?;
                Val::Unit
            }
            Stmt::Do(_, _, pos) => return Err(refuse("a `do` loop", *pos)),
            Stmt::BreakLoop(value, flags, pos) => {
                let brk = flags.contains(ASTFlags::BREAK);
                let what = if brk { "`break`" } else { "`continue`" };
                if value.is_some() {
                    return Err(refuse("`break` with a value", *pos));
                }
                if self.loops.last() != Some(&self.in_expr) {
                    return Err(refuse(
                        format!("{what} inside an expression in a loop"),
                        *pos,
                    ));
                }
                self.raise(if brk { BROKEN } else { CONTINUED });
                Val::Unit
            }
            Stmt::Return(e, flags, pos) if flags.contains(ASTFlags::BREAK) => {
                // `throw`: the value is evaluated (for its faults), then the evaluation
                // fails; a constant cannot fault, and its text is the interpreter's.
                let constant = match e.as_deref() {
                    None => Some(rhai::Dynamic::UNIT),
                    Some(e) => e.get_literal_value(None),
                };
                let message = match constant {
                    Some(value) => {
                        rhai::EvalAltResult::ErrorRuntime(value, rhai::Position::NONE).to_string()
                    }
                    None => {
                        if let Some(e) = e.as_deref() {
                            let v = self.expr(e)?;
                            self.simple(v);
                        }
                        "the script threw a value".to_string()
                    }
                };
                self.fail(EvalErrorKind::Runtime, message, *pos)
            }
            // A `return` inside a loop or a `switch` case, at statement level: the
            // value is returned on this path, and the flag skips the rest.
            Stmt::Return(e, _, pos) if self.in_expr == 0 && self.env.get(RETURNED).is_some() => {
                let v = match e {
                    Some(e) => self.expr(e)?,
                    None => Val::Unit,
                };
                self.ret(v, *pos)?;
                self.raise(RETURNED);
                Val::Unit
            }
            Stmt::Return(_, _, pos) => {
                return Err(refuse("an early `return` inside an expression", *pos))
            }
            Stmt::TryCatch(_, pos) => return Err(refuse("`try` / `catch`", *pos)),
            other => {
                return Err(refuse(
                    "a statement outside the lowered subset",
                    other.position(),
                ))
            }
        })
    }

    fn if_stmt(&mut self, flow: &'a FlowControl, want: bool, pos: Position) -> R<Val> {
        let c = self.cond(&flow.expr)?;
        let (then, other) = (refs(flow.body.statements()), refs(flow.branch.statements()));
        self.branch(
            c,
            want,
            pos,
            |me| me.block(&then, want),
            |me| me.block(&other, want),
        )
    }

    /// A condition: a bool (a path that already failed decides nothing).
    pub(super) fn cond(&mut self, e: &'a Expr) -> R<B> {
        match self.expr(e)? {
            Val::B(b) => Ok(b),
            Val::Never => Ok(B::Const(false)),
            other => Err(refuse(
                format!("a condition that is {}, not a bool", other.type_name()),
                e.position(),
            )),
        }
    }

    /// `lhs = rhs` or `lhs op= rhs` (the right side is evaluated first, as in Rhai).
    fn assign(&mut self, op: &OpAssignment, lhs: &'a Expr, rhs: &'a Expr) -> R<()> {
        let pos = op.position();
        let v = self.expr(rhs)?;
        let update = |me: &mut Self, old: Val, v: Val| -> R<Val> {
            let new = match op.get_op_assignment_info() {
                Some((.., base)) => me.operator(base, vec![old, v], pos)?,
                None => v,
            };
            Ok(me.simple(new))
        };
        match lhs {
            Expr::Variable(x, _, vpos) => {
                let name = x.1.as_str();
                let old = match self.env.get(name) {
                    Some(Val::Obs) => return Err(refuse("an assignment to `obs`", *vpos)),
                    Some(old) => old.clone(),
                    None => {
                        return Err(refuse(
                            format!("an assignment to the unknown variable `{name}`"),
                            *vpos,
                        ))
                    }
                };
                let new = update(self, old, v)?;
                if let Some(slot) = self.env.get_mut(name) {
                    *slot = new;
                }
            }
            Expr::Dot(x, flags, dpos) | Expr::Index(x, flags, dpos) => {
                // One level only: `var.prop` or `var[index]` (an index ends its chain).
                let nested = match lhs {
                    Expr::Dot(..) => !matches!(x.rhs, Expr::Property(..)),
                    _ => !flags.contains(ASTFlags::BREAK),
                };
                let (Expr::Variable(var, _, vpos), false) = (&x.lhs, nested) else {
                    return Err(refuse(
                        "an assignment to a nested property or element",
                        *dpos,
                    ));
                };
                let name = var.1.as_str();
                let container = match self.env.get(name) {
                    Some(Val::Map(m)) => Val::Map(m.clone()),
                    Some(Val::Array(a)) => Val::Array(a.clone()),
                    Some(other) => {
                        return Err(refuse(
                            format!(
                                "an assignment to a property or element of `{name}`, which is {}",
                                other.type_name()
                            ),
                            *vpos,
                        ))
                    }
                    None => {
                        return Err(refuse(
                            format!("an assignment into the unknown variable `{name}`"),
                            *vpos,
                        ))
                    }
                };
                // A map's key: `m.key` or `m["key"]`.
                let key = match (&x.rhs, matches!(lhs, Expr::Dot(..))) {
                    (Expr::Property(p, pos), true) => Some((p.2.as_str(), *pos)),
                    (Expr::StringConstant(k, pos), false) => Some((k.as_str(), *pos)),
                    _ => None,
                };
                let updated = match (container, key, &x.rhs) {
                    (Val::Map(mut m), Some((key, kpos)), _) => {
                        let old = m.get(key).cloned();
                        let new = match (old, op.is_op_assignment()) {
                            (Some(old), true) => update(self, old, v)?,
                            (None, true) => {
                                return Err(refuse(
                                    format!(
                                        "`op=` on the key `{key}`, which the map does not have"
                                    ),
                                    kpos,
                                ))
                            }
                            (_, false) => self.simple(v),
                        };
                        m.insert(key.to_string(), new);
                        self.check_map(&m, kpos)?;
                        Val::Map(m)
                    }
                    (Val::Array(mut a), None, index) => {
                        let i = self.expr(index)?;
                        let Some(k) = self.const_index(&i, a.len(), index.position())? else {
                            self.fail(
                                EvalErrorKind::Runtime,
                                "array index out of bounds",
                                index.position(),
                            );
                            return Ok(());
                        };
                        let new = if op.is_op_assignment() {
                            update(self, a[k].clone(), v)?
                        } else {
                            self.simple(v)
                        };
                        a[k] = new;
                        Val::Array(a)
                    }
                    (_, _, other) => {
                        return Err(refuse(
                            "an assignment to this kind of property or element",
                            other.position(),
                        ))
                    }
                };
                if let Some(slot) = self.env.get_mut(name) {
                    *slot = updated;
                }
            }
            Expr::ThisPtr(tpos) => return Err(refuse("an assignment to `this`", *tpos)),
            other => return Err(refuse("an assignment to this expression", other.position())),
        }
        Ok(())
    }

    /// `for var in iterable { body }`, unrolled over a constant range or an array.
    fn for_loop(
        &mut self,
        var: &'a Ident,
        counter: Option<&'a Ident>,
        flow: &'a FlowControl,
        pos: Position,
    ) -> R<()> {
        let items = self.iteration(&flow.expr)?;
        if items.len() > MAX_TRIPS {
            return Err(refuse(
                format!(
                    "a `for` loop of {} iterations (at most {MAX_TRIPS} are unrolled)",
                    items.len()
                ),
                pos,
            ));
        }
        let body = refs(flow.body.statements());
        self.in_loop(|me| {
            for (k, item) in items.into_iter().enumerate() {
                let mut binds = vec![(var.name.as_str(), item)];
                if let Some(c) = counter {
                    binds.insert(0, (c.name.as_str(), Val::I(I::Const(k as i64))));
                }
                match me.flags(&[BROKEN, RETURNED]) {
                    None => {
                        me.iterate(binds, &body, pos)?;
                    }
                    Some(B::Const(true)) => break,
                    Some(stop) => {
                        me.branch(
                            fold::b_not(stop),
                            false,
                            pos,
                            |me| {
                                me.clear(&[BROKEN, RETURNED]);
                                me.iterate(binds, &body, pos)
                            },
                            |_| Ok(Val::Unit),
                        )?;
                    }
                };
            }
            Ok(())
        })
    }

    /// Runs `f` (the unrolled iterations of one loop) with the loop's `break` flag.
    fn in_loop(&mut self, f: impl FnOnce(&mut Self) -> R<()>) -> R<()> {
        self.env.push();
        self.env.bind(BROKEN, Val::B(B::Const(false)));
        self.loops.push(self.in_expr);
        let r = f(self);
        self.loops.pop();
        self.env.pop();
        r
    }

    /// One iteration: the body in a scope of its own holding `binds` and the
    /// iteration's `continue` flag.
    fn iterate(&mut self, binds: Vec<(&str, Val)>, body: &[&'a Stmt], pos: Position) -> R<Val> {
        self.work(2, pos)?;
        self.env.push();
        let r = self.check_variables(pos).and_then(|()| {
            for (name, v) in binds {
                self.env.bind(name, v);
            }
            self.env.bind(CONTINUED, Val::B(B::Const(false)));
            self.block(body, false)
        });
        self.env.pop();
        r.map(|_| Val::Unit)
    }

    /// `while c { body }` and `loop { body }`, unrolled while the condition (on the
    /// paths that have not broken out) is known at compile time, up to
    /// [`MAX_TRIPS`] iterations, as Rhai runs them: the condition before each one.
    fn while_loop(&mut self, x: &'a FlowControl, pos: Position) -> R<()> {
        let forever = matches!(x.expr, Expr::Unit(..) | Expr::BoolConstant(true, ..));
        let what = if forever {
            "a `loop`"
        } else {
            "a `while` loop"
        };
        let body = refs(x.body.statements());
        self.in_loop(|me| {
            for _ in 0..=MAX_TRIPS {
                let stop = me.flags(&[BROKEN, RETURNED]);
                match &stop {
                    Some(B::Const(true)) => return Ok(()),
                    // Broken out of on some paths only: the trip count is the run's.
                    Some(_) if forever => {
                        return Err(refuse(
                            "a `loop` whose `break` depends on run-time values (only loops with a constant trip count are unrolled)",
                            pos,
                        ))
                    }
                    _ => {}
                }
                let mut more = false;
                let mut once = |me: &mut Self| -> R<Val> {
                    let c = if forever {
                        B::Const(true)
                    } else {
                        me.cond(&x.expr)?
                    };
                    match c {
                        B::Const(false) => Ok(Val::Unit),
                        B::Const(true) => {
                            more = true;
                            me.iterate(Vec::new(), &body, pos)
                        }
                        _ => Err(refuse(
                            format!("{what} whose condition is not known at compile time (only loops with a constant trip count are unrolled)"),
                            x.expr.position(),
                        )),
                    }
                };
                match stop {
                    None => {
                        once(me)?;
                    }
                    Some(stop) => {
                        let go = |me: &mut Self| {
                            me.clear(&[BROKEN, RETURNED]);
                            once(me)
                        };
                        me.branch(fold::b_not(stop), false, pos, go, |_| Ok(Val::Unit))?;
                    }
                }
                if !more {
                    return Ok(());
                }
            }
            Err(refuse(
                format!("{what} not known to end within {MAX_TRIPS} iterations (at most {MAX_TRIPS} are unrolled)"),
                pos,
            ))
        })
    }

    /// The items a `for` loop visits: a range with constant ends, or an array.
    fn iteration(&mut self, e: &'a Expr) -> R<Vec<Val>> {
        let ints = |r: Vec<i64>| r.into_iter().map(|i| Val::I(I::Const(i))).collect();
        if let Expr::DynamicConstant(d, _) = e {
            if let Some(r) = d.read_lock::<std::ops::Range<i64>>() {
                return Ok(ints(bounded(r.clone(), e.position())?));
            }
            if let Some(r) = d.read_lock::<std::ops::RangeInclusive<i64>>() {
                return Ok(ints(bounded(r.clone(), e.position())?));
            }
            if let Some(items) = folded_step_range(d) {
                return Ok(ints(bounded(items.into_iter(), e.position())?));
            }
        }
        if let Expr::FnCall(call, _) = e {
            let name = call.name.as_str();
            if matches!(name, ".." | "..=" | "range") {
                let args: Vec<&Expr> = call.args.iter().collect();
                let vals = self.operands(&args)?;
                let consts: Option<Vec<i64>> = vals
                    .iter()
                    .map(|v| match v {
                        Val::I(I::Const(k)) => Some(*k),
                        _ => None,
                    })
                    .collect();
                let pos = e.position();
                return match (name, consts.as_deref()) {
                    ("..", Some(&[a, b])) | ("range", Some(&[a, b])) => {
                        Ok(ints(bounded(a..b, pos)?))
                    }
                    ("..=", Some(&[a, b])) => Ok(ints(bounded(a..=b, pos)?)),
                    // A zero step is Rhai's error: left to the interpreter.
                    ("range", Some(&[a, b, step])) if step != 0 => {
                        Ok(ints(bounded(rhai_step_range(a, b, step), pos)?))
                    }
                    _ => Err(refuse(
                        "a `for` loop over a range whose ends are not constants",
                        pos,
                    )),
                };
            }
        }
        match self.expr(e)? {
            Val::Array(items) => Ok(items),
            other => Err(refuse(
                format!("a `for` loop over {}", other.type_name()),
                e.position(),
            )),
        }
    }

    /// `switch` on an int: constant cases (their conditions in order), then ranges in
    /// order, then the default (or `()`), as Rhai matches them.
    fn switch(
        &mut self,
        scrutinee: &'a Expr,
        cases: &'a SwitchCasesCollection,
        want: bool,
        pos: Position,
    ) -> R<Val> {
        let v = self.expr(scrutinee)?;
        let (x, tests, ranges) = match self.simple(v) {
            Val::I(x) => {
                let consts = int_cases(cases).ok_or_else(|| {
                    refuse(
                        format!("a `switch` whose cases are not all ints within ±{PROBE}"),
                        pos,
                    )
                })?;
                let tests = consts
                    .into_iter()
                    .map(|(c, blocks)| (fold::cmp_i(Cmp::Eq, x.clone(), I::Const(c)), blocks))
                    .collect();
                (x, tests, cases.ranges.iter().collect())
            }
            // On a bool: the `true` and `false` cases; a range never matches a bool.
            Val::B(b) => {
                let tests = bool_cases(cases, &b).ok_or_else(|| {
                    refuse(
                        "a `switch` on a bool whose cases are not `true` / `false`",
                        pos,
                    )
                })?;
                (I::Const(0), tests, Vec::new())
            }
            Val::Never => return Ok(Val::Never),
            other => {
                return Err(refuse(
                    format!(
                        "`switch` on {} (only ints and bools are lowered)",
                        other.type_name()
                    ),
                    scrutinee.position(),
                ))
            }
        };
        let sw = Switch {
            x,
            ranges,
            default: cases.def_case,
            exprs: &cases.expressions,
            want,
            pos,
        };
        self.switch_consts(&sw, &tests)
    }

    /// The constant cases in Rhai's order: the first whose test holds.
    fn switch_consts(&mut self, sw: &Switch<'a>, consts: &[(B, Vec<usize>)]) -> R<Val> {
        let Some(((test, blocks), rest)) = consts.split_first() else {
            return self.switch_ranges(sw, &sw.ranges);
        };
        self.branch(
            test.clone(),
            sw.want,
            sw.pos,
            |me| me.switch_blocks(sw, blocks),
            |me| me.switch_consts(sw, rest),
        )
    }

    /// The blocks of the constant case that matched: the first whose condition holds;
    /// when none does, the ranges.
    fn switch_blocks(&mut self, sw: &Switch<'a>, blocks: &[usize]) -> R<Val> {
        let Some((first, rest)) = blocks.split_first() else {
            return self.switch_ranges(sw, &sw.ranges);
        };
        self.guarded_case(sw, &sw.exprs[*first], |me| me.switch_blocks(sw, rest))
    }

    /// A case whose value matched: its body when its guard holds, else `otherwise`.
    fn guarded_case(
        &mut self,
        sw: &Switch<'a>,
        case: &'a BinaryExpr,
        otherwise: impl FnOnce(&mut Self) -> R<Val>,
    ) -> R<Val> {
        if let Expr::BoolConstant(true, _) = case.lhs {
            return self.case_body(&case.rhs, sw.want);
        }
        let c = self.cond(&case.lhs)?;
        self.branch(
            c,
            sw.want,
            sw.pos,
            |me| me.case_body(&case.rhs, sw.want),
            otherwise,
        )
    }

    fn switch_ranges(&mut self, sw: &Switch<'a>, ranges: &[&'a RangeCase]) -> R<Val> {
        let Some((r, rest)) = ranges.split_first() else {
            return match sw.default {
                Some(d) => self.case_body(&sw.exprs[d].rhs, sw.want),
                None => Ok(Val::Unit),
            };
        };
        let x = sw.x.clone();
        let (lo, hi, inclusive, index) = match r {
            RangeCase::ExclusiveInt(r, i) => (r.start, r.end, false, *i),
            RangeCase::InclusiveInt(r, i) => (*r.start(), *r.end(), true, *i),
        };
        let upper = if inclusive { Cmp::Le } else { Cmp::Lt };
        let test = fold::b_and(
            fold::cmp_i(Cmp::Le, I::Const(lo), x.clone()),
            fold::cmp_i(upper, x, I::Const(hi)),
        );
        let case = &sw.exprs[index];
        self.branch(
            test,
            sw.want,
            sw.pos,
            |me| me.guarded_case(sw, case, |me| me.switch_ranges(sw, rest)),
            |me| me.switch_ranges(sw, rest),
        )
    }

    fn case_body(&mut self, e: &'a Expr, want: bool) -> R<Val> {
        if let (Expr::Stmt(b), false) = (e, want) {
            // A statement's case: its block at statement level (`continue` may end it).
            return self.block(&refs(b.statements()), false);
        }
        let v = self.expr(e)?;
        Ok(self.discard(v, want))
    }

    /// A function body (`reward` in the call shape, or a helper): every path ends by
    /// returning its value to [`Lowerer::ret`], and the value is returned here.
    pub(super) fn body(&mut self, stmts: &[&'a Stmt]) -> R<Val> {
        let end = stmts.last().map_or(Position::NONE, |s| s.position());
        if !stmts.iter().any(|s| has_return(s)) {
            let v = self.block(stmts, true)?;
            return match self.ret {
                Ret::Reward => self.ret(v, end).map(|()| Val::Unit),
                Ret::Helper(..) => Ok(v),
            };
        }
        self.env.push();
        self.env.bind(RETURNED, Val::B(B::Const(false)));
        let frame = Frame {
            stmts: stmts.to_vec(),
            next: 0,
        };
        self.run(vec![frame], Val::Unit, end)?;
        Ok(match &self.ret {
            // A number of one type on every path is that type.
            Ret::Helper(Some(Val::Num(d)), seen) if !(seen.int && seen.float) => {
                if seen.int {
                    Val::I(d.i.clone())
                } else {
                    Val::F(d.f.clone())
                }
            }
            Ret::Helper(Some(shape), _) => shape.clone(),
            Ret::Helper(None, _) => Val::Never,
            Ret::Reward => Val::Unit,
        })
    }

    /// Lowers the statements left in `cont` (innermost block last) to the end of the
    /// function. An `if` that may return lowers the rest once per branch, each branch
    /// carrying on from its own scopes.
    fn run(&mut self, mut cont: Vec<Frame<'a>>, mut last: Val, end: Position) -> R<()> {
        loop {
            let Some(top) = cont.last_mut() else {
                return self.ret(last, end);
            };
            let Some(&s) = top.stmts.get(top.next) else {
                cont.pop();
                self.env.pop();
                continue;
            };
            top.next += 1;
            let want = cont.iter().all(|f| f.next == f.stmts.len());
            if !has_return(s) || !matches!(s, Stmt::Return(..) | Stmt::Block(..) | Stmt::If(..)) {
                // Also a loop or `switch` that may return: the flag says on which paths.
                last = self.stmt(s, want)?;
                match self.flags(&[RETURNED]) {
                    None => continue,
                    Some(B::Const(true)) => return Ok(()),
                    Some(returned) => {
                        let ((), rest) = self.sub(|me| {
                            me.clear(&[RETURNED]);
                            me.run(cont, last, end)
                        })?;
                        self.emit(Step::If(returned, Vec::new(), rest));
                        return Ok(());
                    }
                }
            }
            self.work(2, s.position())?;
            match s {
                Stmt::Return(e, _, pos) => {
                    let v = match e {
                        Some(e) => self.expr(e)?,
                        None => Val::Unit,
                    };
                    return self.ret(v, *pos);
                }
                Stmt::Block(b) => {
                    self.env.push();
                    cont.push(Frame {
                        stmts: refs(b.statements()),
                        next: 0,
                    });
                    last = Val::Unit;
                }
                Stmt::If(flow, _) => {
                    let c = self.cond(&flow.expr)?;
                    let arms = [refs(flow.body.statements()), refs(flow.branch.statements())];
                    let arm = |cont: &Vec<Frame<'a>>, k: usize| {
                        let mut cont = cont.clone();
                        cont.push(Frame {
                            stmts: arms[k].clone(),
                            next: 0,
                        });
                        cont
                    };
                    if let B::Const(k) = c {
                        cont = arm(&cont, usize::from(!k));
                        self.env.push();
                        last = Val::Unit;
                        continue;
                    }
                    let saved = self.env.clone();
                    let (then, other) = (arm(&cont, 0), arm(&cont, 1));
                    let ((), sa) = self.sub(|me| {
                        me.env.push();
                        me.run(then, Val::Unit, end)
                    })?;
                    self.env = saved.clone();
                    let ((), sb) = self.sub(|me| {
                        me.env.push();
                        me.run(other, Val::Unit, end)
                    })?;
                    self.env = saved;
                    self.emit(Step::If(c, sa, sb));
                    return Ok(());
                }
                other => {
                    return Err(refuse(
                        "an early `return` inside an expression",
                        other.position(),
                    ))
                }
            }
        }
    }

    /// The function returns `v` on this path.
    pub(super) fn ret(&mut self, v: Val, pos: Position) -> R<()> {
        let (shape, mut seen) = match &mut self.ret {
            Ret::Reward => return self.return_components(v, pos),
            Ret::Helper(shape, seen) => (shape.take(), *seen),
        };
        match &v {
            Val::I(_) => seen.int = true,
            Val::F(_) => seen.float = true,
            Val::Num(_) => (seen.int, seen.float) = (true, true),
            _ => {}
        }
        let shape = match shape {
            Some(s) => Some(s),
            None if v == Val::Never => None,
            // A number: int-or-float slots, in case another path returns the other.
            None if matches!(v, Val::I(_) | Val::F(_) | Val::Num(_)) => Some(self.dual_slots()),
            None => Some(self.shape_of(&v)),
        };
        self.ret = Ret::Helper(shape.clone(), seen);
        match shape {
            Some(shape) => self.write(&shape, v, "the returned value", pos),
            None => Ok(()),
        }
    }

    /// `reward` returns `v`: each key's value goes to its component's slot.
    fn return_components(&mut self, v: Val, pos: Position) -> R<()> {
        let map = match v {
            Val::Never => return Ok(()),
            Val::Map(m) => m,
            other => {
                return Err(refuse(
                    format!(
                        "`reward` returns {}, not a map of components",
                        other.type_name()
                    ),
                    pos,
                ))
            }
        };
        for (key, value) in map {
            let f = self.component(&key, value, pos)?;
            let slot = match self.outputs.get(&key) {
                Some(s) => *s,
                None => {
                    let s = self.slot_f();
                    self.outputs.insert(key, s);
                    s
                }
            };
            if let Some(f) = f {
                self.emit(Step::F(slot, f));
            }
        }
        Ok(())
    }

    /// An index known at compile time, Rhai's way (negative counts from the end);
    /// `None` when it is out of bounds.
    pub(super) fn const_index(&self, i: &Val, len: usize, pos: Position) -> R<Option<usize>> {
        let Val::I(I::Const(k)) = i else {
            return Err(refuse(
                format!("an index that is {} and not a constant", i.type_name()),
                pos,
            ));
        };
        let k = *k;
        Ok(if k < 0 {
            usize::try_from(k.unsigned_abs())
                .ok()
                .filter(|&a| a <= len && len > 0)
                .map(|a| len - a)
        } else {
            usize::try_from(k).ok().filter(|&k| k < len)
        })
    }

    /// Refuses a map Rhai would find too large.
    pub(super) fn check_map(
        &self,
        m: &std::collections::BTreeMap<String, Val>,
        pos: Position,
    ) -> R<()> {
        let max = self.bounds.max_map_len;
        if max > 0 && m.len() > max {
            return Err(refuse(format!("a map of more than {max} entries"), pos));
        }
        self.check_nested(m.values(), pos)
    }

    /// Refuses maps and arrays nested past Rhai's size limits (Rhai counts nested
    /// entries; here maps' and arrays' together, against the smaller limit).
    pub(super) fn check_nested<'v>(
        &self,
        items: impl Iterator<Item = &'v Val>,
        pos: Position,
    ) -> R<()> {
        let limits = [self.bounds.max_map_len, self.bounds.max_array_len];
        let max = limits.into_iter().filter(|&l| l > 0).min().unwrap_or(0);
        let mut count = 0;
        for v in items {
            count += 1 + v.nested(max);
            if max > 0 && count > max {
                return Err(refuse(
                    format!("maps and arrays nested past {max} entries"),
                    pos,
                ));
            }
        }
        Ok(())
    }
}

/// The control flags, bound as names no script can write: `continue` (per
/// iteration), `break` (per loop) and `return` (per function body).
const CONTINUED: &str = "$continue";
const BROKEN: &str = "$break";
const RETURNED: &str = "$return";

/// How far from zero the int cases of a `switch` are looked for.
const PROBE: i64 = 4096;

/// Rhai's hash of a `switch` value: a case matches when its constant hashes alike.
fn switch_hash(v: &Dynamic) -> u64 {
    let mut h = match rhai::config::hashing::get_hashing_seed() {
        Some([a, b, c, d]) if (a | b | c | d) != 0 => {
            ahash::RandomState::with_seeds(*a, *b, *c, *d).build_hasher()
        }
        _ => ahash::AHasher::default(),
    };
    v.hash(&mut h);
    h.finish()
}

/// The constant cases of a `switch` as ints, with their blocks, sorted by value;
/// `None` unless every case is an int within ±[`PROBE`].
///
/// The AST keeps only the hash of each case's constant (Rhai matches by it), so the
/// ints are recovered by hashing every candidate as Rhai does: an int whose hash is a
/// case's is exactly an int Rhai sends to that case.
fn int_cases(cases: &SwitchCasesCollection) -> Option<Vec<(i64, Vec<usize>)>> {
    // Range cases are entered too, by the hash of the range itself (they match a
    // scrutinee that is that range, never an int).
    let of_ranges: Vec<usize> = cases.ranges.iter().map(RangeCase::index).collect();
    let constants = cases
        .cases
        .values()
        .filter(|l| !l.blocks.iter().all(|b| of_ranges.contains(b)))
        .count();
    let mut found = Vec::new();
    if constants > 0 {
        for x in -PROBE..=PROBE {
            if let Some(list) = cases.cases.get(&switch_hash(&Dynamic::from_int(x))) {
                found.push((x, list.blocks.to_vec()));
            }
        }
    }
    (found.len() == constants).then_some(found)
}

/// The cases of a `switch` on the bool `b`: `b` for the `true` case, `!b` for the
/// `false` one, with their blocks; `None` unless those are all its constant cases.
fn bool_cases(cases: &SwitchCasesCollection, b: &B) -> Option<Vec<(B, Vec<usize>)>> {
    let of_ranges: Vec<usize> = cases.ranges.iter().map(RangeCase::index).collect();
    let constants = cases
        .cases
        .values()
        .filter(|l| !l.blocks.iter().all(|k| of_ranges.contains(k)))
        .count();
    let mut found = Vec::new();
    for value in [true, false] {
        if let Some(list) = cases.cases.get(&switch_hash(&Dynamic::from_bool(value))) {
            // Tested after the `true` case's test failed, `false` needs no test.
            let test = match (value, found.is_empty()) {
                (true, _) => b.clone(),
                (false, true) => fold::b_not(b.clone()),
                (false, false) => B::Const(true),
            };
            found.push((test, list.blocks.to_vec()));
        }
    }
    (found.len() == constants).then_some(found)
}

/// What a `switch` lowering carries from case to case.
struct Switch<'a> {
    /// The int scrutinee the ranges test (unused on a bool: no ranges).
    x: I,
    ranges: Vec<&'a RangeCase>,
    default: Option<usize>,
    exprs: &'a [BinaryExpr],
    want: bool,
    pos: Position,
}

/// The values of a constant range, or a refusal when it is too long to unroll.
/// The items of Rhai's `range(from, to, step)` (its `StepRange<i64>`, step not 0),
/// exactly: empty unless `from + step` moves towards `to` without overflowing; each
/// item is yielded only once the next (`item + step`) is computed without overflow,
/// and the range ends when that next value reaches or passes `to`. So near
/// `i64::MAX` it stops where `from + step` overflows, unlike `step_by`.
pub(crate) fn rhai_step_range(from: i64, to: i64, step: i64) -> impl Iterator<Item = i64> {
    let dir = match from.checked_add(step) {
        Some(n) if from < to && n > from => 1,
        Some(n) if from > to && n < from => -1,
        _ => 0,
    };
    let mut state = (dir != 0).then_some(from);
    std::iter::from_fn(move || {
        let v = state?;
        let next = v.checked_add(step);
        state = next.filter(|&n| if dir > 0 { n < to } else { n > to });
        next.map(|_| v)
    })
}

/// The items of a constant the optimiser folded from `range(a, b, step)` (Rhai's
/// `StepRange<i64>`, a type Rhai does not export): iterated by Rhai itself, so they
/// are Rhai's, at most `MAX_TRIPS + 1` of them (`bounded` refuses more).
fn folded_step_range(d: &rhai::Dynamic) -> Option<Vec<i64>> {
    if !d.type_name().contains("StepRange<i64>") {
        return None;
    }
    let engine = rhai::Engine::new();
    let mut scope = rhai::Scope::new();
    scope.push_dynamic("r", d.clone());
    let script =
        format!("let a = []; for x in r {{ if a.len() > {MAX_TRIPS} {{ break; }} a.push(x); }} a");
    let items: rhai::Array = engine.eval_with_scope(&mut scope, &script).ok()?;
    items.into_iter().map(|v| v.as_int().ok()).collect()
}

fn bounded(r: impl Iterator<Item = i64>, pos: Position) -> R<Vec<i64>> {
    let items: Vec<i64> = r.take(MAX_TRIPS + 1).collect();
    if items.len() > MAX_TRIPS {
        return Err(refuse(
            format!("a `for` loop of more than {MAX_TRIPS} iterations"),
            pos,
        ));
    }
    let _ = line_col(pos);
    Ok(items)
}
