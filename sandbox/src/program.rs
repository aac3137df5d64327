//! Reward programs: one type over both runtimes.
//!
//! [`ScriptSource`] is a script as received (Rhai text, `.wat` text or a `.wasm`
//! binary). [`check`] lists what it reads and which of those the registry lacks —
//! a normal outcome from which review requests are made — and, when nothing is
//! missing, judges the script on recorded frames ([`check_on`], see [`crate::trial`];
//! the registry's defaults when there are none), so a script that cannot run (a name
//! it never defines, a method on the wrong receiver, a start function that runs away)
//! or costs too much per evaluation is a compile-time problem with its position.
//! [`RewardProgram::compile`] binds a script to a registry once (from the same one
//! parse); [`RewardProgram::evaluate`] then runs it per step without parsing,
//! allocating or looking names up. A panic anywhere in an evaluation is caught and
//! returned as an error of class `runtime`.
//!
//! A Rhai script runs in the fastest form it has: compiled to WebAssembly (see
//! [`crate::compiled`]) when it lowers and compiles, else the lowered trees, else the
//! interpreter. The interpreter stays the reference: [`RewardProgram::force_lowered`]
//! and [`RewardProgram::force_interpreter`] step down, and
//! [`RewardProgram::not_compiled`] says why a script is not compiled.

use crate::analysis::ObsRead;
use crate::compiled::CompiledReward;
use crate::error::{CompileError, EvalError, EvalErrorKind};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::registry::{Registry, VarIndex};
use crate::rhai_engine::panic_message;
use crate::rhai_runtime::{analyse_source, Analysed as RhaiAnalysed, RhaiReward};
use crate::source_text::escaped;
use crate::trial::{run_trial, Cost, CostUnit, FrameSite, Trial, TrialFailure};
use crate::wasm_runtime::{compile_module, ModuleShape, WasmReward};
use sha2::{Digest, Sha256};
use std::fmt;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// The language a reward script is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScriptKind {
    /// A Rhai script defining `fn reward(obs)`.
    Rhai,
    /// A WebAssembly module, as `.wat` text or `.wasm` binary.
    Wasm,
}

impl ScriptKind {
    /// The unit a script of this kind's cost is counted in.
    pub fn cost_unit(self) -> CostUnit {
        match self {
            ScriptKind::Rhai => CostUnit::RhaiOperations,
            ScriptKind::Wasm => CostUnit::WasmFuel,
        }
    }
}

impl fmt::Display for ScriptKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Rhai => "rhai",
            Self::Wasm => "wasm",
        })
    }
}

/// A reward script as received, before any checking.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptSource {
    /// Where it came from (a path, or a label such as `stage 2, branch 3`).
    pub origin: String,
    /// Its language.
    pub kind: ScriptKind,
    /// Its bytes (UTF-8 text for Rhai and `.wat`).
    pub bytes: Vec<u8>,
}

impl ScriptSource {
    /// A Rhai script.
    pub fn rhai(origin: impl Into<String>, text: impl Into<String>) -> Self {
        Self {
            origin: origin.into(),
            kind: ScriptKind::Rhai,
            bytes: text.into().into_bytes(),
        }
    }

    /// A WebAssembly module (`.wat` text or `.wasm` binary).
    pub fn wasm(origin: impl Into<String>, bytes: impl Into<Vec<u8>>) -> Self {
        Self {
            origin: origin.into(),
            kind: ScriptKind::Wasm,
            bytes: bytes.into(),
        }
    }

