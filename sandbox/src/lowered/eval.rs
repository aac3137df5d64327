//! Evaluating lowered programs: a walk over the steps and trees, with Rhai's
//! semantics for every operation (the faults, messages and float comparisons the
//! compiled code reproduces).

use super::ir::{
    Cmp, FTest, Fault, IOp, ITest, Lowered, LoweredValue, Output, Slots, Step, Value, B, F, I,
};
use crate::error::{EvalError, EvalErrorKind};
use crate::source_text::{escaped, LineCol};

/// The locals of one evaluation.
#[derive(Debug, Default)]
pub(crate) struct Locals {
    f: Vec<f64>,
    i: Vec<i64>,
    b: Vec<bool>,
}

impl Slots {
    /// Fresh locals with these counts.
    pub(crate) fn locals(&self) -> Locals {
        Locals {
            f: vec![0.0; self.f],
            i: vec![0; self.i],
            b: vec![false; self.b],
        }
    }
}

type R<T> = Result<T, EvalError>;

/// An arithmetic fault at `pos`.
fn arithmetic(pos: LineCol, what: &str) -> EvalError {
    EvalError::new(EvalErrorKind::Arithmetic, what.to_string()).at(pos)
}

/// The messages of integer faults, shared with the code generator.
pub(crate) mod messages {
    pub(crate) const OVERFLOW: &str = "integer overflow";
    pub(crate) const NEGATION: &str = "integer overflow in negation";
    pub(crate) const ABS: &str = "integer overflow in abs";
    pub(crate) const DIVISION_BY_ZERO: &str = "integer division by zero";
    pub(crate) const MODULO_BY_ZERO: &str = "integer modulo by zero";
    pub(crate) const POWER: &str = "integer power out of range (negative, huge or overflowing)";
    pub(crate) const TO_INT: &str = "integer overflow in to_int";
    pub(crate) const SIGN_OF_NAN: &str = "sign of NaN is undefined";
}

impl Lowered {
    /// Fresh locals sized for this program.
    pub(crate) fn locals(&self) -> Locals {
        self.slots.locals()
    }

    /// Evaluates every component into `out`; returns the total (the components summed
    /// in order).
    pub(crate) fn evaluate(&self, obs: &[f64], locals: &mut Locals, out: &mut [f64]) -> R<f64> {
        for o in &self.outputs {
            locals.f[o.slot] = 0.0;
        }
        let mut cx = Cx { obs, l: locals };
        let mut component = None;
        for step in &self.steps {
            match step {
                Step::Enter(k) => component = *k,
                Step::Check(k) => {
                    out[*k] = check(&self.outputs[*k], cx.l.f[self.outputs[*k].slot])?
                }
                step => cx.step(step).map_err(|e| match component {
                    Some(k) => e.in_component(self.outputs[k].name.as_str()),
                    None => e,
                })?,
            }
        }
        crate::error::finite_total(out.iter().fold(0.0, |total, v| total + v))
    }
}

/// A component's final value, or the non-finite error naming it.
fn check(output: &Output, v: f64) -> R<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(EvalError::new(
            EvalErrorKind::NonFinite,
            format!("component `{}` is {v}", escaped(&output.name)),
        )
        .in_component(output.name.as_str())
        .at(output.pos))
    }
}

impl LoweredValue {
    /// Fresh locals sized for this value.
    pub(crate) fn locals(&self) -> Locals {
        self.slots.locals()
    }

    /// The value as a frame value (ints whole, bools 0 or 1).
    pub(crate) fn evaluate(&self, obs: &[f64], locals: &mut Locals) -> R<f64> {
        let mut cx = Cx { obs, l: locals };
        cx.steps(&self.steps)?;
        Ok(match &self.value {
            Value::F(f) => cx.f(f)?,
            Value::I(i) => cx.i(i)? as f64,
            Value::B(b) => f64::from(u8::from(cx.b(b)?)),
        })
    }
}

