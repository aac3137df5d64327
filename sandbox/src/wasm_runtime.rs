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
//! Each evaluation gets a fresh fuel budget — unless the module's code is statically
//! bounded within that budget (no loops, no recursion, no indirect calls; see
//! `wasm_bound`), in which case it runs without fuel metering, since the budget could
//! never run out; linear memory and tables are capped; a trap leaves the host unhurt
//! and the instance is rebuilt before the next call.
//! The imports are served by a generated bridge module (see [`WasmReward`]), so no
//! host function runs during an evaluation.
//!
//! ```wat
//! (module
//!   (import "obs" "ego_speed" (func $speed (result f64)))
//!   (import "reward" "progress" (func $progress (param f64)))
//!   (func (export "reward")
//!     (call $progress (f64.mul (call $speed) (f64.const 0.1)))))
//! ```

use crate::analysis::ObsRead;
use crate::error::{CompileError, EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::registry::Registry;
use crate::source_text::LineCol;
use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};
use wasmtime::{
    Config, Engine, ExternType, Instance, Linker, Memory, Module, ResourceLimiter, Store, Trap,
    TypedFunc, ValType,
};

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
        .max_wasm_stack(limits.wasm_stack_bytes)
        .cranelift_opt_level(wasmtime::OptLevel::Speed);
    let engine = Engine::new(&config).map_err(|e| format!("cannot configure wasmtime: {e}"))?;
    engines.insert(limits.wasm_stack_bytes, engine.clone());
    Ok(engine)
}

/// Caps on what one module instance may allocate.
struct Caps {
    memory_bytes: usize,
    table_elements: usize,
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
            return Err(wasmtime::format_err!(
                "linear memory would grow to {desired} bytes; the limit is {}",
                self.memory_bytes
            ));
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
            return Err(wasmtime::format_err!(
                "a table would grow to {desired} elements; the limit is {}",
                self.table_elements
            ));
        }
        Ok(true)
    }

    // The reward module and its import bridge.
    fn instances(&self) -> usize {
        2
    }

    fn tables(&self) -> usize {
        4
    }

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
}

/// Compiles a module (`.wat` text or `.wasm` binary) and checks it against the ABI.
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
    // Text is assembled here so the code can be read; anything that is not valid text
    // is handed to wasmtime as it is, which names the problem.
    let binary = wat::parse_bytes(bytes).unwrap_or(std::borrow::Cow::Borrowed(bytes));
    let metered =
        crate::wasm_bound::instruction_bound(&binary, ENTRY).is_none_or(|b| b > limits.wasm_fuel);
    let engine = if metered {
        wasm_engine(limits)
    } else {
        crate::compiled::fuel_free_engine(limits.wasm_stack_bytes)
    }
    .map_err(fail)?;
    let module = Module::new(&engine, &binary).map_err(|e| {
        fail(format!(
            "not a valid WebAssembly module: {}",
            first_line(&e)
        ))
    })?;
    let mut reads = Vec::new();
    let mut components = Vec::new();
    for import in module.imports() {
        let (m, n) = (import.module(), import.name());
        let ExternType::Func(ty) = import.ty() else {
            return Err(fail(format!("import `{m}.{n}` is not a function: a reward module imports only functions from `obs` and `reward`")));
        };
        let params: Vec<ValType> = ty.params().collect();
        let results: Vec<ValType> = ty.results().collect();
        let is_f64 = |v: &[ValType]| v.len() == 1 && matches!(v[0], ValType::F64);
        match m {
            OBS_MODULE if params.is_empty() && is_f64(&results) => reads.push(ObsRead {
                name: n.to_string(),
                pos: LineCol::default(),
            }),
            OBS_MODULE => return Err(fail(format!("import `obs.{n}` has the wrong signature: observation getters are `(func (result f64))`"))),
            REWARD_MODULE if is_f64(&params) && results.is_empty() => components.push(n.to_string()),
            REWARD_MODULE => return Err(fail(format!("import `reward.{n}` has the wrong signature: component sinks are `(func (param f64))`"))),
            _ => return Err(fail(format!("import `{m}.{n}` is outside `obs` and `reward`: a reward module may import nothing else"))),
        }
    }
    match module.get_export(ENTRY) {
        Some(ExternType::Func(ty)) if ty.params().len() == 0 && ty.results().len() == 0 => {}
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
    Ok((
        module,
        ModuleShape {
            reads,
            components,
            metered,
        },
    ))
}

