//! Glue between the simulator and the sandbox.

use ogr_sandbox::{SignalCatalogue, SignalInfo, VarType};
use ogr_sim::SignalKind;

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
