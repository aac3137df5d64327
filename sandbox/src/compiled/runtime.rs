//! Running a compiled reward: one store and instance, reused for every evaluation.

use super::abi::{self, Import};
use super::cache;
use super::codegen::{generate, Site};
use crate::error::{EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::lowered::int_op;
use crate::lowered::ir::IOp;
use crate::lowered::Lowered;
use crate::source_text::LineCol;
use crate::wasm_page::Page;
use wasmtime::{Linker, Module, Store, StoreLimits, StoreLimitsBuilder, Trap, TypedFunc};

/// A lowered Rhai reward compiled to WebAssembly, instantiated and ready.
pub(crate) struct CompiledReward {
    module: Module,
    live: Live,
    /// The registry index of each observation slot.
    reads: Vec<usize>,
    sites: Vec<Site>,
    components: Vec<String>,
    values: Vec<f64>,
    memory_bytes: usize,
    /// Whether the last evaluation trapped (the instance is rebuilt before the next).
    poisoned: bool,
}

/// One instantiation; `page` points into `store`'s memory (see [`Page`]).
struct Live {
    store: Store<StoreLimits>,
    entry: TypedFunc<(), i32>,
    page: Page,
}

impl CompiledReward {
    /// Compiles `program` (or finds it in the cache) and instantiates it; the error
    /// says why the program stays on the lowered path.
    pub(crate) fn compile(program: &Lowered, limits: &Limits) -> Result<Self, String> {
        let generated = generate(program)?;
        // Generated code is bounded like any module before Cranelift sees it; one
        // beyond the bounds stays in lowered form.
        crate::wasm_limits::within_compile_bounds(&generated.bytes, limits)
            .map_err(|e| format!("its WebAssembly is beyond the compile bounds: {e}"))?;
        let engine = cache::engine(limits.wasm_stack_bytes)?;
        let module = cache::module(&engine, limits.wasm_stack_bytes, &generated.bytes)?;
        let slots = generated.components.len() + generated.reads.len();
        let live = instantiate(&module, limits.wasm_memory_bytes, slots)
            .map_err(|e| format!("cannot instantiate the compiled module: {}", e.message))?;
        Ok(Self {
            module,
            live,
            values: vec![0.0; generated.components.len()],
            reads: generated.reads,
            sites: generated.sites,
            components: generated.components,
            memory_bytes: limits.wasm_memory_bytes,
            poisoned: false,
        })
    }

    /// The component names, in the order of [`CompiledReward::values`].
    pub(crate) fn components(&self) -> &[String] {
        &self.components
    }

    /// The component values of the last successful evaluation.
    pub(crate) fn values(&self) -> &[f64] {
        &self.values
    }

    /// Evaluates the reward on `frame`; returns the total.
    pub(crate) fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        if self.poisoned {
            self.live = instantiate(&self.module, self.memory_bytes, self.slots())?;
            self.poisoned = false;
        }
        let n = self.components.len();
        let obs = frame.values();
        let page = self.live.page;
        for (k, &i) in self.reads.iter().enumerate() {
            page.write(n + k, obs.get(i).copied().unwrap_or(0.0));
        }
        let status = match self.live.entry.call(&mut self.live.store, ()) {
            Ok(s) => s,
            Err(e) => {
                self.poisoned = true;
                return Err(map_trap(&e));
            }
        };
        if status != 0 {
            return Err(self.site_error(status, |k| page.read(k)));
        }
        let mut total = 0.0;
        for (k, v) in self.values.iter_mut().enumerate() {
            *v = page.read(k);
            total += *v;
        }
        crate::error::finite_total(total)
    }

    /// The f64 slots the module uses: components, then observations.
    fn slots(&self) -> usize {
        self.components.len() + self.reads.len()
    }

    /// The error of failure site `status - 1`.
    fn site_error(&self, status: i32, value: impl Fn(usize) -> f64) -> EvalError {
        let Some(site) = usize::try_from(status)
            .ok()
            .and_then(|k| k.checked_sub(1))
            .and_then(|k| self.sites.get(k))
        else {
            return EvalError::new(
                EvalErrorKind::Runtime,
                format!("the compiled reward returned an unknown status {status}"),
            );
        };
        let name = site.component.and_then(|k| self.components.get(k));
        let message = match (site.kind, site.component) {
            (EvalErrorKind::NonFinite, Some(k)) => format!(
                "component `{}` is {}",
                crate::source_text::escaped(name.map_or("?", |s| s.as_str())),
                value(k)
            ),
            _ => site.message.to_string(),
        };
        let e = EvalError::new(site.kind, message).at(site.pos);
        match name {
            Some(n) => e.in_component(n.as_str()),
            None => e,
        }
    }
}

/// A fresh store and instance of `module`, with the maths imports linked.
fn instantiate(module: &Module, memory_bytes: usize, slots: usize) -> Result<Live, EvalError> {
    let runtime = |m: String| EvalError::new(EvalErrorKind::Runtime, m);
    let limits = StoreLimitsBuilder::new()
        .memory_size(memory_bytes)
        .instances(1)
        .memories(1)
        .tables(0)
        .build();
    let mut store = Store::new(module.engine(), limits);
    store.limiter(|l| l);
    let mut linker: Linker<StoreLimits> = Linker::new(module.engine());
    let m = abi::MATH_MODULE;
    let link = |e: wasmtime::Error| runtime(format!("cannot link the maths imports: {e}"));
    for import in abi::imports() {
        let name = import.name();
        match import {
            Import::Unary(u) => linker.func_wrap(m, name, move |x: f64| u.apply(x)),
            Import::Binary(op) => linker.func_wrap(m, name, move |x: f64, y: f64| op.apply(x, y)),
            Import::IntPow => linker.func_wrap(m, name, |x: i64, y: i64| {
                match int_op(IOp::Pow, x, y, LineCol::default()) {
                    Ok(v) => (v, 1i32),
                    Err(_) => (0, 0),
                }
            }),
        }
        .map_err(link)?;
    }
    let instance = linker
        .instantiate(&mut store, module)
        .map_err(|e| map_trap(&e))?;
    let entry = instance
        .get_typed_func::<(), i32>(&mut store, abi::ENTRY)
        .map_err(|e| runtime(format!("export `{}`: {e}", abi::ENTRY)))?;
    let memory = instance
        .get_memory(&mut store, abi::MEMORY)
        .ok_or_else(|| runtime("the compiled module exports no memory".into()))?;
    // SAFETY: the page is kept in `Live` next to `store`, which owns the memory, and
    // used only from `&mut CompiledReward` methods between calls.
    let page = unsafe { Page::new(&memory, &store, slots) }
        .map_err(|e| runtime(format!("the compiled module: {e}")))?;
    Ok(Live { store, entry, page })
}

/// A trap of compiled code (only a native stack overflow is expected).
fn map_trap(e: &wasmtime::Error) -> EvalError {
    let kind = match e.downcast_ref::<Trap>() {
        Some(Trap::StackOverflow) => EvalErrorKind::StackDepth,
        Some(Trap::IntegerOverflow | Trap::IntegerDivisionByZero) => EvalErrorKind::Arithmetic,
        Some(Trap::MemoryOutOfBounds) => EvalErrorKind::Memory,
        _ => EvalErrorKind::Runtime,
    };
    EvalError::new(kind, crate::wasm_runtime::reason(e))
}
