//! The error types of the sandbox.
//!
//! * [`CompileError`]: a script that cannot be compiled or is not a valid reward
//!   (with the line and column, and a caret excerpt through [`CompileError::render`]).
//! * [`EvalError`]: one evaluation failed; its [`EvalErrorKind`] is the same class
//!   for Rhai and WebAssembly, so the engine can react to it without knowing the runtime.
//! * [`RegistryError`] / [`RegistryErrors`]: problems in `observation_registry.toml`,
//!   each naming file, line and field; all of them are reported in one pass.

use crate::source_text::{caret_excerpt, escaped, LineCol};
use std::fmt;

/// A reward script that cannot be compiled or does not have the shape of a reward.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}:{pos}: {message}")]
pub struct CompileError {
    /// Where the script came from (usually its path).
    pub origin: String,
    /// Where in the script; unknown positions print as `?`.
    pub pos: LineCol,
    /// What is wrong, in one sentence.
    pub message: String,
}

impl CompileError {
    /// A compile error at `pos` of the script named `origin`.
    pub fn new(origin: impl Into<String>, pos: LineCol, message: impl Into<String>) -> Self {
        Self {
            origin: origin.into(),
            pos,
            message: message.into(),
        }
    }

    /// The error followed by the offending line of `source` and a caret under the column.
    pub fn render(&self, source: &str) -> String {
        format!("error: {self}\n{}", caret_excerpt(source, self.pos))
    }
}

/// The class of an evaluation failure. Rhai and WebAssembly map onto the same classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EvalErrorKind {
    /// The operation budget (Rhai) or the fuel (WebAssembly) ran out: an endless loop, say.
    Budget,
    /// Calls nested too deeply: recursion, or a native stack overflow in WebAssembly.
    StackDepth,
    /// A string, array, map or linear memory grew past its limit.
    Memory,
    /// The evaluation ran past its wall-clock guard.
    Timeout,
    /// A component, or the total of the components, evaluated to NaN or an infinity.
    NonFinite,
    /// The reward returned something other than a map of numbers.
    BadReturn,
    /// An operation was applied to values of the wrong type.
    Type,
    /// Integer overflow, integer division by zero and similar arithmetic faults.
    Arithmetic,
    /// A function that does not exist was called.
    UndefinedFunction,
    /// Any other runtime failure (a `throw`, a WebAssembly trap such as `unreachable`).
    Runtime,
}

impl EvalErrorKind {
    /// A short, stable name for reports and the memory store.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Budget => "budget",
            Self::StackDepth => "stack-depth",
            Self::Memory => "memory",
            Self::Timeout => "timeout",
            Self::NonFinite => "non-finite",
            Self::BadReturn => "bad-return",
            Self::Type => "type",
            Self::Arithmetic => "arithmetic",
            Self::UndefinedFunction => "undefined-function",
            Self::Runtime => "runtime",
        }
    }
}

impl fmt::Display for EvalErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One evaluation of a reward program failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct EvalError {
    /// The class of the failure.
    pub kind: EvalErrorKind,
    /// The component being computed, when known.
    pub component: Option<String>,
    /// Where in the script, when known.
    pub pos: LineCol,
    /// The runtime's own description.
    pub message: String,
}

impl EvalError {
    /// An error of `kind` with `message`, at no particular place.
    pub fn new(kind: EvalErrorKind, message: impl Into<String>) -> Self {
        Self {
            kind,
            component: None,
            pos: LineCol::default(),
            message: message.into(),
        }
    }

    /// The same error, placed at `pos`.
    pub fn at(mut self, pos: LineCol) -> Self {
        self.pos = pos;
        self
    }

    /// The same error, attributed to `component`.
    pub fn in_component(mut self, component: impl Into<String>) -> Self {
        self.component = Some(component.into());
        self
    }
}

/// The total of an evaluation whose components are each finite: the total itself, or
/// a `non-finite` error when their sum overflows (two components of `1.7e308`). Every
/// runtime ends an evaluation here, so no form accepts an infinite total.
pub(crate) fn finite_total(total: f64) -> Result<f64, EvalError> {
    if total.is_finite() {
        Ok(total)
    } else {
        Err(EvalError::new(
            EvalErrorKind::NonFinite,
            format!("the total is {total}: every component is finite, but their sum is not"),
        ))
    }
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} error", self.kind)?;
        if let Some(c) = &self.component {
            write!(f, " in component `{}`", escaped(c))?;
        }
        if self.pos.is_known() {
            write!(f, " at line {}", self.pos)?;
        }
        write!(f, ": {}", self.message)
    }
}

/// One problem in an observation registry file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}: {}{message}", place(.variable.as_deref(), .field))]
pub struct RegistryError {
    /// The registry file.
    pub file: String,
    /// 1-based line of the offending entry or field.
    pub line: u32,
    /// The variable concerned, when its name is known.
    pub variable: Option<String>,
    /// The field concerned (`name`, `type`, `range`, ...); empty for a problem of the
    /// file as a whole (it cannot be read, or is not TOML).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// Where in an entry a registry problem is, as its message starts: ``variable `v`,
/// field `f`: `` — each part only when known.
fn place(variable: Option<&str>, field: &str) -> String {
    match (variable, field.is_empty()) {
        (Some(v), false) => format!("variable `{v}`, field `{field}`: "),
        (Some(v), true) => format!("variable `{v}`: "),
        (None, false) => format!("field `{field}`: "),
        (None, true) => String::new(),
    }
}

/// Every problem found in a registry file, in file order.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct RegistryErrors(pub Vec<RegistryError>);

impl fmt::Display for RegistryErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.0.len();
        writeln!(
            f,
            "{n} problem{} in the observation registry:",
            if n == 1 { "" } else { "s" }
        )?;
        for e in &self.0 {
            writeln!(f, "  {e}")?;
        }
        Ok(())
    }
}
