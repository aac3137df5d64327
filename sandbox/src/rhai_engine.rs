//! The locked-down Rhai engine every script and registry expression runs in, and the
//! state a runtime keeps around it between calls.
//!
//! Starts from [`Engine::new_raw`] (no packages, no module resolver, no print) and
//! registers only pure packages: arithmetic, logic, maths, strings, arrays, maps and
//! ranges. Left out on purpose: `LanguageCorePackage` (it has `sleep`, `Fn`, `call`),
//! time, modules, `eval`. Rhai itself has no file, network or process access.
//! `print` and `debug` go to a bounded [`ScriptLog`](crate::ScriptLog).
//!
//! Every built-in that allocates by a size the script chooses checks that size against
//! the limits before allocating: Rhai's own checks hold for strings, but array `pad`
//! computes its new size with unchecked arithmetic, so a length near 2^62 overflows
//! into a capacity the allocator aborts on; the engine's own `pad` (registered over
//! the package's) refuses it first. Anything that still panics inside Rhai is caught
//! by [`RhaiCore::run`] and becomes an error of class `runtime`.
//!
//! [`RhaiCore`] is the engine of one runtime with the registry's getters, its persistent
//! scope (holding the observation as [`ObsValues`]), global state and caches;
//! [`map_rhai_error`] maps Rhai's errors onto the sandbox's classes.

use crate::analysis::{line_col, OBS};
use crate::error::{EvalError, EvalErrorKind};
use crate::limits::Limits;
use crate::registry::{Registry, VarType};
use crate::script_log::{log_line, ScriptLog, SharedLog};
use rhai::packages::{
    ArithmeticPackage, BasicArrayPackage, BasicIteratorPackage, BasicMapPackage, BasicMathPackage,
    BasicStringPackage, LogicPackage, MoreStringPackage, Package,
};
use rhai::{
    Array, Caches, Dynamic, Engine, EvalAltResult, GlobalRuntimeState, NativeCallContext,
    OptimizationLevel, Position, Scope, Stmt, AST, FLOAT, INT,
};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// How many operations pass between two looks at the clock.
const CLOCK_EVERY_OPS: u64 = 4096;

/// The wall-clock guard of one runtime: the clock starts at the first check of an
/// evaluation (after [`CLOCK_EVERY_OPS`] operations), so short evaluations never read it.
#[derive(Debug, Default)]
pub(crate) struct WallClock {
    started_ns: AtomicU64,
}

impl WallClock {
    /// Forgets the previous evaluation's start; called before every evaluation.
    pub(crate) fn reset(&self) {
        self.started_ns.store(0, Ordering::Relaxed);
    }

    /// Whether the current evaluation has run longer than `limit_ns`.
    fn expired(&self, limit_ns: u64) -> bool {
        let now = monotonic_ns().max(1);
        match self.started_ns.load(Ordering::Relaxed) {
            0 => {
                self.started_ns.store(now, Ordering::Relaxed);
                false
            }
            start => now.saturating_sub(start) > limit_ns,
        }
    }
}

