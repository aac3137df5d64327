//! The subcommands. Each module parses its own arguments and prints its own report;
//! the work itself lives in the library crates.

pub mod agents;
pub mod audit;
pub mod branch;
pub mod experiment;
pub mod registry;
pub mod review;
pub mod reward;
pub mod sim;
pub mod train;

use anyhow::Context as _;
use ogr_sandbox::Registry;
use std::path::PathBuf;

/// Options shared by every subcommand.
pub struct Context {
    /// The observation registry file.
    pub registry: PathBuf,
    /// The review-request directory.
    pub reviews: PathBuf,
}

impl Context {
    /// Loads and validates the registry against the simulator's signals.
    pub fn load_registry(&self) -> anyhow::Result<Registry> {
        Registry::load(&self.registry, &ogr_engine::glue::sim_catalogue())
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("loading {}", self.registry.display()))
    }
}
