//! The per-step glue of training: the simulator's signals fill a registry frame
//! (sources, then derived `expr` variables), the sandboxed reward program turns the
//! frame into a reward, and the policy sees the simulator's observation matrix.
//!
//! [`DrivingEnv`] is an [`ogr_policy::Env`]: the learners step it without knowing
//! about roads or rewards. Each reset draws the episode's task from the branch's
//! curriculum with the reset seed, so a run depends on the master seed only. Nothing
//! on the step path looks a variable up by name or allocates; finished episodes are
//! kept (with per-component sums) until the loop drains them into the memory.
//!
//! A policy *decision* is held for [`DrivingEnv::decision_interval`] simulation steps
//! (highway-env's `simulation_frequency / policy_frequency`): the MPC tracks the same
//! waypoint and reference speed on every one of them, the reward is evaluated on every
//! one of them and summed, and the episode ends at the first step that ends it.

use crate::bridge::Simulation;
use ogr_agents::tasks::Curriculum;
use ogr_policy::{EnvError, StepOutcome};
use ogr_sandbox::{EvalError, Frame, FrameBuilder, Registry, RewardProgram};
use ogr_sim::{Action, Outcome, Task, ACTION_DIMS};
use std::time::{Duration, Instant};

/// One finished training episode.
#[derive(Debug, Clone, PartialEq)]
pub struct FinishedEpisode {
    /// The task it ran.
    pub task: Task,
    /// How it ended.
    pub outcome: Outcome,
    /// Sum of the total reward.
    pub ret: f64,
    /// Simulation steps (not decisions).
    pub length: u32,
    /// Sum of each reward component by name, in the program's component order — every
    /// component the program has named so far (a reward evaluated by call names a
    /// component when it first returns it; one never returned in the episode sums to 0).
    pub components: Vec<(String, f64)>,
}

/// Where the time of stepping went (summed over steps).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepTimes {
    /// Simulation steps, MPC included.
    pub sim: Duration,
    /// Of which the MPC solves.
    pub mpc: Duration,
    /// Frame filling and reward evaluation.
    pub reward: Duration,
    /// Simulation steps taken.
    pub steps: u64,
}

impl StepTimes {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &StepTimes) {
        self.sim += other.sim;
        self.mpc += other.mpc;
        self.reward += other.reward;
        self.steps += other.steps;
    }
}

/// The reward program failed during a step: the branch cannot go on with it.
#[derive(Debug, Clone, thiserror::Error)]
#[error("reward evaluation failed on task {task} at step {step}: {error}")]
pub struct RewardFailure {
    /// The task of the episode.
    pub task: String,
    /// The step within the episode.
    pub step: u32,
    /// The sandbox's error (class, component, line).
    pub error: EvalError,
}

/// A driving environment whose reward comes from a sandboxed reward program.
pub struct DrivingEnv {
    sim: Simulation,
    builder: FrameBuilder,
    frame: Frame,
    program: RewardProgram,
    curriculum: Curriculum,
    task: Option<Task>,
    sums: Vec<f64>,
    decision_sums: Vec<f64>,
    ret: f64,
    length: u32,
    finished: Vec<FinishedEpisode>,
    times: StepTimes,
    failure: Option<RewardFailure>,
    mpc_seen: f64,
    decision_interval: usize,
}

impl std::fmt::Debug for DrivingEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DrivingEnv")
            .field("task", &self.task)
            .field("program", &self.program.runtime_name())
            .finish_non_exhaustive()
    }
}

impl DrivingEnv {
    /// Wraps `sim` with `program` (compiled against `registry`) and the tasks of
    /// `curriculum`.
    pub fn new(
        sim: impl Into<Simulation>,
        registry: &Registry,
        program: RewardProgram,
        curriculum: Curriculum,
    ) -> Result<DrivingEnv, EvalError> {
        let builder = FrameBuilder::new(registry)?;
        let frame = Frame::defaults(registry);
        let n = program.components().len();
        Ok(DrivingEnv {
            sim: sim.into(),
            builder,
            frame,
            program,
            curriculum,
            task: None,
            sums: vec![0.0; n],
            decision_sums: vec![0.0; n],
            ret: 0.0,
            length: 0,
            finished: Vec::new(),
            times: StepTimes::default(),
            failure: None,
            mpc_seen: 0.0,
            decision_interval: 1,
        })
    }

    /// Holds each decision for `steps` simulation steps (at least 1).
    pub fn with_decision_interval(mut self, steps: usize) -> DrivingEnv {
        self.decision_interval = steps.max(1);
        self
    }

    /// Simulation steps each decision is held for.
    pub fn decision_interval(&self) -> usize {
        self.decision_interval
    }

    /// Changes the task distribution from the next reset on.
    pub fn set_curriculum(&mut self, curriculum: Curriculum) {
        self.curriculum = curriculum;
    }

    /// Takes the episodes finished since the last call.
    pub fn drain_finished(&mut self) -> Vec<FinishedEpisode> {
        std::mem::take(&mut self.finished)
    }

