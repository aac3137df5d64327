//! Node constructors that fold constants, with the evaluator's own functions (so a
//! folded value is bit for bit the one the evaluation would compute).
//!
//! Folding matters beyond speed: loop indices and helper arguments that are
//! constants decide `if` conditions, array indices and recursion at compile time. A
//! constant operation that would fault is not folded; it faults when evaluated.

use crate::lowered::eval::{float_cmp, int_op};
use crate::lowered::ir::{Cmp, FOp, IOp, Unary, B, F, I};
use crate::source_text::LineCol;

pub(super) fn f_bin(op: FOp, a: F, b: F) -> F {
    match (&a, &b) {
        (F::Const(x), F::Const(y)) => F::Const(op.apply(*x, *y)),
        _ => F::Bin(op, Box::new(a), Box::new(b)),
    }
}

pub(super) fn f_neg(a: F) -> F {
    match a {
        F::Const(x) => F::Const(-x),
        a => F::Neg(Box::new(a)),
    }
}

pub(super) fn f_call(u: Unary, a: F) -> F {
    match a {
        F::Const(x) => F::Const(u.apply(x)),
        a => F::Call1(u, Box::new(a)),
    }
}

pub(super) fn f_from_int(i: I) -> F {
    match i {
        I::Const(k) => F::Const(k as f64),
        i => F::FromInt(Box::new(i)),
    }
}

pub(super) fn i_bin(op: IOp, a: I, b: I, pos: LineCol) -> I {
    if let (I::Const(x), I::Const(y)) = (&a, &b) {
        if let Ok(v) = int_op(op, *x, *y, pos) {
            return I::Const(v);
        }
    }
    I::Bin(op, Box::new(a), Box::new(b), pos)
}

pub(super) fn i_neg(a: I, pos: LineCol) -> I {
    match a {
        I::Const(x) if x != i64::MIN => I::Const(-x),
        a => I::Neg(Box::new(a), pos),
    }
}

pub(super) fn b_not(a: B) -> B {
    match a {
        B::Const(x) => B::Const(!x),
        a => B::Not(Box::new(a)),
    }
}

/// `a && b`: `b` is evaluated only when `a` is true.
pub(super) fn b_and(a: B, b: B) -> B {
    match a {
        B::Const(false) => B::Const(false),
        B::Const(true) => b,
        a => B::And(Box::new(a), Box::new(b)),
    }
}

/// `a || b`: `b` is evaluated only when `a` is false.
pub(super) fn b_or(a: B, b: B) -> B {
    match a {
        B::Const(true) => B::Const(true),
        B::Const(false) => b,
        a => B::Or(Box::new(a), Box::new(b)),
    }
}

pub(super) fn cmp_f(c: Cmp, a: F, b: F) -> B {
    match (&a, &b) {
        (F::Const(x), F::Const(y)) => B::Const(float_cmp(c, *x, *y)),
        _ => B::CmpF(c, Box::new(a), Box::new(b)),
    }
}

pub(super) fn cmp_i(c: Cmp, a: I, b: I) -> B {
    match (&a, &b) {
        (I::Const(x), I::Const(y)) => B::Const(c.of(x, y)),
        _ => B::CmpI(c, Box::new(a), Box::new(b)),
    }
}

pub(super) fn cmp_b(c: Cmp, a: B, b: B) -> B {
    match (&a, &b) {
        (B::Const(x), B::Const(y)) => B::Const(c.of(x, y)),
        _ => B::CmpBool(c, Box::new(a), Box::new(b)),
    }
}
