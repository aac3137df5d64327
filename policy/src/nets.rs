//! Parameters and multi-layer perceptrons shared by every learner.
//!
//! Weights are initialised on the host from a caller's seeded RNG (candle's CPU device
//! cannot be seeded), so the same seed always gives the same network.

use candle_core::{DType, Device, Tensor, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{config_err, Result};
use crate::kernels;

/// Hidden-layer non-linearity.
///
/// ReLU is the default: candle's CPU `tanh` is scalar and costs several times as much.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// `max(0, x)`.
    #[default]
    Relu,
    /// Hyperbolic tangent (CleanRL's choice; slower here).
    Tanh,
}

/// An ordered set of named trainable tensors (one network's weights and biases).
///
/// The order is fixed at construction, which keeps optimiser state, checkpoints and
/// copies aligned without any name look-up.
#[derive(Debug)]
pub struct ParamSet {
    names: Vec<String>,
    vars: Vec<Var>,
}

impl ParamSet {
    /// An empty set.
    pub fn new() -> Self {
        ParamSet {
            names: Vec::new(),
            vars: Vec::new(),
        }
    }

    /// Adds a tensor with the given initial values (row-major) and shape.
    pub fn push(&mut self, name: impl Into<String>, data: Vec<f32>, shape: &[usize]) -> Result<()> {
        let var = Var::from_vec(data, shape, &Device::Cpu)?;
        self.names.push(name.into());
        self.vars.push(var);
        Ok(())
    }

    /// The tensors' names, in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The tensors, in order.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// Number of scalar parameters.
    pub fn num_scalars(&self) -> usize {
        self.vars.iter().map(|v| v.elem_count()).sum()
    }

    /// An exact, independent copy (new storage, same values).
    pub fn try_clone(&self) -> Result<ParamSet> {
        let vars = self
            .vars
            .iter()
            .map(|v| Var::from_tensor(&v.as_tensor().copy()?))
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(ParamSet {
            names: self.names.clone(),
            vars,
        })
    }

    /// Overwrites every tensor with the values of `other` (same layout).
    pub fn copy_from(&self, other: &ParamSet) -> Result<()> {
        self.check_same_layout(other)?;
        for (dst, src) in self.vars.iter().zip(&other.vars) {
            dst.set(&src.as_tensor().copy()?)?;
        }
        Ok(())
    }

    /// Polyak averaging: `self = tau * other + (1 - tau) * self`.
    pub fn soft_update_from(&self, other: &ParamSet, tau: f64) -> Result<()> {
        self.check_same_layout(other)?;
        for (dst, src) in self.vars.iter().zip(&other.vars) {
            let mixed = ((src.as_tensor() * tau)? + (dst.as_tensor() * (1.0 - tau))?)?;
            dst.set(&mixed)?;
        }
        Ok(())
    }

    fn check_same_layout(&self, other: &ParamSet) -> Result<()> {
        let same = self.vars.len() == other.vars.len()
            && self
                .vars
                .iter()
                .zip(&other.vars)
                .all(|(a, b)| a.dims() == b.dims());
        if same {
            Ok(())
        } else {
            Err(config_err!("parameter sets have different layouts"))
        }
    }

    /// The values of every tensor, flattened, in order.
    pub fn to_host(&self) -> Result<Vec<Vec<f32>>> {
        self.vars
            .iter()
            .map(|v| Ok(v.as_tensor().flatten_all()?.to_vec1::<f32>()?))
            .collect()
    }
}

impl Default for ParamSet {
    fn default() -> Self {
        Self::new()
    }
}

/// A standard-normal sample (Box–Muller), from the caller's RNG.
pub(crate) fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// An orthogonal `(fan_in, fan_out)` matrix scaled by `gain`, as PyTorch's
/// `nn.init.orthogonal_` (the initialisation CleanRL uses), drawn from `rng`.
pub fn orthogonal(fan_in: usize, fan_out: usize, gain: f64, rng: &mut impl Rng) -> Vec<f32> {
    // Orthonormalise min(fan_in, fan_out) Gaussian vectors of length max(...) by modified
    // Gram–Schmidt; they become the columns (fan_in >= fan_out) or rows of the matrix.
    let (count, len) = (fan_in.min(fan_out), fan_in.max(fan_out));
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(count);
    while basis.len() < count {
        let mut v: Vec<f64> = (0..len).map(|_| standard_normal(rng)).collect();
        for b in &basis {
            let dot: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= dot * y);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            v.iter_mut().for_each(|x| *x /= norm);
            basis.push(v);
        }
    }
    let mut out = vec![0f32; fan_in * fan_out];
    for i in 0..fan_in {
        for j in 0..fan_out {
            let value = if fan_in >= fan_out {
                basis[j][i]
            } else {
                basis[i][j]
            };
            out[i * fan_out + j] = (gain * value) as f32;
        }
    }
    out
}

/// Layer sizes of an MLP: `inputs`, the hidden widths, `outputs`.
pub fn layer_sizes(inputs: usize, hidden: &[usize], outputs: usize) -> Vec<usize> {
    let mut sizes = Vec::with_capacity(hidden.len() + 2);
    sizes.push(inputs);
    sizes.extend_from_slice(hidden);
    sizes.push(outputs);
    sizes
}

