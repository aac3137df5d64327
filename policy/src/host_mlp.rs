//! A training copy of an [`Mlp`] on host buffers: forward and backward by hand, with
//! every activation, gradient and weight in buffers that live as long as the copy.
//!
//! The PPO update runs hundreds of minibatch steps on the same two networks. Through
//! candle's autograd each step builds a graph of a hundred small tensors, allocates
//! every one of them and copies the weights in and out of the optimiser; here a step is
//! three matrix products per layer ([`crate::dense::matmul`]) and one pass per
//! element-wise operation, in buffers sized once (they grow to the largest minibatch and
//! are then reused). The weights come from the network at the start of an update
//! ([`HostMlp::new`]) and go back once at its end ([`HostMlp::store`]).

use candle_core::{Device, Tensor};

use crate::dense::{matmul, Layout};
use crate::error::{config_err, Result};
use crate::nets::{Activation, Mlp};
use crate::optim::HostGrads;

/// An MLP's weights, gradients and per-layer buffers on the host.
#[derive(Debug)]
pub(crate) struct HostMlp {
    sizes: Vec<usize>,
    activation: Activation,
    /// Weights and biases in the network's parameter order: `(in, out)` weight then
    /// `(out,)` bias, per layer.
    pub params: Vec<Vec<f32>>,
    /// Gradients of the last [`HostMlp::backward`], same layout as `params`.
    pub grads: HostGrads,
    /// Output of each layer (after the activation, except the last), `(rows, width)`.
    outputs: Vec<Vec<f32>>,
    /// Gradient of the loss with respect to each layer's pre-activation, `(rows, width)`.
    deltas: Vec<Vec<f32>>,
    rows: usize,
}

impl HostMlp {
    /// A copy of `mlp`'s current weights.
    pub fn new(mlp: &Mlp) -> Result<HostMlp> {
        let params = mlp.params().to_host()?;
        let layers = mlp.sizes().len() - 1;
        Ok(HostMlp {
            sizes: mlp.sizes().to_vec(),
            activation: mlp.activation(),
            grads: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            params,
            outputs: vec![Vec::new(); layers],
            deltas: vec![Vec::new(); layers],
            rows: 0,
        })
    }

    /// Writes the weights back into `mlp` (the network this copy was made from).
    pub fn store(&self, mlp: &Mlp) -> Result<()> {
        let vars = mlp.params().vars();
        if vars.len() != self.params.len() {
            return Err(config_err!("host copy and network have different layouts"));
        }
        for (var, p) in vars.iter().zip(&self.params) {
            var.set(&Tensor::from_slice(p, var.shape(), &Device::Cpu)?)?;
        }
        Ok(())
    }

    fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// The gradients of a loss of the network's outputs on `rows` rows of `x` (`(rows,
    /// inputs)` row-major), into [`HostMlp::grads`]: a forward pass, then `loss_grad(outputs,
    /// d_outputs)` writes the loss's gradient with respect to the `(rows, outputs)`
    /// outputs, then the backward pass. Returns what `loss_grad` returns.
    pub fn gradients<T>(
        &mut self,
        x: &[f32],
        rows: usize,
        loss_grad: impl FnOnce(&[f32], &mut [f32]) -> T,
    ) -> T {
        self.forward(x, rows);
        let (last, width) = (self.layers() - 1, self.sizes[self.layers()]);
        self.deltas[last].resize(rows * width, 0.0);
        let result = loss_grad(&self.outputs[last], &mut self.deltas[last]);
        self.backward(x);
        result
    }

    /// Applies the network to `rows` rows of `x` and returns the `(rows, outputs)`
    /// result; keeps what [`HostMlp::backward`] needs.
    fn forward(&mut self, x: &[f32], rows: usize) -> &[f32] {
        self.rows = rows;
        let layers = self.layers();
        for l in 0..layers {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (done, rest) = self.outputs.split_at_mut(l);
            let input = if l == 0 { x } else { &done[l - 1][..] };
            let out = &mut rest[0];
            out.resize(rows * fan_out, 0.0);
            // The bias in every row, then x · W added to it.
            let bias = &self.params[2 * l + 1];
            for row in out.chunks_exact_mut(fan_out) {
                row.copy_from_slice(bias);
            }
            matmul(
                out,
                input,
                Layout::Plain,
                &self.params[2 * l],
                Layout::Plain,
                (rows, fan_in, fan_out),
                true,
            );
            if l + 1 < layers {
                match self.activation {
                    Activation::Relu => out.iter_mut().for_each(|v| *v = v.max(0.0)),
                    Activation::Tanh => out.iter_mut().for_each(|v| *v = v.tanh()),
                }
            }
        }
        &self.outputs[layers - 1]
    }

