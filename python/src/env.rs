//! The driving scenarios as environments: engine's `DrivingEnv` (the simulator with the
//! MPC executor, a sandboxed reward, decisions held for `decision_interval` steps) on
//! one fixed task, stepped one at a time ([`NativeEnv`]) or N at once
//! ([`NativeVecEnv`], the vectorised form, resetting each finished environment itself).

use crate::errors::{eval_error, other};
use crate::sandbox::{controller, limits, Registry, Source};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use ogr_engine::baselines::{fixed_curriculum, EXPERT_REWARD};
use ogr_engine::driving_env::DrivingEnv;
use ogr_engine::train_config::{Preset, TrainConfig};
use ogr_policy::{Env as _, EnvError};
use ogr_sandbox::{RewardProgram, ScriptSource};
use ogr_sim::{Env as SimEnv, Scenario, Task, ACTION_DIMS};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// What a step returns besides the observation.
struct Stepped {
    reward: f64,
    terminated: bool,
    truncated: bool,
    outcome: Option<&'static str>,
}

/// One environment on one task.
struct Core {
    env: DrivingEnv,
    task: Task,
    origin: String,
}

impl Core {
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &str,
        task: &str,
        reward: Option<&Source>,
        registry: Option<&Registry>,
        controller_name: &str,
        decision_interval: Option<usize>,
        limits_json: Option<&str>,
    ) -> PyResult<Core> {
        let scenario: Scenario = scenario.parse().map_err(|e| other(py, e))?;
        let task: Task = task.parse().map_err(|e| other(py, e))?;
        scenario.check_task(&task).map_err(|e| other(py, e))?;
        let registry = match registry {
            Some(r) => r.inner.clone(),
            None => Registry::embedded_arc(py)?,
        };
        let source = reward.map_or_else(
            || ScriptSource::rhai("expert.rhai", EXPERT_REWARD),
            |s| s.inner.clone(),
        );
        let lim = limits(py, limits_json)?;
        let program = RewardProgram::compile(&source, &registry, &lim).map_err(|e| match e {
            ogr_sandbox::PrepareError::Compile(c) => {
                crate::errors::compile_error(py, &c, source.text())
            }
            e => other(py, format!("{}: {e}", source.origin)),
        })?;
        // The simulator and decision interval of `ogr train --preset paper`.
        let cfg = TrainConfig::preset(Preset::Paper);
        let mut sim_cfg = cfg.sim_config();
        sim_cfg.controller = controller(py, controller_name)?;
        let sim = SimEnv::new(scenario, sim_cfg).map_err(|e| other(py, e))?;
        let env = DrivingEnv::new(sim, &registry, program, fixed_curriculum(&[(task, 1.0)]))
            .map_err(|e| eval_error(py, &e, &source.origin, None))?
            .with_decision_interval(decision_interval.unwrap_or(cfg.decision_interval));
        Ok(Core {
            env,
            task,
            origin: source.origin,
        })
    }

    fn failed(&self, py: Python<'_>, e: EnvError) -> PyErr {
        match self.env.failure() {
            Some(f) => eval_error(py, &f.error, &self.origin, None),
            None => other(py, e),
        }
    }

    fn reset(&mut self, py: Python<'_>, seed: u64, obs: &mut [f32]) -> PyResult<()> {
        self.env.reset(seed, obs).map_err(|e| self.failed(py, e))?;
        self.env.drain_finished();
        Ok(())
    }

    fn step(&mut self, py: Python<'_>, action: &[usize], obs: &mut [f32]) -> PyResult<Stepped> {
        let out = self.env.step(action, obs).map_err(|e| self.failed(py, e))?;
        let outcome = self.env.drain_finished().last().map(|f| f.outcome.name());
        Ok(Stepped {
            reward: out.reward,
            terminated: out.terminated,
            truncated: out.truncated,
            outcome,
        })
    }

    fn rewards<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (n, v) in self
            .env
            .components()
            .iter()
            .zip(self.env.decision_components())
        {
            d.set_item(n, v)?;
        }
        Ok(d)
    }
}

fn action_of(py: Python<'_>, action: &[i64]) -> PyResult<[usize; 3]> {
    let ok = action.len() == 3
        && action
            .iter()
            .zip(ACTION_DIMS)
            .all(|(a, n)| *a >= 0 && (*a as usize) < n);
    if !ok {
        return Err(other(
            py,
            format!("action {action:?}: expected 3 indices below {ACTION_DIMS:?}"),
        ));
    }
    Ok([action[0] as usize, action[1] as usize, action[2] as usize])
}

/// One driving environment on one task (`DENSITY/SECOND`, e.g. `high/mode2`).
#[pyclass(unsendable, module = "ogr_rs._native")]
pub struct NativeEnv {
    core: Core,
    obs: Vec<f32>,
}