    /// Reads a script file; `.wat` and `.wasm` are WebAssembly, anything else Rhai.
    pub fn load(path: &Path) -> Result<Self, CompileError> {
        let origin = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| {
            CompileError::new(
                &origin,
                Default::default(),
                format!("cannot read the script: {e}"),
            )
        })?;
        let kind = match path.extension().and_then(|e| e.to_str()) {
            Some("wat" | "wasm") => ScriptKind::Wasm,
            _ => ScriptKind::Rhai,
        };
        if kind == ScriptKind::Rhai && std::str::from_utf8(&bytes).is_err() {
            return Err(CompileError::new(
                &origin,
                Default::default(),
                "a Rhai script must be UTF-8 text",
            ));
        }
        Ok(Self {
            origin,
            kind,
            bytes,
        })
    }

    /// The text of a Rhai or `.wat` script (`None` for binaries).
    pub fn text(&self) -> Option<&str> {
        std::str::from_utf8(&self.bytes).ok()
    }

    /// The SHA-256 of the bytes, as 64 hex digits: the script's identity in reports.
    pub fn hash(&self) -> String {
        Sha256::digest(&self.bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    fn rhai_text(&self) -> Result<&str, CompileError> {
        self.text().ok_or_else(|| {
            CompileError::new(
                &self.origin,
                Default::default(),
                "a Rhai script must be UTF-8 text",
            )
        })
    }
}

/// What a script reads, and which of those the registry lacks.
#[derive(Debug, Clone, PartialEq)]
pub struct ScriptCheck {
    /// Every variable read, in the order they first appear in the source text.
    pub reads: Vec<ObsRead>,
    /// The reads the registry does not define.
    pub missing: Vec<ObsRead>,
    /// Mistakes that do not stop the script: those the registry's types reveal (a
    /// bool compared with a number), in source order, then a failure only on the
    /// registry's defaults (see [`check_on`]).
    pub warnings: Vec<CompileError>,
    /// The mean cost per evaluation on the frames the script was judged on (`None`
    /// when it was not bound: variables are missing).
    pub cost: Option<Cost>,
}

/// A script parsed and checked once, before it is bound to a registry.
enum Analysed {
    Rhai(RhaiAnalysed),
    Wasm(wasmtime::Module, ModuleShape),
}

impl Analysed {
    fn reads(&self) -> &[ObsRead] {
        match self {
            Self::Rhai(a) => &a.reads,
            Self::Wasm(_, shape) => &shape.reads,
        }
    }
}

fn analyse(source: &ScriptSource, limits: &Limits) -> Result<Analysed, CompileError> {
    Ok(match source.kind {
        ScriptKind::Rhai => {
            Analysed::Rhai(analyse_source(source.rhai_text()?, &source.origin, limits)?)
        }
        ScriptKind::Wasm => {
            let (module, shape) = compile_module(&source.bytes, &source.origin, limits)?;
            Analysed::Wasm(module, shape)
        }
    })
}

/// The reads of `analysed` that `registry` lacks.
fn missing_reads(analysed: &Analysed, registry: &Registry) -> Vec<ObsRead> {
    analysed
        .reads()
        .iter()
        .filter(|r| registry.index_of(&r.name).is_none())
        .cloned()
        .collect()
}

/// [`check_on`] with no recorded frames: the script is judged on the registry's
/// defaults alone, and a failure there is a refusal.
pub fn check(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
) -> Result<ScriptCheck, CompileError> {
    check_on(source, registry, limits, &Trial::default())
}

/// Lists what `source` reads and which of those `registry` lacks; when none is
/// missing, binds the script and judges it on the frames of `trial` (see
/// [`crate::trial`]), within the limits: a failing evaluation is a [`CompileError`]
/// at the failure's position naming the frame, and so is a mean cost per evaluation
/// over the budget. A failure on the registry's defaults ([`Frame::defaults`]) that
/// no recorded frame shares is a warning naming the variables read as 0; with no
/// recorded frames the defaults are the only frame, and a failure there is a refusal.
pub fn check_on(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
    trial: &Trial,
) -> Result<ScriptCheck, CompileError> {
    checked(source, registry, limits, trial).map(|(c, _)| c)
}

/// [`check_and_compile_on`] with no recorded frames (see [`check`]).
pub fn check_and_compile(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
) -> Result<(ScriptCheck, Option<RewardProgram>), CompileError> {
    check_and_compile_on(source, registry, limits, &Trial::default())
}

/// [`check_on`], and when nothing is missing the program too, from the same one parse
/// and (for WebAssembly) the same one compilation: what `ogr reward check` reports.
pub fn check_and_compile_on(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
    trial: &Trial,
) -> Result<(ScriptCheck, Option<RewardProgram>), CompileError> {
    let (checked, runtime) = checked(source, registry, limits, trial)?;
    Ok((
        checked,
        runtime.map(|r| RewardProgram::from_runtime(r, source, limits)),
    ))
}

/// [`check_on`], keeping the runtime it bound (when nothing is missing).
fn checked(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
    trial: &Trial,
) -> Result<(ScriptCheck, Option<Runtime>), CompileError> {
    let analysed = analyse(source, limits)?;
    let reads = analysed.reads().to_vec();
    let missing = missing_reads(&analysed, registry);
    let mut warnings = match &analysed {
        Analysed::Rhai(a) => crate::analysis::type_warnings(&a.ast, registry, &source.origin),
        Analysed::Wasm(..) => Vec::new(),
    };
    let mut bound = None;
    let mut cost = None;
    if missing.is_empty() {
        let mut runtime = bind(analysed, source, registry, limits)?;
        // The registry's defaults: exactly the frame the engine's reward generator
        // used to evaluate a new script on; the only one when nothing was recorded.
        let defaults = Frame::defaults(registry);
        let frames: Vec<(Option<&FrameSite>, &Frame)> = if trial.frames.is_empty() {
            vec![(None, &defaults)]
        } else {
            trial
                .frames
                .iter()
                .map(|f| (Some(&f.site), &f.frame))
                .collect()
        };
        let unit = source.kind.cost_unit();
        let judged = run_trial(frames.into_iter(), unit, unit.budget(limits), |f| {
            guarded(|| runtime.evaluate_costed(f))
        });
        let refuse =
            |pos, failure: TrialFailure| CompileError::new(&source.origin, pos, failure.message());
        cost = Some(judged.map_err(|failure| match &failure {
            TrialFailure::Fails { error, .. } => refuse(error.pos, failure.clone()),
            TrialFailure::TooCostly { .. } => refuse(Default::default(), failure),
        })?);
        if !trial.frames.is_empty() {
            if let Err(e) = guarded(|| runtime.evaluate(&defaults)) {
                // Whether the defaults pass with variable `i` as on the first frame.
                let recorded = &trial.frames[0].frame;
                let passes_with = |i: VarIndex| {
                    let mut f = defaults.clone();
                    f.set(i, recorded.get(i));
                    guarded(|| runtime.evaluate(&f)).is_ok()
                };
                warnings.push(defaults_warning(
                    &e,
                    &reads,
                    registry,
                    trial.frames.len(),
                    passes_with,
                    &source.origin,
                ));
            }
        }
        bound = Some(runtime);
    }
    Ok((
        ScriptCheck {
            reads,
            missing,
            warnings,
            cost,
        },
        bound,
    ))
}

/// The warning for a script that fails on the registry's defaults but on none of
/// the `frames` recorded: the variables it reads that have no default (read as 0),
/// else those it reads at their defaults — of those, the ones that alone make the
/// defaults pass when given a recorded value (`passes_with`), if any do.
fn defaults_warning(
    e: &EvalError,
    reads: &[ObsRead],
    registry: &Registry,
    frames: usize,
    mut passes_with: impl FnMut(VarIndex) -> bool,
    origin: &str,
) -> CompileError {
    let mut read: Vec<VarIndex> = Vec::new();
    for i in reads.iter().filter_map(|r| registry.index_of(&r.name)) {
        if !read.contains(&i) {
            read.push(i);
        }
    }
    let var = |i: VarIndex| &registry.variables()[i.0];
    let zeroed: Vec<VarIndex> = read
        .iter()
        .copied()
        .filter(|&i| var(i).default.is_none())
        .collect();
    let candidates = if zeroed.is_empty() {
        read
    } else {
        zeroed.clone()
    };
    let culprits: Vec<VarIndex> = candidates
        .iter()
        .copied()
        .filter(|&i| passes_with(i))
        .collect();
    let shown = if culprits.is_empty() {
        candidates
    } else {
        culprits
    };
    let names: Vec<String> = shown
        .iter()
        .map(|&i| {
            let v = var(i);
            let range = v
                .range
                .map(|(lo, hi)| format!(", range {lo} to {hi}"))
                .unwrap_or_default();
            match v.default {
                None => format!("`{}` (no default{range})", escaped(&v.name)),
                Some(d) => format!("`{}` = {d}{range}", escaped(&v.name)),
            }
        })
        .collect();
    let which = if zeroed.is_empty() {
        format!("read at their defaults: {}", names.join(", "))
    } else {
        format!("read as 0: {}", names.join(", "))
    };
    let component = e
        .component
        .as_deref()
        .map(|c| format!(" (component `{}`)", escaped(c)))
        .unwrap_or_default();
    CompileError::new(
        origin,
        e.pos,
        format!(
            "on the registry's defaults the script fails{component}: {} error: {}; it runs on all {} recorded frames, so this is taken for values no road has ({which}); guard the expression if they can occur",
            e.kind, e.message, frames
        ),
    )
}

/// Runs one evaluation, catching a panic as an error of class `runtime`: the last
/// line of defence, should any runtime still panic on some input.
fn guarded<T>(f: impl FnOnce() -> Result<T, EvalError>) -> Result<T, EvalError> {
    catch_unwind(AssertUnwindSafe(f)).unwrap_or_else(|p| {
        Err(EvalError::new(
            EvalErrorKind::Runtime,
            format!("the evaluation failed: {}", panic_message(&p)),
        ))
    })
}

/// Why a script could not become a program.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrepareError {
    /// It does not compile or is not a valid reward.
    #[error(transparent)]
    Compile(#[from] CompileError),
    /// It reads variables the registry lacks (file review requests for them).
    #[error("{origin}: reads {} variable(s) the registry lacks: {}", missing.len(), missing.iter().map(|m| escaped(&m.name).into_owned()).collect::<Vec<_>>().join(", "))]
    Missing {
        /// The script.
        origin: String,
        /// The missing variables.
        missing: Vec<ObsRead>,
    },
}

enum Runtime {
    Rhai(Box<RhaiReward>),
    Wasm(Box<WasmReward>),
}

/// A reward script bound to a registry, ready to evaluate every step.
pub struct RewardProgram {
    runtime: Runtime,
    /// The compiled form of a lowered Rhai script, evaluated instead of it.
    compiled: Option<Box<CompiledReward>>,
    /// Why a Rhai script has no compiled form.
    not_compiled: Option<String>,
    origin: String,
    hash: String,
}

/// The compiled form of a Rhai reward, or why there is none.
fn compile_rhai(
    rhai: &RhaiReward,
    limits: &Limits,
) -> (Option<Box<CompiledReward>>, Option<String>) {
    let Some(lowered) = rhai.lowered() else {
        let why = rhai.not_lowered().unwrap_or("it is not in lowered form");
        return (None, Some(format!("it is not in lowered form: {why}")));
    };
    match CompiledReward::compile(lowered, limits) {
        Ok(c) => (Some(Box::new(c)), None),
        Err(why) => (None, Some(why)),
    }
}

/// Binds an analysed script to `registry`: the runtime it runs in.
fn bind(
    analysed: Analysed,
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
) -> Result<Runtime, CompileError> {
    Ok(match analysed {
        Analysed::Rhai(a) => Runtime::Rhai(Box::new(RhaiReward::from_analysed(
            a,
            &source.origin,
            registry,
            limits,
        )?)),
        Analysed::Wasm(module, shape) => Runtime::Wasm(Box::new(WasmReward::instantiate(
            module,
            shape,
            &source.origin,
            registry,
            limits,
        )?)),
    })
}

impl Runtime {
    fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        match self {
            Runtime::Rhai(r) => r.evaluate(frame),
            Runtime::Wasm(w) => w.evaluate(frame),
        }
    }

    /// One evaluation's deterministic cost (see [`CostUnit`]): Rhai by the
    /// interpreter's count, WebAssembly by its fuel.
    fn evaluate_costed(&mut self, frame: &Frame) -> Result<u64, EvalError> {
        match self {
            Runtime::Rhai(r) => r.interpreted_operations(frame),
            Runtime::Wasm(w) => w.evaluate(frame).map(|_| w.fuel_used()),
        }
    }
}

