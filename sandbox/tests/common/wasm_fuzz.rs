//! Arbitrary valid WebAssembly modules (`wasm-smith`), offered the reward ABI's
//! imports and required to export `reward`, and what the sandbox makes of each: a
//! refusal with a message, or evaluations within the limits. A panic (caught and
//! reported as such), a hang or an evaluation past its wall clock is a violation.

use ogr_sandbox::{check, EvalError, Frame, Limits, Registry, RewardProgram, ScriptSource};
use std::time::{Duration, Instant};

/// The ABI's imports (getters of the test registry's variables, two sinks), as the
/// imports wasm-smith may choose from.
const IMPORTS: &str = r#"(module
  (import "obs" "speed" (func (result f64)))
  (import "obs" "lane" (func (result f64)))
  (import "obs" "collision" (func (result f64)))
  (import "reward" "a" (func (param f64)))
  (import "reward" "b" (func (param f64))))"#;

/// Imports the sandbox refuses, offered too in one module out of four.
const HOSTILE_IMPORTS: &str = r#"(module
  (import "obs" "speed" (func (result f64)))
  (import "reward" "a" (func (param f64)))
  (import "obs" "not_in_registry" (func (result f64)))
  (import "obs" "gap" (func (param i32) (result f64)))
  (import "env" "memory" (memory 1))
  (import "wasi_snapshot_preview1" "fd_write" (func (param i32 i32 i32 i32) (result i32))))"#;

/// The export the ABI requires.
const EXPORTS: &str = r#"(module (func (export "reward")))"#;

/// The generator's configuration: the ABI where it can (with refused imports on
/// offer when `hostile`), small modules, the features wasmtime compiles here.
pub fn config(hostile: bool) -> wasm_smith::Config {
    let imports = if hostile { HOSTILE_IMPORTS } else { IMPORTS };
    wasm_smith::Config {
        available_imports: Some(wat::parse_str(imports).expect("valid imports")),
        exports: Some(wat::parse_str(EXPORTS).expect("valid exports")),
        max_funcs: 12,
        max_instructions: 120,
        max_memories: 2,
        max_memory32_bytes: 32 << 20,
        max_tables: 2,
        max_table_elements: 2_000,
        max_data_segments: 4,
        max_element_segments: 4,
        allow_start_export: true,
        bulk_memory_enabled: true,
        reference_types_enabled: false,
        multi_value_enabled: true,
        tail_call_enabled: true,
        simd_enabled: true,
        gc_enabled: false,
        exceptions_enabled: false,
        threads_enabled: false,
        shared_everything_threads_enabled: false,
        memory64_enabled: false,
        custom_page_sizes_enabled: false,
        wide_arithmetic_enabled: false,
        relaxed_simd_enabled: false,
        custom_descriptors_enabled: false,
        ..wasm_smith::Config::default()
    }
}

/// The configuration toward what costs the compiler: many functions and long bodies
/// (so deeper nesting and more of wasm-smith's up to 100 locals per function), for
/// the compile bounds of `Limits` to meet.
pub fn costly_config() -> wasm_smith::Config {
    wasm_smith::Config {
        max_funcs: 60,
        max_instructions: 3_000,
        max_types: 60,
        ..config(false)
    }
}

/// A module from `data` in [`costly_config`], or `None` when wasm-smith needs more.
pub fn costly_module(data: &[u8]) -> Option<Vec<u8>> {
    let mut u = arbitrary::Unstructured::new(data);
    wasm_smith::Module::new(costly_config(), &mut u)
        .ok()
        .map(|m| m.to_bytes())
}