/// A fully connected network: `sizes[0]` inputs, hidden layers, `sizes[last]` outputs, the
/// activation between layers and none after the last.
///
/// Weights are stored `(in, out)` so a forward pass is `x · W + b` with no transpose.
/// Parameter names are `{prefix}.{layer}.weight` / `{prefix}.{layer}.bias`.
#[derive(Debug)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    params: ParamSet,
}

impl Mlp {
    /// Builds a network with orthogonal weights (gain √2 on hidden layers, `output_gain` on
    /// the last) and zero biases.
    pub fn new(
        prefix: &str,
        sizes: &[usize],
        activation: Activation,
        output_gain: f64,
        rng: &mut impl Rng,
    ) -> Result<Mlp> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(config_err!(
                "network {prefix}: layer sizes {sizes:?} need an input and an output, none zero"
            ));
        }
        let mut params = ParamSet::new();
        let layers = sizes.len() - 1;
        for (l, pair) in sizes.windows(2).enumerate() {
            let gain = if l + 1 == layers {
                output_gain
            } else {
                std::f64::consts::SQRT_2
            };
            let w = orthogonal(pair[0], pair[1], gain, rng);
            params.push(format!("{prefix}.{l}.weight"), w, &[pair[0], pair[1]])?;
            params.push(format!("{prefix}.{l}.bias"), vec![0.0; pair[1]], &[pair[1]])?;
        }
        Ok(Mlp {
            sizes: sizes.to_vec(),
            activation,
            params,
        })
    }

    /// Applies the network to a `(batch, inputs)` tensor.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let vars = self.params.vars();
        let layers = vars.len() / 2;
        let mut h = x.clone();
        for l in 0..layers {
            h = kernels::bias_add(
                &h.matmul(vars[2 * l].as_tensor())?,
                vars[2 * l + 1].as_tensor(),
            )?;
            if l + 1 < layers {
                h = match self.activation {
                    Activation::Relu => kernels::relu(&h)?,
                    Activation::Tanh => kernels::tanh(&h)?,
                };
            }
        }
        Ok(h)
    }

    /// Applies the network to `batch` rows of a flat host buffer.
    pub fn forward_host(&self, obs: &[f32], batch: usize) -> Result<Tensor> {
        let x = Tensor::from_slice(obs, (batch, self.sizes[0]), &Device::Cpu)?;
        self.forward(&x)
    }

    /// The layer sizes, input first.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The hidden-layer activation.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// The weights and biases.
    pub fn params(&self) -> &ParamSet {
        &self.params
    }

    /// An exact, independent copy whose parameters are named under `prefix` (e.g. a target
    /// network beside its online network).
    pub fn try_clone_as(&self, prefix: &str) -> Result<Mlp> {
        let mut copy = self.try_clone()?;
        for name in &mut copy.params.names {
            if let Some((_, rest)) = name.split_once('.') {
                *name = format!("{prefix}.{rest}");
            }
        }
        Ok(copy)
    }

    /// An exact, independent copy.
    pub fn try_clone(&self) -> Result<Mlp> {
        Ok(Mlp {
            sizes: self.sizes.clone(),
            activation: self.activation,
            params: self.params.try_clone()?,
        })
    }
}

/// Builds a `(rows, cols)` f32 tensor from a host buffer.
pub(crate) fn host_matrix(data: &[f32], rows: usize, cols: usize) -> Result<Tensor> {
    Ok(Tensor::from_slice(data, (rows, cols), &Device::Cpu)?)
}

/// Copies a 2-D f32 tensor to a flat host vector.
pub(crate) fn to_host_flat(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn orthogonal_columns_are_orthonormal() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (fi, fo) in [(6, 4), (4, 6), (5, 5)] {
            let w = orthogonal(fi, fo, 1.0, &mut rng);
            // W is (fi, fo); the smaller side's vectors must be orthonormal.
            let (count, len) = (fi.min(fo), fi.max(fo));
            let get = |k: usize, t: usize| {
                if fi >= fo {
                    w[t * fo + k]
                } else {
                    w[k * fo + t]
                }
            };
            for a in 0..count {
                for b in 0..count {
                    let dot: f32 = (0..len).map(|t| get(a, t) * get(b, t)).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot - want).abs() < 1e-5, "{fi}x{fo}: {a},{b} -> {dot}");
                }
            }
        }
    }

    #[test]
    fn same_seed_same_network_and_clone_is_independent() {
        let a = Mlp::new(
            "n",
            &[3, 8, 2],
            Activation::Relu,
            1.0,
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
        let b = Mlp::new(
            "n",
            &[3, 8, 2],
            Activation::Relu,
            1.0,
            &mut ChaCha8Rng::seed_from_u64(1),
        )
        .unwrap();
        assert_eq!(a.params().to_host().unwrap(), b.params().to_host().unwrap());
        let c = a.try_clone().unwrap();
        let zero = Tensor::zeros((3, 8), DType::F32, &Device::Cpu).unwrap();
        a.params().vars()[0].set(&zero).unwrap();
        assert_eq!(c.params().to_host().unwrap(), b.params().to_host().unwrap());
    }
}
