//! Lowering: from the Rhai AST the interpreter runs to the typed steps of
//! [`ir`](super::ir), or the reason a script stays in the interpreter.
//!
//! The lowerer executes the script symbolically. Every name is bound to a [`Val`]:
//! a constant, an observation, a slot, or a map or array of those. A `let` or an
//! assignment evaluates its expression into a fresh slot (static single assignment);
//! an `if` statement lowers both branches into their own step lists and merges the
//! variables they change into slots both write; loops over constant ranges and
//! arrays, and `while` / `loop` with a trip count known at compile time, are
//! unrolled; helpers are inlined with their arguments bound to their parameters; an
//! early `return` splits the rest of the function into the branch that continues.
//! `continue`, `break` and a `return` inside a loop or `switch` case set a control
//! flag (a bool bound under a name no script can write); what follows on the same
//! path runs under `if !flag`. Constants fold (with the evaluator's functions), so loop indices, array
//! indices and bounded recursion are resolved at compile time.
//!
//! The result gives the interpreter's answer on every frame, or lowering refuses:
//! faults happen in Rhai's evaluation order (operands before the operation, arguments
//! before the call), calls nested past Rhai's limit fail where Rhai fails, and the
//! work lowered is an upper bound on Rhai's operation count, so a program the
//! interpreter would stop for its budget, or its variable count, is never lowered.
//! Every refusal names the construct and its position.

mod call;
mod expr;
mod fold;
mod stmt;
mod value;

use super::ir::{Fault, Lowered, LoweredValue, Output, Slots, Step, Value, B, F, I};
use crate::analysis::{line_col, straight_line_body, OBS};
use crate::error::EvalErrorKind;
use crate::fn_bodies::function_body;
use crate::limits::Limits;
use crate::registry::Registry;
use crate::source_text::{escaped, LineCol};
use rhai::{Expr, Position, Stmt, AST};
use std::collections::{BTreeMap, HashMap};
use value::{Dual, Env, Val};

/// Why a script stays in the interpreter: the construct and its position.
pub(crate) type Unsupported = String;

type R<T> = Result<T, Unsupported>;

/// A refusal: `what` at `pos`.
fn refuse(what: impl std::fmt::Display, pos: Position) -> Unsupported {
    let at = line_col(pos);
    if at.is_known() {
        format!("{what} at {at}")
    } else {
        what.to_string()
    }
}

/// A script function: its parameters and the statements of its body (from the AST).
pub(crate) struct Helper<'a> {
    params: Vec<&'a str>,
    body: Vec<&'a Stmt>,
}

impl<'a> Helper<'a> {
    /// The statements of the body.
    pub(crate) fn body(&self) -> &[&'a Stmt] {
        &self.body
    }
}

/// Every script function of an AST by (name, arity), bodies from the same tree.
pub(crate) type Helpers<'a> = HashMap<(&'a str, usize), Helper<'a>>;

/// The script functions of `ast` (`reward` included).
pub(crate) fn helpers(ast: &AST) -> Helpers<'_> {
    ast.iter_fn_def()
        .filter_map(|f| {
            let arity = f.params.len();
            let body = function_body(ast, f.name.as_str(), arity)?;
            let params = f.params.iter().map(|p| p.as_str()).collect();
            Some(((f.name.as_str(), arity), Helper { params, body }))
        })
        .collect()
}

/// What the interpreter would refuse at run time, and the size lowering may reach.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    /// The interpreter's operation budget (0: none); lowered work must stay below it.
    max_operations: u64,
    max_call_depth: usize,
    max_variables: usize,
    max_array_len: usize,
    max_map_len: usize,
    max_string_len: usize,
}

/// The most work (about one unit per Rhai operation) a lowered program may hold,
/// whatever the budget: it bounds the size of the generated code.
const MAX_WORK: u64 = 60_000;
/// The most iterations one loop is unrolled to.
const MAX_TRIPS: usize = 1_024;

impl From<&Limits> for Bounds {
    fn from(l: &Limits) -> Self {
        Self {
            max_operations: l.max_operations,
            max_call_depth: l.max_call_depth,
            max_variables: l.max_variables,
            max_array_len: l.max_array_len,
            max_map_len: l.max_map_len,
            max_string_len: l.max_string_len,
        }
    }
}

