//! Multi-discrete categorical distributions and the joint-action encoding.
//!
//! A multi-discrete action has one categorical head per dimension; the logits of all heads
//! sit side by side in one row (`sum(dims)` wide). The log-probability of an action is the
//! sum of the heads' log-probabilities and the entropy the sum of their entropies (the heads
//! are independent given the observation).

use candle_core::{DType, Device, Tensor, D};
use rand::Rng;

use crate::error::{config_err, Result};

/// Log-probabilities and entropies of `actions` under `logits`, summed over heads.
///
/// `logits` is `(batch, sum(dims))`, `actions` a `(batch, heads)` `u32` tensor; both
/// results are `(batch,)` and differentiable with respect to `logits`.
pub fn log_prob_and_entropy(
    logits: &Tensor,
    actions: &Tensor,
    dims: &[usize],
) -> Result<(Tensor, Tensor)> {
    let mut log_prob: Option<Tensor> = None;
    let mut entropy: Option<Tensor> = None;
    let mut offset = 0;
    for (h, &d) in dims.iter().enumerate() {
        let head = logits.narrow(1, offset, d)?;
        offset += d;
        let logp_all = candle_nn::ops::log_softmax(&head, D::Minus1)?;
        let a = actions.narrow(1, h, 1)?.contiguous()?;
        let lp = logp_all.gather(&a, 1)?.squeeze(1)?;
        let ent = (logp_all.exp()? * &logp_all)?.sum(1)?.neg()?;
        log_prob = Some(match log_prob {
            None => lp,
            Some(acc) => (acc + lp)?,
        });
        entropy = Some(match entropy {
            None => ent,
            Some(acc) => (acc + ent)?,
        });
    }
    match (log_prob, entropy) {
        (Some(lp), Some(ent)) => Ok((lp, ent)),
        _ => Err(config_err!("an action needs at least one head")),
    }
}

/// Packs `(batch, heads)` actions (flat, row-major) into a `u32` tensor.
pub(crate) fn actions_tensor(actions: &[usize], heads: usize) -> Result<Tensor> {
    let data: Vec<u32> = actions.iter().map(|&a| a as u32).collect();
    let batch = data.len() / heads.max(1);
    Ok(Tensor::from_vec(data, (batch, heads), &Device::Cpu)?.to_dtype(DType::U32)?)
}

/// Draws one action per head from a row of logits, writes it to `out`, and returns the
/// action's log-probability (summed over heads).
pub fn sample_heads(logits: &[f32], dims: &[usize], rng: &mut impl Rng, out: &mut [usize]) -> f32 {
    let mut offset = 0;
    let mut log_prob = 0.0;
    for (h, &d) in dims.iter().enumerate() {
        let head = &logits[offset..offset + d];
        offset += d;
        let max = head.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let sum: f32 = head.iter().map(|&l| (l - max).exp()).sum();
        let mut u = rng.random::<f32>() * sum;
        let mut choice = d - 1;
        for (i, &l) in head.iter().enumerate() {
            u -= (l - max).exp();
            if u < 0.0 {
                choice = i;
                break;
            }
        }
        out[h] = choice;
        log_prob += head[choice] - max - sum.ln();
    }
    log_prob
}

/// Writes the most likely choice of each head to `out`.
pub fn argmax_heads(logits: &[f32], dims: &[usize], out: &mut [usize]) {
    let mut offset = 0;
    for (h, &d) in dims.iter().enumerate() {
        out[h] = argmax(&logits[offset..offset + d]);
        offset += d;
    }
}

/// Index of the largest value (the first one on ties).
pub fn argmax(values: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in values.iter().enumerate() {
        if v > values[best] {
            best = i;
        }
    }
    best
}

/// The joint encoding of a multi-discrete action: every combination of the heads' choices
/// is one index in `0..product(dims)` (mixed radix, first head most significant).
///
/// DQN and discrete SAC work over this joint action: for the driving policy's `[5, 5, 3]`
/// that is 75 outputs, small enough that the exact max over combinations is cheap, and it
/// avoids the independence assumption a branching (per-head) Q-network makes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JointAction {
    dims: Vec<usize>,
    size: usize,
}