impl RewardProgram {
    /// Checks and compiles `source` against `registry` (parsing it once; unlike
    /// [`check`], without a trial evaluation).
    pub fn compile(
        source: &ScriptSource,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, PrepareError> {
        let analysed = analyse(source, limits)?;
        let missing = missing_reads(&analysed, registry);
        if !missing.is_empty() {
            return Err(PrepareError::Missing {
                origin: source.origin.clone(),
                missing,
            });
        }
        let runtime = bind(analysed, source, registry, limits)?;
        Ok(Self::from_runtime(runtime, source, limits))
    }

    /// The program over a bound runtime: a Rhai one compiled to WebAssembly when it can.
    fn from_runtime(runtime: Runtime, source: &ScriptSource, limits: &Limits) -> Self {
        let (compiled, not_compiled) = match &runtime {
            Runtime::Rhai(rhai) => compile_rhai(rhai, limits),
            Runtime::Wasm(_) => (None, None),
        };
        Self {
            runtime,
            compiled,
            not_compiled,
            origin: source.origin.clone(),
            hash: source.hash(),
        }
    }

    /// Evaluates one step: returns the total and leaves the components in [`RewardProgram::values`].
    pub fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        let Self {
            compiled, runtime, ..
        } = self;
        guarded(|| match compiled {
            Some(c) => c.evaluate(frame),
            None => runtime.evaluate(frame),
        })
    }

