//! PPO's minibatch loss and its gradient, written out by hand for the fused update.
//!
//! The loss is CleanRL's: the clipped surrogate on the probability ratio, minus
//! `ent_coef` times the mean entropy of the heads, plus `vf_coef` times the (optionally
//! clipped) value loss. Actor and critic share no parameter, so the loss splits into a
//! policy part, a function of the actor's logits ([`policy_grad`]), and a value part, a
//! function of the critic's outputs ([`value_grad`]); each writes the gradient with respect
//! to its network's outputs, which [`crate::host_mlp::HostMlp::backward`] takes from there.
//!
//! The gradients, per row `i` of a minibatch of `m`, heads `h` with probabilities `p`:
//! * surrogate: `-A_i r_i / m` with respect to `log π(a_i)` where the unclipped term is
//!   the larger one (`r_i` the ratio), else zero (the clipped term is constant there);
//! * `log π(a_i)` with respect to the logit `z_hk`: `[k = a_ih] - p_hk`;
//! * entropy `H_h` with respect to `z_hk`: `-p_hk (log p_hk + H_h)`;
//! * value: `vf_coef (v_i - R_i) / m` through whichever of the unclipped and clipped
//!   squared errors is larger (zero through the clipped one outside the clip range).
//!
//! [`reference`] computes the same loss with candle's autograd (the update's former
//! implementation): the tests check these gradients against it and the bench times both.

/// The loss's coefficients, as `PpoConfig` sets them (`PpoConfig::loss_coefs`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LossCoefs {
    /// The surrogate's clipping range ε (and the value's, with `clip_vloss`).
    pub clip_coef: f64,
    /// The entropy bonus's weight.
    pub ent_coef: f64,
    /// The value loss's weight.
    pub vf_coef: f64,
    /// Whether the value loss is clipped around the rollout's values.
    pub clip_vloss: bool,
}

/// The rollout's rows a minibatch is gathered from (row-major, one row per step).
#[derive(Debug, Clone, Copy)]
pub(crate) struct RolloutRows<'a> {
    /// Observations, `(steps, observation_len)`.
    pub obs: &'a [f32],
    /// Actions, `(steps, heads)`.
    pub actions: &'a [usize],
    /// Log-probabilities of the actions under the rollout's policy.
    pub log_probs: &'a [f32],
    /// The critic's values at the rollout.
    pub values: &'a [f32],
}

/// One minibatch, gathered from the rollout: `rows` samples, row-major.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Minibatch<'a> {
    /// Observations, `(rows, observation_len)`.
    pub obs: &'a [f32],
    /// Actions, `(rows, heads)`.
    pub actions: &'a [usize],
    /// Log-probabilities of the actions under the rollout's policy.
    pub old_log_probs: &'a [f32],
    /// Advantages (normalised when `norm_adv`).
    pub advantages: &'a [f32],
    /// Value targets.
    pub returns: &'a [f32],
    /// The rollout's values.
    pub old_values: &'a [f32],
}

impl Minibatch<'_> {
    /// Number of samples.
    pub fn rows(&self) -> usize {
        self.returns.len()
    }
}

/// The buffers a [`Minibatch`] is gathered into, reused from one minibatch to the next.
#[derive(Debug, Default)]
pub(crate) struct MinibatchBuffers {
    obs: Vec<f32>,
    actions: Vec<usize>,
    old_log_probs: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
    old_values: Vec<f32>,
}

