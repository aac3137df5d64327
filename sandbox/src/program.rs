//! Reward programs: one type over both runtimes.
//!
//! [`ScriptSource`] is a script as received (Rhai text, `.wat` text or a `.wasm`
//! binary). [`check`] lists what it reads and which of those the registry lacks —
//! a normal outcome from which review requests are made. [`RewardProgram::compile`]
//! binds a script to a registry once; [`RewardProgram::evaluate`] then runs it per
//! step without parsing, allocating or looking names up.
//!
//! A Rhai script runs in the fastest form it has: compiled to WebAssembly (see
//! [`crate::compiled`]) when it lowers and compiles, else the lowered trees, else the
//! interpreter. The interpreter stays the reference: [`RewardProgram::force_lowered`]
//! and [`RewardProgram::force_interpreter`] step down, and
//! [`RewardProgram::not_compiled`] says why a script is not compiled.

use crate::analysis::ObsRead;
use crate::compiled::CompiledReward;
use crate::error::{CompileError, EvalError};
use crate::frame::Frame;
use crate::limits::Limits;
use crate::registry::Registry;
use crate::rhai_runtime::{analyse_source, RhaiReward};
use crate::wasm_runtime::{compile_module, WasmReward};
use sha2::{Digest, Sha256};
use std::fmt;
use std::path::Path;

/// The language a reward script is written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScriptKind {
    /// A Rhai script defining `fn reward(obs)`.
    Rhai,
    /// A WebAssembly module, as `.wat` text or `.wasm` binary.
    Wasm,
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
}

/// Compiles `source` far enough to list its reads, without binding it to the registry.
pub fn check(
    source: &ScriptSource,
    registry: &Registry,
    limits: &Limits,
) -> Result<ScriptCheck, CompileError> {
    let reads = match source.kind {
        ScriptKind::Rhai => analyse_source(source.rhai_text()?, &source.origin, limits)?.1,
        ScriptKind::Wasm => {
            compile_module(&source.bytes, &source.origin, limits)?
                .1
                .reads
        }
    };
    let missing = reads
        .iter()
        .filter(|r| registry.index_of(&r.name).is_none())
        .cloned()
        .collect();
    Ok(ScriptCheck { reads, missing })
}

/// Why a script could not become a program.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PrepareError {
    /// It does not compile or is not a valid reward.
    #[error(transparent)]
    Compile(#[from] CompileError),
    /// It reads variables the registry lacks (file review requests for them).
    #[error("{origin}: reads {} variable(s) the registry lacks: {}", missing.len(), missing.iter().map(|m| m.name.as_str()).collect::<Vec<_>>().join(", "))]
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

impl RewardProgram {
    /// Checks and compiles `source` against `registry`.
    pub fn compile(
        source: &ScriptSource,
        registry: &Registry,
        limits: &Limits,
    ) -> Result<Self, PrepareError> {
        let checked = check(source, registry, limits)?;
        if !checked.missing.is_empty() {
            return Err(PrepareError::Missing {
                origin: source.origin.clone(),
                missing: checked.missing,
            });
        }
        let (runtime, compiled, not_compiled) = match source.kind {
            ScriptKind::Rhai => {
                let rhai =
                    RhaiReward::compile(source.rhai_text()?, &source.origin, registry, limits)?;
                let (compiled, why) = compile_rhai(&rhai, limits);
                (Runtime::Rhai(Box::new(rhai)), compiled, why)
            }
            ScriptKind::Wasm => (
                Runtime::Wasm(Box::new(WasmReward::compile(
                    &source.bytes,
                    &source.origin,
                    registry,
                    limits,
                )?)),
                None,
                None,
            ),
        };
        Ok(Self {
            runtime,
            compiled,
            not_compiled,
            origin: source.origin.clone(),
            hash: source.hash(),
        })
    }

    /// Evaluates one step: returns the total and leaves the components in [`RewardProgram::values`].
    pub fn evaluate(&mut self, frame: &Frame) -> Result<f64, EvalError> {
        if let Some(c) = &mut self.compiled {
            return c.evaluate(frame);
        }
        match &mut self.runtime {
            Runtime::Rhai(r) => r.evaluate(frame),
            Runtime::Wasm(w) => w.evaluate(frame),
        }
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

    /// From now on, evaluate a compiled Rhai program in its lowered form instead (for
    /// comparisons and benchmarks). No effect on programs that are not compiled.
    pub fn force_lowered(&mut self) {
        if self.compiled.take().is_some() {
            self.not_compiled = Some("a slower form was forced".into());
        }
    }

    /// Lines the script printed so far (Rhai only; WebAssembly has no print).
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
