//! The lowered form: reward scripts as statically typed steps and trees, evaluated
//! without Rhai's dynamic dispatch — the compiler's input, and the fast path when
//! compiling is unavailable.
//!
//! Generated rewards are mostly "`let`s over `obs.<name>`, arithmetic, `if`/`else`,
//! maths functions, helpers, a map of components", often with early `return`
//! guards, a map built up in a variable (or an array with `push`), small loops over
//! constants (`for`, and `while` with a constant bound, with `continue` / `break`),
//! `switch`, and `print` lines while debugging.
//! [`lower`] turns such a script (the very AST the interpreter runs) into [`ir`]:
//! typed trees — every node's type (`float`, `int` or `bool`) known in advance — and
//! the ordered steps that bind them to slots. [`eval`] runs them.
//!
//! Semantics follow Rhai exactly: integer `+ - * / % **`, negation, `abs`, `to_int`
//! and `sign` are checked (faults are `arithmetic` errors, as in the interpreter),
//! floats are IEEE, float comparisons are Rhai's relative-epsilon ones, `min`/`max`
//! are Rhai's `if x >= y { x } else { y }`, `clamp` is the sandbox's
//! `x.max(lo).min(hi)`, components are checked and summed in the interpreter's order.
//!
//! Anything outside the subset is not an error: [`lower`] says what and where, and
//! the script runs in the interpreter. The equivalence tests run every form on the
//! same frames.

mod eval;
pub(crate) mod ir;
mod lower;

pub(crate) use eval::Locals;
pub(crate) use eval::{int_op, messages};
pub(crate) use ir::{Lowered, LoweredValue};
pub(crate) use lower::{helpers, lower, lower_value};
