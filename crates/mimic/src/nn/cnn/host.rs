//! The batched host passes of a CNN on the CPU: every convolution as im2col (patches in
//! kernel-row, kernel-column, channel order over NHWC maps) times the weight through `gemm`,
//! the dense layers the same products; backward the transposed products, col2im and the pooling
//! argmax. The loops around the products run with AVX2 where the CPU has it.

use super::*;

thread_local! {
    pub(super) static HOST_WORK: RefCell<HostWork> = RefCell::new(HostWork::default());
}

/// Buffers of the host batched passes (grown once, reused).
#[derive(Debug, Default)]
pub(super) struct HostWork {
    /// `maps[0]` the input images (NHWC), `maps[l + 1]` the output of convolution layer `l`.
    pub(super) maps: Vec<Vec<f32>>,
    /// Per layer: im2col patches `[n·h_conv·w_conv, k·k·c_in]` (kernel row, kernel column,
    /// channel).
    pub(super) cols: Vec<Vec<f32>>,
    /// Per layer: the post-ReLU convolution output (NHWC) when the layer pools, and the argmax
    /// of each pooling window into it.
    pub(super) relu: Vec<Vec<f32>>,
    pub(super) argmax: Vec<Vec<u32>>,
    /// Per layer: its weights as `[k·k·c_in, c_out]` (the im2col order).
    pub(super) wp: Vec<Vec<f32>>,
    /// Dense activations: `dense[0]` the joined features, `dense[j]` after dense layer `j`.
    pub(super) dense: Vec<Vec<f32>>,
    pub(super) delta: Vec<f32>,
    pub(super) prev: Vec<f32>,
    pub(super) dmap: Vec<f32>,
    pub(super) dz: Vec<f32>,
    pub(super) dcols: Vec<f32>,
    pub(super) gwp: Vec<f32>,
}

/// One convolution layer by direct loops (the tests' reference): `input` (`c_in × h_in × w_in`) to `out`
/// (`c_out × h_out × w_out`): convolution (output channel outer, kernel tap in the middle, the
/// output row inner), ReLU, max-pool.
#[cfg(test)]
pub(super) fn conv_layer_host(g: &ConvGeom, params: &[f32], input: &[f32], out: &mut Vec<f32>) {
    let (hc, wc) = (g.h_conv, g.w_conv);
    let plane = hc * wc;
    out.clear();
    out.resize(g.c_out * plane, 0.0);
    for o in 0..g.c_out {
        let dst = &mut out[o * plane..(o + 1) * plane];
        dst.fill(params[g.b + o]);
        for i in 0..g.c_in {
            let src = &input[i * g.h_in * g.w_in..(i + 1) * g.h_in * g.w_in];
            for u in 0..g.k {
                for v in 0..g.k {
                    let wv = params[g.w + ((o * g.c_in + i) * g.k + u) * g.k + v];
                    for y in 0..hc {
                        let iy = (g.s * y + u) as isize - g.pad as isize;
                        if iy < 0 || iy >= g.h_in as isize {
                            continue;
                        }
                        let srow = &src[iy as usize * g.w_in..(iy as usize + 1) * g.w_in];
                        let drow = &mut dst[y * wc..(y + 1) * wc];
                        if g.s == 1 && g.pad == 0 {
                            axpy(wv, &srow[v..v + wc], drow);
                        } else {
                            for (x, d) in drow.iter_mut().enumerate() {
                                let ix = (g.s * x + v) as isize - g.pad as isize;
                                if ix >= 0 && (ix as usize) < g.w_in {
                                    *d += wv * srow[ix as usize];
                                }
                            }
                        }
                    }
                }
            }
        }
        dst.iter_mut().for_each(|z| *z = relu(*z));
    }
    if g.pool > 1 {
        let p = g.pool;
        let (ho, wo) = (g.h_out, g.w_out);
        // In place: pooled plane o is written to [o·ho·wo ..], which never passes the unread
        // part of plane o or later planes (ho·wo ≤ plane).
        for o in 0..g.c_out {
            for y in 0..ho {
                for x in 0..wo {
                    let mut m = f32::NEG_INFINITY;
                    for u in 0..p {
                        for v in 0..p {
                            m = m.max(out[o * plane + (y * p + u) * wc + x * p + v]);
                        }
                    }
                    out[(o * ho + y) * wo + x] = m;
                }
            }
        }
        out.truncate(g.c_out * ho * wo);
    }
}

