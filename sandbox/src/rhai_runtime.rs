//! The Rhai reward runtime: parse once, derive every form from that one tree,
//! evaluate many times.
//!
//! `analyse_source` parses the script once and checks it ([`crate::analysis`]); the
//! AST it analysed is the only one: [`RhaiReward::compile`] optimises that AST (as
//! Rhai's own `compile` would) and derives every form from the optimised tree, never
//! from the source text again. Function bodies are the tree's own statements
//! (`crate::fn_bodies`).
//!
//! The observation reaches a script as one value of the custom type [`ObsValues`]
//! (the frame's values), living in a persistent scope; each registry variable has a
//! getter that reads its slot by index, typed as the registry says. The runtime keeps
//! Rhai's global state and function-resolution caches between calls.
//!
//! The interpreted plans, chosen when the script is compiled:
//!
//! * **straight line** — the usual shape, "statements, then a map literal", with no
//!   `return`: the body's statements run directly in the scope, at the call level of
//!   a function body (so helpers nest exactly as deep as from a call), then each
//!   component expression of the map literal is evaluated and checked on its own.
//! * **call** — any other shape: `reward(obs)` is called and the returned map is read
//!   in its (sorted) key order. Keys are matched to the component list (new keys
//!   extend it); when the script lowers, the list starts as the lowered one.
//!
//! On top, the **lowered** form (`crate::lowered`) when the script is in its subset,
//! with the interpreted plan kept as the reference.

use crate::analysis::{analyse_reward, line_col, straight_line_body, ObsRead};
use crate::error::{CompileError, EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::lowered::{helpers, lower, Locals, Lowered};
use crate::registry::{component_name_problem, Registry};
pub use crate::rhai_engine::ObsValues;
use crate::rhai_engine::{panic_message, sandboxed_engine, RhaiCore};
use crate::script_log::ScriptLog;
use crate::source_text::{escaped, LineCol};
use rhai::{Dynamic, Expr, Map, OptimizationLevel, Scope, Stmt, AST};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Arc, Mutex};

enum Plan {
    /// The statically typed form (see `lowered`), with the interpreted plan kept as
    /// the reference.
    Lowered {
        program: Box<Lowered>,
        locals: Locals,
        interpreted: Box<Plan>,
    },
    Straight {
        prefix: Vec<Stmt>,
        /// Each component's expression as a one-statement list, and its position.
        parts: Vec<(Vec<Stmt>, LineCol)>,
    },
    Call {
        call: Vec<Stmt>,
        pos: LineCol,
    },
}

/// A compiled Rhai reward, ready to evaluate against frames.
pub struct RhaiReward {
    core: RhaiCore,
    plan: Plan,
    /// `reward(obs)` as statements, for the call plan.
    call: Vec<Stmt>,
    /// Where the body of `reward` starts (non-finite components of the call plan).
    body_pos: LineCol,
    components: Vec<String>,
    values: Vec<f64>,
    reads: Vec<ObsRead>,
    not_lowered: Option<String>,
    _ast: AST,
}

/// A script parsed and checked once: the tree every form is derived from, and what
/// it reads.
pub(crate) struct Analysed {
    pub(crate) ast: AST,
    pub(crate) reads: Vec<ObsRead>,
}

/// Parses and checks `source` (not yet bound to a registry).
pub(crate) fn analyse_source(
    source: &str,
    origin: &str,
    limits: &Limits,
) -> Result<Analysed, CompileError> {
    if source.len() > limits.max_source_bytes {
        return Err(CompileError::new(
            origin,
            LineCol::default(),
            format!(
                "the script is {} bytes; the limit is {} bytes",
                source.len(),
                limits.max_source_bytes
            ),
        ));
    }
    // Analyse the unoptimised AST, so reads in branches the optimiser could drop still count.
    let mut engine = sandboxed_engine(
        limits,
        Arc::new(Mutex::new(ScriptLog::default())),
        Arc::default(),
    );
    engine.set_optimization_level(OptimizationLevel::None);
    let parsed = catch_unwind(AssertUnwindSafe(|| engine.compile(source))).map_err(|p| {
        CompileError::new(
            origin,
            LineCol::default(),
            format!("the parser failed: {}", panic_message(&p)),
        )
    })?;
    let ast = parsed
        .map_err(|e| CompileError::new(origin, line_col(e.position()), e.err_type().to_string()))?;
    let shape = analyse_reward(&ast, origin)?;
    Ok(Analysed {
        ast,
        reads: shape.reads,
    })
}

