//! A reward script as the reward commands load and compile it: `reward check`, `test`,
//! `bench` and `audit` read the file and print a compile error the same way.

use ogr_sandbox::{Limits, Registry, RewardProgram, ScriptSource};
use std::path::Path;

/// The script at `script` (`.rhai`, `.wat` or `.wasm`).
pub(super) fn load(script: &Path) -> anyhow::Result<ScriptSource> {
    ScriptSource::load(script).map_err(|e| anyhow::anyhow!("{e}"))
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
