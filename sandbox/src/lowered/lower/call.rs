//! Calls: operators (Rhai's built-in fast paths), functions of Rhai's packages and
//! the sandbox's own, and script helpers, inlined.

use super::value::{Env, Val};
use super::{fold, refuse, Helper, Lowerer, Ret, R};
use crate::analysis::line_col;
use crate::error::EvalErrorKind;
use crate::lowered::ir::{Cmp, FOp, FTest, IOp, ITest, Unary, B, F, I};
use rhai::{Expr, FnCallExpr, Position};

impl<'a> Lowerer<'a> {
    /// A call expression: an operator, a helper (script functions come first), or a
    /// native function.
    pub(super) fn call(&mut self, call: &'a FnCallExpr, pos: Position) -> R<Val> {
        let name = call.name.as_str();
        let helper = self.helpers.contains_key(&(name, call.args.len()));
        if matches!(name, "print" | "debug") && !helper {
            return self.print(name, &call.args, pos);
        }
        if let ("Fn", [Expr::StringConstant(f, _)], false) = (name, &call.args[..], helper) {
            if is_identifier(f) {
                return Ok(Val::FnPtr(f.to_string()));
            }
        }
        let args: Vec<&Expr> = call.args.iter().collect();
        let vals = self.operands(&args)?;
        if call.op_token.is_some() {
            return self.operator(name, vals, pos);
        }
        if let Some(helper) = self.helpers.get(&(name, vals.len())) {
            return self.inline(name, helper, vals, None, pos);
        }
        if let (Some(Val::FnPtr(f)), "call") = (vals.first(), name) {
            let f = f.clone();
            return self.call_pointer(&f, vals[1..].to_vec(), pos);
        }
        if matches!(name, "Fn" | "curry" | "call") || name.starts_with("anon$") {
            return Err(refuse("a function pointer or closure", pos));
        }
        self.native(name, vals, pos, false)
    }

    /// An operator as Rhai's built-ins compute it: checked int arithmetic, float
    /// arithmetic with the int side converted, relative-epsilon float comparisons.
    pub(super) fn operator(&mut self, name: &str, args: Vec<Val>, pos: Position) -> R<Val> {
        let at = line_col(pos);
        if args.contains(&Val::Never) {
            return Ok(Val::Never);
        }
        const OPS: [&str; 12] = [
            "+", "-", "*", "/", "%", "**", "==", "!=", "<", "<=", ">", ">=",
        ];
        if OPS.contains(&name) {
            if let Some(v) = self.by_type(name, &args, None, pos) {
                return v;
            }
        }
        let args = beside_float(name, args, &OPS, pos)?;
        if let ("+", [Val::Map(_), Val::Map(_)]) = (name, args.as_slice()) {
            return self.map_merge(args, pos);
        }
        let cmp = match name {
            "==" => Some(Cmp::Eq),
            "!=" => Some(Cmp::Ne),
            "<" => Some(Cmp::Lt),
            "<=" => Some(Cmp::Le),
            ">" => Some(Cmp::Gt),
            ">=" => Some(Cmp::Ge),
            _ => None,
        };
        let int_op = match name {
            "+" => Some(IOp::Add),
            "-" => Some(IOp::Sub),
            "*" => Some(IOp::Mul),
            "/" => Some(IOp::Div),
            "%" => Some(IOp::Rem),
            "**" => Some(IOp::Pow),
            _ => None,
        };
        let float_op = match name {
            "+" => Some(FOp::Add),
            "-" => Some(FOp::Sub),
            "*" => Some(FOp::Mul),
            "/" => Some(FOp::Div),
            "%" => Some(FOp::Rem),
            "**" => Some(FOp::Pow),
            _ => None,
        };
        Ok(match (name, args.as_slice()) {
            ("-", [Val::F(a)]) => Val::F(fold::f_neg(a.clone())),
            ("-", [Val::I(a)]) => Val::I(fold::i_neg(a.clone(), at)),
            ("+", [a]) if a.is_number() => a.clone(),
            ("!", [Val::B(a)]) => Val::B(fold::b_not(a.clone())),
            (_, [Val::I(a), Val::I(b)]) if int_op.is_some() => Val::I(fold::i_bin(
                int_op.unwrap_or(IOp::Add),
                a.clone(),
                b.clone(),
                at,
            )),
            (_, [a, b]) if float_op.is_some() && a.is_number() && b.is_number() => {
                let (x, y) = (
                    a.as_f().unwrap_or(F::Const(0.0)),
                    b.as_f().unwrap_or(F::Const(0.0)),
                );
                Val::F(fold::f_bin(float_op.unwrap_or(FOp::Add), x, y))
            }
            (_, [Val::I(a), Val::I(b)]) if cmp.is_some() => {
                Val::B(fold::cmp_i(cmp.unwrap_or(Cmp::Eq), a.clone(), b.clone()))
            }
            (_, [Val::B(a), Val::B(b)]) if cmp.is_some() => {
                Val::B(fold::cmp_b(cmp.unwrap_or(Cmp::Eq), a.clone(), b.clone()))
            }
            (_, [a, b]) if cmp.is_some() && a.is_number() && b.is_number() => {
                let (x, y) = (
                    a.as_f().unwrap_or(F::Const(0.0)),
                    b.as_f().unwrap_or(F::Const(0.0)),
                );
                Val::B(fold::cmp_f(cmp.unwrap_or(Cmp::Eq), x, y))
            }
            // `&`, `|`, `^` on bools evaluate both sides.
            ("&" | "|" | "^", [Val::B(_), Val::B(_)]) => {
                let mut args = args;
                let b = match self.simple(args.pop().unwrap_or(Val::Unit)) {
                    Val::B(b) => b,
                    _ => B::Const(false),
                };
                let a = match self.simple(args.pop().unwrap_or(Val::Unit)) {
                    Val::B(a) => a,
                    _ => B::Const(false),
                };
                Val::B(match name {
                    "&" => fold::b_and(a, b),
                    "|" => fold::b_or(a, b),
                    _ => fold::cmp_b(Cmp::Ne, a, b),
                })
            }
            _ => {
                return Err(refuse(
                    format!(
                        "operator `{name}` on {}, outside the lowered subset",
                        types(&args)
                    ),
                    pos,
                ))
            }
        })
    }