fn first_line(e: &wasmtime::Error) -> String {
    format!("{e:#}").lines().next().unwrap_or("").to_string()
}

/// A compiled WebAssembly reward, ready to evaluate against frames.
///
/// The `obs` and `reward` imports are not host functions: they are linked to a small
/// generated *bridge* module in the same store, whose getters load the step's values
/// from its memory and whose sinks add into it. The host writes the values before the
/// call and reads the components after it, so an evaluation crosses into the host
/// only once, not once per import.
pub struct WasmReward {
    module: Module,
    bridge: Module,
    live: Live,
    shape: ModuleShape,
    /// The frame position of each `obs` import, in import order.
    read_index: Vec<usize>,
    values: Vec<f64>,
    limits: Limits,
    /// Whether the last evaluation trapped (the instances are rebuilt before the next).
    poisoned: bool,
}

/// The bridge's memory layout: reads at `8 k`, components after them.
fn bridge_wat(reads: usize, components: usize) -> String {
    let mut wat = String::from("(module (memory (export \"mem\") 1)\n");
    for k in 0..reads {
        wat.push_str(&format!(
            "(func (export \"r{k}\") (result f64) (f64.load (i32.const {})))\n",
            8 * k
        ));
    }
    for k in 0..components {
        let at = 8 * (reads + k);
        wat.push_str(&format!(
            "(func (export \"c{k}\") (param f64) (f64.store (i32.const {at}) (f64.add (f64.load (i32.const {at})) (local.get 0))))\n"
        ));
    }
    wat.push(')');
    wat
}

/// The most reads plus components one bridge page holds.
const BRIDGE_SLOTS: usize = 65536 / 8;

