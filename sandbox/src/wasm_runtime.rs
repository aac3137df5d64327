//! The WebAssembly reward runtime (wasmtime, no WASI).
//!
//! # The reward ABI
//!
//! A reward module may import exactly two kinds of function, and export one:
//!
//! * `(import "obs" "<variable>" (func (result f64)))` — reads a registry variable
//!   (ints as whole numbers, bools as 0 or 1). A name the registry lacks goes down the
//!   same missing-variable path as in Rhai.
//! * `(import "reward" "<component>" (func (param f64)))` — adds a value to a reward
//!   component. A component's value in one evaluation is the sum of what was emitted to
//!   it (0 if nothing); the components are the module's `reward` imports, in order.
//! * `(export "reward" (func))` — computes one step's reward.
//!
//! Anything else imported is refused at compile time (no WASI, no other modules).
//! Each evaluation gets a fresh fuel budget and a wall-clock deadline (see
//! `wasm_clock`; fuel is charged per byte of a bulk operation, the deadline is the
//! backstop for everything fuel does not measure) — unless the
//! module's code is statically bounded within that budget and the mean-cost budget
//! (`Limits::wasm_max_mean_fuel`; no loops, no recursion, no indirect calls, no bulk
//! memory or table operations; see `wasm_bound`), in which case it runs without
//! metering, since the budget could never run out, and its bound is its cost. A start
//! function runs under the same fuel and deadline when the module is instantiated.
//! Before anything is compiled the module's shape is bounded (`wasm_limits`: functions,
//! locals, nesting, body size, table and element entries...), so compiling takes
//! bounded time and memory. Mutable globals are reset before every evaluation to
//! their value after instantiation. Component names are ASCII identifiers other than
//! `total`. Linear memory and tables are capped (`memory.grow` past the cap returns
//! -1); a trap leaves the host unhurt, its message is
//! wasmtime's reason, and the instance is rebuilt before the next call.
//!
//! ```wat
//! (module
//!   (import "obs" "ego_speed" (func $speed (result f64)))
//!   (import "reward" "progress" (func $progress (param f64)))
//!   (func (export "reward")
//!     (call $progress (f64.mul (call $speed) (f64.const 0.1)))))
//! ```
//!
//! # How the imports are served: the module is rewritten
//!
//! Entering wasmtime costs about 28 ns here, a call into the host about 20 ns and even
//! a call into another instance about 2.4 ns: a reward with 14 observations and 8
//! components would spend more on its imports than on its own arithmetic. So nothing
//! is linked at all. At compile time, after the module is validated and checked against
//! the ABI, it is rewritten to import nothing (the `wasm_rewrite` module): it gains one
//! fixed page of memory of its own, exported as [`SLOTS_EXPORT`] (observation `k` at
//! byte `8 k`, component `j` at `8 (reads + j)`); every direct call of a getter becomes
//! a load from it and every direct call of a sink an add into it; the imports become
//! defined functions with the same bodies at the same function indices, for tables,
//! `ref.func` and exports. The host writes the step's observations into the page and
//! zeroes the components before the call, and reads the components after it, through
//! a raw pointer into the page. The static bound (`wasm_bound`) is taken on the
//! rewritten code, which is what runs. The ABI the module sees does not change.

use crate::analysis::ObsRead;
use crate::error::{CompileError, EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::registry::{component_name_problem, Registry};
use crate::source_text::{escaped, LineCol};
use crate::wasm_clock;
pub use crate::wasm_page::SLOTS_EXPORT;
use crate::wasm_page::{Page, MAX_SLOTS};
use crate::wasm_rewrite::{self, Inline};
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};
use wasmparser::{ExternalKind, ValType};
use wasmtime::{Config, Engine, Instance, Module, ResourceLimiter, Store, Trap, TypedFunc};

/// The module name observation getters are imported from.
pub const OBS_MODULE: &str = "obs";
/// The module name component sinks are imported from.
pub const REWARD_MODULE: &str = "reward";
/// The exported entry point.
pub const ENTRY: &str = "reward";