    /// `print(x)` / `debug(x)` without a helper of that name. The interpreter appends
    /// the text to the script's bounded log, which only `RewardProgram::log` reads
    /// (nothing on the training path), so the lowered forms drop it; what the
    /// argument computes is still evaluated, in Rhai's order, for its faults, and the
    /// text it may build must stay within Rhai's string limit (else refused).
    fn print(&mut self, name: &str, args: &'a [Expr], pos: Position) -> R<Val> {
        let redefined = ["to_string", "to_debug", "print", "debug"];
        if self.helpers.keys().any(|(n, _)| redefined.contains(n)) {
            return Err(refuse(
                format!(
                    "`{name}` in a script that defines `to_string`, `to_debug`, `print` or `debug`"
                ),
                pos,
            ));
        }
        let [arg] = args else {
            return Err(refuse(format!("`{name}` of {} arguments", args.len()), pos));
        };
        let len = self.printed(arg)?;
        let max = self.bounds.max_string_len;
        if max > 0 && len > max {
            return Err(refuse(
                format!("a `{name}` whose text may exceed Rhai's {max}-byte string limit"),
                pos,
            ));
        }
        Ok(Val::Unit)
    }

    /// The most bytes the text of `e` may take in a `print`: string constants,
    /// interpolations, `+` with a string side and `to_string` are walked, every other
    /// operand is evaluated (a number, bool or `()`: at most [`PRINTED_VALUE`] bytes).
    fn printed(&mut self, e: &'a Expr) -> R<usize> {
        self.work(6, e.position())?;
        match e {
            Expr::StringConstant(s, _) => Ok(s.len()),
            Expr::InterpolatedString(parts, _) => {
                let mut len = 0;
                for p in parts.iter() {
                    len += self.printed(p)?;
                }
                Ok(len)
            }
            Expr::FnCall(call, _)
                if call.op_token.is_some()
                    && call.name == "+"
                    && call.args.len() == 2
                    && call.args.iter().any(is_text) =>
            {
                Ok(self.printed(&call.args[0])? + self.printed(&call.args[1])?)
            }
            Expr::FnCall(call, _)
                if matches!(call.name.as_str(), "to_string" | "to_debug")
                    && call.args.len() == 1 =>
            {
                self.printed(&call.args[0])
            }
            Expr::Dot(x, _, _) if is_to_string(&x.rhs) => self.printed(&x.lhs),
            other => {
                let v = self.expr(other)?;
                match self.simple(v) {
                    Val::F(_) | Val::I(_) | Val::B(_) | Val::Num(_) | Val::Unit | Val::Never => {
                        Ok(PRINTED_VALUE)
                    }
                    v => Err(refuse(
                        format!("printing {}", v.type_name()),
                        other.position(),
                    )),
                }
            }
        }
    }