impl WasmReward {
    /// Compiles `bytes` against `registry`; every `obs` import must be a registry variable.
    pub(crate) fn compile(
        bytes: &[u8],
        origin: &str,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, CompileError> {
        let (module, shape) = compile_module(bytes, origin, limits)?;
        Self::instantiate(module, shape, origin, registry, limits)
    }

    /// Links an already compiled (or deserialised) module against `registry`.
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
            let index = registry
                .index_of(&read.name)
                .ok_or_else(|| fail(format!("`obs.{}` is not a registry variable", read.name)))?;
            read_index.push(index.0);
        }
        if shape.reads.len() + shape.components.len() > BRIDGE_SLOTS {
            return Err(fail(format!(
                "the module imports more than {BRIDGE_SLOTS} observations and components"
            )));
        }
        let bridge = Module::new(
            module.engine(),
            bridge_wat(shape.reads.len(), shape.components.len()),
        )
        .map_err(|e| {
            fail(format!(
                "cannot build the import bridge: {}",
                first_line(&e)
            ))
        })?;
        let live = new_instance(&module, &bridge, &shape, limits)
            .map_err(|e| fail(format!("cannot instantiate the module: {}", e.message)))?;
        Ok(Self {
            values: vec![0.0; shape.components.len()],
            module,
            bridge,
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

    /// Evaluates the reward on `frame`; returns the total.
    pub fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        if self.poisoned {
            self.live = new_instance(&self.module, &self.bridge, &self.shape, &self.limits)?;
            self.poisoned = false;
        }
        let reads = self.read_index.len();
        let slots =
            &mut self.live.memory.data_mut(&mut self.live.store)[..8 * (reads + self.values.len())];
        for (k, &i) in self.read_index.iter().enumerate() {
            slots[8 * k..8 * k + 8].copy_from_slice(&frame.values()[i].to_le_bytes());
        }
        slots[8 * reads..].fill(0);
        if self.shape.metered {
            self.live
                .store
                .set_fuel(self.limits.wasm_fuel)
                .map_err(|e| EvalError::new(EvalErrorKind::Runtime, e.to_string()))?;
        }
        if let Err(e) = self.live.entry.call(&mut self.live.store, ()) {
            self.poisoned = true;
            return Err(map_trap(&e, self.live.store.data().denied));
        }
        let slots = &self.live.memory.data(&self.live.store)[8 * reads..];
        let mut total = 0.0;
        for (k, chunk) in slots.chunks_exact(8).take(self.values.len()).enumerate() {
            let v = f64::from_le_bytes(chunk.try_into().expect("8 bytes"));
            if !v.is_finite() {
                let name = &self.shape.components[k];
                return Err(EvalError::new(
                    EvalErrorKind::NonFinite,
                    format!("component `{name}` is {v}"),
                )
                .in_component(name.as_str()));
            }
            self.values[k] = v;
            total += v;
        }
        Ok(total)
    }
}

/// A fresh store with the bridge and the reward module instantiated and linked.
fn new_instance(
    module: &Module,
    bridge: &Module,
    shape: &ModuleShape,
    limits: &Limits,
) -> Result<Live, EvalError> {
    let runtime = |m: String| EvalError::new(EvalErrorKind::Runtime, m);
    let caps = Caps {
        memory_bytes: limits.wasm_memory_bytes,
        table_elements: 10_000,
        denied: false,
    };
    let mut store = Store::new(module.engine(), caps);
    store.limiter(|caps| caps);
    // Instantiation runs the start function and data segments: it gets a budget too.
    if shape.metered {
        store
            .set_fuel(limits.wasm_fuel)
            .map_err(|e| runtime(e.to_string()))?;
    }
    let bridge_instance = Instance::new(&mut store, bridge, &[])
        .map_err(|e| runtime(format!("the import bridge: {}", first_line(&e))))?;
    let memory = bridge_instance
        .get_memory(&mut store, "mem")
        .ok_or_else(|| runtime("the import bridge has no memory".into()))?;
    let mut linker: Linker<Caps> = Linker::new(module.engine());
    let imports = shape
        .reads
        .iter()
        .enumerate()
        .map(|(k, r)| (OBS_MODULE, r.name.as_str(), format!("r{k}")))
        .chain(
            shape
                .components
                .iter()
                .enumerate()
                .map(|(k, c)| (REWARD_MODULE, c.as_str(), format!("c{k}"))),
        );
    for (module_name, name, export) in imports {
        let func = bridge_instance
            .get_func(&mut store, &export)
            .ok_or_else(|| runtime(format!("the import bridge lacks `{export}`")))?;
        linker
            .define(&store, module_name, name, func)
            .map_err(|e| runtime(format!("cannot link `{module_name}.{name}`: {e}")))?;
    }
    let instance = linker
        .instantiate(&mut store, module)
        .map_err(|e| map_trap(&e, store.data().denied))?;
    let entry = instance
        .get_typed_func::<(), ()>(&mut store, ENTRY)
        .map_err(|e| runtime(format!("export `{ENTRY}`: {e}")))?;
    Ok(Live {
        store,
        entry,
        memory,
    })
}

/// One instantiation: the store, the reward's entry point, the bridge's memory.
struct Live {
    store: Store<Caps>,
    entry: TypedFunc<(), ()>,
    memory: Memory,
}

/// Maps a wasmtime error (usually a trap) to the sandbox's error classes.
fn map_trap(e: &wasmtime::Error, memory_denied: bool) -> EvalError {
    if memory_denied {
        return EvalError::new(EvalErrorKind::Memory, first_line(e));
    }
    let kind = match e.downcast_ref::<Trap>() {
        Some(Trap::OutOfFuel) => EvalErrorKind::Budget,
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
    EvalError::new(kind, first_line(e))
}