    /// The component names, in the order of [`RewardProgram::values`]. For Rhai rewards
    /// that do not end in one map literal, the list grows as new keys are returned.
    pub fn components(&self) -> &[String] {
        if let Some(c) = &self.compiled {
            return c.components();
        }
        match &self.runtime {
            Runtime::Rhai(r) => r.components(),
            Runtime::Wasm(w) => w.components(),
        }
    }

    /// The component values of the last successful evaluation.
    pub fn values(&self) -> &[f64] {
        if let Some(c) = &self.compiled {
            return c.values();
        }
        match &self.runtime {
            Runtime::Rhai(r) => r.values(),
            Runtime::Wasm(w) => w.values(),
        }
    }

    /// The variables the program reads.
    pub fn reads(&self) -> &[ObsRead] {
        match &self.runtime {
            Runtime::Rhai(r) => r.reads(),
            Runtime::Wasm(w) => w.reads(),
        }
    }

    /// How the program runs: `rhai (compiled wasm)`, `rhai (lowered)`,
    /// `rhai (straight line)`, `rhai (call)` or `wasm`.
    pub fn runtime_name(&self) -> &'static str {
        if self.compiled.is_some() {
            return "rhai (compiled wasm)";
        }
        match &self.runtime {
            Runtime::Rhai(r) => match r.plan_name() {
                "lowered" => "rhai (lowered)",
                "straight line" => "rhai (straight line)",
                _ => "rhai (call)",
            },
            Runtime::Wasm(_) => "wasm",
        }
    }

    /// Why a Rhai program is not in lowered form (`None` when it is, or for WebAssembly).
    pub fn not_lowered(&self) -> Option<&str> {
        match &self.runtime {
            Runtime::Rhai(r) => r.not_lowered(),
            Runtime::Wasm(_) => None,
        }
    }

    /// Why a Rhai program is not compiled to WebAssembly (`None` when it is, or for
    /// WebAssembly modules, which need no compiling).
    pub fn not_compiled(&self) -> Option<&str> {
        match &self.runtime {
            Runtime::Rhai(_) => self.not_compiled.as_deref(),
            Runtime::Wasm(_) => None,
        }
    }

    /// From now on, evaluate Rhai with the interpreter only (the reference the lowered
    /// and compiled forms are tested against). No effect on WebAssembly.
    pub fn force_interpreter(&mut self) {
        self.force_lowered();
        if let Runtime::Rhai(r) = &mut self.runtime {
            r.force_interpreter();
        }
    }

    /// From now on, evaluate Rhai with the interpreter's call plan (`reward(obs)`
    /// called, the returned map read by name), whatever the script's shape: for
    /// comparisons of the interpreted plans. No effect on WebAssembly.
    pub fn force_call_plan(&mut self) {
        self.force_lowered();
        if let Runtime::Rhai(r) = &mut self.runtime {
            r.force_call_plan();
        }
    }

    /// From now on, evaluate a compiled Rhai program in its lowered form instead (for
    /// comparisons and benchmarks). No effect on programs that are not compiled.
    pub fn force_lowered(&mut self) {
        if self.compiled.take().is_some() {
            self.not_compiled = Some("a slower form was forced".into());
        }
    }

    /// Lines the script printed so far, when it runs in the interpreter (the lowered
    /// and compiled forms evaluate `print` / `debug` arguments but keep no log:
    /// nothing on the training path reads it; WebAssembly has no print).
    pub fn log(&self) -> Vec<String> {
        match &self.runtime {
            Runtime::Rhai(r) => r.log().lines().to_vec(),
            Runtime::Wasm(_) => Vec::new(),
        }
    }

    /// Where the script came from.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The SHA-256 of the script's bytes.
    pub fn hash(&self) -> &str {
        &self.hash
    }
}

#[cfg(test)]
mod tests {
    use super::guarded;
    use crate::error::EvalErrorKind;

    #[test]
    fn a_panic_in_an_evaluation_is_a_runtime_error() {
        let e = guarded::<f64>(|| panic!("the runtime broke")).unwrap_err();
        assert_eq!(e.kind, EvalErrorKind::Runtime);
        assert!(e.message.contains("the runtime broke"), "{}", e.message);
        assert_eq!(guarded(|| Ok(1.5)), Ok(1.5));
    }
}