    /// `f.call(args)` / `call(f, args)` of a pointer to `name` without curried
    /// arguments: the script function of that name and arity (inlined), else the
    /// native one, as Rhai resolves it (no `this`).
    pub(super) fn call_pointer(&mut self, name: &str, args: Vec<Val>, pos: Position) -> R<Val> {
        let helpers = self.helpers;
        let found = helpers
            .iter()
            .find(|((n, arity), _)| *n == name && *arity == args.len());
        if let Some((&(key, _), helper)) = found {
            return self.inline(key, helper, args, None, pos);
        }
        self.native(name, args, pos, false)
    }

    /// An operator (`native: None`) or a native function (`Some(getter)`) on one
    /// int-or-float value and ints: on each path what Rhai computes for that path's
    /// type (the int path's faults only there), merged. `None` for other arguments.
    fn by_type(
        &mut self,
        name: &str,
        args: &[Val],
        native: Option<bool>,
        pos: Position,
    ) -> Option<R<Val>> {
        let duals: Vec<usize> = (0..args.len())
            .filter(|&k| matches!(args[k], Val::Num(_)))
            .collect();
        let [k] = duals[..] else {
            return None;
        };
        if !args.iter().all(|a| matches!(a, Val::Num(_) | Val::I(_))) {
            return None;
        }
        let Val::Num(d) = &args[k] else {
            return None;
        };
        let d = (**d).clone();
        let (mut fa, mut ia) = (args.to_vec(), args.to_vec());
        fa[k] = Val::F(d.f);
        ia[k] = Val::I(d.i);
        let apply = move |me: &mut Self, args: Vec<Val>| match native {
            Some(getter) => me.native(name, args, pos, getter),
            None => me.operator(name, args, pos),
        };
        Some(self.branch(
            d.is_float,
            true,
            pos,
            |me| apply(me, fa),
            |me| apply(me, ia),
        ))
    }

    /// `x in items` (`contains`), as Rhai's array package runs it: `item == x` for
    /// each item in order until one holds; an item of another type with no `==` for
    /// the pair is not equal.
    fn contains(&mut self, items: &[Val], x: &Val, pos: Position) -> R<Val> {
        let x = self.simple(x.clone());
        let mut any = B::Const(false);
        for item in items {
            let eq = match (item, &x) {
                (Val::B(_), Val::F(_) | Val::I(_)) | (Val::F(_) | Val::I(_), Val::B(_)) => {
                    Val::B(B::Const(false))
                }
                (Val::Unit, Val::Unit) => Val::B(B::Const(true)),
                (Val::Unit, Val::F(_) | Val::I(_) | Val::B(_))
                | (Val::F(_) | Val::I(_) | Val::B(_), Val::Unit) => Val::B(B::Const(false)),
                _ => self.operator("==", vec![item.clone(), x.clone()], pos)?,
            };
            let Val::B(eq) = eq else {
                return Err(refuse(
                    format!("`in` on an array of {}", item.type_name()),
                    pos,
                ));
            };
            any = fold::b_or(any, eq);
        }
        Ok(Val::B(any))
    }

    /// `a + b` (and `a += b`) on two maps: Rhai's merge, `b`'s entries replacing `a`'s.
    fn map_merge(&mut self, args: Vec<Val>, pos: Position) -> R<Val> {
        let mut it = args.into_iter();
        let (Some(Val::Map(mut a)), Some(Val::Map(b))) = (it.next(), it.next()) else {
            return Err(refuse("operator `+` on two maps", pos));
        };
        self.work(a.len() as u64 + b.len() as u64, pos)?;
        a.extend(b);
        self.check_map(&a, pos)?;
        Ok(Val::Map(a))
    }