/// Where the value of a function body goes.
enum Ret {
    /// `reward` in the call shape: a map of components.
    Reward,
    /// A helper: the slots its first returned value was given, once known (a number
    /// gets int-or-float slots: a later path may return the other type), and whether
    /// an int and a float were returned.
    Helper(Option<Val>, Returned),
}

/// The types of the numbers a helper returned so far.
#[derive(Debug, Clone, Copy, Default)]
struct Returned {
    int: bool,
    float: bool,
}

struct Lowerer<'a> {
    registry: &'a Registry,
    helpers: &'a Helpers<'a>,
    bounds: Bounds,
    env: Env,
    /// The step list being written, innermost last.
    lists: Vec<Vec<Step>>,
    slots: Slots,
    work: u64,
    /// Helpers inlined around the current point (0 in `reward`).
    depth: usize,
    /// Variables alive in the callers of the current helper.
    outer_vars: usize,
    ret: Ret,
    /// The components of a reward in the call shape, by name: their output slots.
    outputs: BTreeMap<String, usize>,
    /// The innermost inlined helper, for refusals.
    helper: Option<&'a str>,
    /// Expressions being lowered around the current point, in the current function
    /// (`continue`, `break` and flagged `return`s only at statement level).
    in_expr: usize,
    /// For each loop around the current point in the current function, `in_expr`
    /// at the loop.
    loops: Vec<usize>,
    /// For each chain being lowered, innermost last: its arguments, evaluated before
    /// its base as in Rhai, in the order its links take them.
    pending: Vec<std::collections::VecDeque<Val>>,
}

/// Lowers the reward of `ast` (which defines `fn reward(obs)`).
pub(crate) fn lower(
    helpers: &Helpers<'_>,
    registry: &Registry,
    limits: &Limits,
) -> Result<Lowered, Unsupported> {
    let reward = helpers
        .get(&("reward", 1))
        .ok_or("the script defines no `fn reward(obs)`")?;
    let mut l = Lowerer::new(registry, helpers, limits);
    l.env = Env::function(vec![(OBS.to_string(), Val::Obs)], None);
    let body = &reward.body;
    if straight_line_body(body) {
        l.straight(body)
    } else {
        l.returned(body)
    }
}

/// Lowers "statements, then one expression" (a registry `expr`) to a typed value.
pub(crate) fn lower_value(
    stmts: &[Stmt],
    registry: &Registry,
) -> Result<LoweredValue, Unsupported> {
    let helpers = Helpers::new();
    let mut l = Lowerer::new(registry, &helpers, &Limits::default());
    l.env = Env::function(vec![(OBS.to_string(), Val::Obs)], None);
    let stmts: Vec<&Stmt> = stmts.iter().collect();
    let v = l.block(&stmts, true)?;
    let value = match v {
        Val::F(f) => Value::F(f),
        Val::I(i) => Value::I(i),
        Val::B(b) => Value::B(b),
        other => return Err(format!("the expression is {}", other.type_name())),
    };
    Ok(LoweredValue {
        steps: l.lists.pop().unwrap_or_default(),
        value,
        slots: l.slots,
    })
}

impl<'a> Lowerer<'a> {
    fn new(registry: &'a Registry, helpers: &'a Helpers<'a>, limits: &Limits) -> Self {
        Self {
            registry,
            helpers,
            bounds: Bounds::from(limits),
            env: Env::default(),
            lists: vec![Vec::new()],
            slots: Slots::default(),
            work: 0,
            depth: 0,
            outer_vars: 0,
            ret: Ret::Reward,
            outputs: BTreeMap::new(),
            helper: None,
            in_expr: 0,
            loops: Vec::new(),
            pending: Vec::new(),
        }
    }