impl RhaiReward {
    /// Compiles `source` against `registry`. Every variable it reads must exist
    /// (callers check [`crate::check`]'s reads first and file review requests).
    pub fn compile(
        source: &str,
        origin: &str,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, CompileError> {
        let analysed = analyse_source(source, origin, limits)?;
        Self::from_analysed(analysed, origin, registry, limits)
    }

    /// Binds an analysed script to `registry`: every form from its one tree.
    pub(crate) fn from_analysed(
        analysed: Analysed,
        origin: &str,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, CompileError> {
        let Analysed { ast, reads } = analysed;
        if let Some(missing) = reads.iter().find(|r| registry.index_of(&r.name).is_none()) {
            return Err(CompileError::new(
                origin,
                missing.pos,
                format!("`obs.{}` is not a registry variable", missing.name),
            ));
        }
        let mut core = RhaiCore::new(registry, limits);
        // The optimiser runs native functions on constant arguments: guarded too.
        let ast = catch_unwind(AssertUnwindSafe(|| {
            core.engine
                .optimize_ast(&Scope::new(), ast, OptimizationLevel::Full)
        }))
        .map_err(|p| {
            CompileError::new(
                origin,
                LineCol::default(),
                format!("the optimiser failed: {}", panic_message(&p)),
            )
        })?;
        core.link(&ast);
        let call = core
            .engine
            .compile("reward(obs)")
            .expect("a fixed, valid call")
            .statements()
            .to_vec();
        let (plan, components, not_lowered, body_pos) = {
            let fns = helpers(&ast);
            let body = fns.get(&("reward", 1)).map(|h| h.body()).ok_or_else(|| {
                CompileError::new(
                    origin,
                    LineCol::default(),
                    "the script defines no `fn reward(obs)`",
                )
            })?;
            let pos = body
                .first()
                .map_or(LineCol::default(), |s| line_col(s.position()));
            let (interpreted, names) = if straight_line_body(body) {
                straight_plan(body)
            } else {
                let call = call.clone();
                (Plan::Call { call, pos }, Vec::new())
            };
            match lower(&fns, registry, limits) {
                Ok(program) => {
                    let names = program.outputs.iter().map(|o| o.name.clone()).collect();
                    let plan = Plan::Lowered {
                        locals: program.locals(),
                        program: Box::new(program),
                        interpreted: Box::new(interpreted),
                    };
                    (plan, names, None, pos)
                }
                Err(why) => (interpreted, names, Some(why), pos),
            }
        };
        // Names known before any evaluation are checked now; the call plan checks the
        // keys it meets for the first time.
        let named: Vec<(&str, LineCol)> = match &plan {
            Plan::Lowered { program, .. } => program
                .outputs
                .iter()
                .map(|o| (o.name.as_str(), o.pos))
                .collect(),
            Plan::Straight { parts, .. } => components
                .iter()
                .zip(parts)
                .map(|(c, (_, pos))| (c.as_str(), *pos))
                .collect(),
            Plan::Call { .. } => Vec::new(),
        };
        for (name, pos) in named {
            if let Some(why) = component_name_problem(name) {
                return Err(CompileError::new(origin, pos, why));
            }
        }
        Ok(Self {
            core,
            plan,
            call,
            body_pos,
            values: vec![0.0; components.len()],
            components,
            reads,
            not_lowered,
            _ast: ast,
        })
    }

    /// The lowered form, while the script is evaluated in it (what `compiled` compiles).
    pub(crate) fn lowered(&self) -> Option<&Lowered> {
        match &self.plan {
            Plan::Lowered { program, .. } => Some(program),
            _ => None,
        }
    }

    /// Why the script is not evaluated in lowered form (`None` when it is).
    pub fn not_lowered(&self) -> Option<&str> {
        self.not_lowered.as_deref()
    }

    /// Evaluates with the Rhai interpreter from now on, even where a lowered form
    /// exists: the reference the equivalence tests and benchmarks compare against.
    pub fn force_interpreter(&mut self) {
        let plan = std::mem::replace(
            &mut self.plan,
            Plan::Call {
                call: Vec::new(),
                pos: LineCol::default(),
            },
        );
        self.plan = match plan {
            Plan::Lowered { interpreted, .. } => *interpreted,
            other => other,
        };
    }

    /// Evaluates with the interpreter's call plan from now on (calling `reward(obs)`
    /// and reading the returned map), whatever the shape: for comparisons of the two
    /// interpreted plans. Components keep their names (values are matched by name).
    pub fn force_call_plan(&mut self) {
        self.force_interpreter();
        if !matches!(self.plan, Plan::Call { .. }) {
            self.plan = Plan::Call {
                call: self.call.clone(),
                pos: self.body_pos,
            };
        }
    }

    /// The variables the script reads.
    pub fn reads(&self) -> &[ObsRead] {
        &self.reads
    }

    /// The component names, in the order of [`RhaiReward::values`].
    pub fn components(&self) -> &[String] {
        &self.components
    }

    /// The component values of the last successful evaluation.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// How the script is evaluated: `lowered`, `straight line` or `call`.
    pub fn plan_name(&self) -> &'static str {
        match self.plan {
            Plan::Lowered { .. } => "lowered",
            Plan::Straight { .. } => "straight line",
            Plan::Call { .. } => "call",
        }
    }

    /// What the script printed so far.
    pub fn log(&self) -> ScriptLog {
        self.core.log.lock().map(|l| l.clone()).unwrap_or_default()
    }

    /// Evaluates the reward on `frame`; returns the total and leaves the components in
    /// [`RhaiReward::values`].
    pub fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        if let Plan::Lowered {
            program, locals, ..
        } = &mut self.plan
        {
            return program.evaluate(frame.values(), locals, &mut self.values);
        }
        self.interpret(frame)
    }