    /// Takes the step times summed since the last call.
    pub fn take_times(&mut self) -> StepTimes {
        std::mem::take(&mut self.times)
    }

    /// The reward failure that stopped this environment, if one did.
    pub fn failure(&self) -> Option<&RewardFailure> {
        self.failure.as_ref()
    }

    /// The reward program's component names.
    pub fn components(&self) -> &[String] {
        self.program.components()
    }

    /// Each component summed over the simulation steps of the last decision, in the
    /// order of [`DrivingEnv::components`] (highway-env's `info["rewards"]`); empty
    /// before the first step.
    pub fn decision_components(&self) -> &[f64] {
        &self.decision_sums
    }

    /// OGR's simulator whose world the episode is in (to render it, or read its
    /// signals); with a bridge, the world the outside simulator's states overwrite.
    pub fn sim(&self) -> &ogr_sim::Env {
        &self.sim
    }

    /// The task a reset with `seed` draws (a uniform number from the seed, through the
    /// curriculum's inverse CDF).
    pub fn task_for(&self, seed: u64) -> Option<Task> {
        self.curriculum.pick(unit_interval(seed))
    }
}

/// A uniform number in [0, 1) from `seed` (SplitMix64's finaliser, 53 bits).
pub fn unit_interval(seed: u64) -> f64 {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl ogr_policy::Env for DrivingEnv {
    fn observation_len(&self) -> usize {
        self.sim.observation_len()
    }

    fn action_dims(&self) -> &[usize] {
        &ACTION_DIMS
    }

    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        let task = self
            .task_for(seed)
            .ok_or_else(|| EnvError::msg("the curriculum has no task"))?;
        self.sim.reset(seed, task, obs).map_err(EnvError::new)?;
        self.task = Some(task);
        self.sums.iter_mut().for_each(|s| *s = 0.0);
        self.ret = 0.0;
        self.length = 0;
        self.mpc_seen = self.sim.mpc_stats().total_solve_s;
        Ok(())
    }

    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        let [a, b, c] = action else {
            return Err(EnvError::msg(format!(
                "expected 3 action heads, got {}",
                action.len()
            )));
        };
        let action = Action::from_indices([*a, *b, *c]).map_err(EnvError::new)?;
        let mut reward = 0.0;
        self.decision_sums.iter_mut().for_each(|s| *s = 0.0);
        for _ in 0..self.decision_interval {
            let (r, outcome) = self.sim_step(action, obs)?;
            reward += r;
            let (terminated, truncated) = match outcome {
                None => continue,
                Some(Outcome::Timeout) => (false, true),
                Some(_) => (true, false),
            };
            return Ok(StepOutcome {
                reward,
                terminated,
                truncated,
            });
        }
        Ok(StepOutcome {
            reward,
            terminated: false,
            truncated: false,
        })
    }
}

impl DrivingEnv {
    /// One simulation step under `action`: the reward of that step and how the episode
    /// ended, if it did (the finished episode is then recorded).
    fn sim_step(
        &mut self,
        action: Action,
        obs: &mut [f32],
    ) -> Result<(f64, Option<Outcome>), EnvError> {
        let t0 = Instant::now();
        let step = self.sim.step(action, obs).map_err(EnvError::new)?;
        let t1 = Instant::now();
        let reward = self
            .builder
            .fill(&step.signals.0, &mut self.frame)
            .and_then(|()| self.program.evaluate(&self.frame));
        let t2 = Instant::now();
        let mpc_total = self.sim.mpc_stats().total_solve_s;
        self.times.sim += t1 - t0;
        self.times.mpc += Duration::from_secs_f64((mpc_total - self.mpc_seen).max(0.0));
        self.mpc_seen = mpc_total;
        self.times.reward += t2 - t1;
        self.times.steps += 1;
        self.length += 1;
        let reward = match reward {
            Ok(r) => r,
            Err(error) => {
                let failure = RewardFailure {
                    task: self.task.map(|t| t.to_string()).unwrap_or_default(),
                    step: self.length,
                    error,
                };
                self.failure = Some(failure.clone());
                return Err(EnvError::new(failure));
            }
        };
        accumulate(&mut self.sums, self.program.values());
        accumulate(&mut self.decision_sums, self.program.values());
        self.ret += reward;
        if let (Some(outcome), Some(task)) = (step.outcome, self.task) {
            let names = self.program.components();
            self.sums.resize(names.len(), 0.0);
            self.finished.push(FinishedEpisode {
                task,
                outcome,
                ret: self.ret,
                length: self.length,
                components: names
                    .iter()
                    .cloned()
                    .zip(self.sums.iter().copied())
                    .collect(),
            });
        }
        Ok((reward, step.outcome))
    }
}

/// Adds one evaluation's component `values` into `sums`, growing `sums` when the
/// program has named new components (a reward evaluated by call names each one as it
/// first returns it, at the end of its list), so no component is left out of a sum.
pub fn accumulate(sums: &mut Vec<f64>, values: &[f64]) {
    if sums.len() < values.len() {
        sums.resize(values.len(), 0.0);
    }
    for (s, v) in sums.iter_mut().zip(values) {
        *s += v;
    }
}
