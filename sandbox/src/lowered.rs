//! The lowered plan: the common subset of reward scripts, statically typed and
//! evaluated without Rhai's dynamic dispatch.
//!
//! Most generated rewards are "`let`s over `obs.<name>`, arithmetic, `if`/`else`,
//! maths functions, pure helpers, then a map literal". [`lower`] turns such a script
//! (from the same Rhai AST the interpreter runs) into typed trees — one per component —
//! in which every node's type (`float`, `int` or `bool`) is known in advance: registry
//! variables carry their types, literals theirs, and Rhai's operator rules decide the
//! rest (an `int` meeting a `float` becomes a `float`). Helpers are inlined.
//!
//! Semantics follow Rhai exactly: integer `+ - * / %`, negation and `abs` are checked
//! (overflow and division by zero are `arithmetic` errors, as in the interpreter),
//! floats are IEEE, float comparisons are Rhai's relative-epsilon ones (`float_cmp`),
//! `min`/`max` are Rhai's `if x >= y { x } else { y }`, `clamp` is the sandbox's
//! `x.max(lo).min(hi)`.
//!
//! Anything outside the subset — loops, assignments, strings, arrays, `print`, a
//! condition that is not a `bool`, branches of different types, an `int` passed to a
//! float-only function — is not an error: [`lower`] says why and the script runs in
//! the interpreter. The equivalence tests run both on the same frames.

use crate::analysis::{line_col, OBS};
use crate::error::{EvalError, EvalErrorKind};
use crate::registry::{Registry, VarType};
use crate::source_text::LineCol;
use rhai::{Expr, FnCallExpr, Stmt, AST};
use std::collections::HashMap;

/// A float function of one float.
type Unary = fn(f64) -> f64;

/// A float-valued node.
#[derive(Debug, Clone)]
pub(crate) enum F {
    Const(f64),
    Obs(usize),
    Local(usize),
    FromInt(Box<I>),
    Neg(Box<F>),
    Bin(FOp, Box<F>, Box<F>),
    /// A float function of one float, with its canonical name (`sqrt`, `ceil`, ...).
    Call1(&'static str, Unary, Box<F>),
    Min(Box<F>, Box<F>),
    Max(Box<F>, Box<F>),
    Clamp(Box<[F; 3]>),
    If(Box<B>, Box<F>, Box<F>),
    Block(Vec<Let>, Box<F>),
}

/// An int-valued node; positions are kept for arithmetic errors.
#[derive(Debug, Clone)]
pub(crate) enum I {
    Const(i64),
    Obs(usize),
    Local(usize),
    Neg(Box<I>, LineCol),
    Abs(Box<I>, LineCol),
    Bin(IOp, Box<I>, Box<I>, LineCol),
    Min(Box<I>, Box<I>),
    Max(Box<I>, Box<I>),
    Clamp(Box<[I; 3]>),
    If(Box<B>, Box<I>, Box<I>),
    Block(Vec<Let>, Box<I>),
}

/// A bool-valued node.
#[derive(Debug, Clone)]
pub(crate) enum B {
    Const(bool),
    Obs(usize),
    Local(usize),
    Not(Box<B>),
    And(Box<B>, Box<B>),
    Or(Box<B>, Box<B>),
    CmpF(Cmp, Box<F>, Box<F>),
    CmpI(Cmp, Box<I>, Box<I>),
    BoolEq(bool, Box<B>, Box<B>),
    If(Box<B>, Box<B>, Box<B>),
    Block(Vec<Let>, Box<B>),
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum FOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Pow,
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum IOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum Cmp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

/// A `let` binding into a typed slot.
#[derive(Debug, Clone)]
pub(crate) enum Let {
    F(usize, F),
    I(usize, I),
    B(usize, B),
}

/// A typed node of any type, or `obs` itself as a helper's argument.
#[derive(Debug, Clone)]
pub(crate) enum Node {
    F(F),
    I(I),
    B(B),
    Obs,
}

/// One component: its name, its float-or-int tree, and where it is written.
#[derive(Debug, Clone)]
pub(crate) struct Component {
    pub(crate) name: String,
    pub(crate) value: Node,
    pub(crate) pos: LineCol,
}

/// A reward in lowered form.
#[derive(Debug, Clone)]
pub(crate) struct Lowered {
    pub(crate) prefix: Vec<Let>,
    pub(crate) components: Vec<Component>,
    pub(crate) slots: Slots,
}

/// Slot counts per type (locals live in three flat arrays).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Slots {
    pub(crate) f: usize,
    pub(crate) i: usize,
    pub(crate) b: usize,
}

/// The most nodes a lowered program may have (inlining can multiply a script).
const MAX_NODES: usize = 20_000;

/// Why a script stays in the interpreter.
pub(crate) type Unsupported = String;

/// Helper functions by (name, arity): parameter names and the body compiled as
/// top-level statements.
pub(crate) type Helpers = HashMap<(String, usize), (Vec<String>, AST)>;

/// A variable in lexical scope.
#[derive(Debug, Clone, Copy)]
enum Binding {
    Obs,
    F(usize),
    I(usize),
    B(usize),
}

struct Lowerer<'a> {
    registry: &'a Registry,
    /// Helper bodies by (name, arity): parameter names and compiled top-level statements.
    helpers: &'a Helpers,
    scopes: Vec<Vec<(String, Binding)>>,
    slots: Slots,
    nodes: usize,
    depth: usize,
    max_depth: usize,
}