/// A wasmtime engine configured for rewards; one per native-stack limit, shared.
pub(crate) fn wasm_engine(limits: &Limits) -> Result<Engine, String> {
    static ENGINES: OnceLock<Mutex<HashMap<usize, Engine>>> = OnceLock::new();
    let engines = ENGINES.get_or_init(Default::default);
    let mut engines = engines
        .lock()
        .map_err(|_| "the engine cache is poisoned".to_string())?;
    if let Some(e) = engines.get(&limits.wasm_stack_bytes) {
        return Ok(e.clone());
    }
    let mut config = Config::new();
    config
        .consume_fuel(true)
        .epoch_interruption(true)
        .max_wasm_stack(limits.wasm_stack_bytes)
        .cranelift_opt_level(wasmtime::OptLevel::Speed);
    let engine = Engine::new(&config).map_err(|e| format!("cannot configure wasmtime: {e}"))?;
    wasm_clock::tick(&engine);
    engines.insert(limits.wasm_stack_bytes, engine.clone());
    Ok(engine)
}

/// Caps on what one module instance may allocate. Growth past a cap is refused as
/// WebAssembly says: `memory.grow` and `table.grow` return -1 and the module goes on;
/// at instantiation (a declared minimum past the cap) it fails, of class `memory`.
struct Caps {
    memory_bytes: usize,
    table_elements: usize,
    /// Whether a growth was refused since the last call began (a trap that follows
    /// is then of class `memory`).
    denied: bool,
}

impl ResourceLimiter for Caps {
    fn memory_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _max: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired > self.memory_bytes {
            self.denied = true;
            return Ok(false);
        }
        Ok(true)
    }

    fn table_growing(
        &mut self,
        _current: usize,
        desired: usize,
        _max: Option<usize>,
    ) -> wasmtime::Result<bool> {
        if desired > self.table_elements {
            self.denied = true;
            return Ok(false);
        }
        Ok(true)
    }

    // The reward module, rewritten to import nothing.
    fn instances(&self) -> usize {
        1
    }

    fn tables(&self) -> usize {
        4
    }

    // The module's own memory (at most one) and the slot memory added by the rewrite.
    fn memories(&self) -> usize {
        2
    }
}

/// The imports and exports of a reward module, checked against the ABI.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ModuleShape {
    /// Observation getters, in import order.
    pub reads: Vec<ObsRead>,
    /// Component sinks, in import order.
    pub components: Vec<String>,
    /// Whether evaluations run under fuel (false when the module's run time is
    /// statically bounded within the budget, see `wasm_bound`).
    pub metered: bool,
    /// The static bound on one evaluation's fuel, when the code has one.
    pub bound: Option<u64>,
    /// The mutable globals, reset before every evaluation to their value after
    /// instantiation, so no evaluation sees state another left.
    pub mutable_globals: Vec<u32>,
}