/// The shape the compile bounds of `Limits` measure, read independently of the
/// sandbox: (functions, most locals in a body, deepest nesting, largest body).
pub fn shape(bytes: &[u8]) -> (usize, usize, usize, usize) {
    use wasmparser::{Operator, Parser, Payload, TypeRef};
    let (mut funcs, mut locals, mut nesting, mut body) = (0, 0, 0, 0);
    for payload in Parser::new(0).parse_all(bytes).flatten() {
        match payload {
            Payload::ImportSection(r) => {
                funcs += r
                    .into_imports()
                    .flatten()
                    .filter(|i| matches!(i.ty, TypeRef::Func(_)))
                    .count()
            }
            Payload::FunctionSection(r) => funcs += r.count() as usize,
            Payload::CodeSectionEntry(b) => {
                body = body.max(b.range().end - b.range().start);
                let declared: u32 = b
                    .get_locals_reader()
                    .unwrap()
                    .into_iter()
                    .map(|l| l.unwrap().0)
                    .sum();
                locals = locals.max(declared as usize);
                let (mut depth, mut ops) = (0usize, b.get_operators_reader().unwrap());
                while !ops.eof() {
                    match ops.read().unwrap() {
                        Operator::Block { .. } | Operator::Loop { .. } | Operator::If { .. } => {
                            depth += 1;
                            nesting = nesting.max(depth);
                        }
                        Operator::End => depth = depth.saturating_sub(1),
                        _ => {}
                    }
                }
            }
            _ => {}
        }
    }
    (funcs, locals, nesting, body)
}

/// A module from `data` (arbitrary bytes), or `None` when wasm-smith needs more.
pub fn module(data: &[u8]) -> Option<Vec<u8>> {
    let (first, rest) = data.split_first()?;
    let mut u = arbitrary::Unstructured::new(rest);
    wasm_smith::Module::new(config(first % 4 == 0), &mut u)
        .ok()
        .map(|m| m.to_bytes())
}

/// What the sandbox did with one module.
#[derive(Debug)]
pub enum Outcome {
    /// `check` or `compile` refused it, with this message.
    Refused(String),
    /// It compiled; the outcomes of its evaluations.
    Ran(Vec<Result<f64, EvalError>>),
}

/// Compiles and evaluates `bytes` (three times) in the sandbox; `Err` names a
/// violation of the sandbox's promises.
pub fn run(bytes: &[u8], registry: &Registry, frame: &Frame) -> Result<Outcome, String> {
    run_within(bytes, registry, frame, &Limits::default())
}

/// [`run`] under `limits`.
pub fn run_within(
    bytes: &[u8],
    registry: &Registry,
    frame: &Frame,
    limits: &Limits,
) -> Result<Outcome, String> {
    let limits = limits.clone();
    let source = ScriptSource::wasm("smith.wasm", bytes.to_vec());
    let slow = |what: &str, t: Duration, most: Duration| {
        (t > most).then(|| format!("{what} took {t:?} (at most {most:?})"))
    };
    let panicked = |m: &str| {
        m.contains("failed:") && m.contains("panic") || m.contains("the evaluation failed")
    };
    let t = Instant::now();
    let checked = check(&source, registry, &limits);
    if let Some(v) = slow("check", t.elapsed(), Duration::from_secs(20)) {
        return Err(v);
    }
    if let Err(e) = &checked {
        if panicked(&e.message) {
            return Err(format!("check panicked: {e}"));
        }
    }
    let t = Instant::now();
    let compiled = RewardProgram::compile(&source, registry, &limits);
    if let Some(v) = slow("compile", t.elapsed(), Duration::from_secs(20)) {
        return Err(v);
    }
    let mut program = match compiled {
        Ok(p) => p,
        Err(e) => return Ok(Outcome::Refused(e.to_string())),
    };
    // Instantiation and each call get the wall clock (50 ms by default); allow for a
    // loaded machine, never for a hang.
    let most = limits.wall_clock() * 10 + Duration::from_millis(500);
    let mut outcomes = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        let r = program.evaluate(frame);
        if let Some(v) = slow("an evaluation", t.elapsed(), most) {
            return Err(v);
        }
        if let Err(e) = &r {
            if panicked(&e.message) {
                return Err(format!("an evaluation panicked: {e}"));
            }
        }
        outcomes.push(r);
    }
    Ok(Outcome::Ran(outcomes))
}