/// Lowers a reward whose body (as top-level statements) is `body`: `let`s then a map literal.
pub(crate) fn lower(
    body: &[Stmt],
    helpers: &Helpers,
    registry: &Registry,
    max_call_depth: usize,
) -> Result<Lowered, Unsupported> {
    let mut l = Lowerer::new(registry, helpers, max_call_depth);
    let (last, prefix) = body.split_last().ok_or("the body is empty")?;
    let prefix = l.lets(prefix)?;
    let Stmt::Expr(map) = last else {
        return Err("the body does not end in a map literal".into());
    };
    let Expr::Map(entries, _) = map.as_ref() else {
        return Err("the body does not end in a map literal".into());
    };
    let mut components = Vec::new();
    for (key, expr) in &entries.0 {
        let value = match l.expr(expr)? {
            Node::B(_) | Node::Obs => {
                return Err(format!("component `{}` is not a number", key.name))
            }
            n => n,
        };
        components.push(Component {
            name: key.name.to_string(),
            value,
            pos: line_col(expr.position()),
        });
    }
    Ok(Lowered {
        prefix,
        components,
        slots: l.slots,
    })
}

/// One value in lowered form: a registry `expr` (its statements are `let`s binding the
/// variables it reads, then the expression).
#[derive(Debug, Clone)]
pub(crate) struct LoweredValue {
    value: Node,
    slots: Slots,
}

/// Lowers "`let`s, then one expression" to a typed value.
pub(crate) fn lower_value(
    stmts: &[Stmt],
    registry: &Registry,
) -> Result<LoweredValue, Unsupported> {
    let helpers = Helpers::new();
    let mut l = Lowerer::new(registry, &helpers, 0);
    let value = l.block(stmts)?;
    if matches!(value, Node::Obs) {
        return Err("`obs` as a value".into());
    }
    Ok(LoweredValue {
        value,
        slots: l.slots,
    })
}

impl LoweredValue {
    /// Fresh locals sized for this value.
    pub(crate) fn locals(&self) -> Locals {
        self.slots.locals()
    }

    /// The value as a frame value (ints whole, bools 0 or 1).
    pub(crate) fn evaluate(&self, obs: &[f64], locals: &mut Locals) -> R<f64> {
        let mut cx = Cx { obs, l: locals };
        Ok(match &self.value {
            Node::F(f) => cx.f(f)?,
            Node::I(i) => cx.i(i)? as f64,
            Node::B(b) => f64::from(u8::from(cx.b(b)?)),
            Node::Obs => unreachable!("lower_value refuses obs"),
        })
    }
}

impl<'a> Lowerer<'a> {
    fn new(registry: &'a Registry, helpers: &'a Helpers, max_depth: usize) -> Self {
        Lowerer {
            registry,
            helpers,
            scopes: vec![vec![(OBS.to_string(), Binding::Obs)]],
            slots: Slots::default(),
            nodes: 0,
            depth: 0,
            max_depth,
        }
    }

    fn count(&mut self) -> Result<(), Unsupported> {
        self.nodes += 1;
        if self.nodes > MAX_NODES {
            return Err(format!(
                "more than {MAX_NODES} nodes after inlining helpers"
            ));
        }
        Ok(())
    }

