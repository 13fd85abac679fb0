//! The MLP on burn (feature `gpu`): the `cuda`/`wgpu` training path and, on burn's CPU backend,
//! the reference the fused host gradient is tested against.

use super::*;

/// A burn tensor's values, read back to the host (any rank).
#[cfg(feature = "gpu")]
pub(crate) fn to_vec<const D: usize>(t: Tensor<D>) -> Result<Vec<f32>, NnError> {
    t.into_data()
        .try_into_vec::<f32>()
        .map_err(|e| NnError::File(format!("reading a tensor back from burn failed: {e:?}")))
}

impl MlpLayout {
    /// The batched forward pass as burn operations (matmul, bias, activation per layer, with
    /// autodiff when `theta` is on an autodiff device): this layout's parameters are
    /// `theta[offset..offset + n_params]`, sliced into each layer's `[d_in, d_out]` weight and
    /// `[1, d_out]` bias views on the device (no copy through the host).
    #[cfg(feature = "gpu")]
    pub fn forward_burn(&self, theta: &Tensor<1>, offset: usize, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (l, layer) in self.layers.iter().enumerate() {
            let (w, b) = (offset + layer.w, offset + layer.b);
            let wt: Tensor<2> = theta.clone().slice([w..b]).reshape([layer.d_in, layer.d_out]);
            let bt: Tensor<2> = theta.clone().slice([b..b + layer.d_out]).reshape([1, layer.d_out]);
            h = h.matmul(wt).add(bt);
            if l < last {
                h = self.spec.activation.tensor(h);
            }
        }
        h
    }
}

impl Mlp {
    /// [`Model::grad_with`] on burn with autodiff, on `device` (parameters uploaded for this one
    /// pass; the reference the fused host gradient is tested against).
    #[cfg(feature = "gpu")]
    pub fn grad_with_burn(
        &self,
        device: ComputeDevice,
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        let (d_in, d_out) = (self.layout.spec.input, self.layout.spec.output);
        check_len("input batch", x.len(), n * d_in)?;
        check_len("gradient buffer", grad.len(), self.params.len())?;
        let dev = device.burn()?.autodiff();
        let theta = crate::nn::upload_flat(&self.params, &dev);
        let (l, g) = crate::nn::burn_grad(&theta, |t| self.burn_pass(t, x, n, &dev), n, d_out, &dev, head)?;
        grad.copy_from_slice(&to_vec(g)?);
        Ok(l)
    }

    #[cfg(feature = "gpu")]
    pub(super) fn burn_pass(
        &self,
        theta: &Tensor<1>,
        x: &[f32],
        n: usize,
        dev: &burn::tensor::Device,
    ) -> Tensor<2> {
        let xt = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [n, self.layout.spec.input]), dev);
        self.layout.forward_burn(theta, 0, xt)
    }
}