fn monotonic_ns() -> u64 {
    static BASE: OnceLock<Instant> = OnceLock::new();
    BASE.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

/// The marker value a terminated evaluation carries, so it maps to a timeout.
pub(crate) const TIMEOUT_TOKEN: &str = "ogr:wall-clock";

/// Builds the sandboxed engine with `limits`; `print` / `debug` go to `log`, and the
/// wall-clock guard to `clock`.
pub(crate) fn sandboxed_engine(limits: &Limits, log: SharedLog, clock: Arc<WallClock>) -> Engine {
    let mut engine = Engine::new_raw();
    for package in [
        ArithmeticPackage::new().as_shared_module(),
        LogicPackage::new().as_shared_module(),
        BasicMathPackage::new().as_shared_module(),
        BasicStringPackage::new().as_shared_module(),
        MoreStringPackage::new().as_shared_module(),
        BasicArrayPackage::new().as_shared_module(),
        BasicMapPackage::new().as_shared_module(),
        BasicIteratorPackage::new().as_shared_module(),
    ] {
        engine.register_global_module(package);
    }
    register_reward_math(&mut engine);
    register_size_guards(&mut engine);

    engine.set_optimization_level(OptimizationLevel::Full);
    engine.set_max_operations(limits.max_operations);
    engine.set_max_call_levels(limits.max_call_depth);
    engine.set_max_expr_depths(limits.max_expr_depth, limits.max_fn_expr_depth);
    engine.set_max_string_size(limits.max_string_len);
    engine.set_max_array_size(limits.max_array_len);
    engine.set_max_map_size(limits.max_map_len);
    engine.set_max_functions(limits.max_functions);
    engine.set_max_variables(limits.max_variables);
    engine.disable_symbol("eval");

    let print_log = log.clone();
    engine.on_print(move |s| log_line(&print_log, s));
    engine.on_debug(move |s, _, pos| log_line(&log, &format!("[debug {pos}] {s}")));

    let limit_ns = limits.wall_clock().as_nanos() as u64;
    engine.on_progress(move |ops| {
        if ops % CLOCK_EVERY_OPS == 0 && clock.expired(limit_ns) {
            Some(Dynamic::from(TIMEOUT_TOKEN))
        } else {
            None
        }
    });
    engine
}

/// Functions reward authors expect beyond Rhai's packages: `clamp`, `ceil`, `powf`.
fn register_reward_math(engine: &mut Engine) {
    engine.register_fn("clamp", |x: FLOAT, lo: FLOAT, hi: FLOAT| x.max(lo).min(hi));
    engine.register_fn("clamp", |x: INT, lo: INT, hi: INT| x.max(lo).min(hi));
    engine.register_fn("ceil", |x: FLOAT| x.ceil());
    engine.register_fn("powf", |x: FLOAT, y: FLOAT| x.powf(y));
}

/// Built-ins that size an allocation by a script's number, re-registered with the
/// check before the allocation (functions registered on the engine are found before
/// the packages').
fn register_size_guards(engine: &mut Engine) {
    engine.register_fn(
        "pad",
        |ctx: NativeCallContext,
         array: &mut Array,
         len: INT,
         item: Dynamic|
         -> Result<(), Box<EvalAltResult>> {
            let Ok(len) = usize::try_from(len) else {
                return Ok(());
            };
            if len <= array.len() {
                return Ok(());
            }
            let engine = ctx.engine();
            let pad = len - array.len();
            let (a, m, s) = array_sizes(array);
            let (ia, im, is) = data_sizes(&item);
            // Elements (each element and what it nests), map entries and string bytes
            // after padding; `None` when the sum does not even fit a `usize`.
            let grown = |now: usize, each: usize| each.checked_mul(pad)?.checked_add(now);
            let within =
                |size: Option<usize>, max: usize| size.is_some_and(|n| max == 0 || n <= max);
            if !within(grown(a, ia + 1), engine.max_array_size())
                || !within(grown(m, im), engine.max_map_size())
                || !within(grown(s, is), engine.max_string_size())
            {
                return Err(EvalAltResult::ErrorDataTooLarge(
                    "Size of array".to_string(),
                    ctx.call_position(),
                )
                .into());
            }
            array.resize(len, item);
            Ok(())
        },
    );
}

/// Array elements, map entries and string bytes: what Rhai's size limits count.
type Sizes = (usize, usize, usize);

/// The sizes of `array` and everything it nests.
fn array_sizes(array: &[Dynamic]) -> Sizes {
    array
        .iter()
        .fold((array.len(), 0, 0), |acc, v| add_sizes(acc, data_sizes(v)))
}

/// The sizes of `value` and everything it nests, counted the way Rhai counts them.
fn data_sizes(value: &Dynamic) -> Sizes {
    if let Some(array) = value.read_lock::<Array>() {
        return array_sizes(&array);
    }
    if let Some(map) = value.read_lock::<rhai::Map>() {
        return map
            .values()
            .fold((0, map.len(), 0), |acc, v| add_sizes(acc, data_sizes(v)));
    }
    if let Some(s) = value.read_lock::<rhai::ImmutableString>() {
        return (0, 0, s.len());
    }
    (0, 0, 0)
}

fn add_sizes((a, m, s): Sizes, (x, y, z): Sizes) -> Sizes {
    (
        a.saturating_add(x),
        m.saturating_add(y),
        s.saturating_add(z),
    )
}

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
        scope.push(OBS, ObsValues(vec![0.0; registry.len()]));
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
            .get_value_mut::<ObsValues>(OBS)
            .expect("the scope always holds obs at its base");
        &mut obs.0
    }

    /// Starts an evaluation at call level `level`: fresh budgets, `obs` alone in the
    /// scope. Statements of a function body run at level 1, as inside the call of that
    /// function, so helpers they call nest exactly as deep as from a real call.
    pub(crate) fn begin(&mut self, level: usize) {
        self.global.num_operations = 0;
        self.global.level = level;
        self.global.scope_level = 0;
        self.scope.rewind(1);
        self.clock.reset();
    }

    /// The operations Rhai counted since the last [`RhaiCore::begin`].
    pub(crate) fn operations(&self) -> u64 {
        self.global.num_operations
    }

    /// Runs `stmts` in the current scope (whose `let`s stay for later statements). A
    /// panic inside Rhai is caught and returned as an error of class `runtime`.
    pub(crate) fn run(&mut self, stmts: &[Stmt]) -> Result<Dynamic, EvalError> {
        let Self {
            engine,
            global,
            caches,
            scope,
            ..
        } = self;
        let result = catch_unwind(AssertUnwindSafe(|| {
            #[allow(deprecated)]
            engine.eval_statements_raw(global, caches, scope, stmts)
        }));
        match result {
            Ok(Ok(value)) => Ok(value),
            Ok(Err(e)) => Err(map_rhai_error(&e)),
            Err(panic) => Err(EvalError::new(
                EvalErrorKind::Runtime,
                format!("the interpreter failed: {}", panic_message(&panic)),
            )),
        }
    }
}

