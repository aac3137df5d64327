//! Unit tests for reward scripts: `ogr reward test SCRIPT --cases CASES.toml`.
//!
//! ```toml
//! [[case]]
//! name = "cruising at the limit"
//! obs = { ego_speed = 25.0, speed_limit = 25.0, collision = false }
//! expect.total = { gt = 0.0 }
//! expect.progress = { eq = 1.0, tol = 1e-9 }   # exact within tol (default 1e-9)
//! expect.safety = 0.0                           # a bare number: exact within 1e-9
//! expect.comfort = { between = [-0.1, 0.0] }    # also `lt` and `gt`
//!
//! [[case]]
//! name = "division by zero is caught"
//! obs = { lane_index = 0 }
//! error = "arithmetic"                          # expect an evaluation error of this class
//! ```
//!
//! A variable a case leaves unset takes its registry default; a derived variable
//! is computed from its `expr`; a source variable the script needs (directly or
//! through an `expr`) that has no default fails the case with a message naming it. `total` always means the sum of the components.

use crate::error::{EvalError, EvalErrorKind};
use crate::frame::{Frame, FrameBuilder};
use crate::program::RewardProgram;
use crate::registry::{Derivation, Registry, VarType};
use crate::source_text::escaped;
use serde::Deserialize;
use std::collections::BTreeMap;
use toml::{Spanned, Value};

/// A file of cases.
#[derive(Debug, Clone)]
pub struct CaseFile {
    /// The cases, in file order.
    pub case: Vec<Case>,
}

/// One case: observation values and what the reward must give.
#[derive(Debug, Clone)]
pub struct Case {
    /// What the case is about.
    pub name: String,
    /// Observation values by registry variable name.
    pub obs: BTreeMap<String, Value>,
    /// Expectations by component name (or `total`).
    pub expect: BTreeMap<String, Expectation>,
    /// The error class the evaluation must fail with, if it must fail.
    pub error: Option<String>,
}

/// A case as the file writes it: expectations still raw TOML, with their positions,
/// so that a malformed one is reported by case, field and line.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    case: Vec<RawCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    #[serde(default)]
    obs: BTreeMap<String, Value>,
    #[serde(default)]
    expect: BTreeMap<String, Spanned<Value>>,
    #[serde(default)]
    error: Option<String>,
}

/// An expectation on one number.
#[derive(Debug, Clone)]
pub enum Expectation {
    /// Exactly this value, within 1e-9.
    Exact(f64),
    /// A comparison.
    Compare(Comparison),
}

/// The comparison forms of an expectation (one of them).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Comparison {
    /// Equal within `tol`.
    pub eq: Option<f64>,
    /// Tolerance for `eq` (default 1e-9).
    pub tol: Option<f64>,
    /// Strictly less than.
    pub lt: Option<f64>,
    /// Strictly greater than.
    pub gt: Option<f64>,
    /// Inclusive range.
    pub between: Option<[f64; 2]>,
}

const EXPECTATION_FORMS: &str =
    "a number, or a table of `eq` (with `tol`), `lt`, `gt` or `between = [lo, hi]`";

impl Expectation {
    /// The expectation a TOML value writes, or what is wrong with it.
    pub fn from_value(v: &Value) -> Result<Expectation, String> {
        match v {
            Value::Float(x) => Ok(Self::Exact(*x)),
            Value::Integer(i) => Ok(Self::Exact(*i as f64)),
            Value::Table(_) => {
                let c: Comparison = v.clone().try_into().map_err(|e: toml::de::Error| {
                    format!("{} (expected {EXPECTATION_FORMS})", e.message().trim())
                })?;
                if c.eq.is_none() && c.lt.is_none() && c.gt.is_none() && c.between.is_none() {
                    return Err(format!(
                        "gives none of eq, lt, gt, between (expected {EXPECTATION_FORMS})"
                    ));
                }
                Ok(Self::Compare(c))
            }
            other => Err(format!(
                "is a {}; expected {EXPECTATION_FORMS}",
                other.type_str()
            )),
        }
    }

    /// Checks `v`; `Err` says what was expected.
    pub fn check(&self, v: f64) -> Result<(), String> {
        let (ok, want) = match self {
            Self::Exact(x) => ((v - x).abs() <= 1e-9, format!("= {x}")),
            Self::Compare(c) => {
                if let Some(x) = c.eq {
                    let tol = c.tol.unwrap_or(1e-9);
                    ((v - x).abs() <= tol, format!("= {x} ± {tol}"))
                } else if let Some(x) = c.lt {
                    (v < x, format!("< {x}"))
                } else if let Some(x) = c.gt {
                    (v > x, format!("> {x}"))
                } else if let Some([lo, hi]) = c.between {
                    ((lo..=hi).contains(&v), format!("in [{lo}, {hi}]"))
                } else {
                    return Err("the expectation gives none of eq, lt, gt, between".into());
                }
            }
        };
        if ok {
            Ok(())
        } else {
            Err(format!("expected {want}, got {v}"))
        }
    }
}

