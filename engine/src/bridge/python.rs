//! An adapter written in Python: which Python runs it (an environment variable, else the
//! venv its install script puts under target/) and the arguments that run its source,
//! compiled into `ogr` with the shared request loop (`bridge/serve.py`) appended.

use std::ffi::OsString;
use std::path::PathBuf;

/// A simulator whose adapter runs in a Python venv.
#[derive(Debug, Clone, Copy)]
pub struct PythonAdapter {
    /// The simulator's name, for messages.
    pub simulator: &'static str,
    /// The environment variable naming its Python (`OGR_HIGHWAY_ENV_PYTHON`).
    pub python_var: &'static str,
    /// The venv's directory under target/ (`highway-env-venv`).
    pub venv: &'static str,
    /// The script that installs it (`scripts/highway-env-venv.sh`).
    pub install_script: &'static str,
    /// The adapter's source with `bridge/serve.py` appended.
    pub source: &'static str,
}

impl PythonAdapter {
    /// The venv's Python from the repository root (`target/<venv>/bin/python`).
    pub fn venv_python(&self) -> PathBuf {
        PathBuf::from("target").join(self.venv).join("bin/python")
    }

    /// The Python to run the adapter with: `$python_var`, else the venv under the
    /// working directory or above the `ogr` executable (`target/debug/ogr` →
    /// `target/<venv>`). The error says how to install it.
    pub fn python(&self) -> Result<PathBuf, String> {
        let var = self.python_var;
        if let Some(p) = std::env::var_os(var) {
            let p = PathBuf::from(p);
            return if p.exists() {
                Ok(p)
            } else {
                Err(format!(
                    "{var} names `{}`, which does not exist",
                    p.display()
                ))
            };
        }
        let mut candidates = vec![self.venv_python()];
        if let Ok(exe) = std::env::current_exe() {
            // target/<profile>/ogr or target/<profile>/deps/<test>
            for up in exe.ancestors().skip(1).take(3) {
                candidates.push(up.join(self.venv).join("bin/python"));
            }
        }
        candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
            format!(
                "no Python with {} found: run `{}` (it installs {} into {}) or set {var}",
                self.simulator,
                self.install_script,
                self.simulator,
                self.venv_python().display()
            )
        })
    }

    /// The arguments that run the compiled-in adapter (`python -c SOURCE`).
    pub fn args(&self) -> Vec<OsString> {
        vec!["-c".into(), self.source.into()]
    }
}
