//! What an expression lowers to ([`Val`]) and the lexical scopes that bind names to
//! values ([`Env`]).

use crate::lowered::ir::{B, F, I};
use std::collections::BTreeMap;

/// A lowered value: a typed tree, or a value with no tree of its own.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Val {
    F(F),
    I(I),
    B(B),
    /// Rhai's `()`.
    Unit,
    /// The observation (only passed on to helpers, or read as `obs.<name>`).
    Obs,
    /// An object map with keys known at compile time, in Rhai's (sorted) order.
    Map(BTreeMap<String, Val>),
    /// An array of known length.
    Array(Vec<Val>),
    /// A number that is an int on some paths and a float on others ([`Dual`]).
    Num(Box<Dual>),
    /// A function pointer to a named function without curried arguments (`Fn("f")`).
    FnPtr(String),
    /// The value of a path that has already failed (any type).
    Never,
}

impl Val {
    /// Rhai's name for the value's type, for refusals.
    pub(super) fn type_name(&self) -> &'static str {
        match self {
            Self::F(_) => "float",
            Self::I(_) => "int",
            Self::B(_) => "bool",
            Self::Unit => "()",
            Self::Obs => "the observation",
            Self::Map(_) => "map",
            Self::Array(_) => "array",
            Self::Num(_) => "int or float",
            Self::FnPtr(_) => "a function pointer",
            Self::Never => "(a failed path)",
        }
    }

    /// Whether reading the value twice, or later, gives the same answer and cannot
    /// fail: constants, observations and slots, or containers of them.
    pub(super) fn is_simple(&self) -> bool {
        match self {
            Self::F(f) => matches!(f, F::Const(_) | F::Obs(_) | F::Local(_)),
            Self::I(i) => matches!(i, I::Const(_) | I::Obs(_) | I::Local(_)),
            Self::B(b) => matches!(b, B::Const(_) | B::Obs(_) | B::Local(_)),
            Self::Num(d) => {
                matches!(d.is_float, B::Const(_) | B::Local(_))
                    && matches!(d.i, I::Const(_) | I::Local(_))
                    && matches!(d.f, F::Const(_) | F::Local(_))
            }
            Self::Unit | Self::Obs | Self::Never | Self::FnPtr(_) => true,
            Self::Map(m) => m.values().all(Self::is_simple),
            Self::Array(a) => a.iter().all(Self::is_simple),
        }
    }

    /// Whether two simple values are certainly the same (constants compared by bits).
    pub(super) fn same(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::F(F::Const(a)), Self::F(F::Const(b))) => a.to_bits() == b.to_bits(),
            (Self::Map(a), Self::Map(b)) => {
                a.len() == b.len()
                    && a.iter()
                        .zip(b)
                        .all(|((ka, va), (kb, vb))| ka == kb && va.same(vb))
            }
            (Self::Array(a), Self::Array(b)) => {
                a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same(y))
            }
            (a, b) => a == b,
        }
    }

    /// The value as a float node, if it is a number (Rhai converts the int side of a
    /// mixed operation).
    pub(super) fn as_f(&self) -> Option<F> {
        match self {
            Self::F(f) => Some(f.clone()),
            Self::Num(d) => Some(d.f.clone()),
            Self::I(i) => Some(F::FromInt(Box::new(i.clone()))),
            _ => None,
        }
    }

    /// The entries of the maps and arrays inside the value, counted up to `cap`.
    pub(super) fn nested(&self, cap: usize) -> usize {
        let items: Box<dyn Iterator<Item = &Val>> = match self {
            Self::Map(m) => Box::new(m.values()),
            Self::Array(a) => Box::new(a.iter()),
            _ => return 0,
        };
        let mut n = 0;
        for v in items {
            n += 1 + v.nested(cap);
            if cap > 0 && n > cap {
                break;
            }
        }
        n
    }

    /// Whether the value is a float or an int.
    pub(super) fn is_number(&self) -> bool {
        matches!(self, Self::F(_) | Self::I(_))
    }
}

/// A value that is an int on some paths and a float on others, as Rhai's dynamic
/// value is: which it is on this path (`is_float`), the int (read only where it is
/// one) and its float (on an int path the int as `f64`, so reading it where Rhai
/// converts the int anyway — a component, beside a float — needs no test).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Dual {
    pub(super) is_float: B,
    pub(super) i: I,
    pub(super) f: F,
}

/// The names in scope: one list per nested block, innermost last, plus `this`.
#[derive(Debug, Clone, Default)]
pub(super) struct Env {
    scopes: Vec<Vec<(String, Val)>>,
    /// The receiver of a method call, inside the method.
    pub(super) this: Option<Val>,
}

impl Env {
    /// A function's scope: its parameters bound to `params`.
    pub(super) fn function(params: Vec<(String, Val)>, this: Option<Val>) -> Self {
        Self {
            scopes: vec![params],
            this,
        }
    }

    pub(super) fn push(&mut self) {
        self.scopes.push(Vec::new());
    }

    pub(super) fn pop(&mut self) {
        self.scopes.pop();
    }

    /// Binds `name` in the innermost scope (shadowing any outer one).
    pub(super) fn bind(&mut self, name: &str, v: Val) {
        if self.scopes.is_empty() {
            self.push();
        }
        if let Some(s) = self.scopes.last_mut() {
            s.push((name.to_string(), v));
        }
    }

    /// The value `name` is bound to, innermost first.
    pub(super) fn get(&self, name: &str) -> Option<&Val> {
        self.scopes
            .iter()
            .rev()
            .find_map(|s| s.iter().rev().find(|(n, _)| n == name).map(|(_, v)| v))
    }

    /// The binding of `name`, to assign to it.
    pub(super) fn get_mut(&mut self, name: &str) -> Option<&mut Val> {
        self.scopes
            .iter_mut()
            .rev()
            .find_map(|s| s.iter_mut().rev().find(|(n, _)| n == name).map(|(_, v)| v))
    }

    /// How many variables are alive (shadowed ones included, as in Rhai's scope).
    pub(super) fn len(&self) -> usize {
        self.scopes.iter().map(Vec::len).sum()
    }

    /// Every binding, outermost first, for merging two branches' scopes.
    pub(super) fn values_mut(&mut self) -> impl Iterator<Item = &mut Val> {
        self.scopes
            .iter_mut()
            .flat_map(|s| s.iter_mut().map(|(_, v)| v))
            .chain(self.this.iter_mut())
    }
}