/// The result of one case.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseReport {
    /// The case's name.
    pub name: String,
    /// The total and components, when the evaluation succeeded.
    pub values: Vec<(String, f64)>,
    /// Every failed expectation or problem; empty when the case passed.
    pub failures: Vec<String>,
}

impl CaseReport {
    /// Whether every expectation held.
    pub fn passed(&self) -> bool {
        self.failures.is_empty()
    }
}

/// A cases file that cannot be run: every problem names its file and line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CasesError {
    /// Not TOML of a cases file.
    #[error("{file}:{line}: {message}")]
    Syntax {
        /// The file, as the caller named it.
        file: String,
        /// The line the parser points at.
        line: u32,
        /// The parser's message.
        message: String,
    },
    /// No `[[case]]` at all (it would pass, testing nothing).
    #[error(
        "{file}: no cases in it; write at least one [[case]] with a `name`, `obs` and `expect`"
    )]
    Empty {
        /// The file.
        file: String,
    },
    /// Expectations that are not of a form a case can check (one per line).
    #[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("\n"))]
    Expectations(Vec<ExpectationProblem>),
}

/// One malformed expectation: its place and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{file}:{line}: case `{}`, expect.{}: {why}",
    escaped(case),
    escaped(field)
)]
pub struct ExpectationProblem {
    /// The file.
    pub file: String,
    /// Its line.
    pub line: u32,
    /// The case's name.
    pub case: String,
    /// The expected field.
    pub field: String,
    /// What is wrong, and the forms an expectation may take.
    pub why: String,
}

/// Parses a cases file: every problem names its line, and a malformed expectation its
/// case and field; a file without a case is an error (it would pass, testing nothing).
pub fn parse_cases(text: &str, file: &str) -> Result<CaseFile, CasesError> {
    let line = |at: usize| crate::source_text::LineCol::of_offset(text, at).line;
    let raw: RawFile = toml::from_str(text).map_err(|e| CasesError::Syntax {
        file: file.to_string(),
        line: e.span().map_or(0, |s| line(s.start)),
        message: e.message().trim().to_string(),
    })?;
    if raw.case.is_empty() {
        return Err(CasesError::Empty {
            file: file.to_string(),
        });
    }
    let mut problems = Vec::new();
    let mut cases = Vec::new();
    for c in raw.case {
        let mut expect = BTreeMap::new();
        for (field, v) in c.expect {
            match Expectation::from_value(v.get_ref()) {
                Ok(x) => {
                    expect.insert(field, x);
                }
                Err(why) => problems.push(ExpectationProblem {
                    file: file.to_string(),
                    line: line(v.span().start),
                    case: c.name.clone(),
                    field,
                    why,
                }),
            }
        }
        cases.push(Case {
            name: c.name,
            obs: c.obs,
            expect,
            error: c.error,
        });
    }
    if problems.is_empty() {
        Ok(CaseFile { case: cases })
    } else {
        Err(CasesError::Expectations(problems))
    }
}

/// Runs every case of `cases` against `program`.
pub fn run_cases(
    program: &mut RewardProgram,
    registry: &Registry,
    cases: &CaseFile,
) -> Vec<CaseReport> {
    cases
        .case
        .iter()
        .map(|c| run_case(program, registry, c))
        .collect()
}

fn run_case(program: &mut RewardProgram, registry: &Registry, case: &Case) -> CaseReport {
    let mut report = CaseReport {
        name: case.name.clone(),
        values: Vec::new(),
        failures: Vec::new(),
    };
    let frame = match frame_for(program, registry, &case.obs) {
        Ok(f) => f,
        Err(problems) => {
            report.failures = problems;
            return report;
        }
    };
    match (program.evaluate(&frame), &case.error) {
        (Ok(total), None) => {
            report.values.push(("total".into(), total));
            for (name, v) in program.components().iter().zip(program.values()) {
                report.values.push((name.clone(), *v));
            }
            for (name, expectation) in &case.expect {
                match report.values.iter().find(|(n, _)| n == name) {
                    Some((_, v)) => {
                        if let Err(why) = expectation.check(*v) {
                            report.failures.push(format!("{}: {why}", escaped(name)));
                        }
                    }
                    None => report.failures.push(format!(
                        "{name}: the reward has no component `{name}` (it has: {})",
                        program
                            .components()
                            .iter()
                            .map(|c| escaped(c).into_owned())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )),
                }
            }
        }
        (Ok(total), Some(class)) => report.failures.push(format!(
            "expected a {class} error, but the reward returned {total}"
        )),
        (Err(e), None) => report.failures.push(format!("evaluation failed: {e}")),
        (Err(e), Some(class)) => {
            if e.kind.as_str() != class {
                let known: Vec<&str> = ALL_KINDS.iter().map(|k| k.as_str()).collect();
                report.failures.push(format!(
                    "expected a {class} error, got: {e} (classes: {})",
                    known.join(", ")
                ));
            }
        }
    }
    report
}