    fn lookup(&self, name: &str) -> Option<Binding> {
        self.scopes
            .iter()
            .rev()
            .find_map(|s| s.iter().rev().find(|(n, _)| n == name).map(|(_, b)| *b))
    }

    fn bind(&mut self, name: &str, node: &Node) -> Result<(Binding, usize), Unsupported> {
        let (b, slot) = match node {
            Node::Obs => return Err("`obs` bound to a name".into()),
            Node::F(_) => {
                self.slots.f += 1;
                (Binding::F(self.slots.f - 1), self.slots.f - 1)
            }
            Node::I(_) => {
                self.slots.i += 1;
                (Binding::I(self.slots.i - 1), self.slots.i - 1)
            }
            Node::B(_) => {
                self.slots.b += 1;
                (Binding::B(self.slots.b - 1), self.slots.b - 1)
            }
        };
        self.scopes
            .last_mut()
            .expect("a scope")
            .push((name.to_string(), b));
        Ok((b, slot))
    }

    fn lets(&mut self, stmts: &[Stmt]) -> Result<Vec<Let>, Unsupported> {
        let mut out = Vec::new();
        for s in stmts {
            match s {
                Stmt::Var(x, ..) => {
                    let node = self.expr(&x.1)?;
                    let (_, slot) = self.bind(x.0.name.as_str(), &node)?;
                    out.push(as_let(slot, node)?);
                }
                Stmt::Noop(_) => {}
                other => {
                    return Err(format!(
                        "statement at line {} is not a `let`",
                        line_col(other.position()).line
                    ))
                }
            }
        }
        Ok(out)
    }

    /// A block: `let`s, then one expression; evaluated in its own scope.
    fn block(&mut self, stmts: &[Stmt]) -> Result<Node, Unsupported> {
        let (last, prefix) = stmts.split_last().ok_or("an empty block has no value")?;
        self.scopes.push(Vec::new());
        let result = (|| {
            let lets = self.lets(prefix)?;
            let value = match last {
                Stmt::Expr(e) => self.expr(e)?,
                Stmt::FnCall(call, pos) => self.call(call, line_col(*pos))?,
                Stmt::If(..) => self.stmt_if(last)?,
                _ => return Err("a block does not end in an expression".into()),
            };
            if lets.is_empty() {
                Ok(value)
            } else {
                with_lets(lets, value)
            }
        })();
        self.scopes.pop();
        result
    }

    fn stmt_if(&mut self, s: &Stmt) -> Result<Node, Unsupported> {
        let Stmt::If(flow, _) = s else {
            return Err("not an if".into());
        };
        let Node::B(cond) = self.expr(&flow.expr)? else {
            return Err("an `if` condition is not a bool".into());
        };
        if flow.branch.is_empty() {
            return Err("an `if` without `else` has no value".into());
        }
        let then = self.block(flow.body.statements())?;
        let other = self.block(flow.branch.statements())?;
        let c = Box::new(cond);
        Ok(match (then, other) {
            (Node::F(a), Node::F(b)) => Node::F(F::If(c, Box::new(a), Box::new(b))),
            (Node::I(a), Node::I(b)) => Node::I(I::If(c, Box::new(a), Box::new(b))),
            (Node::B(a), Node::B(b)) => Node::B(B::If(c, Box::new(a), Box::new(b))),
            _ => return Err("the branches of an `if` have different types".into()),
        })
    }

