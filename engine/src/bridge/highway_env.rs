//! highway-env (Farama's `highway-env`, PyPI) through the bridge: where its Python is,
//! the adapter (`bridge/highway_env_adapter.py`, compiled in and run with `python -c`),
//! and how OGR's tasks map onto its configuration (docs/SIMULATORS.md has the table).

use ogr_sim::scenario::{Density, SpeedMode, TaskMode};
use ogr_sim::Task;
use serde_json::json;
use std::path::{Path, PathBuf};

/// The adapter's source, compiled in so that `ogr` runs it from any directory.
pub const ADAPTER: &str = include_str!("../../../bridge/highway_env_adapter.py");

/// The environment variable naming the Python that has highway-env.
pub const PYTHON_VAR: &str = "OGR_HIGHWAY_ENV_PYTHON";

/// Where `scripts/highway-env-venv.sh` puts the venv's Python, from the repository root.
pub const VENV_PYTHON: &str = "target/highway-env-venv/bin/python";

/// The Python to run the adapter with: `$OGR_HIGHWAY_ENV_PYTHON`, else the venv of
/// `scripts/highway-env-venv.sh` under the working directory or above the `ogr`
/// executable (`target/debug/ogr` → `target/highway-env-venv`). The error says how to
/// install it.
pub fn python() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os(PYTHON_VAR) {
        let p = PathBuf::from(p);
        return if p.exists() {
            Ok(p)
        } else {
            Err(format!(
                "{PYTHON_VAR} names `{}`, which does not exist",
                p.display()
            ))
        };
    }
    let mut candidates = vec![PathBuf::from(VENV_PYTHON)];
    if let Ok(exe) = std::env::current_exe() {
        // target/<profile>/ogr or target/<profile>/deps/<test>
        for up in exe.ancestors().skip(1).take(3) {
            candidates.push(up.join("highway-env-venv/bin/python"));
        }
    }
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        format!(
            "no Python with highway-env found: run `scripts/highway-env-venv.sh` (it installs \
             highway-env into {VENV_PYTHON}) or set {PYTHON_VAR}"
        )
    })
}

/// The arguments that run the compiled-in adapter.
pub fn adapter_args() -> Vec<std::ffi::OsString> {
    vec!["-c".into(), ADAPTER.into()]
}

/// Whether `path` is a Python that can import highway-env (for tests that skip loudly).
pub fn has_highway_env(path: &Path) -> bool {
    std::process::Command::new(path)
        .args(["-c", "import highway_env"])
        .output()
        .is_ok_and(|o| o.status.success())
}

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