/// Compiles a module (`.wat` text or `.wasm` binary): validates it, checks it against
/// the ABI, rewrites it to import nothing (see `wasm_rewrite`) and compiles the result.
pub(crate) fn compile_module(
    bytes: &[u8],
    origin: &str,
    limits: &Limits,
) -> Result<(Module, ModuleShape), CompileError> {
    let fail = |m: String| CompileError::new(origin, LineCol::default(), m);
    if bytes.len() > limits.max_source_bytes {
        return Err(fail(format!(
            "the module is {} bytes; the limit is {} bytes",
            bytes.len(),
            limits.max_source_bytes
        )));
    }
    let binary = assemble(bytes).map_err(|(m, pos)| CompileError::new(origin, pos, m))?;
    let invalid = |m: String| fail(format!("not a valid WebAssembly module: {m}"));
    // The shape is bounded before anything costs more than one pass over the bytes.
    crate::wasm_limits::within_compile_bounds(&binary, limits).map_err(&fail)?;
    Module::validate(&wasm_engine(limits).map_err(&fail)?, &binary)
        .map_err(|e| invalid(first_line(&e)))?;
    let iface = wasm_rewrite::interface(&binary).map_err(invalid)?;
    let mut reads = Vec::new();
    let mut components = Vec::new();
    // Per function import: a read (`Ok`) or a component (`Err`), by position.
    let mut kinds: Vec<Result<usize, usize>> = Vec::new();
    for &(m, n, ty) in &iface.imports {
        // Names as they may be printed (a name is any UTF-8, escape sequences included).
        let (em, en) = (escaped(m), escaped(n));
        let Some(ty) = ty.and_then(|t| iface.func_type(t)) else {
            return Err(fail(format!("import `{em}.{en}` is not a function: a reward module imports only functions from `obs` and `reward`")));
        };
        let is_f64 = |v: &[ValType]| v.len() == 1 && matches!(v[0], ValType::F64);
        let (params, results) = (ty.params(), ty.results());
        match m {
            OBS_MODULE if params.is_empty() && is_f64(results) => {
                kinds.push(Ok(reads.len()));
                reads.push(ObsRead {
                    name: n.to_string(),
                    pos: LineCol::default(),
                });
            }
            OBS_MODULE => return Err(fail(format!("import `obs.{en}` has the wrong signature: observation getters are `(func (result f64))`"))),
            REWARD_MODULE if is_f64(params) && results.is_empty() => {
                if let Some(why) = component_name_problem(n) {
                    return Err(fail(format!("import `reward.{en}`: {why}")));
                }
                kinds.push(Err(components.len()));
                components.push(n.to_string());
            }
            REWARD_MODULE => return Err(fail(format!("import `reward.{en}` has the wrong signature: component sinks are `(func (param f64))`"))),
            _ => return Err(fail(format!("import `{em}.{en}` is outside `obs` and `reward`: a reward module may import nothing else"))),
        }
    }
    let entry = iface.exports.iter().find(|e| e.0 == ENTRY);
    match entry.map(|&(_, kind, index)| (kind, iface.function_type(index))) {
        Some((ExternalKind::Func | ExternalKind::FuncExact, Some(ty)))
            if ty.params().is_empty() && ty.results().is_empty() => {}
        Some(_) => {
            return Err(fail(format!(
                "export `{ENTRY}` must be a function with no parameters and no results"
            )))
        }
        None => {
            return Err(fail(format!(
                "missing export: the module must export a function `{ENTRY}`"
            )))
        }
    }
    if let Some(e) = iface
        .exports
        .iter()
        .find(|e| e.0.starts_with(wasm_rewrite::GLOBAL_EXPORT_PREFIX))
    {
        return Err(fail(format!(
            "export `{}` is reserved: the sandbox exports the module's mutable globals under names starting `{}`",
            escaped(e.0),
            wasm_rewrite::GLOBAL_EXPORT_PREFIX
        )));
    }
    if iface.exports.iter().any(|e| e.0 == SLOTS_EXPORT) {
        return Err(fail(format!(
            "export `{SLOTS_EXPORT}` is reserved: the sandbox exports the module's observation and component slots under that name"
        )));
    }
    if reads.len() + components.len() > MAX_SLOTS {
        return Err(fail(format!(
            "the module imports more than {MAX_SLOTS} observations and components"
        )));
    }
    let slot = |k: usize| (8 * k) as u32;
    let inlines: Vec<Inline> = kinds
        .iter()
        .map(|k| match *k {
            Ok(r) => Inline::Load(slot(r)),
            Err(c) => Inline::Add(slot(reads.len() + c)),
        })
        .collect();
    let rewritten = wasm_rewrite::rewrite(&binary, &iface, &inlines)
        .map_err(|e| fail(format!("cannot inline the module's imports: {e}")))?;
    // Bounded on the rewritten code, which is what runs (its imports are inlined).
    // Within the mean-cost budget as well, so that an unmetered module's cost per
    // evaluation is known without fuel: its bound (see `trial`).
    let bound = crate::wasm_bound::instruction_bound(&rewritten, ENTRY);
    let metered = bound.is_none_or(|b| b > limits.wasm_fuel.min(limits.wasm_max_mean_fuel));
    let engine = if metered {
        wasm_engine(limits)
    } else {
        crate::compiled::fuel_free_engine(limits.wasm_stack_bytes)
    }
    .map_err(fail)?;
    let module = Module::new(&engine, &rewritten).map_err(|e| {
        fail(format!(
            "cannot compile the module once its imports are inlined: {}",
            first_line(&e)
        ))
    })?;
    Ok((
        module,
        ModuleShape {
            reads,
            components,
            metered,
            bound,
            mutable_globals: iface.mutable_globals.clone(),
        },
    ))
}

