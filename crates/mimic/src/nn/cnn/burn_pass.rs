//! A CNN's passes on burn (feature `gpu`): the `cuda`/`wgpu` path (`conv2d`, `max_pool2d`,
//! matrix products, autodiff), and on burn's CPU backend the reference the host passes are
//! tested against.

use super::*;

impl CnnLayout {
    /// The batched forward pass as burn operations on parameters held in one flat tensor `theta`
    /// (this layout's order; on `dev`, with autodiff when `dev` is an autodiff device): each
    /// layer's weight and bias are slices of `theta` reshaped on the device (`conv2d`, ReLU,
    /// `max_pool2d`, flatten, the vector branch joined by `cat`, then the head's
    /// `MlpLayout::forward_burn`). Only the batch `x` is uploaded.
    #[cfg(feature = "gpu")]
    pub fn forward_burn(
        &self,
        theta: &Tensor<1>,
        x: &[f32],
        n: usize,
        dev: &burn::tensor::Device,
    ) -> Tensor<2> {
        let [c, h, w] = self.spec.image;
        let n_img = c * h * w;
        let d = self.input_dim();
        let mut img = Vec::with_capacity(n * n_img);
        let mut vec = Vec::with_capacity(n * self.spec.vector);
        for row in x.chunks_exact(d) {
            img.extend_from_slice(&row[..n_img]);
            vec.extend_from_slice(&row[n_img..]);
        }
        let mut hmap = Tensor::<4>::from_data(TensorData::new(img, [n, c, h, w]), dev);
        for g in &self.convs {
            let wt: Tensor<4> = theta.clone().slice([g.w..g.b]).reshape([g.c_out, g.c_in, g.k, g.k]);
            let bt: Tensor<1> = theta.clone().slice([g.b..g.b + g.c_out]);
            let opts = ConvOptions::new([g.s, g.s], [g.pad, g.pad], [1, 1], 1);
            hmap = activation::relu(conv2d(hmap, wt, Some(bt), opts));
            if g.pool > 1 {
                hmap = max_pool2d(hmap, MaxPoolOptions::new([g.pool, g.pool]));
            }
        }
        let flat = self.spec.conv_features().expect("validated");
        let mut feat: Tensor<2> = hmap.reshape([n, flat]);
        if self.spec.vector > 0 {
            let v = Tensor::<2>::from_data(TensorData::new(vec, [n, self.spec.vector]), dev);
            feat = Tensor::cat(vec![feat, v], 1);
        }
        self.mlp.forward_burn(theta, self.n_conv, feat)
    }

    /// [`forward_batch`](Self::forward_batch) on burn (the accelerator path; on `flex` the
    /// reference the host pass is tested against).
    #[cfg(feature = "gpu")]
    pub fn forward_batch_burn(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), NnError> {
        self.check_pass(params, x, n, None)?;
        out.clear();
        if n == 0 {
            return Ok(());
        }
        self.burn_forward(device, params, x, n, out)
    }

    /// The burn forward pass on checked inputs (`n ≥ 1`).
    #[cfg(feature = "gpu")]
    pub(super) fn burn_forward(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), NnError> {
        let dev = device.burn()?;
        let theta = crate::nn::upload_flat(params, &dev);
        *out = to_vec(self.forward_burn(&theta, x, n, &dev))?;
        Ok(())
    }

    /// [`grad_with`](Self::grad_with) on burn with autodiff (`conv2d`, `max_pool2d`, matrix
    /// products): the `cuda`/`wgpu` path, and on `flex` the reference the host gradient is
    /// tested against.
    #[cfg(feature = "gpu")]
    pub fn grad_with_burn(
        &self,
        device: ComputeDevice,
        params: &[f32],
        x: &[f32],
        n: usize,
        head: &mut dyn FnMut(&[f32], &mut [f32]) -> f32,
        grad: &mut [f32],
    ) -> Result<f32, NnError> {
        self.check_pass(params, x, n, Some(grad))?;
        let d_out = self.output_dim();
        let dev = device.burn()?.autodiff();
        let theta = crate::nn::upload_flat(params, &dev);
        let (l, g) =
            crate::nn::burn_grad(&theta, |t| self.forward_burn(t, x, n, &dev), n, d_out, &dev, head)?;
        grad.copy_from_slice(&to_vec(g)?);
        Ok(l)
    }
}