impl MinibatchBuffers {
    /// Gathers rows `idx` of the rollout `buf` (with its `advantages` and `returns`),
    /// normalising the advantages over the minibatch when `norm_adv`.
    pub fn gather(
        &mut self,
        buf: RolloutRows<'_>,
        advantages: &[f32],
        returns: &[f32],
        idx: &[usize],
        norm_adv: bool,
    ) -> Minibatch<'_> {
        let obs_len = buf.obs.len() / buf.values.len().max(1);
        let heads = buf.actions.len() / buf.values.len().max(1);
        self.obs.clear();
        self.actions.clear();
        for &i in idx {
            self.obs
                .extend_from_slice(&buf.obs[i * obs_len..(i + 1) * obs_len]);
            self.actions
                .extend_from_slice(&buf.actions[i * heads..(i + 1) * heads]);
        }
        let pick = |dst: &mut Vec<f32>, src: &[f32]| {
            dst.clear();
            dst.extend(idx.iter().map(|&i| src[i]));
        };
        pick(&mut self.old_log_probs, buf.log_probs);
        pick(&mut self.advantages, advantages);
        pick(&mut self.returns, returns);
        pick(&mut self.old_values, buf.values);
        let m = idx.len();
        if norm_adv && m > 1 {
            let adv = &mut self.advantages;
            let mean = adv.iter().sum::<f32>() / m as f32;
            let var = adv.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / (m - 1) as f32;
            let std = var.sqrt() + 1e-8;
            adv.iter_mut().for_each(|a| *a = (*a - mean) / std);
        }
        Minibatch {
            obs: &self.obs,
            actions: &self.actions,
            old_log_probs: &self.old_log_probs,
            advantages: &self.advantages,
            returns: &self.returns,
            old_values: &self.old_values,
        }
    }
}

/// The policy part's figures for one minibatch (means over its rows).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PolicyTerms {
    /// The clipped surrogate loss.
    pub loss: f64,
    /// Entropy, summed over heads.
    pub entropy: f64,
    /// Approximate KL from the rollout's policy (k3 estimator).
    pub approx_kl: f64,
    /// Fraction of rows whose ratio left the clip range.
    pub clipfrac: f64,
}

/// The policy part of the loss for `logits` (`(rows, sum(dims))`), its figures, and
/// its gradient with respect to the logits written into `d_logits` (same shape).
pub(crate) fn policy_grad(
    logits: &[f32],
    dims: &[usize],
    mb: &Minibatch<'_>,
    c: &LossCoefs,
    d_logits: &mut [f32],
) -> PolicyTerms {
    let (m, heads) = (mb.rows(), dims.len());
    let width = logits.len() / m.max(1);
    let clip = c.clip_coef as f32;
    let inv_m = 1.0 / m as f32;
    let ent_scale = c.ent_coef as f32 * inv_m;
    let mut t = PolicyTerms::default();
    let rows = logits
        .chunks_exact(width)
        .zip(d_logits.chunks_exact_mut(width));
    for (i, (z, d)) in rows.enumerate() {
        let action = &mb.actions[i * heads..(i + 1) * heads];
        // Pass 1: log-softmax of each head into `d`; the action's log-probability and
        // the entropy, summed over heads.
        let (mut logp, mut entropy, mut offset) = (0.0f32, 0.0f32, 0);
        for (&n, &a) in dims.iter().zip(action) {
            let (zh, dh) = (&z[offset..offset + n], &mut d[offset..offset + n]);
            let max = zh.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let lse = max + zh.iter().map(|&v| (v - max).exp()).sum::<f32>().ln();
            dh.iter_mut().zip(zh).for_each(|(o, &v)| *o = v - lse);
            logp += dh[a];
            entropy -= dh.iter().map(|&l| l.exp() * l).sum::<f32>();
            offset += n;
        }
        // The clipped surrogate and its derivative with respect to log π(a).
        let logratio = logp - mb.old_log_probs[i];
        let ratio = logratio.exp();
        let adv = mb.advantages[i];
        let (pg1, pg2) = (-adv * ratio, -adv * ratio.clamp(1.0 - clip, 1.0 + clip));
        let g_logp = if pg1 >= pg2 {
            -adv * ratio * inv_m
        } else {
            0.0
        };
        t.loss += f64::from(pg1.max(pg2));
        t.entropy += f64::from(entropy);
        t.approx_kl += f64::from(ratio - 1.0 - logratio);
        if f64::from((ratio - 1.0).abs()) > c.clip_coef {
            t.clipfrac += 1.0;
        }
        // Pass 2: the gradient of surrogate − ent_coef · entropy per logit.
        let mut offset = 0;
        for (&n, &a) in dims.iter().zip(action) {
            let dh = &mut d[offset..offset + n];
            let h = -dh.iter().map(|&l| l.exp() * l).sum::<f32>();
            for (k, g) in dh.iter_mut().enumerate() {
                let (l, p) = (*g, g.exp());
                let chosen = if k == a { 1.0 } else { 0.0 };
                *g = g_logp * (chosen - p) + ent_scale * p * (l + h);
            }
            offset += n;
        }
    }
    let n = m.max(1) as f64;
    PolicyTerms {
        loss: t.loss / n,
        entropy: t.entropy / n,
        approx_kl: t.approx_kl / n,
        clipfrac: t.clipfrac / n,
    }
}