/// The binary of `bytes`: a binary module as it is, text assembled (so the code can
/// be read). Text that does not assemble is refused with the text parser's message
/// and position, not the binary reader's ("magic header not detected").
fn assemble(bytes: &[u8]) -> Result<std::borrow::Cow<'_, [u8]>, (String, LineCol)> {
    if bytes.starts_with(b"\0asm") {
        return Ok(std::borrow::Cow::Borrowed(bytes));
    }
    wat::parse_bytes(bytes).map_err(|e| {
        // The parser renders `message\n --> file:line:col` and an excerpt.
        let text = e.to_string();
        let message = text.lines().next().unwrap_or("").trim().to_string();
        let pos = text
            .lines()
            .find_map(|l| l.trim().strip_prefix("--> "))
            .and_then(|at| {
                let mut parts = at.rsplitn(3, ':');
                let col = parts.next()?.parse().ok()?;
                let line = parts.next()?.parse().ok()?;
                Some(LineCol::new(line, col))
            })
            .unwrap_or_default();
        (format!("not valid WebAssembly text: {message}"), pos)
    })
}

fn first_line(e: &wasmtime::Error) -> String {
    format!("{e:#}").lines().next().unwrap_or("").to_string()
}

/// What went wrong in a wasmtime run-time error: the trap's reason, or the innermost
/// cause (the outer message is only "error while executing at wasm backtrace:").
pub(crate) fn reason(e: &wasmtime::Error) -> String {
    match e.downcast_ref::<Trap>() {
        Some(trap) => trap.to_string(),
        None => e
            .root_cause()
            .to_string()
            .lines()
            .next()
            .unwrap_or("")
            .to_string(),
    }
}

/// A compiled WebAssembly reward, ready to evaluate against frames.
///
/// The module was rewritten at compile time to import nothing (see the module
/// documentation): its getters and sinks read and add into a slot memory of its own.
/// The host writes the observations there before the call and reads the components
/// after it, through a raw pointer, so an evaluation is one call into WebAssembly and
/// no other crossing.
pub struct WasmReward {
    module: Module,
    live: Live,
    shape: ModuleShape,
    /// The frame position of each `obs` import, in import order.
    read_index: Vec<usize>,
    values: Vec<f64>,
    /// Where an evaluation reads its components before they are checked (then swapped
    /// with `values`).
    spare: Vec<f64>,
    limits: Limits,
    /// Whether the last evaluation trapped (the instance is rebuilt before the next).
    poisoned: bool,
}