    /// Backpropagates the last layer's delta through the last forward pass on `x`,
    /// writing the parameters' gradients into `grads`.
    fn backward(&mut self, x: &[f32]) {
        let rows = self.rows;
        for l in (0..self.layers()).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let input = if l == 0 { x } else { &self.outputs[l - 1][..] };
            let (below, here) = self.deltas.split_at_mut(l);
            let delta = &here[0][..rows * fan_out];
            // dW = inputᵀ · δ and db = the column sums of δ.
            matmul(
                &mut self.grads[2 * l],
                input,
                Layout::Transposed,
                delta,
                Layout::Plain,
                (fan_in, rows, fan_out),
                false,
            );
            let db = &mut self.grads[2 * l + 1];
            db.fill(0.0);
            for row in delta.chunks_exact(fan_out) {
                db.iter_mut().zip(row).for_each(|(g, d)| *g += d);
            }
            if l == 0 {
                break;
            }
            // δ below = (δ · Wᵀ) times the activation's derivative, read from its output.
            let prev = &mut below[l - 1];
            prev.resize(rows * fan_in, 0.0);
            matmul(
                prev,
                delta,
                Layout::Plain,
                &self.params[2 * l],
                Layout::Transposed,
                (rows, fan_out, fan_in),
                false,
            );
            let y = &self.outputs[l - 1];
            match self.activation {
                // An unconditional store of a select, which vectorises; a conditional
                // store branches on every element (a third of the update, profiled).
                Activation::Relu => prev
                    .iter_mut()
                    .zip(y)
                    .for_each(|(g, &y)| *g = if y > 0.0 { *g } else { 0.0 }),
                Activation::Tanh => prev.iter_mut().zip(y).for_each(|(g, &y)| *g *= 1.0 - y * y),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optim::host_grads;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn close(a: &[f32], b: &[f32], what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (x, y) in a.iter().zip(b) {
            assert!(
                (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                "{what}: {x} vs {y}"
            );
        }
    }

    #[test]
    fn forward_and_backward_match_candle_autograd() {
        for activation in [Activation::Relu, Activation::Tanh] {
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let mlp = Mlp::new("n", &[6, 9, 7, 4], activation, 1.0, &mut rng).unwrap();
            let rows = 11;
            let x: Vec<f32> = (0..rows * 6).map(|i| (i as f32 * 0.53).sin()).collect();
            let w: Vec<f32> = (0..rows * 4).map(|i| (i as f32 * 0.29).cos()).collect();
            // candle: loss = sum(out ⊙ w), so d loss / d out = w.
            let xt = Tensor::from_slice(&x, (rows, 6), &Device::Cpu).unwrap();
            let out = mlp.forward(&xt).unwrap();
            let wt = Tensor::from_slice(&w, (rows, 4), &Device::Cpu).unwrap();
            let grads = (&out * &wt).unwrap().sum_all().unwrap().backward().unwrap();
            let want = host_grads(mlp.params(), &grads).unwrap();

            let mut host = HostMlp::new(&mlp).unwrap();
            let ours = host.gradients(&x, rows, |out, d| {
                d.copy_from_slice(&w);
                out.to_vec()
            });
            close(
                &ours,
                &out.flatten_all().unwrap().to_vec1().unwrap(),
                "output",
            );
            for (i, (g, t)) in host.grads.iter().zip(&want).enumerate() {
                close(g, t, &format!("{activation:?} gradient {i}"));
            }
            // A smaller batch reuses the buffers and still agrees.
            let small = host.forward(&x[..3 * 6], 3).to_vec();
            close(&small, &ours[..3 * 4], "smaller batch");
        }
    }

    #[test]
    fn store_writes_the_weights_back() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mlp = Mlp::new("n", &[3, 4, 2], Activation::Relu, 1.0, &mut rng).unwrap();
        let mut host = HostMlp::new(&mlp).unwrap();
        host.params[0][0] = 42.0;
        host.store(&mlp).unwrap();
        assert_eq!(mlp.params().to_host().unwrap()[0][0], 42.0);
        assert_eq!(mlp.params().to_host().unwrap(), host.params);
    }
}