/// The value loss (half the mean squared error, clipped around the rollout's values
/// when `clip_vloss`) of `values` (`(rows,)`), with `vf_coef` times its gradient written
/// into `d_values`.
pub(crate) fn value_grad(
    values: &[f32],
    mb: &Minibatch<'_>,
    c: &LossCoefs,
    d_values: &mut [f32],
) -> f64 {
    let m = mb.rows();
    let (clip, scale) = (c.clip_coef as f32, c.vf_coef as f32 / m as f32);
    let mut loss = 0.0f64;
    for (i, (&v, d)) in values.iter().zip(d_values.iter_mut()).enumerate() {
        let (ret, old) = (mb.returns[i], mb.old_values[i]);
        let unclipped = (v - ret) * (v - ret);
        if !c.clip_vloss {
            loss += f64::from(unclipped);
            *d = scale * (v - ret);
            continue;
        }
        let step = v - old;
        let vc = old + step.clamp(-clip, clip);
        let clipped = (vc - ret) * (vc - ret);
        loss += f64::from(unclipped.max(clipped));
        *d = if unclipped >= clipped {
            scale * (v - ret)
        } else if step.abs() < clip {
            scale * (vc - ret)
        } else {
            0.0
        };
    }
    0.5 * loss / m.max(1) as f64
}

/// The same loss through candle's autograd, as the update computed it before the fused
/// path: the yardstick of the tests and of the bench.
pub(crate) mod reference {
    use candle_core::Tensor;

    use super::{LossCoefs, Minibatch, PolicyTerms};
    use crate::distributions::{actions_tensor, log_prob_and_entropy};
    use crate::error::Result;
    use crate::nets::{host_matrix, Mlp};
    use crate::optim::{host_grads, HostGrads};

    /// The actor's and the critic's gradients of the whole loss, the policy figures and
    /// the value loss.
    pub fn grads(
        actor: &Mlp,
        critic: &Mlp,
        dims: &[usize],
        mb: &Minibatch<'_>,
        c: &LossCoefs,
    ) -> Result<(HostGrads, HostGrads, PolicyTerms, f64)> {
        let dev = &candle_core::Device::Cpu;
        let (m, clip) = (mb.rows(), c.clip_coef);
        let obs_t = host_matrix(mb.obs, m, mb.obs.len() / m)?;
        let act_t = actions_tensor(mb.actions, dims.len())?;
        let old_logp = Tensor::from_slice(mb.old_log_probs, m, dev)?;
        let adv_t = Tensor::from_slice(mb.advantages, m, dev)?;
        let ret_t = Tensor::from_slice(mb.returns, m, dev)?;
        let old_v = Tensor::from_slice(mb.old_values, m, dev)?;

        let logits = actor.forward(&obs_t)?;
        let (new_logp, entropy) = log_prob_and_entropy(&logits, &act_t, dims)?;
        let logratio = (new_logp - &old_logp)?;
        let ratio = logratio.exp()?;
        let neg_adv = adv_t.neg()?;
        let pg1 = (&neg_adv * &ratio)?;
        let pg2 = (&neg_adv * ratio.clamp(1.0 - clip, 1.0 + clip)?)?;
        let pg_loss = pg1.maximum(&pg2)?.mean_all()?;

        let new_v = critic.forward(&obs_t)?.squeeze(1)?;
        let v_loss = if c.clip_vloss {
            let unclipped = (&new_v - &ret_t)?.sqr()?;
            let clipped_v = (&old_v + (&new_v - &old_v)?.clamp(-clip, clip)?)?;
            let clipped = (clipped_v - &ret_t)?.sqr()?;
            (unclipped.maximum(&clipped)?.mean_all()? * 0.5)?
        } else {
            ((&new_v - &ret_t)?.sqr()?.mean_all()? * 0.5)?
        };
        let ent = entropy.mean_all()?;
        let loss = ((&pg_loss - (&ent * c.ent_coef)?)? + (&v_loss * c.vf_coef)?)?;
        let grads = loss.backward()?;
        let lr = logratio.to_vec1::<f32>()?;
        let approx_kl = lr.iter().map(|&x| (x.exp() - 1.0 - x) as f64).sum::<f64>() / m as f64;
        let clipfrac = lr
            .iter()
            .filter(|&&x| (x.exp() - 1.0).abs() as f64 > clip)
            .count() as f64
            / m as f64;
        let terms = PolicyTerms {
            loss: pg_loss.to_scalar::<f32>()? as f64,
            entropy: ent.to_scalar::<f32>()? as f64,
            approx_kl,
            clipfrac,
        };
        Ok((
            host_grads(actor.params(), &grads)?,
            host_grads(critic.params(), &grads)?,
            terms,
            v_loss.to_scalar::<f32>()? as f64,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host_mlp::HostMlp;
    use crate::nets::{Activation, Mlp};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: &[f32], b: &[f32], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        let scale = b.iter().fold(0f32, |s, v| s.max(v.abs())).max(1e-6);
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 2e-4 * scale,
                "{what}: {x} vs {y} (scale {scale})"
            );
        }
    }

