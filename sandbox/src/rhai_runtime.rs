//! The Rhai reward runtime: compile once, evaluate many times.
//!
//! The observation reaches a script as one value of the custom type [`ObsValues`]
//! (the frame's values), living in a persistent [`Scope`]; each registry variable
//! has a getter that reads its slot by index, typed as the registry says. The
//! runtime keeps Rhai's global state and function-resolution caches between calls,
//! so a call does no set-up work.
//!
//! Two evaluation plans, chosen when the script is compiled:
//!
//! * **straight line** — the usual shape, "`let`s, then a map literal", with no early
//!   `return`: the body's statements run directly in the scope, then each component
//!   expression of the map literal is evaluated on its own. No function call frame,
//!   no map is built, component names are resolved once.
//! * **call** — any other shape: `reward(obs)` is called and the returned map is read.
//!   Keys are matched to the component list (new keys extend it).
//!
//! Both plans give the same answers; the tests run every example through both.

use crate::analysis::{analyse_reward, line_col, straight_line_body, ObsRead};
use crate::error::{CompileError, EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::lowered::{lower, Helpers, Locals, Lowered};
use crate::registry::{Registry, VarType};
use crate::rhai_engine::{sandboxed_engine, WallClock, TIMEOUT_TOKEN};
use crate::script_log::{ScriptLog, SharedLog};
use crate::source_text::LineCol;
use rhai::{
    Caches, Dynamic, Engine, EvalAltResult, Expr, GlobalRuntimeState, Map, Position, Scope, Stmt,
    AST, FLOAT, INT,
};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// The observation as scripts see it: the frame's values, read through getters.
#[derive(Debug, Clone, Default)]
pub struct ObsValues(Vec<f64>);

/// A Rhai engine with the registry's getters, plus the state kept between calls.
pub(crate) struct RhaiCore {
    pub(crate) engine: Engine,
    global: GlobalRuntimeState,
    caches: Caches,
    scope: Scope<'static>,
    clock: Arc<WallClock>,
    pub(crate) log: SharedLog,
}

impl RhaiCore {
    /// An engine over `registry` with `limits`, and a scope holding `obs`.
    pub(crate) fn new(registry: &Registry, limits: &Limits) -> Self {
        let log: SharedLog = Arc::new(Mutex::new(ScriptLog::new(
            limits.max_log_lines,
            limits.max_log_line_len,
        )));
        let clock = Arc::new(WallClock::default());
        let mut engine = sandboxed_engine(limits, log.clone(), clock.clone());
        engine.register_type_with_name::<ObsValues>("Observation");
        for (i, var) in registry.variables().iter().enumerate() {
            match var.ty {
                VarType::Float => {
                    engine.register_get(&var.name, move |o: &mut ObsValues| -> FLOAT { o.0[i] })
                }
                VarType::Int => engine
                    .register_get(&var.name, move |o: &mut ObsValues| -> INT { o.0[i] as INT }),
                VarType::Bool => engine.register_get(&var.name, move |o: &mut ObsValues| -> bool {
                    o.0[i] != 0.0
                }),
            };
        }
        let global = engine.new_global_runtime_state();
        let mut scope = Scope::new();
        scope.push(crate::analysis::OBS, ObsValues(vec![0.0; registry.len()]));
        Self {
            engine,
            global,
            caches: Caches::new(),
            scope,
            clock,
            log,
        }
    }

    /// Makes the script functions of `ast` callable from evaluated statements.
    pub(crate) fn link(&mut self, ast: &AST) {
        self.global.lib.push(ast.shared_lib().clone());
    }

    /// The observation values the next evaluation reads.
    pub(crate) fn obs_mut(&mut self) -> &mut Vec<f64> {
        let obs = self
            .scope
            .get_value_mut::<ObsValues>(crate::analysis::OBS)
            .expect("the scope always holds obs at its base");
        &mut obs.0
    }

    /// Starts an evaluation: fresh budgets, `obs` alone in the scope.
    pub(crate) fn begin(&mut self) {
        self.global.num_operations = 0;
        self.global.level = 0;
        self.global.scope_level = 0;
        self.scope.rewind(1);
        self.clock.reset();
    }

    /// Runs `stmts` in the current scope (whose `let`s stay for later statements).
    pub(crate) fn run(&mut self, stmts: &[Stmt]) -> Result<Dynamic, Box<EvalAltResult>> {
        #[allow(deprecated)]
        self.engine
            .eval_statements_raw(&mut self.global, &mut self.caches, &mut self.scope, stmts)
    }
}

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
    components: Vec<String>,
    values: Vec<f64>,
    reads: Vec<ObsRead>,
    not_lowered: Option<String>,
    _ast: AST,
}