    fn expr(&mut self, e: &Expr) -> Result<Node, Unsupported> {
        self.count()?;
        Ok(match e {
            Expr::FloatConstant(f, _) => Node::F(F::Const(**f)),
            Expr::IntegerConstant(i, _) => Node::I(I::Const(*i)),
            Expr::BoolConstant(b, _) => Node::B(B::Const(*b)),
            Expr::Variable(v, ..) => match self.lookup(v.1.as_str()) {
                Some(Binding::F(s)) => Node::F(F::Local(s)),
                Some(Binding::I(s)) => Node::I(I::Local(s)),
                Some(Binding::B(s)) => Node::B(B::Local(s)),
                Some(Binding::Obs) => return Err("`obs` used as a value".into()),
                None => return Err(format!("unknown variable `{}`", v.1)),
            },
            Expr::Dot(x, ..) => {
                let (Expr::Variable(v, ..), Expr::Property(p, _)) = (&x.lhs, &x.rhs) else {
                    return Err("a `.` chain other than `obs.<name>`".into());
                };
                if !matches!(self.lookup(v.1.as_str()), Some(Binding::Obs)) {
                    return Err("a property of something other than `obs`".into());
                }
                let name = p.2.as_str();
                let index = self
                    .registry
                    .index_of(name)
                    .ok_or_else(|| format!("`obs.{name}` is not a registry variable"))?;
                match self.registry.get(index).ty {
                    VarType::Float => Node::F(F::Obs(index.0)),
                    VarType::Int => Node::I(I::Obs(index.0)),
                    VarType::Bool => Node::B(B::Obs(index.0)),
                }
            }
            Expr::And(x, _) | Expr::Or(x, _) => {
                let is_and = matches!(e, Expr::And(..));
                let mut acc: Option<B> = None;
                for item in x.iter() {
                    let Node::B(b) = self.expr(item)? else {
                        return Err("`&&` / `||` on a value that is not a bool".into());
                    };
                    acc = Some(match acc {
                        None => b,
                        Some(a) if is_and => B::And(Box::new(a), Box::new(b)),
                        Some(a) => B::Or(Box::new(a), Box::new(b)),
                    });
                }
                Node::B(acc.ok_or("an empty `&&` / `||`")?)
            }
            Expr::Stmt(block) => self.block(block.statements())?,
            Expr::FnCall(call, pos) => self.call(call, line_col(*pos))?,
            _ => {
                return Err(format!(
                    "an expression at line {} outside the lowered subset",
                    line_col(e.position()).line
                ))
            }
        })
    }

    fn call(&mut self, call: &FnCallExpr, pos: LineCol) -> Result<Node, Unsupported> {
        let name = call.name.as_str();
        let args: Vec<Node> = call
            .args
            .iter()
            .map(|a| self.expr_or_obs(a))
            .collect::<Result<_, _>>()?;
        if let Some(helper) = self.helpers.get(&(name.to_string(), args.len())) {
            return self.inline(name, helper, args);
        }
        use Node::{B as Nb, F as Nf, I as Ni};
        Ok(match (name, args.as_slice()) {
            ("-", [Nf(a)]) => Nf(F::Neg(Box::new(a.clone()))),
            ("-", [Ni(a)]) => Ni(I::Neg(Box::new(a.clone()), pos)),
            ("!", [Nb(a)]) => Nb(B::Not(Box::new(a.clone()))),
            ("+" | "-" | "*" | "/" | "%", [Ni(a), Ni(b)]) => {
                let op = match name {
                    "+" => IOp::Add,
                    "-" => IOp::Sub,
                    "*" => IOp::Mul,
                    "/" => IOp::Div,
                    _ => IOp::Rem,
                };
                Ni(I::Bin(op, Box::new(a.clone()), Box::new(b.clone()), pos))
            }
            ("+" | "-" | "*" | "/" | "%" | "**", [a, b]) if is_number(a) && is_number(b) => {
                let op = match name {
                    "+" => FOp::Add,
                    "-" => FOp::Sub,
                    "*" => FOp::Mul,
                    "/" => FOp::Div,
                    "%" => FOp::Rem,
                    _ => FOp::Pow,
                };
                if matches!(op, FOp::Pow) && !(matches!(a, Nf(_)) && matches!(b, Nf(_))) {
                    return Err("`**` on integers".into());
                }
                Nf(F::Bin(op, Box::new(as_f(a)), Box::new(as_f(b))))
            }
            ("==" | "!=" | "<" | "<=" | ">" | ">=", [a, b]) => {
                let cmp = match name {
                    "==" => Cmp::Eq,
                    "!=" => Cmp::Ne,
                    "<" => Cmp::Lt,
                    "<=" => Cmp::Le,
                    ">" => Cmp::Gt,
                    _ => Cmp::Ge,
                };
                match (a, b) {
                    (Ni(x), Ni(y)) => Nb(B::CmpI(cmp, Box::new(x.clone()), Box::new(y.clone()))),
                    (Nb(x), Nb(y)) if matches!(cmp, Cmp::Eq | Cmp::Ne) => Nb(B::BoolEq(
                        matches!(cmp, Cmp::Eq),
                        Box::new(x.clone()),
                        Box::new(y.clone()),
                    )),
                    (x, y) if is_number(x) && is_number(y) => {
                        Nb(B::CmpF(cmp, Box::new(as_f(x)), Box::new(as_f(y))))
                    }
                    _ => return Err(format!("`{name}` on a bool and a number")),
                }
            }
            ("abs", [Nf(a)]) => Nf(F::Call1("abs", f64::abs, Box::new(a.clone()))),
            ("abs", [Ni(a)]) => Ni(I::Abs(Box::new(a.clone()), pos)),
            ("min" | "max", [Ni(a), Ni(b)]) => {
                let (a, b) = (Box::new(a.clone()), Box::new(b.clone()));
                Ni(if name == "min" {
                    I::Min(a, b)
                } else {
                    I::Max(a, b)
                })
            }
            ("min" | "max", [a, b]) if is_number(a) && is_number(b) => {
                let (a, b) = (Box::new(as_f(a)), Box::new(as_f(b)));
                Nf(if name == "min" {
                    F::Min(a, b)
                } else {
                    F::Max(a, b)
                })
            }
            ("clamp", [Nf(x), Nf(lo), Nf(hi)]) => {
                Nf(F::Clamp(Box::new([x.clone(), lo.clone(), hi.clone()])))
            }
            ("clamp", [Ni(x), Ni(lo), Ni(hi)]) => {
                Ni(I::Clamp(Box::new([x.clone(), lo.clone(), hi.clone()])))
            }
            ("powf", [Nf(a), Nf(b)]) => {
                Nf(F::Bin(FOp::Pow, Box::new(a.clone()), Box::new(b.clone())))
            }
            (f, [Nf(a)]) => match unary_float(f) {
                Some((canonical, func)) => Nf(F::Call1(canonical, func, Box::new(a.clone()))),
                None => return Err(format!("function `{f}` outside the lowered subset")),
            },
            (f, _) => {
                return Err(format!(
                    "function `{f}` with these argument types is outside the lowered subset"
                ))
            }
        })
    }