    /// The fused gradients of both networks agree with candle's autograd on random data
    /// where some ratios leave the clip range, with and without value clipping.
    #[test]
    fn fused_gradients_match_candle_autograd() {
        let dims = [5, 5, 3];
        let (m, obs_len) = (37, 10);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let actor = Mlp::new("a", &[obs_len, 16, 13], Activation::Relu, 0.5, &mut rng).unwrap();
        let critic = Mlp::new("c", &[obs_len, 16, 1], Activation::Tanh, 1.0, &mut rng).unwrap();
        let obs: Vec<f32> = (0..m * obs_len)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let actions: Vec<usize> = (0..m)
            .flat_map(|_| dims.map(|d| rng.random_range(0..d)))
            .collect();
        // Old log-probabilities far enough from the current ones that ratios get clipped.
        let old_log_probs: Vec<f32> = (0..m).map(|_| rng.random_range(-5.0..-2.0)).collect();
        let advantages: Vec<f32> = (0..m).map(|_| rng.random_range(-2.0..2.0)).collect();
        let returns: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let old_values: Vec<f32> = (0..m).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mb = Minibatch {
            obs: &obs,
            actions: &actions,
            old_log_probs: &old_log_probs,
            advantages: &advantages,
            returns: &returns,
            old_values: &old_values,
        };
        for clip_vloss in [true, false] {
            // The paper preset's clipping and value weight, a visible entropy bonus.
            let c = LossCoefs {
                clip_coef: 0.2,
                ent_coef: 0.05,
                vf_coef: 0.5,
                clip_vloss,
            };
            let (want_a, want_c, want_terms, want_v) =
                reference::grads(&actor, &critic, &dims, &mb, &c).unwrap();

            let mut a = HostMlp::new(&actor).unwrap();
            let terms = a.gradients(&obs, m, |z, d| policy_grad(z, &dims, &mb, &c, d));
            let mut v = HostMlp::new(&critic).unwrap();
            let v_loss = v.gradients(&obs, m, |out, d| value_grad(out, &mb, &c, d));

            assert!(terms.clipfrac > 0.1 && terms.clipfrac < 0.9, "{terms:?}");
            for (got, want) in [
                (terms.loss, want_terms.loss),
                (terms.entropy, want_terms.entropy),
                (terms.approx_kl, want_terms.approx_kl),
                (terms.clipfrac, want_terms.clipfrac),
                (v_loss, want_v),
            ] {
                assert!(
                    (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                    "{got} vs {want}"
                );
            }
            for (i, (g, w)) in a.grads.iter().zip(&want_a).enumerate() {
                close(g, w, &format!("actor gradient {i}"));
            }
            for (i, (g, w)) in v.grads.iter().zip(&want_c).enumerate() {
                close(
                    g,
                    w,
                    &format!("critic gradient {i} (clip_vloss {clip_vloss})"),
                );
            }
        }
    }
}
