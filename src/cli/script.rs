//! A reward script as the reward commands load and compile it: `reward check`, `test`,
//! `bench` and `audit` read the file and print a compile error the same way; `check`
//! and `audit` judge it on the reference episodes' frames under the limits given.

use anyhow::{anyhow, Context as _};
use ogr_engine::audit::Library;
use ogr_engine::train_config::{ControllerName, Target};
use ogr_sandbox::{CompileError, Limits, Registry, RewardProgram, ScriptSource, Trial};
use ogr_sim::env::Controller;
use std::path::Path;
use std::sync::Arc;

/// The script at `script` (`.rhai`, `.wat` or `.wasm`).
pub(super) fn load(script: &Path) -> anyhow::Result<ScriptSource> {
    Ok(ScriptSource::load(script)?)
}

/// The program of `source`, or the diagnostic to print (a compile error with its caret
/// excerpt).
pub(super) fn compile(source: &ScriptSource, registry: &Registry) -> Result<RewardProgram, String> {
    RewardProgram::compile(source, registry, &Limits::default()).map_err(|e| {
        match (&e, source.text()) {
            (ogr_sandbox::PrepareError::Compile(c), Some(text)) => c.render(text),
            _ => format!("error: {e}\n"),
        }
    })
}

/// `e` as printed: with its caret excerpt when the script is text.
pub(super) fn rendered(source: &ScriptSource, e: &CompileError) -> String {
    source
        .text()
        .map_or_else(|| format!("error: {e}\n"), |t| e.render(t))
}

/// The limits of `file` — its `[limits]` table (a run configuration's will do), or
/// when it has none its top-level fields — or the defaults; fields left out keep
/// their defaults.
pub(super) fn limits(file: Option<&Path>) -> anyhow::Result<Limits> {
    let Some(file) = file else {
        return Ok(Limits::default());
    };
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e| anyhow!("{}: {e}", file.display()))?;
    let limits = match table.remove("limits") {
        Some(toml::Value::Table(t)) => t,
        Some(_) => return Err(anyhow!("{}: `limits` must be a table", file.display())),
        None => table,
    };
    limits
        .try_into()
        .map_err(|e| anyhow!("{}: [limits]: {e}", file.display()))
}

/// The reference episodes of `scenario` under `controller`, and the frames a script
/// is checked on ([`Library::trial`]).
pub(super) fn reference(
    registry: &Registry,
    target: &Target,
    controller: Controller,
) -> anyhow::Result<(Arc<Library>, Trial)> {
    let library = Library::cached(target, controller)?;
    let trial = library
        .trial(registry)
        .map_err(|e| anyhow!("the registry fails on a reference episode: {e}"))?;
    Ok((library, trial))
}

/// The reference episodes a script is judged on, and the limits it is held to.
#[derive(Clone, Copy)]
pub struct Reference<'a> {
    /// The target whose episodes are recorded.
    pub scenario: Target,
    /// Their controller.
    pub controller: ControllerName,
    /// A TOML file of limits, or the defaults.
    pub limits: Option<&'a Path>,
}
