//! The lowered program: statically typed expression trees, and the steps that bind
//! them to slots in the order Rhai evaluates them.
//!
//! Expressions are pure trees of one type each (`F` float, `I` int, `B` bool); only
//! their faults (checked integer arithmetic, `to_int`, `sign`) are effects. Everything
//! with an order — `let`, assignments, branches of `if` statements, unrolled loops,
//! inlined helpers, early returns — is a list of [`Step`]s writing slots: every
//! assignment writes a fresh slot (static single assignment), and a variable changed
//! on the branches of an `if` is merged into a slot both branches write.

use crate::error::EvalErrorKind;
use crate::source_text::LineCol;

/// A float function of one float, as Rhai's maths package defines it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Unary {
    Abs,
    Sqrt,
    Exp,
    Ln,
    Log10,
    Sin,
    Cos,
    Tan,
    Sinh,
    Cosh,
    Tanh,
    Asin,
    Acos,
    Atan,
    Asinh,
    Acosh,
    Atanh,
    Floor,
    Ceil,
    Round,
    Trunc,
    Fract,
    ToRadians,
    ToDegrees,
}

impl Unary {
    /// Every function, for the code generator's import table.
    pub(crate) const ALL: [Unary; 24] = [
        Self::Abs,
        Self::Sqrt,
        Self::Exp,
        Self::Ln,
        Self::Log10,
        Self::Sin,
        Self::Cos,
        Self::Tan,
        Self::Sinh,
        Self::Cosh,
        Self::Tanh,
        Self::Asin,
        Self::Acos,
        Self::Atan,
        Self::Asinh,
        Self::Acosh,
        Self::Atanh,
        Self::Floor,
        Self::Ceil,
        Self::Round,
        Self::Trunc,
        Self::Fract,
        Self::ToRadians,
        Self::ToDegrees,
    ];

    /// The function of Rhai's package (or the sandbox's own `ceil`) named `name`.
    pub(crate) fn named(name: &str) -> Option<Self> {
        Some(match name {
            "abs" => Self::Abs,
            "sqrt" => Self::Sqrt,
            "exp" => Self::Exp,
            "ln" => Self::Ln,
            "sin" => Self::Sin,
            "cos" => Self::Cos,
            "tan" => Self::Tan,
            "sinh" => Self::Sinh,
            "cosh" => Self::Cosh,
            "tanh" => Self::Tanh,
            "asin" => Self::Asin,
            "acos" => Self::Acos,
            "atan" => Self::Atan,
            "asinh" => Self::Asinh,
            "acosh" => Self::Acosh,
            "atanh" => Self::Atanh,
            "floor" => Self::Floor,
            "ceiling" | "ceil" => Self::Ceil,
            "round" => Self::Round,
            "int" => Self::Trunc,
            "fraction" => Self::Fract,
            "to_radians" => Self::ToRadians,
            "to_degrees" => Self::ToDegrees,
            "log" => Self::Log10,
            _ => return None,
        })
    }

    /// The Rust function Rhai runs for it.
    pub(crate) fn apply(self, x: f64) -> f64 {
        match self {
            Self::Abs => x.abs(),
            Self::Sqrt => x.sqrt(),
            Self::Exp => x.exp(),
            Self::Ln => x.ln(),
            Self::Log10 => x.log10(),
            Self::Sin => x.sin(),
            Self::Cos => x.cos(),
            Self::Tan => x.tan(),
            Self::Sinh => x.sinh(),
            Self::Cosh => x.cosh(),
            Self::Tanh => x.tanh(),
            Self::Asin => x.asin(),
            Self::Acos => x.acos(),
            Self::Atan => x.atan(),
            Self::Asinh => x.asinh(),
            Self::Acosh => x.acosh(),
            Self::Atanh => x.atanh(),
            Self::Floor => x.floor(),
            Self::Ceil => x.ceil(),
            Self::Round => x.round(),
            Self::Trunc => x.trunc(),
            Self::Fract => x.fract(),
            Self::ToRadians => x.to_radians(),
            Self::ToDegrees => x.to_degrees(),
        }
    }

    /// Whether WebAssembly computes it exactly with its own instructions (the others
    /// are host imports running the Rust function above).
    pub(crate) fn is_exact_in_wasm(self) -> bool {
        matches!(
            self,
            Self::Abs
                | Self::Sqrt
                | Self::Floor
                | Self::Ceil
                | Self::Round
                | Self::Trunc
                | Self::Fract
        )
    }

    /// The function's name, as the compiled module imports it.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Abs => "abs",
            Self::Sqrt => "sqrt",
            Self::Exp => "exp",
            Self::Ln => "ln",
            Self::Log10 => "log10",
            Self::Sin => "sin",
            Self::Cos => "cos",
            Self::Tan => "tan",
            Self::Sinh => "sinh",
            Self::Cosh => "cosh",
            Self::Tanh => "tanh",
            Self::Asin => "asin",
            Self::Acos => "acos",
            Self::Atan => "atan",
            Self::Asinh => "asinh",
            Self::Acosh => "acosh",
            Self::Atanh => "atanh",
            Self::Floor => "floor",
            Self::Ceil => "ceil",
            Self::Round => "round",
            Self::Trunc => "trunc",
            Self::Fract => "fract",
            Self::ToRadians => "to_radians",
            Self::ToDegrees => "to_degrees",
        }
    }
}

/// A float-valued node.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum F {
    Const(f64),
    Obs(usize),
    Local(usize),
    /// An int as a float (Rust's `as f64`).
    FromInt(Box<I>),
    Neg(Box<F>),
    Bin(FOp, Box<F>, Box<F>),
    Call1(Unary, Box<F>),
    /// Rhai's `min` / `max`: `if x <= y { x } else { y }` / `if x >= y { x } else { y }`.
    Min(Box<F>, Box<F>),
    Max(Box<F>, Box<F>),
    /// The sandbox's `clamp`: `x.max(lo).min(hi)`.
    Clamp(Box<[F; 3]>),
    If(Box<B>, Box<F>, Box<F>),
}

