//! A trained run's policy from Python: a run directory (its final policy) or a
//! checkpoint directory, acting on observations ([`ogr_engine::trained::Trained`], what
//! `ogr eval` loads).

use crate::errors::other;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use ogr_engine::trained::Trained;
use ogr_policy::ActMode;
use pyo3::prelude::*;
use std::path::PathBuf;

/// A trained policy.
#[pyclass(unsendable, module = "ogr_rs._native")]
pub struct Policy {
    trained: Trained,
}

/// Greedy acting when `deterministic`, else a draw from the policy.
fn mode(deterministic: bool) -> ActMode {
    if deterministic {
        ActMode::Greedy
    } else {
        ActMode::Sample
    }
}

#[pymethods]
impl Policy {
    /// Opens a run directory or a checkpoint directory.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Policy> {
        Trained::open(&path)
            .map(|trained| Policy { trained })
            .map_err(|e| other(py, e))
    }

    /// The checkpoint directory the policy was read from.
    #[getter]
    fn path(&self) -> String {
        self.trained.path.display().to_string()
    }

    /// The observation length the policy takes.
    #[getter]
    fn observation_len(&self) -> usize {
        self.trained.policy.observation_len()
    }

    /// The run's scenario (`overtaking` for a bare checkpoint).
    #[getter]
    fn scenario(&self, py: Python<'_>) -> PyResult<String> {
        let t = self.trained.target(None).map_err(|e| other(py, e))?;
        Ok(t.name())
    }

    /// Simulation steps each decision was held for in training (1 for a bare checkpoint).
    #[getter]
    fn decision_interval(&self) -> usize {
        self.trained.decision_interval(None)
    }

    /// The action for one observation (the most likely one when `deterministic`, else a
    /// draw from the policy's seeded generator).
    #[pyo3(signature = (obs, deterministic = true))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray1<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let m = mode(deterministic);
        let a = self.one(py, obs.as_slice()?, m)?;
        Ok(PyArray1::from_vec(py, a))
    }

    /// The actions for a batch of observations (N × length) → N × 3.
    #[pyo3(signature = (obs, deterministic = true))]
    fn act_batch<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let m = mode(deterministic);
        let obs = obs.as_array();
        let mut rows = Vec::with_capacity(obs.nrows());
        for row in obs.rows() {
            rows.push(self.one(py, &row.to_vec(), m)?);
        }
        PyArray2::from_vec2(py, &rows).map_err(|e| other(py, e))
    }
}

impl Policy {
    fn one(&mut self, py: Python<'_>, obs: &[f32], m: ActMode) -> PyResult<Vec<i64>> {
        let n = self.trained.policy.observation_len();
        if obs.len() != n {
            return Err(other(
                py,
                format!(
                    "{}: the policy takes {n} observation values, got {}",
                    self.trained.path.display(),
                    obs.len()
                ),
            ));
        }
        let a = self.trained.policy.act(obs, m).map_err(|e| other(py, e))?;
        Ok(a.into_iter().map(|x| x as i64).collect())
    }
}
