//! Shared test inputs: the shipped registry.

use ogr_agents::glue::load_registry;
use ogr_sandbox::Registry;
use std::path::Path;

/// The shipped registry, loaded against the simulator's catalogue.
pub fn registry() -> Registry {
    load_registry(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"))
        .expect("the shipped registry loads")
}