/// A binary float operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FOp {
    Add,
    Sub,
    Mul,
    Div,
    /// `%`: Rust's remainder.
    Rem,
    /// `**` and `powf`: `powf`.
    Pow,
    /// `atan(x, y)`: `x.atan2(y)`.
    Atan2,
    Hypot,
    /// `log(x, base)`: `x.log(base)`.
    Log,
}

impl FOp {
    /// The operation as Rhai computes it.
    pub(crate) fn apply(self, x: f64, y: f64) -> f64 {
        match self {
            Self::Add => x + y,
            Self::Sub => x - y,
            Self::Mul => x * y,
            Self::Div => x / y,
            Self::Rem => x % y,
            Self::Pow => x.powf(y),
            Self::Atan2 => x.atan2(y),
            Self::Hypot => x.hypot(y),
            Self::Log => x.log(y),
        }
    }
}

impl FOp {
    /// The operations compiled as host imports, with their import names.
    pub(crate) const IMPORTED: [(FOp, &'static str); 5] = [
        (Self::Rem, "rem"),
        (Self::Pow, "pow"),
        (Self::Atan2, "atan2"),
        (Self::Hypot, "hypot"),
        (Self::Log, "log"),
    ];
}

/// An int-valued node; positions are kept for arithmetic faults.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum I {
    Const(i64),
    /// A registry int, read as Rust's saturating `as i64`.
    Obs(usize),
    Local(usize),
    Neg(Box<I>, LineCol),
    Abs(Box<I>, LineCol),
    Bin(IOp, Box<I>, Box<I>, LineCol),
    Min(Box<I>, Box<I>),
    Max(Box<I>, Box<I>),
    Clamp(Box<[I; 3]>),
    /// `sign` of an int: `signum`.
    Sign(Box<I>),
    /// `sign` of a float: 0 for zeros, a fault for NaN, else `signum` as an int.
    SignF(Box<F>, LineCol),
    /// `to_int` of a float: a fault beyond the int range, else `trunc` as an int.
    ToInt(Box<F>, LineCol),
    If(Box<B>, Box<I>, Box<I>),
}

/// A checked binary int operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IOp {
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    /// `**`: `checked_pow`, a fault for negative or huge exponents.
    Pow,
}

/// A bool-valued node.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum B {
    Const(bool),
    /// A registry bool: true when the value is not zero.
    Obs(usize),
    Local(usize),
    Not(Box<B>),
    /// `&&` / `||`: the right side is evaluated only when it decides.
    And(Box<B>, Box<B>),
    Or(Box<B>, Box<B>),
    /// Rhai's relative-epsilon float comparison (see `eval::float_cmp`).
    CmpF(Cmp, Box<F>, Box<F>),
    CmpI(Cmp, Box<I>, Box<I>),
    /// Comparisons of bools (`false < true`).
    CmpBool(Cmp, Box<B>, Box<B>),
    /// `is_nan`, `is_finite`, `is_infinite`, `is_zero` of a float.
    TestF(FTest, Box<F>),
    /// `is_zero`, `is_odd`, `is_even` of an int.
    TestI(ITest, Box<I>),
    If(Box<B>, Box<B>, Box<B>),
}

/// A comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Cmp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

impl Cmp {
    /// The comparison of two ordered values.
    pub(crate) fn of<T: PartialOrd>(self, x: T, y: T) -> bool {
        match self {
            Self::Eq => x == y,
            Self::Ne => x != y,
            Self::Lt => x < y,
            Self::Le => x <= y,
            Self::Gt => x > y,
            Self::Ge => x >= y,
        }
    }
}

/// A test of a float.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FTest {
    Nan,
    Finite,
    Infinite,
    Zero,
}

/// A test of an int.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ITest {
    Zero,
    Odd,
    Even,
}

/// One thing done in order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Step {
    /// Evaluates the tree into the float slot.
    F(usize, F),
    I(usize, I),
    B(usize, B),
    /// Runs one list or the other.
    If(B, Vec<Step>, Vec<Step>),
    /// Fails the evaluation (a path Rhai would fail on: calls nested past the limit,
    /// an array index out of bounds).
    Fail(Fault),
    /// From here on, faults belong to component `k` (only in the top-level list).
    Enter(Option<usize>),
    /// Output `k` is final: it is recorded, and a non-finite value fails (only in the
    /// top-level list).
    Check(usize),
}

/// A fault known at compile time.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Fault {
    pub(crate) kind: EvalErrorKind,
    pub(crate) message: String,
    pub(crate) pos: LineCol,
}

/// A reward component: its name, the float slot holding its value, and the position
/// a non-finite value is reported at.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Output {
    pub(crate) name: String,
    pub(crate) slot: usize,
    pub(crate) pos: LineCol,
}

/// A reward in lowered form. Its output slots start at 0 in every evaluation (a
/// component a path does not return is 0); the steps write and check them.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Lowered {
    pub(crate) steps: Vec<Step>,
    pub(crate) outputs: Vec<Output>,
    pub(crate) slots: Slots,
}

/// One value in lowered form (a registry `expr`): steps, then the value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LoweredValue {
    pub(crate) steps: Vec<Step>,
    pub(crate) value: Value,
    pub(crate) slots: Slots,
}

/// A typed value.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Value {
    F(F),
    I(I),
    B(B),
}

/// Slot counts per type (locals live in three flat arrays).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct Slots {
    pub(crate) f: usize,
    pub(crate) i: usize,
    pub(crate) b: usize,
}