/// Rhai's float comparison (checked builds): relative to the larger magnitude, within
/// one `f64::EPSILON`; so `1e-308 > 0.0` is false in Rhai, and here.
pub(crate) fn float_cmp(c: Cmp, x: f64, y: f64) -> bool {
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

/// A checked int operation as Rhai's arithmetic package computes it.
pub(crate) fn int_op(op: IOp, x: i64, y: i64, pos: LineCol) -> R<i64> {
    use messages as m;
    let r = match op {
        IOp::Add => x.checked_add(y),
        IOp::Sub => x.checked_sub(y),
        IOp::Mul => x.checked_mul(y),
        IOp::Div if y == 0 => return Err(arithmetic(pos, m::DIVISION_BY_ZERO)),
        IOp::Rem if y == 0 => return Err(arithmetic(pos, m::MODULO_BY_ZERO)),
        IOp::Div => x.checked_div(y),
        IOp::Rem => x.checked_rem(y),
        IOp::Pow => {
            return u32::try_from(y)
                .ok()
                .and_then(|y| x.checked_pow(y))
                .ok_or_else(|| arithmetic(pos, m::POWER))
        }
    };
    r.ok_or_else(|| arithmetic(pos, m::OVERFLOW))
}

/// Rhai's `to_int` of a float.
pub(crate) fn to_int(x: f64, pos: LineCol) -> R<i64> {
    if x > i64::MAX as f64 || x < i64::MIN as f64 {
        Err(arithmetic(pos, messages::TO_INT))
    } else {
        Ok(x.trunc() as i64)
    }
}

/// Rhai's `sign` of a float.
pub(crate) fn sign_f(x: f64, pos: LineCol) -> R<i64> {
    if x == 0.0 {
        Ok(0)
    } else if x.is_nan() {
        Err(arithmetic(pos, messages::SIGN_OF_NAN))
    } else {
        Ok(x.signum() as i64)
    }
}

/// A float test.
pub(crate) fn test_f(t: FTest, x: f64) -> bool {
    match t {
        FTest::Nan => x.is_nan(),
        FTest::Finite => x.is_finite(),
        FTest::Infinite => x.is_infinite(),
        FTest::Zero => x == 0.0,
    }
}

/// An int test.
pub(crate) fn test_i(t: ITest, x: i64) -> bool {
    match t {
        ITest::Zero => x == 0,
        ITest::Odd => x % 2 != 0,
        ITest::Even => x % 2 == 0,
    }
}

/// A fault as an error.
pub(crate) fn fault(f: &Fault) -> EvalError {
    EvalError::new(f.kind, f.message.clone()).at(f.pos)
}

struct Cx<'a> {
    obs: &'a [f64],
    l: &'a mut Locals,
}

impl Cx<'_> {
    fn steps(&mut self, steps: &[Step]) -> R<()> {
        for s in steps {
            self.step(s)?;
        }
        Ok(())
    }

    fn step(&mut self, s: &Step) -> R<()> {
        match s {
            Step::F(slot, f) => self.l.f[*slot] = self.f(f)?,
            Step::I(slot, i) => self.l.i[*slot] = self.i(i)?,
            Step::B(slot, b) => self.l.b[*slot] = self.b(b)?,
            Step::If(c, a, b) => {
                if self.b(c)? {
                    self.steps(a)?
                } else {
                    self.steps(b)?
                }
            }
            Step::Fail(f) => return Err(fault(f)),
            Step::Enter(_) | Step::Check(_) => {
                unreachable!("component markers appear only in the top-level list")
            }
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
                op.apply(x, y)
            }
            F::Call1(func, a) => func.apply(self.f(a)?),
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
        })
    }

    fn i(&mut self, n: &I) -> R<i64> {
        use messages as m;
        Ok(match n {
            I::Const(v) => *v,
            I::Obs(i) => self.obs[*i] as i64,
            I::Local(s) => self.l.i[*s],
            I::Neg(a, pos) => self
                .i(a)?
                .checked_neg()
                .ok_or_else(|| arithmetic(*pos, m::NEGATION))?,
            I::Abs(a, pos) => self
                .i(a)?
                .checked_abs()
                .ok_or_else(|| arithmetic(*pos, m::ABS))?,
            I::Bin(op, a, b, pos) => {
                let (x, y) = (self.i(a)?, self.i(b)?);
                int_op(*op, x, y, *pos)?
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
            I::Sign(a) => self.i(a)?.signum(),
            I::SignF(a, pos) => sign_f(self.f(a)?, *pos)?,
            I::ToInt(a, pos) => to_int(self.f(a)?, *pos)?,
            I::If(c, a, b) => {
                if self.b(c)? {
                    self.i(a)?
                } else {
                    self.i(b)?
                }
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
                c.of(x, y)
            }
            B::CmpBool(c, a, b) => {
                let (x, y) = (self.b(a)?, self.b(b)?);
                c.of(x, y)
            }
            B::TestF(t, a) => test_f(*t, self.f(a)?),
            B::TestI(t, a) => test_i(*t, self.i(a)?),
            B::If(c, a, b) => {
                if self.b(c)? {
                    self.b(a)?
                } else {
                    self.b(b)?
                }
            }
        })
    }
}
