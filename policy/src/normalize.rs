//! Running normalisation of observations and rewards, as Stable-Baselines3's
//! `VecNormalize` does it.
//!
//! * Observations: each feature is shifted and scaled by the running mean and variance of
//!   every observation the learner has trained on, `(x − μ) / √(σ² + ε)`, clipped to
//!   `±clip_obs`. The statistics move only while training; acting and evaluating use them
//!   frozen, and a checkpoint carries them, so a saved policy sees what it learned on.
//! * Rewards: each reward is divided by the running standard deviation of the discounted
//!   return `R ← γ R + r` (kept per environment, reset when an episode ends), clipped to
//!   `±clip_reward`. The value function then learns returns of order one whatever the
//!   reward's scale, so a generated reward's units do not change the critic's step sizes.
//!
//! The running moments use Chan et al.'s parallel update (a batch's mean and variance
//! merged into the totals), in `f64`.

use serde::{Deserialize, Serialize};

/// Added to variances before the square root.
pub const EPSILON: f64 = 1e-8;

/// Running mean and variance of a vector quantity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    /// Mean of each component.
    pub mean: Vec<f64>,
    /// Population variance of each component.
    pub var: Vec<f64>,
    /// Samples seen (starts at a tiny positive count, as SB3's does, so the first batch
    /// sets the moments).
    pub count: f64,
}

impl RunningMeanStd {
    /// Moments of `width` components: mean 0, variance 1, a count of 1e-4.
    pub fn new(width: usize) -> Self {
        RunningMeanStd {
            mean: vec![0.0; width],
            var: vec![1.0; width],
            count: 1e-4,
        }
    }

    /// Components per sample.
    pub fn width(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of samples (rows of [`RunningMeanStd::width`], flat) into the
    /// moments.
    pub fn update<T: Copy + Into<f64>>(&mut self, batch: &[T]) {
        let w = self.width();
        if w == 0 || batch.len() < w {
            return;
        }
        let n = (batch.len() / w) as f64;
        for k in 0..w {
            let column = batch.chunks_exact(w).map(|row| row[k].into());
            let mean = column.clone().sum::<f64>() / n;
            let var = column.map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
            let delta = mean - self.mean[k];
            let total = self.count + n;
            self.mean[k] += delta * n / total;
            let m2 = self.var[k] * self.count + var * n + delta * delta * self.count * n / total;
            self.var[k] = m2 / total;
        }
        self.count += n;
    }

    /// Writes `(x − μ) / √(σ² + ε)`, clipped to `±clip`, of each row of `x` into `out`.
    pub fn normalize(&self, x: &[f32], clip: f64, out: &mut [f32]) {
        let w = self.width();
        for (row, o) in x.chunks_exact(w).zip(out.chunks_exact_mut(w)) {
            for k in 0..w {
                let z = (row[k] as f64 - self.mean[k]) / (self.var[k] + EPSILON).sqrt();
                o[k] = z.clamp(-clip, clip) as f32;
            }
        }
    }
}

/// What [`Normalizer`] does, taken from the learner's config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalizeSettings {
    /// Normalise observations.
    pub obs: bool,
    /// Scale rewards by the running return's standard deviation.
    pub reward: bool,
    /// Observation clip after normalising.
    pub clip_obs: f64,
    /// Reward clip after scaling.
    pub clip_reward: f64,
    /// The discount of the running return.
    pub gamma: f64,
}

/// The normalisation state of a learner: what a checkpoint saves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Observation moments (when observations are normalised).
    pub obs: Option<RunningMeanStd>,
    /// Moments of the discounted return (when rewards are scaled).
    pub ret: Option<RunningMeanStd>,
    /// The running discounted return of each environment.
    pub returns: Vec<f64>,
}

impl Normalizer {
    /// A fresh state for observations of `obs_len` under `settings`.
    pub fn new(obs_len: usize, settings: &NormalizeSettings) -> Self {
        Normalizer {
            obs: settings.obs.then(|| RunningMeanStd::new(obs_len)),
            ret: settings.reward.then(|| RunningMeanStd::new(1)),
            returns: Vec::new(),
        }
    }

    /// Whether this state matches `settings` and the observation length (a checkpoint's
    /// state against its recorded config).
    pub fn fits(&self, obs_len: usize, settings: &NormalizeSettings) -> bool {
        self.obs.as_ref().map(RunningMeanStd::width) == settings.obs.then_some(obs_len)
            && self.ret.as_ref().map(RunningMeanStd::width) == settings.reward.then_some(1)
            && self.obs.iter().chain(&self.ret).all(|r| {
                r.var.len() == r.width()
                    && r.count.is_finite()
                    && r.count > 0.0
                    && r.mean.iter().chain(&r.var).all(|x| x.is_finite())
            })
            && self.returns.iter().all(|x| x.is_finite())
    }

