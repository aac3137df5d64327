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
        if matches!(name, "print" | "debug") && !self.helpers.contains_key(&(name, call.args.len()))
        {
            return Err(refuse(
                format!("`{name}` (the lowered forms keep no log)"),
                pos,
            ));
        }
        let args: Vec<&Expr> = call.args.iter().collect();
        let vals = self.operands(&args)?;
        if call.op_token.is_some() {
            return self.operator(name, vals, pos);
        }
        if let Some(helper) = self.helpers.get(&(name, vals.len())) {
            return self.inline(name, helper, vals, None, pos);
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
        let saved_ret = std::mem::replace(&mut self.ret, Ret::Helper(None));
        let saved_helper = self.helper.replace(name);
        self.outer_vars += outer;
        self.depth += 1;
        let result = self
            .check_variables(pos)
            .and_then(|()| self.body(&helper.body));
        self.depth -= 1;
        self.outer_vars -= outer;
        self.helper = saved_helper;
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
