//! MetaDrive (PyPI `metadrive-simulator` 0.3.0.1, Bullet physics through Panda3D)
//! through the bridge: its adapter (`bridge/metadrive_adapter.py`, compiled in and run
//! with `python -c`) and how OGR's tasks map onto it (docs/SIMULATORS.md has the table).

use super::highway_env::target_speeds;
use super::python::PythonAdapter;
use ogr_sim::scenario::{Density, TaskMode};
use ogr_sim::Task;
use serde_json::json;

/// MetaDrive's adapter: its venv, its install script, its compiled-in source.
pub const ADAPTER: PythonAdapter = PythonAdapter {
    simulator: "metadrive",
    python_var: "OGR_METADRIVE_PYTHON",
    venv: "metadrive-venv",
    install_script: "scripts/metadrive-venv.sh",
    source: concat!(
        include_str!("../../../bridge/metadrive_adapter.py"),
        include_str!("../../../bridge/serve.py")
    ),
};

/// Vehicles the adapter places ahead of the ego, and their mean gap along a lane (m),
/// for a density: highway-env's counts (a density means the same number of vehicles on
/// both); gaps no shorter than MetaDrive's IDM tolerates at speed (it brakes hard for
/// any vehicle within its 30 m look-ahead: its desired gap reads km/h as m/s), so the
/// traffic starts near its own equilibrium rather than in a jam.
pub fn traffic(density: Density) -> (usize, f64) {
    match density {
        Density::Empty => (0, 80.0),
        Density::Low => (10, 80.0),
        Density::Medium => (20, 60.0),
        Density::High => (30, 46.0),
    }
}

/// The task in the adapter's vocabulary (the reset request's `task`): the count, the
/// gap and the other vehicles' desired speeds (fractions of the limit, as on
/// highway-env).
pub fn task_config(task: &Task) -> serde_json::Value {
    let (count, gap) = traffic(task.density);
    let speeds = match task.mode {
        TaskMode::Speed(m) => target_speeds(m),
        TaskMode::Turn(_) => [0.7, 0.8],
    };
    json!({
        "vehicles_count": count,
        "gap_m": gap,
        "target_speed": speeds,
    })
}