    /// A function of Rhai's packages, or of the sandbox (`clamp`, `ceil`, `powf`).
    /// `getter` marks the property form (`x.floor`).
    pub(super) fn native(
        &mut self,
        name: &str,
        args: Vec<Val>,
        pos: Position,
        getter: bool,
    ) -> R<Val> {
        let at = line_col(pos);
        if args.contains(&Val::Never) {
            return Ok(Val::Never);
        }
        let f = |v: &F| Box::new(v.clone());
        let i = |v: &I| Box::new(v.clone());
        let getters = [
            "floor",
            "ceiling",
            "round",
            "int",
            "fraction",
            "is_nan",
            "is_finite",
            "is_infinite",
            "is_zero",
            "is_odd",
            "is_even",
        ];
        if ["abs", "min", "max", "sign", "to_int", "is_zero"].contains(&name) {
            if let Some(v) = self.by_type(name, &args, Some(getter), pos) {
                return v;
            }
        }
        let args = beside_float(name, args, &["min", "max", "to_float"], pos)?;
        if getter && !getters.contains(&name) {
            return Err(refuse(
                format!("property `{name}` of {}", types(&args)),
                pos,
            ));
        }
        Ok(match (name, args.as_slice()) {
            ("abs", [Val::I(a)]) => Val::I(I::Abs(i(a), at)),
            ("sign", [Val::I(a)]) => Val::I(I::Sign(i(a))),
            ("sign", [Val::F(a)]) => Val::I(I::SignF(f(a), at)),
            ("min" | "max", [Val::I(a), Val::I(b)]) => Val::I(if name == "min" {
                I::Min(i(a), i(b))
            } else {
                I::Max(i(a), i(b))
            }),
            ("min" | "max", [a, b]) if a.is_number() && b.is_number() => {
                let (x, y) = (
                    Box::new(a.as_f().unwrap_or(F::Const(0.0))),
                    Box::new(b.as_f().unwrap_or(F::Const(0.0))),
                );
                Val::F(if name == "min" {
                    F::Min(x, y)
                } else {
                    F::Max(x, y)
                })
            }
            ("clamp", [Val::F(x), Val::F(lo), Val::F(hi)]) => {
                Val::F(F::Clamp(Box::new([x.clone(), lo.clone(), hi.clone()])))
            }
            ("clamp", [Val::I(x), Val::I(lo), Val::I(hi)]) => {
                Val::I(I::Clamp(Box::new([x.clone(), lo.clone(), hi.clone()])))
            }
            ("powf", [Val::F(a), Val::F(b)]) => Val::F(fold::f_bin(FOp::Pow, a.clone(), b.clone())),
            ("atan", [Val::F(a), Val::F(b)]) => {
                Val::F(fold::f_bin(FOp::Atan2, a.clone(), b.clone()))
            }
            ("hypot", [Val::F(a), Val::F(b)]) => {
                Val::F(fold::f_bin(FOp::Hypot, a.clone(), b.clone()))
            }
            ("log", [Val::F(a), Val::F(b)]) => Val::F(fold::f_bin(FOp::Log, a.clone(), b.clone())),
            ("to_float", [Val::F(a)]) => Val::F(a.clone()),
            ("to_float", [Val::Num(d)]) => Val::F(d.f.clone()),
            ("to_float", [Val::I(a)]) => Val::F(fold::f_from_int(a.clone())),
            ("to_int", [Val::I(a)]) => Val::I(a.clone()),
            ("to_int", [Val::F(a)]) => Val::I(I::ToInt(f(a), at)),
            ("is_nan", [Val::F(a)]) => Val::B(B::TestF(FTest::Nan, f(a))),
            ("is_finite", [Val::F(a)]) => Val::B(B::TestF(FTest::Finite, f(a))),
            ("is_infinite", [Val::F(a)]) => Val::B(B::TestF(FTest::Infinite, f(a))),
            ("is_zero", [Val::F(a)]) => Val::B(B::TestF(FTest::Zero, f(a))),
            ("is_zero", [Val::I(a)]) => Val::B(B::TestI(ITest::Zero, i(a))),
            ("is_odd", [Val::I(a)]) => Val::B(B::TestI(ITest::Odd, i(a))),
            ("is_even", [Val::I(a)]) => Val::B(B::TestI(ITest::Even, i(a))),
            ("PI", []) => Val::F(F::Const(std::f64::consts::PI)),
            ("E", []) => Val::F(F::Const(std::f64::consts::E)),
            ("contains", [Val::Array(items), x]) => self.contains(items, x, pos)?,
            ("len", [Val::Array(a)]) => Val::I(I::Const(a.len() as i64)),
            ("len", [Val::Map(m)]) => Val::I(I::Const(m.len() as i64)),
            ("print" | "debug", _) => {
                return Err(refuse(
                    format!("`{name}` (the lowered forms keep no log)"),
                    pos,
                ))
            }
            (n, [Val::F(a)]) if Unary::named(n).is_some() => Val::F(fold::f_call(
                Unary::named(n).unwrap_or(Unary::Abs),
                a.clone(),
            )),
            _ => {
                return Err(refuse(
                    format!(
                        "function `{name}` on {}, outside the lowered subset",
                        types(&args)
                    ),
                    pos,
                ))
            }
        })
    }