impl JointAction {
    /// Largest joint action space accepted.
    pub const MAX_SIZE: usize = 4096;

    /// The encoding for these head sizes.
    pub fn new(dims: &[usize]) -> Result<Self> {
        if dims.is_empty() || dims.contains(&0) {
            return Err(config_err!(
                "action dimensions {dims:?} must be non-empty and non-zero"
            ));
        }
        let size = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .filter(|&s| s <= Self::MAX_SIZE)
            .ok_or_else(|| {
                config_err!(
                    "joint action space of {dims:?} exceeds {} combinations",
                    Self::MAX_SIZE
                )
            })?;
        Ok(JointAction {
            dims: dims.to_vec(),
            size,
        })
    }

    /// Number of joint actions.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Head sizes.
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    /// Joint index of one action (one choice per head).
    pub fn encode(&self, action: &[usize]) -> usize {
        action
            .iter()
            .zip(&self.dims)
            .fold(0, |acc, (&a, &d)| acc * d + a)
    }

    /// Writes the per-head choices of joint index `index` into `out`.
    pub fn decode(&self, mut index: usize, out: &mut [usize]) {
        for (o, &d) in out.iter_mut().zip(&self.dims).rev() {
            *o = index % d;
            index /= d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn log_prob_and_entropy_match_hand_computation() {
        // Two heads: [3] choices with logits (0, ln 2, ln 3) -> p = (1/6, 2/6, 3/6);
        // [2] choices with logits (0, 0) -> p = (1/2, 1/2).
        let ln2 = 2f32.ln();
        let ln3 = 3f32.ln();
        let logits = Tensor::from_vec(
            vec![0.0, ln2, ln3, 0.0, 0.0, 0.0, ln2, ln3, 0.0, 0.0],
            (2, 5),
            &Device::Cpu,
        )
        .unwrap();
        let actions = actions_tensor(&[2, 1, 0, 0], 2).unwrap();
        let (lp, ent) = log_prob_and_entropy(&logits, &actions, &[3, 2]).unwrap();
        let lp = lp.to_vec1::<f32>().unwrap();
        let ent = ent.to_vec1::<f32>().unwrap();
        let want_lp0 = (0.5f32).ln() + (0.5f32).ln();
        let want_lp1 = (1.0f32 / 6.0).ln() + (0.5f32).ln();
        let p = [1.0f32 / 6.0, 2.0 / 6.0, 3.0 / 6.0];
        let h1: f32 = -p.iter().map(|q| q * q.ln()).sum::<f32>();
        let want_ent = h1 + 2f32.ln();
        assert!((lp[0] - want_lp0).abs() < 1e-5, "{lp:?}");
        assert!((lp[1] - want_lp1).abs() < 1e-5, "{lp:?}");
        assert!((ent[0] - want_ent).abs() < 1e-5 && (ent[1] - want_ent).abs() < 1e-5);
    }

    #[test]
    fn host_sampling_log_prob_agrees_and_frequencies_follow_probabilities() {
        let ln2 = 2f32.ln();
        let logits = [0.0, ln2, 0.0, 0.0, 0.0];
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut a = [0usize; 2];
        let mut count = [0usize; 2];
        for _ in 0..30_000 {
            let lp = sample_heads(&logits, &[2, 3], &mut rng, &mut a);
            let p0 = if a[0] == 0 { 1.0 / 3.0 } else { 2.0 / 3.0 };
            assert!((lp - (p0 / 3.0f32).ln()).abs() < 1e-5);
            count[a[0]] += 1;
        }
        let freq = count[1] as f64 / 30_000.0;
        assert!((freq - 2.0 / 3.0).abs() < 0.02, "{freq}");
    }

    #[test]
    fn joint_action_round_trips() {
        let j = JointAction::new(&[5, 5, 3]).unwrap();
        assert_eq!(j.size(), 75);
        let mut out = [0; 3];
        for i in 0..75 {
            j.decode(i, &mut out);
            assert_eq!(j.encode(&out), i);
        }
        assert_eq!(j.encode(&[4, 4, 2]), 74);
        assert!(JointAction::new(&[100, 100]).is_err());
        assert!(JointAction::new(&[]).is_err());
    }
}
