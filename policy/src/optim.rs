//! Adam with its state on the host, so it can be copied and checkpointed exactly.
//!
//! candle-nn's `AdamW` keeps its moments private; a branch of the OGR loop must continue
//! from a copy of the policy *and* its optimiser, so this crate keeps its own Adam. The
//! update is one fused loop per tensor over host buffers, which is also faster than a
//! chain of small tensor ops.

use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{config_err, Result};
use crate::nets::ParamSet;

/// Adam's hyperparameters (PyTorch's defaults but CleanRL's `eps = 1e-5`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// Decay of the first moment.
    pub beta1: f64,
    /// Decay of the second moment.
    pub beta2: f64,
    /// Added to the denominator.
    pub eps: f64,
}

impl AdamConfig {
    /// Adam with this learning rate and the other values at their defaults.
    pub fn with_lr(lr: f64) -> Self {
        AdamConfig {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
        }
    }
}

/// Adam's state for one [`ParamSet`]: first and second moments and the step count.
#[derive(Debug, Clone)]
pub struct Adam {
    /// Current hyperparameters (the learning rate may be annealed).
    pub config: AdamConfig,
    step: u64,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

/// Gradients of one [`ParamSet`], flattened on the host, in the set's order.
pub type HostGrads = Vec<Vec<f32>>;

/// Copies the gradients of `params` out of `grads` (zeros where a tensor got none).
pub fn host_grads(params: &ParamSet, grads: &GradStore) -> Result<HostGrads> {
    params
        .vars()
        .iter()
        .map(|v| match grads.get(v.as_tensor()) {
            Some(g) => Ok(g.flatten_all()?.to_vec1::<f32>()?),
            None => Ok(vec![0.0; v.elem_count()]),
        })
        .collect()
}

/// The factor that scales all gradients so that their global L2 norm is at most `max_norm`
/// (PyTorch's `clip_grad_norm_`), and the norm itself.
pub fn clip_factor(groups: &[&HostGrads], max_norm: f64) -> (f32, f64) {
    let sq: f64 = groups
        .iter()
        .flat_map(|g| g.iter())
        .flat_map(|t| t.iter())
        .map(|&x| f64::from(x) * f64::from(x))
        .sum();
    let norm = sq.sqrt();
    let factor = if max_norm > 0.0 && norm > max_norm {
        max_norm / (norm + 1e-6)
    } else {
        1.0
    };
    (factor as f32, norm)
}

impl Adam {
    /// Fresh state (zero moments) for `params`.
    pub fn new(params: &ParamSet, config: AdamConfig) -> Self {
        let zeros: Vec<Vec<f32>> = params
            .vars()
            .iter()
            .map(|v| vec![0.0; v.elem_count()])
            .collect();
        Adam {
            config,
            step: 0,
            m: zeros.clone(),
            v: zeros,
        }
    }

    /// Number of updates applied so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// One update of `params` with `grads` multiplied by `scale` (for clipping).
    pub fn step(&mut self, params: &ParamSet, grads: &HostGrads, scale: f32) -> Result<()> {
        let mut host = params.to_host()?;
        self.step_host(&mut host, grads, scale)?;
        for (var, p) in params.vars().iter().zip(host) {
            var.set(&Tensor::from_vec(p, var.shape(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    /// [`Adam::step`] on a host copy of the parameters (same order), in place.
    pub fn step_host(
        &mut self,
        params: &mut [Vec<f32>],
        grads: &HostGrads,
        scale: f32,
    ) -> Result<()> {
        if grads.len() != self.m.len() || params.len() != self.m.len() {
            return Err(config_err!("gradient count does not match the optimiser"));
        }
        self.step += 1;
        let c = self.config;
        let bc1 = 1.0 - c.beta1.powi(self.step as i32);
        let bc2 = 1.0 - c.beta2.powi(self.step as i32);
        let step_size = (c.lr / bc1) as f32;
        let inv_bc2_sqrt = (1.0 / bc2.sqrt()) as f32;
        let (b1, b2, eps) = (c.beta1 as f32, c.beta2 as f32, c.eps as f32);
        for (i, p) in params.iter_mut().enumerate() {
            let (m, v, g) = (&mut self.m[i], &mut self.v[i], &grads[i]);
            if p.len() != g.len() || p.len() != m.len() {
                return Err(config_err!("gradient shape does not match parameter {i}"));
            }
            // Iterators rather than indices, so the loop has no bounds checks and vectorises.
            for (((p, m), v), &g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
                let g = g * scale;
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= step_size * *m / (v.sqrt() * inv_bc2_sqrt + eps);
            }
        }
        Ok(())
    }

    /// The moments as `(name suffix, values)` pairs for a checkpoint: `m` then `v` per tensor.
    pub(crate) fn moments(&self) -> (&[Vec<f32>], &[Vec<f32>]) {
        (&self.m, &self.v)
    }

    /// Restores moments and step count (lengths must match the current state).
    pub(crate) fn restore(&mut self, step: u64, m: Vec<Vec<f32>>, v: Vec<Vec<f32>>) -> Result<()> {
        let fits = |a: &[Vec<f32>], b: &[Vec<f32>]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.len() == y.len())
        };
        if !fits(&m, &self.m) || !fits(&v, &self.v) {
            return Err(config_err!(
                "optimiser state does not match the network's shapes"
            ));
        }
        self.step = step;
        self.m = m;
        self.v = v;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_adam_step_moves_by_lr_against_the_gradient_sign() {
        let mut ps = ParamSet::new();
        ps.push("w", vec![1.0, -1.0, 0.5], &[3]).unwrap();
        let mut adam = Adam::new(
            &ps,
            AdamConfig {
                eps: 1e-12,
                ..AdamConfig::with_lr(0.1)
            },
        );
        adam.step(&ps, &vec![vec![2.0, -3.0, 0.0]], 1.0).unwrap();
        let p = ps.to_host().unwrap();
        assert!((p[0][0] - 0.9).abs() < 1e-6);
        assert!((p[0][1] + 0.9).abs() < 1e-6);
        assert!((p[0][2] - 0.5).abs() < 1e-6);
    }

    #[test]
    fn clipping_scales_to_the_max_norm() {
        let g: HostGrads = vec![vec![3.0], vec![4.0]];
        let (f, n) = clip_factor(&[&g], 1.0);
        assert!((n - 5.0).abs() < 1e-9);
        assert!((f - 0.2).abs() < 1e-6);
        assert_eq!(clip_factor(&[&g], 10.0).0, 1.0);
    }
}