    /// Training: merges the rows of `raw` into the observation moments, then writes them
    /// normalised into `out` (a copy when observations are not normalised).
    pub fn observe(&mut self, raw: &[f32], clip: f64, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(raw);
        if let Some(rms) = &mut self.obs {
            rms.update(raw);
            rms.normalize(raw, clip, out);
        }
    }

    /// Acting and evaluating: `raw` normalised with the moments frozen, into `out`.
    pub fn apply(&self, raw: &[f32], clip: f64, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(raw);
        if let Some(rms) = &self.obs {
            rms.normalize(raw, clip, out);
        }
    }

    /// Whether observations are normalised.
    pub fn normalizes_obs(&self) -> bool {
        self.obs.is_some()
    }

    /// Training: the rewards of one vector step (`dones` where an episode ended) scaled in
    /// place, after merging the running returns into their moments.
    pub fn scale_rewards(&mut self, rewards: &mut [f64], dones: &[bool], s: &NormalizeSettings) {
        let Some(rms) = &mut self.ret else { return };
        if self.returns.len() != rewards.len() {
            self.returns = vec![0.0; rewards.len()];
        }
        for (ret, &r) in self.returns.iter_mut().zip(rewards.iter()) {
            *ret = *ret * s.gamma + r;
        }
        rms.update(&self.returns);
        let std = (rms.var[0] + EPSILON).sqrt();
        for (r, (ret, &done)) in rewards.iter_mut().zip(self.returns.iter_mut().zip(dones)) {
            *r = (*r / std).clamp(-s.clip_reward, s.clip_reward);
            if done {
                *ret = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_moments_match_the_whole_sample() {
        let data: Vec<f64> = (0..300)
            .map(|i| ((i * 37) % 101) as f64 * 0.5 - 7.0)
            .collect();
        let mut rms = RunningMeanStd::new(3);
        for chunk in data.chunks(3 * 7) {
            rms.update(chunk);
        }
        for k in 0..3 {
            let col: Vec<f64> = data.chunks(3).map(|r| r[k]).collect();
            let n = col.len() as f64;
            let mean = col.iter().sum::<f64>() / n;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
            // The 1e-4 prior count moves the moments by ~1e-6 relative.
            assert!(
                (rms.mean[k] - mean).abs() < 1e-4 * mean.abs().max(1.0),
                "{k}"
            );
            assert!((rms.var[k] - var).abs() < 1e-4 * var, "{k}");
        }
        assert!((rms.count - 100.0).abs() < 1e-3);
    }

    #[test]
    fn normalised_observations_are_centred_and_clipped() {
        let settings = NormalizeSettings {
            obs: true,
            reward: false,
            clip_obs: 5.0,
            clip_reward: 10.0,
            gamma: 0.99,
        };
        let mut n = Normalizer::new(2, &settings);
        let raw: Vec<f32> = (0..200)
            .flat_map(|i| [100.0 + (i % 10) as f32, -3.0])
            .collect();
        let mut out = Vec::new();
        n.observe(&raw, 5.0, &mut out);
        let mean0 = out.chunks(2).map(|r| r[0] as f64).sum::<f64>() / 200.0;
        assert!(mean0.abs() < 1e-3, "{mean0}");
        assert!(
            out.chunks(2).all(|r| r[1].abs() < 1e-3),
            "a constant feature maps to 0"
        );
        n.apply(&[1000.0, -3.0], 5.0, &mut out);
        assert_eq!(out[0], 5.0, "clipped");
        let before = n.clone();
        n.apply(&raw, 5.0, &mut out);
        assert_eq!(n, before, "acting does not move the moments");
    }

    #[test]
    fn rewards_are_scaled_by_the_return_spread() {
        let settings = NormalizeSettings {
            obs: false,
            reward: true,
            clip_obs: 10.0,
            clip_reward: 10.0,
            gamma: 0.9,
        };
        let mut n = Normalizer::new(4, &settings);
        let mut last = 0.0;
        for step in 0..500 {
            let mut r = vec![50.0, 50.0];
            let done = [step % 20 == 19, false];
            n.scale_rewards(&mut r, &done, &settings);
            last = r[0];
        }
        // Returns of rewards of 50 spread over tens of units: scaled rewards of order one.
        assert!(last > 0.1 && last < 5.0, "{last}");
        assert_eq!(n.returns.len(), 2);
        assert!(n.fits(4, &settings));
        assert!(!n.fits(
            4,
            &NormalizeSettings {
                obs: true,
                ..settings
            }
        ));
    }
}