const ALL_KINDS: [EvalErrorKind; 10] = [
    EvalErrorKind::Budget,
    EvalErrorKind::StackDepth,
    EvalErrorKind::Memory,
    EvalErrorKind::Timeout,
    EvalErrorKind::NonFinite,
    EvalErrorKind::BadReturn,
    EvalErrorKind::Type,
    EvalErrorKind::Arithmetic,
    EvalErrorKind::UndefinedFunction,
    EvalErrorKind::Runtime,
];

/// Which variables the program needs: those it reads, and what their exprs read, transitively.
fn needed(program: &RewardProgram, registry: &Registry) -> Vec<bool> {
    let mut need = vec![false; registry.len()];
    for r in program.reads() {
        if let Some(i) = registry.index_of(&r.name) {
            need[i.0] = true;
        }
    }
    // Expressions read only earlier variables, so one backwards pass closes the set.
    for (i, var) in registry.variables().iter().enumerate().rev() {
        if let (true, Derivation::Expr { reads, .. }) = (need[i], &var.derivation) {
            for r in reads {
                need[r.0] = true;
            }
        }
    }
    need
}

/// The frame `program` is evaluated on for the observation `obs` (variable name →
/// value), as a case's `obs` table gives it (see [`ObsFrames`]).
pub fn frame_for(
    program: &RewardProgram,
    registry: &Registry,
    obs: &BTreeMap<String, Value>,
) -> Result<Frame, Vec<String>> {
    ObsFrames::new(program, registry)
        .map_err(|e| vec![e.to_string()])?
        .frame(registry, obs)
}

/// Frames for observations given by name, as a case's `obs` table gives them: a
/// variable left out takes its registry default, a derived one is computed from its
/// `expr`. Hosts that take observations from elsewhere (the Python package) use it so
/// that a reward sees what `ogr reward test` shows it.
pub struct ObsFrames {
    needed: Vec<bool>,
    builder: FrameBuilder,
}

impl ObsFrames {
    /// The frames `program` (compiled against `registry`) is evaluated on.
    pub fn new(program: &RewardProgram, registry: &Registry) -> Result<Self, EvalError> {
        Ok(Self {
            needed: needed(program, registry),
            builder: FrameBuilder::new(registry)?,
        })
    }

    /// The frame of `obs`, or every problem with its values (an unknown name, a wrong
    /// type, a value outside the range, a needed source variable without a default left
    /// out), each starting `obs.NAME:`.
    pub fn frame(
        &mut self,
        registry: &Registry,
        obs: &BTreeMap<String, Value>,
    ) -> Result<Frame, Vec<String>> {
        let needed = &self.needed;
        let mut problems = Vec::new();
        let mut frame = Frame::defaults(registry);
        let mut given = vec![false; registry.len()];
        for (name, value) in obs {
            let Some(index) = registry.index_of(name) else {
                problems.push(format!("obs.{name}: the registry has no variable `{name}`"));
                continue;
            };
            let var = registry.get(index);
            let v = match (var.ty, value) {
                (VarType::Bool, Value::Boolean(b)) => f64::from(u8::from(*b)),
                (VarType::Int, Value::Integer(i)) => *i as f64,
                (VarType::Float, Value::Float(f)) => *f,
                (VarType::Float, Value::Integer(i)) => *i as f64,
                (ty, v) => {
                    problems.push(format!(
                        "obs.{name}: is {ty}, but the case gives a {}",
                        v.type_str()
                    ));
                    continue;
                }
            };
            if let Some((lo, hi)) = var.range.filter(|(lo, hi)| !(*lo..=*hi).contains(&v)) {
                problems.push(format!(
                    "obs.{name} = {v} is outside the registry's range [{lo}, {hi}]"
                ));
                continue;
            }
            frame.set(index, v);
            given[index.0] = true;
        }
        for (i, var) in registry.variables().iter().enumerate() {
            if needed[i]
                && !given[i]
                && var.default.is_none()
                && matches!(var.derivation, Derivation::Source { .. })
            {
                problems.push(format!(
                    "obs.{}: not given, and the registry has no default for it",
                    var.name
                ));
            }
        }
        if !problems.is_empty() {
            return Err(problems);
        }
        self.builder
            .compute_derived_except(&mut frame, &given)
            .map_err(|e| vec![e.to_string()])?;
        Ok(frame)
    }
}