/// The text of a caught panic.
pub(crate) fn panic_message(panic: &Box<dyn std::any::Any + Send>) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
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

#[cfg(test)]
mod tests {
    use super::RhaiCore;
    use crate::error::EvalErrorKind;
    use crate::limits::Limits;
    use crate::registry::{Registry, SignalCatalogue, SignalInfo, VarType};

    #[test]
    fn a_panic_inside_the_interpreter_is_a_runtime_error_and_the_core_carries_on() {
        let signals = SignalCatalogue::new([SignalInfo::new("v", VarType::Float, "-")]);
        let text = "[[variable]]\nname = \"v\"\ntype = \"float\"\nunit = \"-\"\nrange = [0.0, 1.0]\ndescription = \"v\"\nsource = \"v\"\n";
        let registry = Registry::parse(text, "r.toml", &signals).unwrap();
        let mut core = RhaiCore::new(&registry, &Limits::default());
        core.engine
            .register_fn("explode", |_: f64| -> i64 { panic!("boom") });
        // Not foldable at compile time (the optimiser runs natives on constants).
        let boom = core.engine.compile("explode(obs.v)").unwrap();
        core.begin(0);
        let e = core.run(boom.statements()).unwrap_err();
        assert_eq!(e.kind, EvalErrorKind::Runtime);
        assert!(e.message.contains("boom"), "{}", e.message);
        let fine = core.engine.compile("40 + 2").unwrap();
        core.begin(0);
        assert_eq!(core.run(fine.statements()).unwrap().as_int(), Ok(42));
    }
}