impl WasmReward {
    /// Instantiates an already compiled (or deserialised) module against `registry`.
    pub(crate) fn instantiate(
        module: Module,
        shape: ModuleShape,
        origin: &str,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, CompileError> {
        let fail = |m: String| CompileError::new(origin, LineCol::default(), m);
        let mut read_index = Vec::new();
        for read in &shape.reads {
            let index = registry.index_of(&read.name).ok_or_else(|| {
                fail(format!(
                    "`obs.{}` is not a registry variable",
                    escaped(&read.name)
                ))
            })?;
            read_index.push(index.0);
        }
        let live = new_instance(&module, &shape, limits)
            .map_err(|e| fail(format!("cannot instantiate the module: {}", e.message)))?;
        Ok(Self {
            values: vec![0.0; shape.components.len()],
            spare: vec![0.0; shape.components.len()],
            module,
            live,
            shape,
            read_index,
            limits: limits.clone(),
            poisoned: false,
        })
    }

    /// The variables the module reads.
    pub fn reads(&self) -> &[ObsRead] {
        &self.shape.reads
    }

    /// The component names, in the order of [`WasmReward::values`].
    pub fn components(&self) -> &[String] {
        &self.shape.components
    }

    /// The component values of the last successful evaluation.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Whether evaluations run under fuel (false for a module whose run time is bounded
    /// within the budget by its code alone).
    pub fn metered(&self) -> bool {
        self.shape.metered
    }

    /// The fuel the last successful evaluation consumed (metered), or the module's
    /// static bound on it (unmetered): one evaluation's deterministic cost.
    pub(crate) fn fuel_used(&self) -> u64 {
        match (self.shape.metered, self.shape.bound) {
            (false, Some(bound)) => bound,
            _ => {
                let left = self.live.store.get_fuel().unwrap_or(0);
                self.limits.wasm_fuel.saturating_sub(left)
            }
        }
    }

    /// Evaluates the reward on `frame`; returns the total.
    pub fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        if self.poisoned {
            self.live = new_instance(&self.module, &self.shape, &self.limits)?;
            self.poisoned = false;
        }
        let page = self.live.page;
        let reads = self.read_index.len();
        let obs = frame.values();
        for (k, &i) in self.read_index.iter().enumerate() {
            page.write(k, obs.get(i).copied().unwrap_or(0.0));
        }
        for k in 0..self.values.len() {
            page.write(reads + k, 0.0);
        }
        self.live.store.data_mut().denied = false;
        for (global, value) in &self.live.globals {
            global
                .set(&mut self.live.store, *value)
                .map_err(|e| EvalError::new(EvalErrorKind::Runtime, e.to_string()))?;
        }
        if self.shape.metered {
            self.live
                .store
                .set_fuel(self.limits.wasm_fuel)
                .map_err(|e| EvalError::new(EvalErrorKind::Runtime, e.to_string()))?;
            wasm_clock::arm(&mut self.live.store, &self.limits);
        }
        if let Err(e) = self.live.entry.call(&mut self.live.store, ()) {
            self.poisoned = true;
            return Err(map_trap(&e, self.live.store.data().denied));
        }
        // Read into the spare buffer, swapped in on success.
        let mut total = 0.0;
        for (k, v) in self.spare.iter_mut().enumerate() {
            *v = page.read(reads + k);
            total += *v;
        }
        // A finite sum means every component is finite: one test, not one per
        // component (measured: 5-8 ns less on the example reward).
        if !total.is_finite() {
            if let Some(k) = self.spare.iter().position(|v| !v.is_finite()) {
                // As the check component by component always did, the components
                // before the first non-finite one are updated.
                self.values[..k].copy_from_slice(&self.spare[..k]);
                let (name, v) = (&self.shape.components[k], self.spare[k]);
                return Err(EvalError::new(
                    EvalErrorKind::NonFinite,
                    format!("component `{}` is {v}", escaped(name)),
                )
                .in_component(name.as_str()));
            }
            return crate::error::finite_total(total);
        }
        std::mem::swap(&mut self.values, &mut self.spare);
        Ok(total)
    }
}