#[pymethods]
impl NativeEnv {
    /// The environment of `scenario` on `task` with `reward` (the expert reward when
    /// none) compiled against `registry` (the embedded one when none).
    #[new]
    #[pyo3(signature = (scenario, task, reward = None, registry = None, controller = "mpc", decision_interval = None, limits_json = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scenario: &str,
        task: &str,
        reward: Option<&Source>,
        registry: Option<&Registry>,
        controller: &str,
        decision_interval: Option<usize>,
        limits_json: Option<&str>,
    ) -> PyResult<NativeEnv> {
        let core = Core::new(
            py,
            scenario,
            task,
            reward,
            registry,
            controller,
            decision_interval,
            limits_json,
        )?;
        let n = core.env.observation_len();
        Ok(NativeEnv {
            core,
            obs: vec![0.0; n],
        })
    }

    /// The observation's length.
    #[getter]
    fn observation_len(&self) -> usize {
        self.obs.len()
    }

    /// The action heads' sizes (waypoint, speed, lane).
    #[getter]
    fn action_dims(&self) -> Vec<usize> {
        ACTION_DIMS.to_vec()
    }

    /// The task, as text.
    #[getter]
    fn task(&self) -> String {
        self.core.task.to_string()
    }

    /// The reward's component names.
    #[getter]
    fn components(&self) -> Vec<String> {
        self.core.env.components().to_vec()
    }

    /// Starts an episode with `seed`; returns the observation.
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray1<f32>>> {
        self.core.reset(py, seed, &mut self.obs)?;
        Ok(PyArray1::from_slice(py, &self.obs))
    }

    /// One decision: `(observation, reward, terminated, truncated, rewards by
    /// component, outcome or None)`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: Vec<i64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
        Option<&'static str>,
    )> {
        let a = action_of(py, &action)?;
        let s = self.core.step(py, &a, &mut self.obs)?;
        Ok((
            PyArray1::from_slice(py, &self.obs),
            s.reward,
            s.terminated,
            s.truncated,
            self.core.rewards(py)?,
            s.outcome,
        ))
    }

    /// The current frame as RGB rows (height × width × 3), or `None` before a reset.
    fn render<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyAny>>> {
        let Some(frame) = ogr_sim::render::render(self.core.env.sim()) else {
            return Ok(None);
        };
        let rgb = PyArray1::from_vec(py, frame.rgb());
        Ok(Some(
            rgb.reshape([frame.height, frame.width, 3])?.into_any(),
        ))
    }
}

/// N environments of one task stepped together; an environment whose episode ends is
/// reset at once with the next seed of its stream (`seed + k·N + i`), and the step
/// reports the final observation of the ended episode.
#[pyclass(unsendable, module = "ogr_rs._native")]
pub struct NativeVecEnv {
    cores: Vec<Core>,
    obs: Vec<f32>,
    len: usize,
    seeds: Vec<u64>,
}

#[pymethods]
impl NativeVecEnv {
    /// `num_envs` environments, as [`NativeEnv`] makes one.
    #[new]
    #[pyo3(signature = (num_envs, scenario, task, reward = None, registry = None, controller = "mpc", decision_interval = None, limits_json = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: usize,
        scenario: &str,
        task: &str,
        reward: Option<&Source>,
        registry: Option<&Registry>,
        controller: &str,
        decision_interval: Option<usize>,
        limits_json: Option<&str>,
    ) -> PyResult<NativeVecEnv> {
        if num_envs == 0 {
            return Err(other(py, "num_envs must be at least 1"));
        }
        let cores = (0..num_envs)
            .map(|_| {
                Core::new(
                    py,
                    scenario,
                    task,
                    reward,
                    registry,
                    controller,
                    decision_interval,
                    limits_json,
                )
            })
            .collect::<PyResult<Vec<_>>>()?;
        let len = cores[0].env.observation_len();
        Ok(NativeVecEnv {
            obs: vec![0.0; len * num_envs],
            cores,
            len,
            seeds: vec![0; num_envs],
        })
    }

    /// The number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.cores.len()
    }

    /// The observation's length.
    #[getter]
    fn observation_len(&self) -> usize {
        self.len
    }

    /// Resets every environment, environment `i` with `seed + i`; returns the
    /// observations (N × length).
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let n = self.cores.len() as u64;
        for (i, (core, obs)) in self
            .cores
            .iter_mut()
            .zip(self.obs.chunks_mut(self.len))
            .enumerate()
        {
            self.seeds[i] = seed.wrapping_add(i as u64);
            core.reset(py, self.seeds[i], obs)?;
            self.seeds[i] = self.seeds[i].wrapping_add(n);
        }
        self.observations(py)
    }

    /// One decision in every environment (`actions`: N × 3): observations, rewards,
    /// terminated, truncated, and for each ended episode `(index, final observation,
    /// outcome)`; ended environments are reset already.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Vec<(usize, Bound<'py, PyArray1<f32>>, Option<&'static str>)>,
    )> {
        let actions = actions.as_array();
        let n = self.cores.len();
        if actions.nrows() != n || actions.ncols() != 3 {
            return Err(other(py, format!("actions: expected shape ({n}, 3)")));
        }
        let (mut rewards, mut term, mut trunc) = (vec![0.0; n], vec![false; n], vec![false; n]);
        let mut ended = Vec::new();
        for (i, (core, obs)) in self
            .cores
            .iter_mut()
            .zip(self.obs.chunks_mut(self.len))
            .enumerate()
        {
            let row: Vec<i64> = actions.row(i).to_vec();
            let a = action_of(py, &row)?;
            let s = core.step(py, &a, obs)?;
            rewards[i] = s.reward;
            term[i] = s.terminated;
            trunc[i] = s.truncated;
            if s.terminated || s.truncated {
                ended.push((i, PyArray1::from_slice(py, obs), s.outcome));
                core.reset(py, self.seeds[i], obs)?;
                self.seeds[i] = self.seeds[i].wrapping_add(n as u64);
            }
        }
        Ok((
            self.observations(py)?,
            PyArray1::from_vec(py, rewards),
            PyArray1::from_vec(py, term),
            PyArray1::from_vec(py, trunc),
            ended,
        ))
    }
}

impl NativeVecEnv {
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        PyArray1::from_slice(py, &self.obs).reshape([self.cores.len(), self.len])
    }
}
