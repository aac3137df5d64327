//! What a run records of the reward it trains on when that is a file of its own
//! (`ogr train --reward`): the file's language and its record in `config.toml`. Plain
//! data the run directory, the configuration and the job files name; reading and
//! checking the file is [`crate::own_reward`].

use ogr_sandbox::ScriptSource;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The language of a reward a run trains on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardLanguage {
    /// A Rhai script (`fn reward(obs)`): every generated reward.
    #[default]
    Rhai,
    /// A WebAssembly module as text (the ABI of ARCHITECTURE.md).
    Wat,
}

impl RewardLanguage {
    /// The language of a file: `.wat` and `.wasm` are WebAssembly, anything else Rhai
    /// (as `ogr reward check` reads it).
    pub fn of(path: &Path) -> RewardLanguage {
        match path.extension().and_then(|e| e.to_str()) {
            Some("wat" | "wasm") => RewardLanguage::Wat,
            _ => RewardLanguage::Rhai,
        }
    }

    /// The extension of a file in this language (`rhai` or `wat`).
    pub fn extension(self) -> &'static str {
        match self {
            RewardLanguage::Rhai => "rhai",
            RewardLanguage::Wat => "wat",
        }
    }

    /// `text` as a script of this language named `stem.<extension>`.
    pub fn source(self, stem: &str, text: &str) -> ScriptSource {
        let origin = format!("{stem}.{}", self.extension());
        match self {
            RewardLanguage::Rhai => ScriptSource::rhai(origin, text),
            RewardLanguage::Wat => ScriptSource::wasm(origin, text.as_bytes()),
        }
    }

    /// Serde's `skip_serializing_if`: Rhai is left out of `job.json`.
    pub fn is_rhai(&self) -> bool {
        *self == RewardLanguage::Rhai
    }
}

/// Which reward file a run trains on: `[reward_file]` of its `config.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardFileRecord {
    /// The file as it was named (`ogr train --reward` records it absolute).
    pub source: String,
    /// SHA-256 of the text the run keeps (filled in when the run starts).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub sha256: String,
}