/// What a script reads before it is bound to a registry: the analysis alone.
pub(crate) fn analyse_source(
    source: &str,
    origin: &str,
    limits: &Limits,
) -> Result<(AST, Vec<ObsRead>), CompileError> {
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
    engine.set_optimization_level(rhai::OptimizationLevel::None);
    let ast = engine
        .compile(source)
        .map_err(|e| CompileError::new(origin, line_col(e.position()), e.err_type().to_string()))?;
    let shape = analyse_reward(&ast, origin)?;
    Ok((ast, shape.reads))
}

impl RhaiReward {
    /// Compiles `source` against `registry`. Every variable it reads must exist
    /// (callers check [`analyse_source`]'s reads first and file review requests).
    pub fn compile(
        source: &str,
        origin: &str,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, CompileError> {
        let (_, reads) = analyse_source(source, origin, limits)?;
        if let Some(missing) = reads.iter().find(|r| registry.index_of(&r.name).is_none()) {
            return Err(CompileError::new(
                origin,
                missing.pos,
                format!("`obs.{}` is not a registry variable", missing.name),
            ));
        }
        let mut core = RhaiCore::new(registry, limits);
        let ast = core.engine.compile(source).map_err(|e| {
            CompileError::new(origin, line_col(e.position()), e.err_type().to_string())
        })?;
        core.link(&ast);
        let reward = ast
            .iter_fn_def()
            .find(|f| f.name == "reward" && f.params.len() == 1)
            .expect("analysis guarantees fn reward(obs)");
        // The body, compiled on its own as top-level statements, padded so that its
        // positions are those of the original script.
        let body_ast = compile_body(
            &core.engine,
            source,
            reward.body.start_position(),
            reward.body.end_position(),
        )
        .map_err(|e| CompileError::new(origin, line_col(e.position()), e.err_type().to_string()))?;
        let body = body_ast.statements();
        let helpers = helper_bodies(&core.engine, &ast, source).map_err(|e| {
            CompileError::new(origin, line_col(e.position()), e.err_type().to_string())
        })?;
        let (plan, components, not_lowered) = if straight_line_body(body) {
            let (interpreted, names) = straight_plan(body);
            match lower(body, &helpers, registry, limits.max_call_depth) {
                Ok(program) => {
                    let locals = program.locals();
                    let plan = Plan::Lowered {
                        program: Box::new(program),
                        locals,
                        interpreted: Box::new(interpreted),
                    };
                    (plan, names, None)
                }
                Err(why) => (interpreted, names, Some(why)),
            }
        } else {
            let call = core
                .engine
                .compile("reward(obs)")
                .expect("a fixed, valid call");
            let pos = body
                .first()
                .map_or(LineCol::default(), |s| line_col(s.position()));
            let plan = Plan::Call {
                call: call.statements().to_vec(),
                pos,
            };
            let why = "the body is not `let`s then one map literal (an early `return`, say)";
            (plan, Vec::new(), Some(why.to_string()))
        };
        let values = vec![0.0; components.len()];
        Ok(Self {
            core,
            plan,
            components,
            values,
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
        self.core.obs_mut().copy_from_slice(frame.values());
        self.core.begin();
        match &self.plan {
            Plan::Lowered { .. } => unreachable!("handled above"),
            Plan::Straight { prefix, parts } => {
                let _ = self.core.run(prefix).map_err(|e| map_rhai_error(&e))?;
                let mut total = 0.0;
                for (k, (stmts, pos)) in parts.iter().enumerate() {
                    let name = &self.components[k];
                    let value = self
                        .core
                        .run(stmts)
                        .map_err(|e| map_rhai_error(&e).in_component(name.as_str()))?;
                    let v = component_number(&value, name, *pos)?;
                    self.values[k] = v;
                    total += v;
                }
                Ok(total)
            }
            Plan::Call { call, pos } => {
                let value = self.core.run(call).map_err(|e| map_rhai_error(&e))?;
                let pos = *pos;
                let map = value.try_cast::<Map>().ok_or_else(|| {
                    EvalError::new(
                        EvalErrorKind::BadReturn,
                        "`reward` must return a map of components, e.g. #{ progress: 1.0 }",
                    )
                    .at(pos)
                })?;
                self.values.iter_mut().for_each(|v| *v = 0.0);
                let mut total = 0.0;
                for (key, value) in &map {
                    let v = component_number(value, key, pos)?;
                    let k = match self.components.iter().position(|c| c == key.as_str()) {
                        Some(k) => k,
                        None => {
                            self.components.push(key.to_string());
                            self.values.push(0.0);
                            self.components.len() - 1
                        }
                    };
                    self.values[k] = v;
                    total += v;
                }
                Ok(total)
            }
        }
    }
}

/// The straight-line plan for a body known to be `let`s then a map literal.
fn straight_plan(body: &[Stmt]) -> (Plan, Vec<String>) {
    let (last, prefix) = body.split_last().expect("checked by straight_line_body");
    let (Stmt::Expr(map), Some(entries)) = (last, map_entries(last)) else {
        unreachable!("checked by straight_line_body")
    };
    let _ = map;
    let mut names = Vec::new();
    let mut parts = Vec::new();
    for (key, expr) in entries {
        names.push(key.name.to_string());
        parts.push((
            vec![Stmt::Expr(Box::new(expr.clone()))],
            line_col(expr.position()),
        ));
    }
    let plan = Plan::Straight {
        prefix: prefix.to_vec(),
        parts,
    };
    (plan, names)
}

fn map_entries(stmt: &Stmt) -> Option<&[(rhai::Ident, Expr)]> {
    match stmt {
        Stmt::Expr(e) => match e.as_ref() {
            Expr::Map(entries, _) => Some(&entries.0),
            _ => None,
        },
        _ => None,
    }
}

/// Every script function but `reward`, by (name, arity): its parameters and its body
/// compiled as top-level statements (for inlining into the lowered form).
fn helper_bodies(
    engine: &Engine,
    ast: &AST,
    source: &str,
) -> Result<Helpers, Box<rhai::ParseError>> {
    let mut out = HashMap::new();
    for f in ast.iter_fn_def() {
        if f.name == "reward" && f.params.len() == 1 {
            continue;
        }
        let body = compile_body(
            engine,
            source,
            f.body.start_position(),
            f.body.end_position(),
        )?;
        let params = f.params.iter().map(|p| p.to_string()).collect();
        out.insert((f.name.to_string(), f.params.len()), (params, body));
    }
    Ok(out)
}

/// Compiles the text between the braces at `open` and `close` of `source` as a
/// top-level script, padded with blank lines and spaces so positions are unchanged.
fn compile_body(
    engine: &Engine,
    source: &str,
    open: Position,
    close: Position,
) -> Result<AST, Box<rhai::ParseError>> {
    let start = offset_of(source, line_col(open)).map_or(0, |o| o + 1);
    let end = offset_of(source, line_col(close))
        .unwrap_or(source.len())
        .max(start);
    let open = line_col(open);
    let mut padded = "\n".repeat(open.line.saturating_sub(1) as usize);
    padded.push_str(&" ".repeat(open.col as usize));
    padded.push_str(&source[start..end]);
    engine.compile(padded).map_err(Box::new)
}

/// The byte offset of a 1-based line and column (counted in characters).
fn offset_of(text: &str, pos: LineCol) -> Option<usize> {
    if !pos.is_known() {
        return None;
    }
    let mut line_start = 0;
    for _ in 1..pos.line {
        line_start += text[line_start..].find('\n')? + 1;
    }
    let line = &text[line_start..];
    let col = (pos.col.max(1) - 1) as usize;
    line.char_indices().nth(col).map(|(i, _)| line_start + i)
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
                "component `{name}` is a {}, not a number",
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
            format!("component `{name}` is {v}"),
        )
        .in_component(name)
        .at(pos))
    }
}

