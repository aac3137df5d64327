//! The simulator's signal catalogue, as the sandbox's registry sees it.
//!
//! The sandbox does not know the simulator; this is the one place the two meet for
//! the CLI (the engine does the same for training).

use ogr_sandbox::{SignalCatalogue, SignalInfo, VarType};
use ogr_sim::SignalKind;

/// The catalogue of every signal the simulator provides, in its value order.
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