    /// An argument: `obs` itself is allowed (it is passed to helpers).
    fn expr_or_obs(&mut self, e: &Expr) -> Result<Node, Unsupported> {
        if let Expr::Variable(v, ..) = e {
            if matches!(self.lookup(v.1.as_str()), Some(Binding::Obs)) {
                return Ok(Node::Obs);
            }
        }
        self.expr(e)
    }

    fn inline(
        &mut self,
        name: &str,
        helper: &(Vec<String>, AST),
        args: Vec<Node>,
    ) -> Result<Node, Unsupported> {
        if self.depth >= self.max_depth {
            return Err(format!("helpers nest deeper than {} calls", self.max_depth));
        }
        let (params, body) = helper;
        // A helper sees only its parameters, like a Rhai function.
        let saved = std::mem::take(&mut self.scopes);
        self.scopes.push(Vec::new());
        let mut lets = Vec::new();
        for (p, arg) in params.iter().zip(args) {
            if matches!(arg, Node::Obs) {
                self.scopes[0].push((p.clone(), Binding::Obs));
                continue;
            }
            let (_, slot) = self.bind(p, &arg)?;
            lets.push(as_let(slot, arg)?);
        }
        self.depth += 1;
        let result = self.block(body.statements());
        self.depth -= 1;
        self.scopes = saved;
        let value = result.map_err(|e| format!("in helper `{name}`: {e}"))?;
        with_lets(lets, value)
    }
}

/// A `let` of `node` into `slot`.
fn as_let(slot: usize, node: Node) -> Result<Let, Unsupported> {
    Ok(match node {
        Node::F(f) => Let::F(slot, f),
        Node::I(i) => Let::I(slot, i),
        Node::B(b) => Let::B(slot, b),
        Node::Obs => return Err("`obs` bound to a name".into()),
    })
}

/// `lets` evaluated before `value`.
fn with_lets(lets: Vec<Let>, value: Node) -> Result<Node, Unsupported> {
    Ok(match value {
        Node::F(f) => Node::F(F::Block(lets, Box::new(f))),
        Node::I(i) => Node::I(I::Block(lets, Box::new(i))),
        Node::B(b) => Node::B(B::Block(lets, Box::new(b))),
        Node::Obs => return Err("`obs` as a value".into()),
    })
}

fn is_number(n: &Node) -> bool {
    matches!(n, Node::F(_) | Node::I(_))
}

/// A number as a float node (Rhai converts the int side of a mixed operation).
fn as_f(n: &Node) -> F {
    match n {
        Node::F(f) => f.clone(),
        Node::I(i) => F::FromInt(Box::new(i.clone())),
        Node::B(_) | Node::Obs => unreachable!("checked by is_number"),
    }
}

