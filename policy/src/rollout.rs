//! Vectorised environments stepped on worker threads, and episode bookkeeping.
//!
//! A [`VecEnv`] holds `N` environments and their current observations as one
//! `(N, observation_len)` row-major buffer, ready for a batched forward pass. Finished
//! episodes are reset automatically with a seed drawn from that environment's own seeded
//! stream, so a run depends only on the master seed, never on thread timing.

use std::collections::VecDeque;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{Env, StepOutcome};
use crate::error::{config_err, PolicyError, Result};

/// One finished episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// Index of the environment that ran it.
    pub env: usize,
    /// Undiscounted sum of rewards.
    pub episode_return: f64,
    /// Number of steps.
    pub length: u64,
}

/// What one step of all environments produced (reused between steps to avoid allocation).
#[derive(Debug, Clone, Default)]
pub struct StepBatch {
    /// Outcome per environment.
    pub outcomes: Vec<StepOutcome>,
    /// For environments whose episode ended this step, the final observation (row `e` of a
    /// `(N, observation_len)` buffer; rows of other environments are stale).
    pub final_obs: Vec<f32>,
}

struct Slot<E> {
    env: E,
    seeds: ChaCha8Rng,
    episode_return: f64,
    episode_length: u64,
    finished: Option<EpisodeRecord>,
}

/// `N` environments stepped together, on up to `workers` threads.
pub struct VecEnv<E: Env> {
    slots: Vec<Slot<E>>,
    obs: Vec<f32>,
    obs_len: usize,
    action_dims: Vec<usize>,
    workers: usize,
    episodes: Vec<EpisodeRecord>,
    steps: u64,
}

impl<E: Env> VecEnv<E> {
    /// Wraps `envs` (all with the same observation length and action dimensions), derives
    /// each one's episode-seed stream from `seed`, and resets them all.
    ///
    /// Environments are stepped on the calling thread; see [`VecEnv::with_workers`].
    pub fn new(envs: Vec<E>, seed: u64) -> Result<Self> {
        let first = envs
            .first()
            .ok_or_else(|| config_err!("a VecEnv needs at least one environment"))?;
        let obs_len = first.observation_len();
        let action_dims = first.action_dims().to_vec();
        if obs_len == 0 || action_dims.is_empty() || action_dims.contains(&0) {
            return Err(config_err!(
                "environment has observation length {obs_len} and action dims {action_dims:?}"
            ));
        }
        for (i, e) in envs.iter().enumerate() {
            if e.observation_len() != obs_len || e.action_dims() != action_dims.as_slice() {
                return Err(config_err!(
                    "environment {i} has observation length {} and action dims {:?}, \
                     environment 0 has {obs_len} and {action_dims:?}",
                    e.observation_len(),
                    e.action_dims()
                ));
            }
        }
        let n = envs.len();
        let mut slots: Vec<Slot<E>> = envs
            .into_iter()
            .enumerate()
            .map(|(i, env)| Slot {
                env,
                seeds: stream_rng(seed, i as u64),
                episode_return: 0.0,
                episode_length: 0,
                finished: None,
            })
            .collect();
        let mut obs = vec![0.0; n * obs_len];
        for (i, (slot, row)) in slots.iter_mut().zip(obs.chunks_mut(obs_len)).enumerate() {
            let s = slot.seeds.next_u64();
            slot.env
                .reset(s, row)
                .map_err(|source| PolicyError::Env { index: i, source })?;
        }
        Ok(VecEnv {
            slots,
            obs,
            obs_len,
            action_dims,
            workers: 1,
            episodes: Vec::new(),
            steps: 0,
        })
    }

