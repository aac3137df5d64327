//! Glue between the simulator and the sandbox: the simulator's signals as the
//! catalogue registry `source = ...` entries resolve against.

use ogr_sandbox::{Registry, RegistryErrors, SignalCatalogue, SignalInfo, VarType};
use ogr_sim::SignalKind;
use std::path::Path;

/// The simulator's signal catalogue as the sandbox sees it (registry `source = ...`
/// entries resolve against it).
pub fn sim_catalogue() -> SignalCatalogue {
    SignalCatalogue::new(ogr_sim::catalogue().iter().map(|s| SignalInfo {
        name: s.name.to_string(),
        ty: match s.kind {
            SignalKind::Float => VarType::Float,
            SignalKind::Int => VarType::Int,
            SignalKind::Bool => VarType::Bool,
        },
        unit: s.unit.to_string(),
    }))
}

/// The registry file at `path`, validated against the simulator's signals.
pub fn load_registry(path: &Path) -> Result<Registry, RegistryErrors> {
    Registry::load(path, &sim_catalogue())
}