/// Rhai's float-only maths functions (plus the sandbox's `ceil`), with their
/// canonical names (`ceiling` is `ceil`).
fn unary_float(name: &str) -> Option<(&'static str, Unary)> {
    Some(match name {
        "sqrt" => ("sqrt", f64::sqrt),
        "exp" => ("exp", f64::exp),
        "ln" => ("ln", f64::ln),
        "sin" => ("sin", f64::sin),
        "cos" => ("cos", f64::cos),
        "tan" => ("tan", f64::tan),
        "tanh" => ("tanh", f64::tanh),
        "floor" => ("floor", f64::floor),
        "ceiling" | "ceil" => ("ceil", f64::ceil),
        "round" => ("round", f64::round),
        _ => return None,
    })
}

impl Slots {
    fn locals(&self) -> Locals {
        Locals {
            f: vec![0.0; self.f],
            i: vec![0; self.i],
            b: vec![false; self.b],
        }
    }
}

/// The locals of one evaluation.
#[derive(Debug, Default)]
pub(crate) struct Locals {
    f: Vec<f64>,
    i: Vec<i64>,
    b: Vec<bool>,
}

type R<T> = Result<T, EvalError>;

fn overflow(pos: LineCol, what: &str) -> EvalError {
    EvalError::new(EvalErrorKind::Arithmetic, what.to_string()).at(pos)
}

impl Lowered {
    /// Fresh locals sized for this program.
    pub(crate) fn locals(&self) -> Locals {
        self.slots.locals()
    }

    /// Evaluates every component into `out`; returns the total.
    pub(crate) fn evaluate(&self, obs: &[f64], locals: &mut Locals, out: &mut [f64]) -> R<f64> {
        let mut cx = Cx { obs, l: locals };
        for l in &self.prefix {
            cx.bind(l)?;
        }
        let mut total = 0.0;
        for (k, c) in self.components.iter().enumerate() {
            let v = match &c.value {
                Node::F(f) => cx.f(f),
                Node::I(i) => cx.i(i).map(|i| i as f64),
                Node::B(_) | Node::Obs => unreachable!("lower refuses non-number components"),
            }
            .map_err(|e| e.in_component(c.name.as_str()))?;
            if !v.is_finite() {
                return Err(EvalError::new(
                    EvalErrorKind::NonFinite,
                    format!("component `{}` is {v}", c.name),
                )
                .in_component(c.name.as_str())
                .at(c.pos));
            }
            out[k] = v;
            total += v;
        }
        Ok(total)
    }
}

/// Rhai's float comparison (checked builds): relative to the larger magnitude, within
/// one `f64::EPSILON`; so `1e-308 > 0.0` is false in Rhai, and here.
fn float_cmp(c: Cmp, x: f64, y: f64) -> bool {
    let max = if x * y == 0.0 {
        1.0
    } else {
        x.abs().max(y.abs())
    };
    if max == 0.0 {
        return matches!(c, Cmp::Eq | Cmp::Ge | Cmp::Le);
    }
    let eps = f64::EPSILON;
    match c {
        Cmp::Eq => (x - y).abs() / max <= eps,
        Cmp::Ne => (x - y).abs() / max > eps,
        Cmp::Gt => (x - y) / max > eps,
        Cmp::Ge => (x - y) / max > -eps,
        Cmp::Lt => (y - x) / max > eps,
        Cmp::Le => (y - x) / max > -eps,
    }
}

struct Cx<'a> {
    obs: &'a [f64],
    l: &'a mut Locals,
}