    /// Steps the environments on `workers` threads (1 = the calling thread). Worth it when
    /// an environment step costs more than a thread hand-off (tens of microseconds).
    pub fn with_workers(mut self, workers: usize) -> Self {
        self.workers = workers.clamp(1, self.slots.len());
        self
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Always false (a VecEnv holds at least one environment).
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Observation length of each environment.
    pub fn observation_len(&self) -> usize {
        self.obs_len
    }

    /// Action dimensions shared by the environments.
    pub fn action_dims(&self) -> &[usize] {
        &self.action_dims
    }

    /// Fails unless these environments have the observation length and action heads of
    /// a policy built for `obs_len` and `action_dims` (every learner checks before it
    /// trains).
    pub(crate) fn check_shapes(&self, obs_len: usize, action_dims: &[usize]) -> Result<()> {
        if self.obs_len != obs_len || self.action_dims != action_dims {
            return Err(config_err!(
                "environments have observation length {} and actions {:?}, the policy {obs_len} and {action_dims:?}",
                self.obs_len,
                self.action_dims
            ));
        }
        Ok(())
    }

    /// Current observations, `(N, observation_len)` row-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// Total environment steps taken (summed over environments).
    pub fn total_steps(&self) -> u64 {
        self.steps
    }

    /// The environments, e.g. to change their task between training calls.
    pub fn envs_mut(&mut self) -> impl Iterator<Item = &mut E> {
        self.slots.iter_mut().map(|s| &mut s.env)
    }

    /// Episodes finished since the last call, in the order they finished.
    pub fn drain_episodes(&mut self) -> Vec<EpisodeRecord> {
        std::mem::take(&mut self.episodes)
    }

    /// Steps every environment with its action (`actions` is `(N, heads)` row-major).
    /// Finished episodes are recorded and their environments reset; `out.final_obs` keeps
    /// their last observation.
    pub fn step(&mut self, actions: &[usize], out: &mut StepBatch) -> Result<()> {
        let (n, heads, obs_len) = (self.slots.len(), self.action_dims.len(), self.obs_len);
        if actions.len() != n * heads {
            return Err(config_err!(
                "got {} action entries for {n} environments of {heads} heads",
                actions.len()
            ));
        }
        for (a, &d) in actions.iter().zip(self.action_dims.iter().cycle()) {
            if *a >= d {
                return Err(config_err!(
                    "action {a} out of range for a head of size {d}"
                ));
            }
        }
        out.outcomes.resize(
            n,
            StepOutcome {
                reward: 0.0,
                terminated: false,
                truncated: false,
            },
        );
        out.final_obs.resize(n * obs_len, 0.0);
        let per_worker = n.div_ceil(self.workers);
        let chunks = self
            .slots
            .chunks_mut(per_worker)
            .zip(self.obs.chunks_mut(per_worker * obs_len))
            .zip(actions.chunks(per_worker * heads))
            .zip(out.outcomes.chunks_mut(per_worker))
            .zip(out.final_obs.chunks_mut(per_worker * obs_len))
            .enumerate()
            .map(|(c, ((((s, o), a), r), f))| (c * per_worker, s, o, a, r, f));
        if self.workers == 1 {
            for (base, s, o, a, r, f) in chunks {
                step_chunk(base, s, o, a, r, f, obs_len, heads)?;
            }
        } else {
            std::thread::scope(|scope| {
                let handles: Vec<_> = chunks
                    .map(|(base, s, o, a, r, f)| {
                        scope.spawn(move || step_chunk(base, s, o, a, r, f, obs_len, heads))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|_| Err(config_err!("an environment panicked")))
                    })
                    .collect::<Result<Vec<()>>>()
            })?;
        }
        self.steps += n as u64;
        for slot in &mut self.slots {
            if let Some(record) = slot.finished.take() {
                self.episodes.push(record);
            }
        }
        Ok(())
    }
}

impl<E: Env> VecEnv<E> {
    /// Runs `policy` (observation rows in, `(N, heads)` actions out) until `episodes`
    /// episodes have finished, and returns them in the order they finished.
    ///
    /// Every environment keeps stepping until the count is reached, so with several
    /// environments short episodes finish first; pass one environment, or count on the
    /// mean over many episodes, for an unbiased estimate.
    pub fn run_episodes(
        &mut self,
        policy: &mut dyn FnMut(&[f32]) -> Result<Vec<usize>>,
        episodes: usize,
    ) -> Result<Vec<EpisodeRecord>> {
        let mut done = std::mem::take(&mut self.episodes);
        let mut out = StepBatch::default();
        while done.len() < episodes {
            let actions = policy(&self.obs)?;
            self.step(&actions, &mut out)?;
            done.append(&mut self.episodes);
        }
        let rest = done.split_off(episodes);
        self.episodes = rest;
        Ok(done)
    }
}

/// The `index`-th independent stream derived from `seed`.
pub(crate) fn stream_rng(seed: u64, index: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index + 1);
    rng
}