/// Maps a Rhai error to the sandbox's error classes, keeping the innermost position.
pub(crate) fn map_rhai_error(err: &EvalAltResult) -> EvalError {
    use EvalAltResult as E;
    let pos: Position = err.position();
    let kind = match err {
        E::ErrorInFunctionCall(_, _, inner, _) => {
            let mut e = map_rhai_error(inner);
            if !e.pos.is_known() {
                e.pos = line_col(pos);
            }
            return e;
        }
        E::ErrorTooManyOperations(_) => EvalErrorKind::Budget,
        E::ErrorStackOverflow(_) => EvalErrorKind::StackDepth,
        E::ErrorDataTooLarge(..) | E::ErrorTooManyVariables(_) => EvalErrorKind::Memory,
        E::ErrorTerminated(token, _)
            if token
                .clone()
                .into_string()
                .is_ok_and(|s| s == TIMEOUT_TOKEN) =>
        {
            EvalErrorKind::Timeout
        }
        E::ErrorArithmetic(..) => EvalErrorKind::Arithmetic,
        E::ErrorFunctionNotFound(..) => EvalErrorKind::UndefinedFunction,
        E::ErrorMismatchDataType(..)
        | E::ErrorMismatchOutputType(..)
        | E::ErrorIndexingType(..)
        | E::ErrorDotExpr(..)
        | E::ErrorFor(..) => EvalErrorKind::Type,
        _ => EvalErrorKind::Runtime,
    };
    EvalError::new(kind, err.to_string()).at(line_col(pos))
}