    /// Evaluates `frame` with the interpreter, whatever form the script runs in, and
    /// counts the operations Rhai spent: the deterministic cost of one evaluation
    /// (see `trial`). The interpreter is the reference every form agrees with.
    pub(crate) fn interpreted_operations(&mut self, frame: &Frame) -> Result<u64, EvalError> {
        self.interpret(frame)?;
        Ok(self.core.operations())
    }

    /// Runs the interpreted plan (the lowered form's reference, when it has one).
    fn interpret(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        self.core.obs_mut().copy_from_slice(frame.values());
        let plan = match &self.plan {
            Plan::Lowered { interpreted, .. } => interpreted.as_ref(),
            plan => plan,
        };
        match plan {
            Plan::Lowered { .. } => unreachable!("an interpreted plan is never lowered"),
            Plan::Straight { prefix, parts } => {
                // The body of `reward` runs as inside its call: at call level 1.
                self.core.begin(1);
                let _ = self.core.run(prefix)?;
                let mut total = 0.0;
                for (k, (stmts, pos)) in parts.iter().enumerate() {
                    let name = &self.components[k];
                    let value = self
                        .core
                        .run(stmts)
                        .map_err(|e| e.in_component(name.as_str()))?;
                    let v = component_number(&value, name, *pos)?;
                    self.values[k] = v;
                    total += v;
                }
                crate::error::finite_total(total)
            }
            Plan::Call { call, pos } => {
                self.core.begin(0);
                let value = self.core.run(call)?;
                let map = value.try_cast::<Map>().ok_or_else(|| {
                    EvalError::new(
                        EvalErrorKind::BadReturn,
                        "`reward` must return a map of components, e.g. #{ progress: 1.0 }",
                    )
                    .at(*pos)
                })?;
                self.values.iter_mut().for_each(|v| *v = 0.0);
                let mut total = 0.0;
                for (key, value) in &map {
                    let v = component_number(value, key, *pos)?;
                    let k = match self.components.iter().position(|c| c == key.as_str()) {
                        Some(k) => k,
                        None => {
                            if let Some(why) = component_name_problem(key) {
                                return Err(EvalError::new(EvalErrorKind::BadReturn, why).at(*pos));
                            }
                            self.components.push(key.to_string());
                            self.values.push(0.0);
                            self.components.len() - 1
                        }
                    };
                    self.values[k] = v;
                    total += v;
                }
                crate::error::finite_total(total)
            }
        }
    }
}

/// The straight-line plan for a body known to be statements then a map literal.
fn straight_plan(body: &[&Stmt]) -> (Plan, Vec<String>) {
    let Some((Stmt::Expr(last), prefix)) = body.split_last() else {
        unreachable!("checked by straight_line_body")
    };
    let Expr::Map(entries, _) = last.as_ref() else {
        unreachable!("checked by straight_line_body")
    };
    let mut names = Vec::new();
    let mut parts = Vec::new();
    for (key, expr) in &entries.0 {
        names.push(key.name.to_string());
        parts.push((
            vec![Stmt::Expr(Box::new(expr.clone()))],
            line_col(expr.position()),
        ));
    }
    let plan = Plan::Straight {
        prefix: prefix.iter().map(|s| (*s).clone()).collect(),
        parts,
    };
    (plan, names)
}

/// A component's value as a finite number, or the error that says why not.
fn component_number(value: &Dynamic, name: &str, pos: LineCol) -> Result<f64, EvalError> {
    let v = if let Ok(f) = value.as_float() {
        f
    } else if let Ok(i) = value.as_int() {
        i as f64
    } else {
        return Err(EvalError::new(
            EvalErrorKind::BadReturn,
            format!(
                "component `{}` is a {}, not a number",
                escaped(name),
                value.type_name()
            ),
        )
        .in_component(name)
        .at(pos));
    };
    if v.is_finite() {
        Ok(v)
    } else {
        Err(EvalError::new(
            EvalErrorKind::NonFinite,
            format!("component `{}` is {v}", escaped(name)),
        )
        .in_component(name)
        .at(pos))
    }
}