impl CnnLayout {
    /// The batched forward pass on the host (im2col and `gemm` for every layer), leaving every
    /// intermediate in `w` for [`Self::host_backward`]; the outputs end in `w.dense.last()`.
    /// The loops around the products run with AVX2 where the CPU has it (chosen at run time, as
    /// the MLP's: the same IEEE operations, so the same bits).
    pub(super) fn host_forward(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.host_forward_avx2(params, x, n, w) };
            return;
        }
        self.host_forward_generic(params, x, n, w)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn host_forward_avx2(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        self.host_forward_generic(params, x, n, w)
    }

    pub(super) fn host_backward(&self, params: &[f32], n: usize, grad: &mut [f32], w: &mut HostWork) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { self.host_backward_avx2(params, n, grad, w) };
            return;
        }
        self.host_backward_generic(params, n, grad, w)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn host_backward_avx2(
        &self,
        params: &[f32],
        n: usize,
        grad: &mut [f32],
        w: &mut HostWork,
    ) {
        self.host_backward_generic(params, n, grad, w)
    }

    #[inline(always)]
    pub(super) fn host_forward_generic(&self, params: &[f32], x: &[f32], n: usize, w: &mut HostWork) {
        let [c, h, wd] = self.spec.image;
        let n_img = c * h * wd;
        let d = self.input_dim();
        let nl = self.convs.len();
        w.maps.resize_with(nl + 1, Vec::new);
        w.cols.resize_with(nl, Vec::new);
        w.relu.resize_with(nl, Vec::new);
        w.argmax.resize_with(nl, Vec::new);
        w.wp.resize_with(nl, Vec::new);
        // CHW rows to NHWC.
        let m0 = &mut w.maps[0];
        m0.clear();
        m0.resize(n * n_img, 0.0);
        for (b, row) in x.chunks_exact(d).enumerate() {
            for ch in 0..c {
                for p in 0..h * wd {
                    m0[(b * h * wd + p) * c + ch] = row[ch * h * wd + p];
                }
            }
        }
        for (l, g) in self.convs.iter().enumerate() {
            let kk = g.k * g.k * g.c_in;
            let rows = n * g.h_conv * g.w_conv;
            // im2col: row (b, y, x), column (u, v, ci).
            let (before, after) = w.maps.split_at_mut(l + 1);
            let input = &before[l];
            let cols = &mut w.cols[l];
            cols.clear();
            cols.resize(rows * kk, 0.0);
            for b in 0..n {
                for y in 0..g.h_conv {
                    for xo in 0..g.w_conv {
                        let r = (b * g.h_conv + y) * g.w_conv + xo;
                        let dst = &mut cols[r * kk..(r + 1) * kk];
                        for u in 0..g.k {
                            let iy = (g.s * y + u) as isize - g.pad as isize;
                            if iy < 0 || iy >= g.h_in as isize {
                                continue;
                            }
                            for v in 0..g.k {
                                let ix = (g.s * xo + v) as isize - g.pad as isize;
                                if ix < 0 || ix >= g.w_in as isize {
                                    continue;
                                }
                                let src = ((b * g.h_in + iy as usize) * g.w_in + ix as usize) * g.c_in;
                                let o = (u * g.k + v) * g.c_in;
                                dst[o..o + g.c_in].copy_from_slice(&input[src..src + g.c_in]);
                            }
                        }
                    }
                }
            }
            // Wp[(u, v, ci), co] = W[co, ci, u, v].
            let wp = &mut w.wp[l];
            wp.clear();
            wp.resize(kk * g.c_out, 0.0);
            for co in 0..g.c_out {
                for ci in 0..g.c_in {
                    for u in 0..g.k {
                        for v in 0..g.k {
                            wp[((u * g.k + v) * g.c_in + ci) * g.c_out + co] =
                                params[g.w + ((co * g.c_in + ci) * g.k + u) * g.k + v];
                        }
                    }
                }
            }
            let out = if g.pool > 1 { &mut w.relu[l] } else { &mut after[0] };
            out.clear();
            for _ in 0..rows {
                out.extend_from_slice(&params[g.b..g.b + g.c_out]);
            }
            if kk <= 16 {
                // A first layer on few channels (K = 9 for a 3×3 grey image): gemm's packing
                // costs more than the products; a row loop over the small weight vectorises.
                for (zr, cr) in out.chunks_exact_mut(g.c_out).zip(cols.chunks_exact(kk)) {
                    for (q, &a) in cr.iter().enumerate() {
                        axpy(a, &wp[q * g.c_out..(q + 1) * g.c_out], zr);
                    }
                    zr.iter_mut().for_each(|z| *z = relu(*z));
                }
            } else {
                matmul(rows, g.c_out, kk, out, true, cols, false, wp, false);
                out.iter_mut().for_each(|z| *z = relu(*z));
            }
            if g.pool > 1 {
                let (p, relu) = (g.pool, &w.relu[l]);
                let pooled = &mut after[0];
                let am = &mut w.argmax[l];
                pooled.clear();
                am.clear();
                for b in 0..n {
                    for y in 0..g.h_out {
                        for xo in 0..g.w_out {
                            for co in 0..g.c_out {
                                let mut best = (f32::NEG_INFINITY, 0u32);
                                for u in 0..p {
                                    for v in 0..p {
                                        let i = ((b * g.h_conv + y * p + u) * g.w_conv + xo * p + v)
                                            * g.c_out
                                            + co;
                                        if relu[i] > best.0 {
                                            best = (relu[i], i as u32);
                                        }
                                    }
                                }
                                pooled.push(best.0);
                                am.push(best.1);
                            }
                        }
                    }
                }
            }
        }
        // Flatten in CHW order (nn.Flatten on NCHW) and join the vector.
        let sizes = self.mlp.spec().sizes();
        w.dense.resize_with(sizes.len(), Vec::new);
        let (feat_w, last) = (sizes[0], &w.maps[nl]);
        let (ho, wo, co) = self.convs.last().map_or((h, wd, c), |g| (g.h_out, g.w_out, g.c_out));
        let plane = ho * wo;
        let f0 = &mut w.dense[0];
        f0.clear();
        f0.resize(n * feat_w, 0.0);
        for (b, row) in x.chunks_exact(d).enumerate() {
            let fr = &mut f0[b * feat_w..(b + 1) * feat_w];
            for p in 0..plane {
                for ch in 0..co {
                    fr[ch * plane + p] = last[(b * plane + p) * co + ch];
                }
            }
            fr[co * plane..].copy_from_slice(&row[n_img..]);
        }
        let mp = &params[self.n_conv..];
        let nd = sizes.len() - 1;
        for j in 0..nd {
            let (wo_, bo) = self.mlp.layer_offsets(j).expect("layer exists");
            let (di, dout) = (sizes[j], sizes[j + 1]);
            let (lo, hi) = w.dense.split_at_mut(j + 1);
            let y = &mut hi[0];
            y.clear();
            for _ in 0..n {
                y.extend_from_slice(&mp[bo..bo + dout]);
            }
            matmul(n, dout, di, y, true, &lo[j], false, &mp[wo_..bo], false);
            if j + 1 < nd {
                let act = self.spec.activation;
                y.iter_mut().for_each(|v| *v = act.host(*v));
            }
        }
    }

    /// Backward from `w.delta` (`∂L/∂y`) through the intermediates of [`Self::host_forward`]:
    /// `∂L/∂θ` into `grad` (every entry written).
    #[inline(always)]
    pub(super) fn host_backward_generic(&self, params: &[f32], n: usize, grad: &mut [f32], w: &mut HostWork) {
        let sizes = self.mlp.spec().sizes();
        let nd = sizes.len() - 1;
        let mp = &params[self.n_conv..];
        let (gconv, gdense) = grad.split_at_mut(self.n_conv);
        // Dense layers: gW = hᵀ δ, gb = Σ δ, δ_prev = δ Wᵀ ⊙ σ'(h) (no σ' at the joined features).
        for j in (0..nd).rev() {
            let (wo_, bo) = self.mlp.layer_offsets(j).expect("layer exists");
            let (di, dout) = (sizes[j], sizes[j + 1]);
            let h = &w.dense[j];
            matmul(di, dout, n, &mut gdense[wo_..bo], false, h, true, &w.delta, false);
            let gb = &mut gdense[bo..bo + dout];
            gb.fill(0.0);
            for dr in w.delta.chunks_exact(dout) {
                gb.iter_mut().zip(dr).for_each(|(g, d)| *g += d);
            }
            w.prev.clear();
            w.prev.resize(n * di, 0.0);
            matmul(n, di, dout, &mut w.prev, false, &w.delta, false, &mp[wo_..bo], true);
            if j > 0 {
                let act = self.spec.activation;
                w.prev.iter_mut().zip(h).for_each(|(p, &hv)| *p *= act.derivative_from_output(hv));
            }
            std::mem::swap(&mut w.delta, &mut w.prev);
        }
        let nl = self.convs.len();
        if nl == 0 {
            return;
        }
        // Unflatten ∂L/∂features (CHW) to the last map (NHWC); the vector part has no parameters.
        let feat_w = sizes[0];
        let gl = self.convs[nl - 1];
        let plane = gl.h_out * gl.w_out;
        w.dmap.clear();
        w.dmap.resize(n * plane * gl.c_out, 0.0);
        for b in 0..n {
            for p in 0..plane {
                for ch in 0..gl.c_out {
                    w.dmap[(b * plane + p) * gl.c_out + ch] = w.delta[b * feat_w + ch * plane + p];
                }
            }
        }
        for l in (0..nl).rev() {
            let g = self.convs[l];
            let kk = g.k * g.k * g.c_in;
            let rows = n * g.h_conv * g.w_conv;
            // Through the pool (to each window's argmax) and the ReLU.
            w.dz.clear();
            if g.pool > 1 {
                w.dz.resize(rows * g.c_out, 0.0);
                for (&i, &d) in w.argmax[l].iter().zip(&w.dmap) {
                    w.dz[i as usize] += d;
                }
                w.dz.iter_mut().zip(&w.relu[l]).for_each(|(d, &r)| *d = if r > 0.0 { *d } else { 0.0 });
            } else {
                let out = &w.maps[l + 1];
                w.dz.extend(w.dmap.iter().zip(out).map(|(&d, &r)| if r > 0.0 { d } else { 0.0 }));
            }
            // gWp = colsᵀ dz, back to [c_out, c_in, k, k]; gb = Σ dz.
            w.gwp.clear();
            w.gwp.resize(kk * g.c_out, 0.0);
            matmul(kk, g.c_out, rows, &mut w.gwp, false, &w.cols[l], true, &w.dz, false);
            for co in 0..g.c_out {
                for ci in 0..g.c_in {
                    for u in 0..g.k {
                        for v in 0..g.k {
                            gconv[g.w + ((co * g.c_in + ci) * g.k + u) * g.k + v] =
                                w.gwp[((u * g.k + v) * g.c_in + ci) * g.c_out + co];
                        }
                    }
                }
            }
            let gb = &mut gconv[g.b..g.b + g.c_out];
            gb.fill(0.0);
            for dr in w.dz.chunks_exact(g.c_out) {
                gb.iter_mut().zip(dr).for_each(|(s, d)| *s += d);
            }
            if l == 0 {
                break;
            }
            // ∂L/∂input: dcols = dz Wpᵀ, then col2im (scatter-add into the NHWC input map).
            w.dcols.clear();
            w.dcols.resize(rows * kk, 0.0);
            matmul(rows, kk, g.c_out, &mut w.dcols, false, &w.dz, false, &w.wp[l], true);
            w.dmap.clear();
            w.dmap.resize(n * g.h_in * g.w_in * g.c_in, 0.0);
            for b in 0..n {
                for y in 0..g.h_conv {
                    for xo in 0..g.w_conv {
                        let r = (b * g.h_conv + y) * g.w_conv + xo;
                        for u in 0..g.k {
                            let iy = (g.s * y + u) as isize - g.pad as isize;
                            if iy < 0 || iy >= g.h_in as isize {
                                continue;
                            }
                            for v in 0..g.k {
                                let ix = (g.s * xo + v) as isize - g.pad as isize;
                                if ix < 0 || ix >= g.w_in as isize {
                                    continue;
                                }
                                let dst = ((b * g.h_in + iy as usize) * g.w_in + ix as usize) * g.c_in;
                                let src = r * kk + (u * g.k + v) * g.c_in;
                                for ci in 0..g.c_in {
                                    w.dmap[dst + ci] += w.dcols[src + ci];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}
