//! Each simulator's signal catalogue: which of OGR's signals it fills. OGR computes the
//! signals from the states any simulator reports, so most are filled everywhere; those
//! below are not, and a registry variable drawn from one is dropped from a run on that
//! simulator ([`registry_for`]), so a reward that reads it is a structured review
//! request (the agents' missing-variable path), not a crash.

use super::SimulatorName;
use ogr_sandbox::registry::Registry;
use ogr_sim::{Signal, SignalSpec};

/// Why `simulator` cannot fill `signal`; None when it fills it.
pub fn unfilled(simulator: SimulatorName, signal: Signal) -> Option<&'static str> {
    use Signal::*;
    match (simulator, signal) {
        (SimulatorName::Ogr, SimReward) => Some("OGR's simulator has no reward of its own"),
        (SimulatorName::Ogr, _) => None,
        (SimulatorName::MetaDrive, SvCollision) => Some(
            "MetaDrive's Bullet physics resolves contacts between its own vehicles (of its \
             own sizes); OGR's box check on its 5 m × 2 m vehicles would not be that",
        ),
        (_, SvCollision) => Some(
            "highway-env resolves collisions between its own vehicles (they crash and stop); \
             OGR's box check on its 5 m × 2 m vehicles would not be that",
        ),
        (
            SimulatorName::HighwayEnvMeta,
            TargetSpeed | WaypointDistance | MpcFailed | MpcIterations,
        ) => Some(
            "with DiscreteMetaAction highway-env's own controllers drive the ego: no OGR \
             reference or MPC solve",
        ),
        _ => None,
    }
}

/// One row of a catalogue.
#[derive(Debug, Clone, Copy)]
pub struct Entry {
    /// The signal.
    pub spec: &'static SignalSpec,
    /// Why it is not filled; None when it is.
    pub unfilled: Option<&'static str>,
}

/// `simulator`'s catalogue, in OGR's signal order.
pub fn catalogue(simulator: SimulatorName) -> Vec<Entry> {
    Signal::ALL
        .iter()
        .map(|s| Entry {
            spec: s.spec(),
            unfilled: unfilled(simulator, *s),
        })
        .collect()
}

/// The registry a run on `simulator` uses: `registry` without the variables it cannot
/// fill (and the derived ones that read them), with their names.
pub fn registry_for(simulator: SimulatorName, registry: &Registry) -> (Registry, Vec<String>) {
    registry.retain_sources(|name| {
        Signal::from_name(name).is_some_and(|s| unfilled(simulator, s).is_none())
    })
}