/// A fresh store with the (rewritten) reward module instantiated.
fn new_instance(module: &Module, shape: &ModuleShape, limits: &Limits) -> Result<Live, EvalError> {
    let runtime = |m: String| EvalError::new(EvalErrorKind::Runtime, m);
    let caps = Caps {
        memory_bytes: limits.wasm_memory_bytes,
        table_elements: limits.wasm_max_table_entries,
        denied: false,
    };
    let mut store = Store::new(module.engine(), caps);
    store.limiter(|caps| caps);
    // Instantiation runs the start function and data segments: it gets the same fuel
    // and wall-clock deadline as an evaluation.
    if shape.metered {
        store
            .set_fuel(limits.wasm_fuel)
            .map_err(|e| runtime(e.to_string()))?;
        wasm_clock::arm(&mut store, limits);
    }
    let instance =
        Instance::new(&mut store, module, &[]).map_err(|e| map_trap(&e, store.data().denied))?;
    let entry = instance
        .get_typed_func::<(), ()>(&mut store, ENTRY)
        .map_err(|e| runtime(format!("export `{ENTRY}`: {e}")))?;
    let memory = instance
        .get_memory(&mut store, SLOTS_EXPORT)
        .ok_or_else(|| runtime("the rewritten module exports no slot memory".into()))?;
    let slots = shape.reads.len() + shape.components.len();
    // SAFETY: the page is kept in `Live` next to `store`, which owns the memory, and
    // used only from `&mut WasmReward` methods between calls.
    let page = unsafe { Page::new(&memory, &store, slots) }.map_err(runtime)?;
    let mut globals = Vec::new();
    for &g in &shape.mutable_globals {
        let global = instance
            .get_global(&mut store, &wasm_rewrite::global_export(g))
            .ok_or_else(|| runtime(format!("the rewritten module does not export global {g}")))?;
        let value = global.get(&mut store);
        globals.push((global, value));
    }
    Ok(Live {
        store,
        entry,
        page,
        globals,
    })
}

/// One instantiation: the store, the reward's entry point, and the slot memory (a
/// pointer into `store`, see [`Page`]).
struct Live {
    store: Store<Caps>,
    entry: TypedFunc<(), ()>,
    page: Page,
    /// The mutable globals and their values after instantiation.
    globals: Vec<(wasmtime::Global, wasmtime::Val)>,
}

/// Maps a wasmtime error (usually a trap) to the sandbox's error classes.
fn map_trap(e: &wasmtime::Error, memory_denied: bool) -> EvalError {
    let kind = match e.downcast_ref::<Trap>() {
        // A refused growth returned -1; what failed after it is still its own class.
        // Without a trap (an instantiation whose declared minimum is past the cap),
        // the refusal is the reason.
        None if memory_denied => EvalErrorKind::Memory,
        Some(Trap::OutOfFuel) => EvalErrorKind::Budget,
        Some(Trap::Interrupt) => EvalErrorKind::Timeout,
        Some(Trap::StackOverflow) => EvalErrorKind::StackDepth,
        Some(
            Trap::IntegerOverflow | Trap::IntegerDivisionByZero | Trap::BadConversionToInteger,
        ) => EvalErrorKind::Arithmetic,
        Some(Trap::MemoryOutOfBounds | Trap::TableOutOfBounds | Trap::AllocationTooLarge) => {
            EvalErrorKind::Memory
        }
        Some(Trap::BadSignature | Trap::IndirectCallToNull | Trap::NullReference) => {
            EvalErrorKind::Type
        }
        _ => EvalErrorKind::Runtime,
    };
    EvalError::new(kind, reason(e))
}

#[cfg(test)]
mod tests {
    use super::compile_module;
    use crate::limits::Limits;

    fn metered(wat: &str) -> bool {
        compile_module(wat.as_bytes(), "test.wat", &Limits::default())
            .unwrap()
            .1
            .metered
    }

    #[test]
    fn the_bound_is_taken_on_the_rewritten_module() {
        // Getters and sinks are inlined: straight-line code stays unmetered.
        assert!(!metered(
            r#"(module (import "obs" "v" (func $v (result f64)))
              (import "reward" "c" (func $c (param f64)))
              (func (export "reward") (call $c (call $v)) (call $c (call $v))))"#
        ));
        // Loops and indirect calls keep fuel.
        assert!(metered(
            r#"(module (import "reward" "c" (func $c (param f64)))
              (func (export "reward") (loop $l (call $c (f64.const 1)) (br $l))))"#
        ));
        assert!(metered(
            r#"(module (type $t (func (param f64))) (import "reward" "c" (func $c (type $t)))
              (table 1 funcref) (elem (i32.const 0) func $c)
              (func (export "reward") (call_indirect (type $t) (f64.const 1) (i32.const 0))))"#
        ));
    }

    #[test]
    fn the_overtaking_example_runs_without_fuel() {
        let wat = include_str!("../../examples/rewards/overtaking.wat");
        assert!(!metered(wat));
    }
}
