//! The locked-down Rhai engine every script and registry expression runs in.
//!
//! Starts from [`Engine::new_raw`] (no packages, no module resolver, no print) and
//! registers only pure packages: arithmetic, logic, maths, strings, arrays, maps and
//! ranges. Left out on purpose: `LanguageCorePackage` (it has `sleep`, `Fn`, `call`),
//! time, modules, `eval`. Rhai itself has no file, network or process access.
//! `print` and `debug` go to a bounded [`ScriptLog`](crate::ScriptLog).

use crate::limits::Limits;
use crate::script_log::{log_line, SharedLog};
use rhai::packages::{
    ArithmeticPackage, BasicArrayPackage, BasicIteratorPackage, BasicMapPackage, BasicMathPackage,
    BasicStringPackage, LogicPackage, MoreStringPackage, Package,
};
use rhai::{Dynamic, Engine, OptimizationLevel, FLOAT, INT};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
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