#[allow(clippy::too_many_arguments)]
fn step_chunk<E: Env>(
    base: usize,
    slots: &mut [Slot<E>],
    obs: &mut [f32],
    actions: &[usize],
    outcomes: &mut [StepOutcome],
    final_obs: &mut [f32],
    obs_len: usize,
    heads: usize,
) -> Result<()> {
    for (k, slot) in slots.iter_mut().enumerate() {
        let index = base + k;
        let row = &mut obs[k * obs_len..(k + 1) * obs_len];
        let outcome = slot
            .env
            .step(&actions[k * heads..(k + 1) * heads], row)
            .map_err(|source| PolicyError::Env { index, source })?;
        slot.episode_return += outcome.reward;
        slot.episode_length += 1;
        if outcome.done() {
            final_obs[k * obs_len..(k + 1) * obs_len].copy_from_slice(row);
            slot.finished = Some(EpisodeRecord {
                env: index,
                episode_return: slot.episode_return,
                length: slot.episode_length,
            });
            slot.episode_return = 0.0;
            slot.episode_length = 0;
            let seed = slot.seeds.next_u64();
            slot.env
                .reset(seed, row)
                .map_err(|source| PolicyError::Env { index, source })?;
        }
        outcomes[k] = outcome;
    }
    Ok(())
}

/// The returns of the most recent episodes (up to a fixed capacity), oldest first.
#[derive(Debug, Clone)]
pub struct ReturnWindow {
    capacity: usize,
    returns: VecDeque<f64>,
    total: u64,
}

impl ReturnWindow {
    /// A window keeping the last `capacity` returns.
    pub fn new(capacity: usize) -> Self {
        ReturnWindow {
            capacity: capacity.max(1),
            returns: VecDeque::new(),
            total: 0,
        }
    }

    /// Records finished episodes.
    pub fn extend(&mut self, episodes: &[EpisodeRecord]) {
        for e in episodes {
            if self.returns.len() == self.capacity {
                self.returns.pop_front();
            }
            self.returns.push_back(e.episode_return);
            self.total += 1;
        }
    }

    /// Episodes recorded since creation.
    pub fn episodes(&self) -> u64 {
        self.total
    }

    /// Mean return of the last `n` episodes, `None` until `n` have finished.
    pub fn mean_last(&self, n: usize) -> Option<f64> {
        if n == 0 || self.returns.len() < n {
            return None;
        }
        Some(self.returns.iter().rev().take(n).sum::<f64>() / n as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cartpole::CartPole;

    fn run(workers: usize) -> (Vec<f32>, Vec<EpisodeRecord>) {
        let envs = (0..5).map(|_| CartPole::new()).collect();
        let mut v = VecEnv::new(envs, 42).unwrap().with_workers(workers);
        let mut out = StepBatch::default();
        for t in 0..300 {
            let actions: Vec<usize> = (0..5).map(|e| (t / 7 + e) % 2).collect();
            v.step(&actions, &mut out).unwrap();
        }
        (v.observations().to_vec(), v.drain_episodes())
    }

    #[test]
    fn threads_do_not_change_the_run() {
        let (obs1, ep1) = run(1);
        let (obs3, ep3) = run(3);
        assert_eq!(obs1, obs3);
        assert_eq!(ep1, ep3);
        assert!(!ep1.is_empty());
    }

    #[test]
    fn bad_actions_are_errors() {
        let mut v = VecEnv::new(vec![CartPole::new(), CartPole::new()], 0).unwrap();
        let mut out = StepBatch::default();
        assert!(v.step(&[0], &mut out).is_err());
        assert!(v.step(&[0, 2], &mut out).is_err());
        assert!(VecEnv::<CartPole>::new(vec![], 0).is_err());
    }

    #[test]
    fn return_window_means() {
        let mut w = ReturnWindow::new(3);
        let rec = |r| EpisodeRecord {
            env: 0,
            episode_return: r,
            length: 1,
        };
        w.extend(&[rec(1.0), rec(2.0)]);
        assert_eq!(w.mean_last(3), None);
        w.extend(&[rec(3.0), rec(6.0)]);
        assert_eq!(w.mean_last(3), Some((2.0 + 3.0 + 6.0) / 3.0));
        assert_eq!(w.episodes(), 4);
    }
}
