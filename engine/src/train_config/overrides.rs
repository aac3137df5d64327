//! What the command line lays over a preset and the user's file: `ogr train`'s
//! `--scenario`, `--scenario-file`, `--seed`, `--reward`, `--executor`,
//! `--ray-address` and `--simulator`, as typed values.

use super::{ConfigError, ExecutorName, Preset, Target, TrainConfig, UserFile};
use crate::bridge::SimulatorName;
use std::path::PathBuf;

/// The flags of one `ogr train` (each unset one leaves the layers below it).
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// The target (`--scenario`, or a scenario file's family).
    pub scenario: Option<Target>,
    /// A scenario file's text (`--scenario-file`).
    pub scenario_file: Option<String>,
    /// The master seed.
    pub seed: Option<u64>,
    /// The reward file every branch trains on (`--reward`; made absolute here, so that
    /// `config.toml` names the file wherever the run is read).
    pub reward_file: Option<PathBuf>,
    /// Where the branches train.
    pub executor: Option<ExecutorName>,
    /// The Ray dashboard's address.
    pub ray_address: Option<String>,
    /// The simulator.
    pub simulator: Option<SimulatorName>,
}

impl Overrides {
    /// The flags as the table laid last.
    fn table(&self) -> Result<toml::Table, ConfigError> {
        let mut t = toml::Table::new();
        let mut put = |k: &str, v: toml::Value| {
            t.insert(k.into(), v);
        };
        if let Some(target) = &self.scenario {
            put("scenario", target.name().into());
        }
        if let Some(text) = &self.scenario_file {
            put("scenario_file", text.clone().into());
        }
        if let Some(seed) = self.seed {
            let seed = i64::try_from(seed).map_err(|_| {
                ConfigError::Invalid(format!(
                    "--seed {seed}: a seed is at most 2^63 − 1 = {} (config.toml holds it as a TOML integer)",
                    i64::MAX
                ))
            })?;
            put("seed", seed.into());
        }
        if let Some(path) = &self.reward_file {
            let path = std::path::absolute(path).unwrap_or_else(|_| path.clone());
            let mut record = toml::Table::new();
            record.insert("source".into(), path.display().to_string().into());
            put("reward_file", toml::Value::Table(record));
        }
        if let Some(e) = self.executor {
            put("executor", toml::Value::try_from(e)?);
        }
        if let Some(a) = &self.ray_address {
            put("ray_address", a.clone().into());
        }
        if let Some(s) = self.simulator {
            put("simulator", s.name().into());
        }
        Ok(t)
    }

    /// `--executor` and `--ray-address` over a resumed run's configuration (for this
    /// process only: what the run computes does not depend on them).
    pub fn lay_executor_over(&self, cfg: &mut TrainConfig) -> Result<(), ConfigError> {
        if let Some(e) = self.executor {
            cfg.executor = e;
        }
        if let Some(a) = &self.ray_address {
            cfg.ray_address = a.clone();
        }
        cfg.validate()
    }
}

impl TrainConfig {
    /// The preset, the user's `file` laid over it, then the flags `over`; validated
    /// (an error in the file names its own line, see [`TrainConfig::layered`]).
    pub fn resolve(
        preset: Preset,
        file: Option<UserFile<'_>>,
        over: &Overrides,
    ) -> Result<TrainConfig, ConfigError> {
        let base: toml::Table = toml::from_str(&TrainConfig::preset(preset).to_toml()?)
            .map_err(|e| ConfigError::Invalid(format!("the {} preset: {e}", preset.name())))?;
        TrainConfig::layered(base, file, over.table()?)
    }
}
