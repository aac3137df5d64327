//! Fused CPU kernels for the MLP's hot path, as candle custom ops.
//!
//! candle's own backward passes allocate several temporaries per op: ReLU's gradient is
//! built from a comparison, a dtype cast and a product, and a broadcast bias add is undone
//! by a strided reduction over the batch dimension, which profiling showed to take a fifth
//! of a training step. These ops do each in one contiguous pass.

use candle_core::{CpuStorage, CustomOp1, CustomOp2, Layout, Result, Shape, Tensor};

fn slice<'a>(storage: &'a CpuStorage, layout: &Layout, op: &str) -> Result<&'a [f32]> {
    let data = match storage {
        CpuStorage::F32(v) => v.as_slice(),
        _ => candle_core::bail!("{op}: only f32 tensors are supported"),
    };
    match layout.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => candle_core::bail!("{op}: the input must be contiguous"),
    }
}

/// `x + b` for `x` of shape `(rows, n)` and `b` of shape `(n,)`.
struct BiasAdd;

impl CustomOp2 for BiasAdd {
    fn name(&self) -> &'static str {
        "ogr-bias-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = slice(s1, l1, self.name())?;
        let b = slice(s2, l2, self.name())?;
        let n = b.len();
        if n == 0 || l1.dims().last() != Some(&n) {
            candle_core::bail!("{}: bias of {n} for input {:?}", self.name(), l1.dims());
        }
        let mut out = Vec::with_capacity(x.len());
        for row in x.chunks_exact(n) {
            out.extend(row.iter().zip(b).map(|(a, c)| a + c));
        }
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let grad_b = grad.apply_op1_no_bwd(&ColumnSum)?;
        Ok((Some(grad), Some(grad_b)))
    }
}

/// Sums a `(rows, n)` tensor over its rows, giving `(n,)`.
struct ColumnSum;

impl CustomOp1 for ColumnSum {
    fn name(&self) -> &'static str {
        "ogr-column-sum"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = slice(storage, layout, self.name())?;
        let n = *layout.dims().last().unwrap_or(&1);
        let mut out = vec![0f32; n];
        for row in x.chunks_exact(n.max(1)) {
            out.iter_mut().zip(row).for_each(|(o, v)| *o += v);
        }
        Ok((CpuStorage::F32(out), Shape::from(n)))
    }
}

/// ReLU whose backward pass is one fused pass.
struct Relu;

impl CustomOp1 for Relu {
    fn name(&self) -> &'static str {
        "ogr-relu"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = slice(storage, layout, self.name())?;
        Ok((
            CpuStorage::F32(x.iter().map(|v| v.max(0.0)).collect()),
            layout.shape().clone(),
        ))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(res.apply_op2_no_bwd(
            &grad.contiguous()?,
            &ActivationGrad::Relu,
        )?))
    }
}

/// Hyperbolic tangent whose backward pass is one fused pass.
struct Tanh;

impl CustomOp1 for Tanh {
    fn name(&self) -> &'static str {
        "ogr-tanh"
    }

    fn cpu_fwd(&self, storage: &CpuStorage, layout: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = slice(storage, layout, self.name())?;
        Ok((
            CpuStorage::F32(x.iter().map(|v| v.tanh()).collect()),
            layout.shape().clone(),
        ))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(res.apply_op2_no_bwd(
            &grad.contiguous()?,
            &ActivationGrad::Tanh,
        )?))
    }
}

/// The gradient of an activation from its output and the incoming gradient.
enum ActivationGrad {
    Relu,
    Tanh,
}

impl CustomOp2 for ActivationGrad {
    fn name(&self) -> &'static str {
        "ogr-activation-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let y = slice(s1, l1, self.name())?;
        let g = slice(s2, l2, self.name())?;
        if y.len() != g.len() {
            candle_core::bail!(
                "{}: shapes {:?} and {:?}",
                self.name(),
                l1.dims(),
                l2.dims()
            );
        }
        let out = match self {
            ActivationGrad::Relu => y
                .iter()
                .zip(g)
                .map(|(&y, &g)| if y > 0.0 { g } else { 0.0 })
                .collect(),
            ActivationGrad::Tanh => y.iter().zip(g).map(|(&y, &g)| g * (1.0 - y * y)).collect(),
        };
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

/// `x + b` row-wise (`x`: `(rows, n)`, `b`: `(n,)`), differentiable in both.
pub fn bias_add(x: &Tensor, b: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op2(b, BiasAdd)
}

/// ReLU with a fused backward pass.
pub fn relu(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Relu)
}

/// tanh with a fused backward pass.
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Tanh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn close(a: &Tensor, b: &Tensor) {
        let a = a.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let b = b.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
    }

    #[test]
    fn fused_ops_match_candle_values_and_gradients() {
        let dev = &Device::Cpu;
        let xs: Vec<f32> = (0..15).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.3).collect();
        let x = Var::from_vec(xs, (5, 3), dev).unwrap();
        let b = Var::from_vec(vec![0.5f32, -1.0, 0.25], 3, dev).unwrap();
        let w = Tensor::from_vec(
            (0..15).map(|i| i as f32 * 0.1 - 0.7).collect::<Vec<_>>(),
            (5, 3),
            dev,
        )
        .unwrap();
        for tanh_act in [false, true] {
            let ours = {
                let h = bias_add(&x, &b).unwrap();
                if tanh_act {
                    tanh(&h).unwrap()
                } else {
                    relu(&h).unwrap()
                }
            };
            let theirs = {
                let h = x.broadcast_add(&b).unwrap();
                if tanh_act {
                    h.tanh().unwrap()
                } else {
                    h.relu().unwrap()
                }
            };
            close(&ours, &theirs);
            let g1 = (ours * &w).unwrap().sum_all().unwrap().backward().unwrap();
            let g2 = (theirs * &w)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            close(g1.get(&x).unwrap(), g2.get(&x).unwrap());
            close(g1.get(&b).unwrap(), g2.get(&b).unwrap());
        }
    }
}
