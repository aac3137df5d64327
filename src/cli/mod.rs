//! The subcommands. Each module parses its own arguments and prints its own report;
//! the work itself lives in the library crates.

pub mod agents;
pub mod audit;
pub mod bench_train;
pub mod branch;
pub mod experiment;
pub mod registry;
pub mod review;
pub mod reward;
pub mod run_backend;
pub mod sim;
pub mod train;
pub mod vlm;

use ogr_engine::glue::RegistrySource;
use ogr_sandbox::Registry;
use std::path::{Path, PathBuf};

/// Options shared by every subcommand.
pub struct Context {
    /// The observation registry file named with `--registry`, if any.
    pub registry: Option<PathBuf>,
    /// The review-request directory.
    pub reviews: PathBuf,
}

impl Context {
    /// Where the registry comes from: `--registry FILE`, else
    /// `./observation_registry.toml`, else the one compiled into `ogr`.
    pub fn registry_source(&self) -> anyhow::Result<RegistrySource> {
        Ok(RegistrySource::resolve(
            self.registry.as_deref(),
            Path::new("."),
        )?)
    }

    /// Loads and validates the registry against the simulator's signals.
    pub fn load_registry(&self) -> anyhow::Result<Registry> {
        Ok(self.registry_source()?.load()?)
    }
}