    /// The straight shape: statements, then the map literal whose entries are the
    /// components, each evaluated and checked in turn (the interpreter's straight-line
    /// plan).
    fn straight(mut self, body: &[&'a Stmt]) -> R<Lowered> {
        let (last, prefix) = body.split_last().ok_or("the body is empty")?;
        let Stmt::Expr(map) = last else {
            return Err("the body does not end in a map literal".into());
        };
        let Expr::Map(entries, _) = map.as_ref() else {
            return Err("the body does not end in a map literal".into());
        };
        // The body's own block, inside the function's scope.
        self.env.push();
        for s in prefix {
            self.stmt(s, false)?;
        }
        let mut outputs = Vec::new();
        for (k, (key, e)) in entries.0.iter().enumerate() {
            self.emit(Step::Enter(Some(k)));
            let v = self.expr(e)?;
            let value = self.component(key.name.as_str(), v, e.position())?;
            let slot = self.slot_f();
            if let Some(value) = value {
                self.emit(Step::F(slot, value));
            }
            self.emit(Step::Check(k));
            outputs.push(Output {
                name: key.name.to_string(),
                slot,
                pos: line_col(e.position()),
            });
        }
        self.emit(Step::Enter(None));
        self.finish(outputs)
    }

    /// Any other shape: the body runs like a call of `reward`, every path ends by
    /// returning a map, and the components are checked afterwards in Rhai's map
    /// (sorted) order (the interpreter's call plan).
    fn returned(mut self, body: &[&'a Stmt]) -> R<Lowered> {
        let pos = body
            .first()
            .map_or(LineCol::default(), |s| line_col(s.position()));
        self.ret = Ret::Reward;
        self.body(body)?;
        let outputs: Vec<Output> = std::mem::take(&mut self.outputs)
            .into_iter()
            .map(|(name, slot)| Output { name, slot, pos })
            .collect();
        for k in 0..outputs.len() {
            self.emit(Step::Check(k));
        }
        self.finish(outputs)
    }

    fn finish(mut self, outputs: Vec<Output>) -> R<Lowered> {
        if outputs.len() > self.bounds.max_map_len && self.bounds.max_map_len > 0 {
            return Err(format!(
                "{} components; a map holds at most {}",
                outputs.len(),
                self.bounds.max_map_len
            ));
        }
        Ok(Lowered {
            steps: self.lists.pop().unwrap_or_default(),
            outputs,
            slots: self.slots,
        })
    }

    /// A component's value as a float tree (`None` on a path that already failed).
    fn component(&self, name: &str, v: Val, pos: Position) -> R<Option<F>> {
        match v {
            Val::Never => Ok(None),
            v => v.as_f().map(Some).ok_or_else(|| {
                refuse(
                    format!(
                        "component `{}` is {}, not a number",
                        escaped(name),
                        v.type_name()
                    ),
                    pos,
                )
            }),
        }
    }

    /// Records `units` of work: about one Rhai operation each, summed over every path.
    fn work(&mut self, units: u64, pos: Position) -> R<()> {
        self.work += units;
        let ops = self.bounds.max_operations;
        if ops > 0 && self.work * 2 > ops {
            return Err(refuse(
                format!("the script may run more than half its budget of {ops} operations (lowered up to here)"),
                pos,
            ));
        }
        if self.work > MAX_WORK {
            return Err(refuse(
                format!("more than {MAX_WORK} operations after unrolling loops and inlining helpers (up to here)"),
                pos,
            ));
        }
        Ok(())
    }

    /// Checks that Rhai would not run out of variables at a new binding.
    fn check_variables(&self, pos: Position) -> R<()> {
        let alive = self.outer_vars + self.env.len();
        if alive + 2 >= self.bounds.max_variables {
            return Err(refuse(
                format!(
                    "about {alive} variables alive at once; Rhai allows {}",
                    self.bounds.max_variables
                ),
                pos,
            ));
        }
        Ok(())
    }

    fn emit(&mut self, s: Step) {
        if let Some(list) = self.lists.last_mut() {
            list.push(s);
        }
    }

    /// The step list being written.
    fn current(&mut self) -> &mut Vec<Step> {
        if self.lists.is_empty() {
            self.lists.push(Vec::new());
        }
        let last = self.lists.len() - 1;
        &mut self.lists[last]
    }

    /// Runs `f` with a fresh step list, returned with its result.
    fn sub<T>(&mut self, f: impl FnOnce(&mut Self) -> R<T>) -> R<(T, Vec<Step>)> {
        self.lists.push(Vec::new());
        let result = f(self);
        let steps = self.lists.pop().unwrap_or_default();
        result.map(|v| (v, steps))
    }

    /// Runs `f` appending to `steps` (a branch's list, after the branch was lowered).
    fn within<T>(&mut self, steps: &mut Vec<Step>, f: impl FnOnce(&mut Self) -> R<T>) -> R<T> {
        self.lists.push(std::mem::take(steps));
        let result = f(self);
        *steps = self.lists.pop().unwrap_or_default();
        result
    }

    fn slot_f(&mut self) -> usize {
        self.slots.f += 1;
        self.slots.f - 1
    }

    fn slot_i(&mut self) -> usize {
        self.slots.i += 1;
        self.slots.i - 1
    }

    fn slot_b(&mut self) -> usize {
        self.slots.b += 1;
        self.slots.b - 1
    }

    /// The value with every tree evaluated into a slot now (so it can be read later,
    /// or twice, with the same answer and no second fault).
    fn simple(&mut self, v: Val) -> Val {
        match v {
            v if v.is_simple() => v,
            Val::F(f) => {
                let s = self.slot_f();
                self.emit(Step::F(s, f));
                Val::F(F::Local(s))
            }
            Val::I(i) => {
                let s = self.slot_i();
                self.emit(Step::I(s, i));
                Val::I(I::Local(s))
            }
            Val::B(b) => {
                let s = self.slot_b();
                self.emit(Step::B(s, b));
                Val::B(B::Local(s))
            }
            Val::Num(d) => {
                let d = *d;
                let parts = (
                    self.simple(Val::B(d.is_float)),
                    self.simple(Val::I(d.i)),
                    self.simple(Val::F(d.f)),
                );
                let (Val::B(is_float), Val::I(i), Val::F(f)) = parts else {
                    unreachable!("simple keeps the type")
                };
                Val::Num(Box::new(Dual { is_float, i, f }))
            }
            Val::Map(m) => Val::Map(m.into_iter().map(|(k, v)| (k, self.simple(v))).collect()),
            Val::Array(a) => Val::Array(a.into_iter().map(|v| self.simple(v)).collect()),
            v => v,
        }
    }

    /// Fresh slots shaped like `v` (for a value several paths write).
    fn shape_of(&mut self, v: &Val) -> Val {
        match v {
            Val::F(_) => Val::F(F::Local(self.slot_f())),
            Val::I(_) => Val::I(I::Local(self.slot_i())),
            Val::B(_) => Val::B(B::Local(self.slot_b())),
            Val::Num(_) => self.dual_slots(),
            Val::Map(m) => Val::Map(
                m.iter()
                    .map(|(k, v)| (k.clone(), self.shape_of(v)))
                    .collect(),
            ),
            Val::Array(a) => Val::Array(a.iter().map(|v| self.shape_of(v)).collect()),
            other => other.clone(),
        }
    }

    /// Fresh slots for an int-or-float value.
    fn dual_slots(&mut self) -> Val {
        Val::Num(Box::new(Dual {
            is_float: B::Local(self.slot_b()),
            i: I::Local(self.slot_i()),
            f: F::Local(self.slot_f()),
        }))
    }

    /// Writes a number into the slots of an int-or-float value: which it is, the
    /// int (on an int path) and the float (the int as `f64` on an int path).
    fn write_dual(&mut self, d: &Dual, v: Val) {
        let (B::Local(t), I::Local(si), F::Local(sf)) = (&d.is_float, &d.i, &d.f) else {
            return;
        };
        let (t, si, sf) = (*t, *si, *sf);
        match v {
            Val::I(x) => {
                self.emit(Step::I(si, x));
                self.emit(Step::F(sf, F::FromInt(Box::new(I::Local(si)))));
                self.emit(Step::B(t, B::Const(false)));
            }
            Val::F(x) => {
                self.emit(Step::F(sf, x));
                self.emit(Step::B(t, B::Const(true)));
            }
            Val::Num(x) => {
                self.emit(Step::I(si, x.i));
                self.emit(Step::F(sf, x.f));
                self.emit(Step::B(t, x.is_float));
            }
            _ => {}
        }
    }

    /// Writes `v` into the slots of `shape` (same types, keys and lengths).
    fn write(&mut self, shape: &Val, v: Val, what: &str, pos: Position) -> R<()> {
        let mismatch = |v: &Val| {
            refuse(
                format!(
                    "{what} has different types on two paths: {} and {}",
                    shape.type_name(),
                    v.type_name()
                ),
                pos,
            )
        };
        match (shape, v) {
            (_, Val::Never) => {}
            (Val::F(F::Local(s)), Val::F(f)) => self.emit(Step::F(*s, f)),
            (Val::I(I::Local(s)), Val::I(i)) => self.emit(Step::I(*s, i)),
            (Val::B(B::Local(s)), Val::B(b)) => self.emit(Step::B(*s, b)),
            (Val::Num(d), v @ (Val::F(_) | Val::I(_) | Val::Num(_))) => self.write_dual(d, v),
            (Val::Map(a), Val::Map(b)) if a.len() == b.len() && a.keys().eq(b.keys()) => {
                for ((_, sa), (_, vb)) in a.iter().zip(b) {
                    self.write(sa, vb, what, pos)?;
                }
            }
            (Val::Array(a), Val::Array(b)) if a.len() == b.len() => {
                for (sa, vb) in a.iter().zip(b) {
                    self.write(sa, vb, what, pos)?;
                }
            }
            (Val::Unit, Val::Unit) | (Val::Obs, Val::Obs) => {}
            (Val::FnPtr(a), Val::FnPtr(b)) if *a == b => {}
            (_, v) => return Err(mismatch(&v)),
        }
        Ok(())
    }

    /// The value after two branches that left `a` and `b` (simple values): itself if
    /// they agree, else slots both branches write.
    fn merge(
        &mut self,
        a: Val,
        b: Val,
        steps: (&mut Vec<Step>, &mut Vec<Step>),
        what: &str,
        pos: Position,
    ) -> R<Val> {
        match (&a, &b) {
            _ if a.same(&b) => Ok(a),
            (Val::Never, _) => Ok(b),
            (_, Val::Never) => Ok(a),
            (Val::Map(x), Val::Map(y)) if x.len() == y.len() && x.keys().eq(y.keys()) => {
                let (Val::Map(x), Val::Map(y)) = (a, b) else {
                    unreachable!("matched above")
                };
                let mut out = BTreeMap::new();
                let (sa, sb) = steps;
                for ((k, va), (_, vb)) in x.into_iter().zip(y) {
                    let v = self.merge(va, vb, (&mut *sa, &mut *sb), what, pos)?;
                    out.insert(k, v);
                }
                Ok(Val::Map(out))
            }
            (Val::Array(x), Val::Array(y)) if x.len() == y.len() => {
                let (Val::Array(x), Val::Array(y)) = (a, b) else {
                    unreachable!("matched above")
                };
                let (sa, sb) = steps;
                let mut out = Vec::new();
                for (va, vb) in x.into_iter().zip(y) {
                    out.push(self.merge(va, vb, (&mut *sa, &mut *sb), what, pos)?);
                }
                Ok(Val::Array(out))
            }
            (Val::F(_), Val::F(_)) | (Val::I(_), Val::I(_)) | (Val::B(_), Val::B(_)) => {
                let shape = self.shape_of(&a);
                let (sa, sb) = steps;
                self.within(sa, |me| me.write(&shape, a, what, pos))?;
                self.within(sb, |me| me.write(&shape, b, what, pos))?;
                Ok(shape)
            }
            // An int on one path and a float on the other (`if c { 10 } else { 0.0 }`):
            // a float slot both write, read only where Rhai converts the int anyway.
            (Val::F(_) | Val::I(_) | Val::Num(_), Val::F(_) | Val::I(_) | Val::Num(_)) => {
                let shape = self.dual_slots();
                let (sa, sb) = steps;
                self.within(sa, |me| me.write(&shape, a, what, pos))?;
                self.within(sb, |me| me.write(&shape, b, what, pos))?;
                Ok(shape)
            }
            (Val::Array(x), Val::Array(y)) => Err(refuse(
                format!(
                    "{what} is an array of {} elements on one branch and {} on the other (only arrays of one length on every path are lowered)",
                    x.len(),
                    y.len()
                ),
                pos,
            )),
            (Val::Map(_), Val::Map(_)) => Err(refuse(
                format!("{what} is a map whose keys differ on the two branches"),
                pos,
            )),
            _ => Err(refuse(
                format!(
                    "{what} has different types on the two branches: {} and {}",
                    a.type_name(),
                    b.type_name()
                ),
                pos,
            )),
        }
    }

    /// Lowers `if c { then } else { other }`: both branches in their own step lists
    /// and scopes, the variables they change merged, and the value merged when `want`.
    fn branch(
        &mut self,
        c: B,
        want: bool,
        pos: Position,
        then: impl FnOnce(&mut Self) -> R<Val>,
        other: impl FnOnce(&mut Self) -> R<Val>,
    ) -> R<Val> {
        if let B::Const(k) = c {
            return if k { then(self) } else { other(self) };
        }
        let saved = self.env.clone();
        let (va, mut sa) = self.sub(then)?;
        let env_a = std::mem::replace(&mut self.env, saved);
        let (vb, mut sb) = self.sub(other)?;
        let env_b = std::mem::replace(&mut self.env, env_a);
        let (fails_a, fails_b) = (fails(&sa), fails(&sb));
        if fails_a {
            self.env = env_b;
        } else if !fails_b {
            self.env = self.merge_envs(env_b, (&mut sa, &mut sb), pos)?;
        }
        // An `if` expression of two pure trees, changing nothing: one tree.
        if want && sa.is_empty() && sb.is_empty() {
            if let Some(v) = pure_if(&c, &va, &vb) {
                return Ok(v);
            }
        }
        let v = if !want {
            Val::Unit
        } else {
            let va = self.within(&mut sa, |me| Ok(me.simple(va)))?;
            let vb = self.within(&mut sb, |me| Ok(me.simple(vb)))?;
            match (fails_a, fails_b) {
                (true, true) => Val::Never,
                (true, false) => vb,
                (false, true) => va,
                (false, false) => {
                    self.merge(va, vb, (&mut sa, &mut sb), "the value of an `if`", pos)?
                }
            }
        };
        self.emit(Step::If(c, sa, sb));
        Ok(v)
    }

    /// The current scopes (left by the first branch) merged with `other` (left by the
    /// second): a variable either changed becomes a slot both write.
    fn merge_envs(
        &mut self,
        mut other: Env,
        (sa, sb): (&mut Vec<Step>, &mut Vec<Step>),
        pos: Position,
    ) -> R<Env> {
        let mut merged = self.env.clone();
        let theirs: Vec<Val> = other.values_mut().map(|v| v.clone()).collect();
        let ours: Vec<Val> = merged.values_mut().map(|v| v.clone()).collect();
        let mut out = Vec::with_capacity(ours.len());
        for (a, b) in ours.into_iter().zip(theirs) {
            out.push(self.merge(a, b, (&mut *sa, &mut *sb), "a variable", pos)?);
        }
        for (slot, v) in merged.values_mut().zip(out) {
            *slot = v;
        }
        Ok(merged)
    }

    /// A fault on this path: the step, and the value the path has (none).
    fn fail(&mut self, kind: EvalErrorKind, message: impl Into<String>, pos: Position) -> Val {
        self.emit(Step::Fail(Fault {
            kind,
            message: message.into(),
            pos: line_col(pos),
        }));
        Val::Never
    }
}

/// Whether a branch's steps always fail (they end in a fault).
fn fails(steps: &[Step]) -> bool {
    matches!(steps.last(), Some(Step::Fail(_)))
}

/// `if c { a } else { b }` as one tree, when both are trees of one type.
fn pure_if(c: &B, a: &Val, b: &Val) -> Option<Val> {
    let c = Box::new(c.clone());
    Some(match (a, b) {
        (Val::F(x), Val::F(y)) => Val::F(F::If(c, Box::new(x.clone()), Box::new(y.clone()))),
        (Val::I(x), Val::I(y)) => Val::I(I::If(c, Box::new(x.clone()), Box::new(y.clone()))),
        (Val::B(x), Val::B(y)) => Val::B(B::If(c, Box::new(x.clone()), Box::new(y.clone()))),
        _ => return None,
    })
}