impl Cx<'_> {
    fn bind(&mut self, l: &Let) -> R<()> {
        match l {
            Let::F(s, f) => self.l.f[*s] = self.f(f)?,
            Let::I(s, i) => self.l.i[*s] = self.i(i)?,
            Let::B(s, b) => self.l.b[*s] = self.b(b)?,
        }
        Ok(())
    }

    fn f(&mut self, n: &F) -> R<f64> {
        Ok(match n {
            F::Const(v) => *v,
            F::Obs(i) => self.obs[*i],
            F::Local(s) => self.l.f[*s],
            F::FromInt(i) => self.i(i)? as f64,
            F::Neg(a) => -self.f(a)?,
            F::Bin(op, a, b) => {
                let (x, y) = (self.f(a)?, self.f(b)?);
                match op {
                    FOp::Add => x + y,
                    FOp::Sub => x - y,
                    FOp::Mul => x * y,
                    FOp::Div => x / y,
                    FOp::Rem => x % y,
                    FOp::Pow => x.powf(y),
                }
            }
            F::Call1(_, func, a) => func(self.f(a)?),
            F::Min(a, b) => {
                let (x, y) = (self.f(a)?, self.f(b)?);
                if x <= y {
                    x
                } else {
                    y
                }
            }
            F::Max(a, b) => {
                let (x, y) = (self.f(a)?, self.f(b)?);
                if x >= y {
                    x
                } else {
                    y
                }
            }
            F::Clamp(args) => {
                let [x, lo, hi] = &**args;
                self.f(x)?.max(self.f(lo)?).min(self.f(hi)?)
            }
            F::If(c, a, b) => {
                if self.b(c)? {
                    self.f(a)?
                } else {
                    self.f(b)?
                }
            }
            F::Block(lets, v) => {
                for l in lets {
                    self.bind(l)?;
                }
                self.f(v)?
            }
        })
    }

    fn i(&mut self, n: &I) -> R<i64> {
        Ok(match n {
            I::Const(v) => *v,
            I::Obs(i) => self.obs[*i] as i64,
            I::Local(s) => self.l.i[*s],
            I::Neg(a, pos) => self
                .i(a)?
                .checked_neg()
                .ok_or_else(|| overflow(*pos, "integer overflow in negation"))?,
            I::Abs(a, pos) => self
                .i(a)?
                .checked_abs()
                .ok_or_else(|| overflow(*pos, "integer overflow in abs"))?,
            I::Bin(op, a, b, pos) => {
                let (x, y) = (self.i(a)?, self.i(b)?);
                let r = match op {
                    IOp::Add => x.checked_add(y),
                    IOp::Sub => x.checked_sub(y),
                    IOp::Mul => x.checked_mul(y),
                    IOp::Div if y == 0 => return Err(overflow(*pos, "integer division by zero")),
                    IOp::Rem if y == 0 => return Err(overflow(*pos, "integer modulo by zero")),
                    IOp::Div => x.checked_div(y),
                    IOp::Rem => x.checked_rem(y),
                };
                r.ok_or_else(|| overflow(*pos, "integer overflow"))?
            }
            I::Min(a, b) => {
                let (x, y) = (self.i(a)?, self.i(b)?);
                x.min(y)
            }
            I::Max(a, b) => {
                let (x, y) = (self.i(a)?, self.i(b)?);
                x.max(y)
            }
            I::Clamp(args) => {
                let [x, lo, hi] = &**args;
                self.i(x)?.max(self.i(lo)?).min(self.i(hi)?)
            }
            I::If(c, a, b) => {
                if self.b(c)? {
                    self.i(a)?
                } else {
                    self.i(b)?
                }
            }
            I::Block(lets, v) => {
                for l in lets {
                    self.bind(l)?;
                }
                self.i(v)?
            }
        })
    }

    fn b(&mut self, n: &B) -> R<bool> {
        Ok(match n {
            B::Const(v) => *v,
            B::Obs(i) => self.obs[*i] != 0.0,
            B::Local(s) => self.l.b[*s],
            B::Not(a) => !self.b(a)?,
            B::And(a, b) => self.b(a)? && self.b(b)?,
            B::Or(a, b) => self.b(a)? || self.b(b)?,
            B::CmpF(c, a, b) => float_cmp(*c, self.f(a)?, self.f(b)?),
            B::CmpI(c, a, b) => {
                let (x, y) = (self.i(a)?, self.i(b)?);
                match c {
                    Cmp::Eq => x == y,
                    Cmp::Ne => x != y,
                    Cmp::Lt => x < y,
                    Cmp::Le => x <= y,
                    Cmp::Gt => x > y,
                    Cmp::Ge => x >= y,
                }
            }
            B::BoolEq(eq, a, b) => (self.b(a)? == self.b(b)?) == *eq,
            B::If(c, a, b) => {
                if self.b(c)? {
                    self.b(a)?
                } else {
                    self.b(b)?
                }
            }
            B::Block(lets, v) => {
                for l in lets {
                    self.bind(l)?;
                }
                self.b(v)?
            }
        })
    }
}
