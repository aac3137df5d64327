//! highway-env (Farama's `highway-env`, PyPI) through the bridge: where its Python is,
//! its adapter (`bridge/highway_env_adapter.py`, compiled in and run with `python -c`),
//! and how OGR's tasks map onto its configuration (docs/SIMULATORS.md has the table).

use super::python::PythonAdapter;
use ogr_sim::scenario::{Density, SpeedMode, TaskMode};
use ogr_sim::Task;
use serde_json::json;

/// highway-env's adapter: its venv, its install script, its compiled-in source.
pub const ADAPTER: PythonAdapter = PythonAdapter {
    simulator: "highway-env",
    python_var: "OGR_HIGHWAY_ENV_PYTHON",
    venv: "highway-env-venv",
    install_script: "scripts/highway-env-venv.sh",
    source: concat!(
        include_str!("../../../bridge/highway_env_adapter.py"),
        include_str!("../../../bridge/serve.py")
    ),
};

/// Surrounding vehicles highway-env places (`vehicles_count`) and its spacing factor
/// (`vehicles_density`) for a density.
pub fn traffic(density: Density) -> (usize, f64) {
    match density {
        Density::Empty => (0, 1.0),
        Density::Low => (10, 0.6),
        Density::Medium => (20, 1.0),
        Density::High => (30, 1.5),
    }
}

/// The desired speeds (IDM `target_speed`) of the other vehicles, as fractions of the
/// speed limit, for a speed mode (OGR's ranges for the vehicles ahead of the ego, where
/// highway-env places them all).
pub fn target_speeds(mode: SpeedMode) -> [f64; 2] {
    match mode {
        SpeedMode::Mode0 => [0.7, 0.8],
        SpeedMode::Mode1 => [0.45, 1.0],
        SpeedMode::Mode2 => [0.3, 0.55],
    }
}

/// The task in highway-env's vocabulary (the reset request's `task`).
pub fn task_config(task: &Task) -> serde_json::Value {
    let (count, density) = traffic(task.density);
    let speeds = match task.mode {
        TaskMode::Speed(m) => target_speeds(m),
        TaskMode::Turn(_) => [0.7, 0.8],
    };
    json!({
        "vehicles_count": count,
        "vehicles_density": density,
        "target_speed": speeds,
    })
}