    /// A helper inlined: its body lowered in a scope holding only its parameters (and
    /// `this` in a method call), one call level deeper. A call Rhai would find nested
    /// past its limit fails there, as in Rhai.
    pub(super) fn inline(
        &mut self,
        name: &'a str,
        helper: &'a Helper<'a>,
        args: Vec<Val>,
        this: Option<Val>,
        pos: Position,
    ) -> R<Val> {
        if args.contains(&Val::Never) {
            return Ok(Val::Never);
        }
        self.work(4, pos)?;
        // `reward` runs at call level 1; this call would run at `depth + 2`.
        if self.depth + 2 > self.bounds.max_call_depth {
            return Ok(self.fail(
                EvalErrorKind::StackDepth,
                format!(
                    "calls nest deeper than {} levels (in `{name}`)",
                    self.bounds.max_call_depth
                ),
                pos,
            ));
        }
        let args: Vec<Val> = args.into_iter().map(|v| self.simple(v)).collect();
        let params = helper
            .params
            .iter()
            .map(|p| p.to_string())
            .zip(args)
            .collect();
        let this = this.map(|t| self.simple(t));
        let outer = self.env.len();
        let saved_env = std::mem::replace(&mut self.env, Env::function(params, this));
        let saved_ret = std::mem::replace(&mut self.ret, Ret::Helper(None, Default::default()));
        let saved_helper = self.helper.replace(name);
        let saved_expr = std::mem::take(&mut self.in_expr);
        let saved_loops = std::mem::take(&mut self.loops);
        self.outer_vars += outer;
        self.depth += 1;
        let result = self
            .check_variables(pos)
            .and_then(|()| self.body(&helper.body));
        self.depth -= 1;
        self.outer_vars -= outer;
        self.helper = saved_helper;
        self.in_expr = saved_expr;
        self.loops = saved_loops;
        self.ret = saved_ret;
        self.env = saved_env;
        result.map_err(|e| {
            if e.contains(" (in helper `") || self.helper.is_some() {
                e
            } else {
                format!("{e} (in helper `{name}`)")
            }
        })
    }
}

/// The types of `args`, for refusals: `(float, int)`.
fn types(args: &[Val]) -> String {
    let names: Vec<&str> = args.iter().map(Val::type_name).collect();
    format!("({})", names.join(", "))
}

/// The arguments with a value that is an int on some paths and a float on others
/// ([`Val::Num`]) read as its float, where that is Rhai's answer on every path:
/// beside a float in an operator of `ops` (the int converts, as in Rhai), or alone in
/// `to_float`. (Beside ints it is split by path first: `Lowerer::by_type`.) Anything
/// else — two such values, other functions — depends on the paths and is refused.
fn beside_float(name: &str, args: Vec<Val>, ops: &[&str], pos: Position) -> R<Vec<Val>> {
    if !args.iter().any(|a| matches!(a, Val::Num(_))) {
        return Ok(args);
    }
    let floats = args.iter().filter(|a| matches!(a, Val::F(_))).count();
    let settled = ops.contains(&name)
        && (args.len() == 2 && floats == 1 || args.len() == 1 && name == "to_float");
    if !settled {
        return Err(refuse(
            format!(
                "`{name}` on {}, where a value is an int on some paths and a float on others: the result would depend on the path (write the int as a float, `10.0`)",
                types(&args)
            ),
            pos,
        ));
    }
    Ok(args
        .into_iter()
        .map(|a| match a {
            Val::Num(d) => Val::F(d.f),
            a => a,
        })
        .collect())
}

/// Whether `s` is a name Rhai's `Fn` accepts (an identifier, not a closure's).
fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The most bytes Rhai's text of a number, bool or `()` takes (a float is written
/// in full below 1e13 and above 1e-13, else in exponent form).
const PRINTED_VALUE: usize = 48;

/// Whether `e` is text in a `print` argument: a string, an interpolation, a `+`
/// with a text side, `to_string`.
fn is_text(e: &Expr) -> bool {
    match e {
        Expr::StringConstant(..) | Expr::InterpolatedString(..) => true,
        Expr::FnCall(call, _) => {
            (call.op_token.is_some() && call.name == "+" && call.args.iter().any(is_text))
                || matches!(call.name.as_str(), "to_string" | "to_debug")
        }
        Expr::Dot(x, _, _) => is_to_string(&x.rhs),
        _ => false,
    }
}

/// Whether a chain's link is `.to_string()` / `.to_debug()`.
fn is_to_string(e: &Expr) -> bool {
    matches!(e, Expr::MethodCall(call, _) if matches!(call.name.as_str(), "to_string" | "to_debug") && call.args.is_empty())
}
