//! The MLP's host kernels on the CPU: the fused batched forward and backward passes. Small layers
//! (under 4,096 weights or 16 rows) are loops that process rows four at a time so that each weight
//! row is read once per four samples, with AVX2 where the CPU has it (chosen at run time: the same
//! IEEE operations in the same order, so the same bits as the baseline loops); larger ones call
//! the `gemm` crate's blocked matrix product for `hW`, `hᵀδ` and `δWᵀ`.

use super::*;

/// `y = x W + b` for the rows of `x` (`d_in` wide), four rows per pass over `W` (each weight row
/// is loaded once for four samples).
#[inline(always)]
pub(super) fn dense_forward(w: &[f32], b: &[f32], x: &[f32], d_in: usize, d_out: usize, y: &mut [f32]) {
    for (xr, yr) in x.chunks(4 * d_in).zip(y.chunks_mut(4 * d_out)) {
        for row in yr.chunks_exact_mut(d_out) {
            row.copy_from_slice(b);
        }
        if yr.len() == 4 * d_out {
            let (y0, rest) = yr.split_at_mut(d_out);
            let (y1, rest) = rest.split_at_mut(d_out);
            let (y2, y3) = rest.split_at_mut(d_out);
            for i in 0..d_in {
                let wi = &w[i * d_out..(i + 1) * d_out];
                let (a0, a1, a2, a3) = (xr[i], xr[d_in + i], xr[2 * d_in + i], xr[3 * d_in + i]);
                for ((((o0, o1), o2), o3), &wj) in
                    y0.iter_mut().zip(y1.iter_mut()).zip(y2.iter_mut()).zip(y3.iter_mut()).zip(wi)
                {
                    *o0 += a0 * wj;
                    *o1 += a1 * wj;
                    *o2 += a2 * wj;
                    *o3 += a3 * wj;
                }
            }
        } else {
            for (xrow, yrow) in xr.chunks_exact(d_in).zip(yr.chunks_exact_mut(d_out)) {
                for (i, &a) in xrow.iter().enumerate() {
                    axpy(a, &w[i * d_out..(i + 1) * d_out], yrow);
                }
            }
        }
    }
}

/// `gW = hᵀ δ`, `gb = Σ_rows δ` (accumulated into zeroed buffers), four rows per pass over `gW`.
#[inline(always)]
pub(super) fn dense_backward_params(
    h: &[f32],
    delta: &[f32],
    d_in: usize,
    d_out: usize,
    gw: &mut [f32],
    gb: &mut [f32],
) {
    bias_grad(delta, d_out, gb);
    weight_grad(h, delta, d_in, d_out, gw);
}

/// `gb += Σ_rows δ`, rows in order.
#[inline(always)]
pub(super) fn bias_grad(delta: &[f32], d_out: usize, gb: &mut [f32]) {
    for dr in delta.chunks_exact(d_out) {
        for (g, &d) in gb.iter_mut().zip(dr) {
            *g += d;
        }
    }
}

/// `gW += hᵀ δ` (`gW` `[d_in, d_out]`), four rows per pass over `gW`:
/// `gW[i, j] += ((h₀ᵢ δ₀ⱼ + h₁ᵢ δ₁ⱼ) + h₂ᵢ δ₂ⱼ) + h₃ᵢ δ₃ⱼ`, then the remaining rows one by one.
/// Called with `h` and `δ` swapped it gives `gWᵀ` with the same bits (each product commutes,
/// the sums run in the same order): [`narrow_backward`] does that.
#[inline(always)]
pub(super) fn weight_grad(h: &[f32], delta: &[f32], d_in: usize, d_out: usize, gw: &mut [f32]) {
    for (hr, dr) in h.chunks(4 * d_in).zip(delta.chunks(4 * d_out)) {
        if dr.len() == 4 * d_out {
            let (d0, rest) = dr.split_at(d_out);
            let (d1, rest) = rest.split_at(d_out);
            let (d2, d3) = rest.split_at(d_out);
            for i in 0..d_in {
                let (a0, a1, a2, a3) = (hr[i], hr[d_in + i], hr[2 * d_in + i], hr[3 * d_in + i]);
                let gi = &mut gw[i * d_out..(i + 1) * d_out];
                for ((((g, &e0), &e1), &e2), &e3) in gi.iter_mut().zip(d0).zip(d1).zip(d2).zip(d3) {
                    *g += a0 * e0 + a1 * e1 + a2 * e2 + a3 * e3;
                }
            }
        } else {
            for (hrow, drow) in hr.chunks_exact(d_in).zip(dr.chunks_exact(d_out)) {
                for (i, &a) in hrow.iter().enumerate() {
                    axpy(a, drow, &mut gw[i * d_out..(i + 1) * d_out]);
                }
            }
        }
    }
}

/// Rows per block of [`narrow_forward`] (two 8-wide AVX2 registers per output).
pub(super) const NARROW_ROWS: usize = 16;

/// `y = x W + b` for a layer with fewer than 8 outputs, vectorised over blocks of
/// [`NARROW_ROWS`] rows (the block's inputs transposed into `xt`) instead of over the outputs;
/// each output is `(((b_j + x₀ W₀ⱼ) + x₁ W₁ⱼ) + …)` in input order, the operations and order of
/// [`dense_forward`], so the same bits.
#[inline(always)]
pub(super) fn narrow_forward(
    w: &[f32],
    b: &[f32],
    x: &[f32],
    d_in: usize,
    d_out: usize,
    y: &mut [f32],
    xt: &mut Vec<f32>,
) {
    for (xr, yr) in x.chunks(NARROW_ROWS * d_in).zip(y.chunks_mut(NARROW_ROWS * d_out)) {
        let rows = xr.len() / d_in;
        xt.clear();
        xt.resize(d_in * NARROW_ROWS, 0.0);
        transpose_rows(xr, d_in, rows, xt);
        for j in 0..d_out {
            let mut acc = [b[j]; NARROW_ROWS];
            for (i, xi) in xt.chunks_exact(NARROW_ROWS).enumerate() {
                let wij = w[i * d_out + j];
                for (a, &v) in acc.iter_mut().zip(xi) {
                    *a += v * wij;
                }
            }
            for (r, &a) in acc[..rows].iter().enumerate() {
                yr[r * d_out + j] = a;
            }
        }
    }
}

/// `xt[i·NARROW_ROWS + r] = x[r·d_in + i]` for the `rows ≤ NARROW_ROWS` rows of `x` (a block of
/// rows transposed: only data moves, so every path gives the same numbers). Blocks of 8 rows × 8
/// inputs go through AVX2 registers where the CPU has it (the scalar loop's strided stores were
/// 1.6% of a 4-256-256-2 training step); the rest is the scalar loop.
#[inline(always)]
pub(super) fn transpose_rows(x: &[f32], d_in: usize, rows: usize, xt: &mut [f32]) {
    assert!(rows <= NARROW_ROWS && x.len() >= rows * d_in && xt.len() >= d_in * NARROW_ROWS);
    #[allow(unused_mut)]
    let (mut done_rows, mut done_cols) = (0, 0);
    #[cfg(target_arch = "x86_64")]
    if rows >= 8 && d_in >= 8 && std::arch::is_x86_feature_detected!("avx2") {
        done_rows = rows / 8 * 8;
        done_cols = d_in / 8 * 8;
        // SAFETY: AVX2 is present (checked just above); the assertion above bounds every access
        // of the 8 × 8 blocks (rows < done_rows ≤ rows, inputs < done_cols ≤ d_in).
        unsafe { transpose8_avx2(x, d_in, done_rows, done_cols, xt) };
    }
    for (r, xrow) in x.chunks_exact(d_in).take(rows).enumerate() {
        let start = if r < done_rows { done_cols } else { 0 };
        for (i, &v) in xrow.iter().enumerate().skip(start) {
            xt[i * NARROW_ROWS + r] = v;
        }
    }
}

/// The 8 × 8 blocks of [`transpose_rows`] (`rows`, `cols` multiples of 8): the standard
/// unpack / shuffle / lane-permute transpose.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn transpose8_avx2(x: &[f32], d_in: usize, rows: usize, cols: usize, xt: &mut [f32]) {
    use std::arch::x86_64::*;
    for r0 in (0..rows).step_by(8) {
        for i0 in (0..cols).step_by(8) {
            let p = x.as_ptr().add(r0 * d_in + i0);
            let r: [__m256; 8] = std::array::from_fn(|k| _mm256_loadu_ps(p.add(k * d_in)));
            // t: pairs of rows interleaved; s: four rows of columns c and c + 4; o: one column.
            let t0 = _mm256_unpacklo_ps(r[0], r[1]);
            let t1 = _mm256_unpackhi_ps(r[0], r[1]);
            let t2 = _mm256_unpacklo_ps(r[2], r[3]);
            let t3 = _mm256_unpackhi_ps(r[2], r[3]);
            let t4 = _mm256_unpacklo_ps(r[4], r[5]);
            let t5 = _mm256_unpackhi_ps(r[4], r[5]);
            let t6 = _mm256_unpacklo_ps(r[6], r[7]);
            let t7 = _mm256_unpackhi_ps(r[6], r[7]);
            let s0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let s1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let s2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let s3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let s4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let s5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let s6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let s7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let o = [
                _mm256_permute2f128_ps::<0x20>(s0, s4),
                _mm256_permute2f128_ps::<0x20>(s1, s5),
                _mm256_permute2f128_ps::<0x20>(s2, s6),
                _mm256_permute2f128_ps::<0x20>(s3, s7),
                _mm256_permute2f128_ps::<0x31>(s0, s4),
                _mm256_permute2f128_ps::<0x31>(s1, s5),
                _mm256_permute2f128_ps::<0x31>(s2, s6),
                _mm256_permute2f128_ps::<0x31>(s3, s7),
            ];
            let q = xt.as_mut_ptr().add(i0 * NARROW_ROWS + r0);
            for (k, v) in o.into_iter().enumerate() {
                _mm256_storeu_ps(q.add(k * NARROW_ROWS), v);
            }
        }
    }
}

/// The backward pass of a layer with fewer than 8 outputs (a Q-network's or policy's output
/// layer), vectorised over its inputs instead of its outputs, with every number computed by the
/// same IEEE operations in the same order as [`dense_backward_params`] and the [`dot`] loop of
/// `backward_generic` (so the same bits): the transposed gradient by [`weight_grad`] with `h`
/// and `δ` swapped, and, when `prev` is given,
/// `δ_prev[r, i] = (0 + ((0 + W[i, 0] δ[r, 0]) + W[i, 1] δ[r, 1] + …)) · σ'(h[r, i])` (what
/// [`dot`] returns for fewer than 8 terms: its tail sum added to its zero partial sums) from the
/// transposed weight. Each output's loop over `j` then runs along a contiguous row of `d_in`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(super) fn narrow_backward(
    w: &[f32],
    h: &[f32],
    delta: &[f32],
    d_in: usize,
    d_out: usize,
    gw: &mut [f32],
    gb: &mut [f32],
    wt: &mut Vec<f32>,
    gwt: &mut Vec<f32>,
    prev: Option<(&mut Vec<f32>, Activation)>,
) {
    gb.fill(0.0);
    bias_grad(delta, d_out, gb);
    // gWᵀ = δᵀ h: the general loop with the roles swapped, so that it runs along d_in.
    gwt.clear();
    gwt.resize(d_out * d_in, 0.0);
    weight_grad(delta, h, d_out, d_in, gwt);
    for j in 0..d_out {
        for i in 0..d_in {
            gw[i * d_out + j] = gwt[j * d_in + i];
        }
    }
    let Some((prev, act)) = prev else { return };
    wt.clear();
    wt.resize(d_out * d_in, 0.0);
    for i in 0..d_in {
        for j in 0..d_out {
            wt[j * d_in + i] = w[i * d_out + j];
        }
    }
    prev.clear();
    prev.resize(delta.len() / d_out * d_in, 0.0);
    for ((pr, dr), hr) in prev.chunks_exact_mut(d_in).zip(delta.chunks_exact(d_out)).zip(h.chunks_exact(d_in))
    {
        for (j, &d) in dr.iter().enumerate() {
            for (p, &wv) in pr.iter_mut().zip(&wt[j * d_in..(j + 1) * d_in]) {
                *p += wv * d;
            }
        }
        for (p, &hv) in pr.iter_mut().zip(hr) {
            *p = (0.0 + *p) * act.derivative_from_output(hv);
        }
    }
}

/// `Σ_k a_k b_k` with eight independent partial sums, so that the compiler vectorises it (a single
/// running sum cannot be reordered); the partial sums are added pairwise.
#[inline(always)]
pub(super) fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    let mut acc = [0.0f32; 8];
    for (x, y) in ca.zip(cb) {
        for j in 0..8 {
            acc[j] += x[j] * y[j];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// `y ← y + α x` (contiguous: vectorises).
#[inline(always)]
pub(crate) fn axpy(alpha: f32, x: &[f32], y: &mut [f32]) {
    for (yi, &xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `c = a · b` for row-major `n × n` matrices through the same `gemm` call as the host passes
/// (one thread): the "matmul rate" that benchmarks compare a training step with. Panics if a
/// buffer is shorter than `n × n`.
pub fn square_product(n: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    matmul(n, n, n, c, false, a, false, b, false);
}

/// `C (m×n) = C + A·B` (`accumulate`) or `A·B` on row-major buffers through the `gemm` crate,
/// one thread (the same bits every run). `a_t`/`b_t` read `A`/`B` transposed from row-major storage of `Aᵀ`/`Bᵀ`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    m: usize,
    n: usize,
    k: usize,
    c: &mut [f32],
    accumulate: bool,
    a: &[f32],
    a_t: bool,
    b: &[f32],
    b_t: bool,
) {
    // Checked in every build (not a debug assertion): the unsafe call below trusts these bounds.
    // The products cannot overflow unnoticed: checked_mul, then the comparison.
    let fits = |len: usize, r: usize, c: usize| r.checked_mul(c).is_some_and(|rc| len >= rc);
    assert!(
        fits(c.len(), m, n) && fits(a.len(), m, k) && fits(b.len(), k, n),
        "matmul: buffers too short for {m}x{k} times {k}x{n} (c {}, a {}, b {})",
        c.len(),
        a.len(),
        b.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return;
    }
    // Element (i, j) of A sits at i·rs + j·cs.
    let (a_rs, a_cs) = if a_t { (1, m as isize) } else { (k as isize, 1) };
    let (b_rs, b_cs) = if b_t { (1, k as isize) } else { (n as isize, 1) };
    // SAFETY: the slices hold at least m×n, m×k and k×n elements (asserted above, in every build),
    // and the strides address exactly those row-major layouts.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    }
}

/// Whether a dense layer's batched products go through [`matmul`] (`gemm`, cache-blocked and
/// register-tiled) rather than the four-row loops: from 16 rows and 4,096 weights (a 64×64 layer)
/// up, where blocking pays; the small policy networks (32 wide) keep the loops.
#[inline(always)]
pub(super) fn use_gemm(l: &Layer, n: usize) -> bool {
    n >= 16 && l.d_in * l.d_out >= 4096
}

impl MlpLayout {
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn forward_one_avx2(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        self.forward_one_generic(params, x, out)
    }

    #[inline(always)]
    pub(super) fn forward_one_generic(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        // h_j = b_j + Σ_i x_i W_ij (i outer, j inner: contiguous, vectorises). The first layer
        // reads `x` where it lies (a CNN's flattened features are thousands wide), the others
        // the hidden activations on the stack.
        let mut cur: SmallVec<[f32; 512]> = SmallVec::new();
        let mut next: SmallVec<[f32; 512]> = SmallVec::new();
        let last = self.layers.len() - 1;
        for (k, l) in self.layers.iter().enumerate() {
            next.clear();
            next.extend_from_slice(&params[l.b..l.b + l.d_out]);
            let input: &[f32] = if k == 0 { x } else { &cur };
            for (i, &xi) in input.iter().enumerate() {
                if xi == 0.0 {
                    continue;
                }
                axpy(xi, &params[l.w + i * l.d_out..l.w + (i + 1) * l.d_out], &mut next);
            }
            if k < last {
                next.iter_mut().for_each(|h| *h = self.spec.activation.host(*h));
            }
            std::mem::swap(&mut cur, &mut next);
        }
        out.copy_from_slice(&cur);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn forward_batch_avx2(&self, params: &[f32], x: &[f32], n: usize, work: &mut MlpWork) {
        self.forward_batch_generic(params, x, n, work)
    }

    #[inline(always)]
    pub(super) fn forward_batch_generic(&self, params: &[f32], x: &[f32], n: usize, work: &mut MlpWork) {
        let n_layers = self.layers.len();
        work.acts.resize_with(n_layers + 1, Vec::new);
        work.acts[0].clear();
        work.acts[0].extend_from_slice(x);
        for (k, l) in self.layers.iter().enumerate() {
            let (lo, hi) = work.acts.split_at_mut(k + 1);
            let (h, y) = (&lo[k], &mut hi[0]);
            y.resize(n * l.d_out, 0.0);
            if use_gemm(l, n) {
                for row in y.chunks_exact_mut(l.d_out) {
                    row.copy_from_slice(&params[l.b..l.b + l.d_out]);
                }
                matmul(n, l.d_out, l.d_in, y, true, h, false, &params[l.w..l.b], false);
            } else if l.d_out < 8 {
                narrow_forward(
                    &params[l.w..l.b],
                    &params[l.b..l.b + l.d_out],
                    h,
                    l.d_in,
                    l.d_out,
                    y,
                    &mut work.xt,
                );
            } else {
                dense_forward(&params[l.w..l.b], &params[l.b..l.b + l.d_out], h, l.d_in, l.d_out, y);
            }
            if k + 1 < n_layers {
                let act = self.spec.activation;
                y.iter_mut().for_each(|v| *v = act.host(*v));
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn backward_avx2(
        &self,
        params: &[f32],
        n: usize,
        grad: &mut [f32],
        work: &mut MlpWork,
    ) {
        self.backward_generic(params, n, grad, work)
    }

    /// `∂L/∂Wₗ = hₗ₋₁ᵀ δₗ`, `∂L/∂bₗ = Σ_rows δₗ`, `δₗ₋₁ = (δₗ Wₗᵀ) ⊙ σ'(hₗ₋₁)`, from `work.delta`
    /// (`δ_L = ∂L/∂y`) and the activations of the forward pass.
    #[inline(always)]
    pub(super) fn backward_generic(&self, params: &[f32], n: usize, grad: &mut [f32], work: &mut MlpWork) {
        // Every layer writes all of its slice of `grad` (the layers tile it): the products
        // overwrite gW, the loops below accumulate into slices they zero first.
        let act = self.spec.activation;
        for (k, l) in self.layers.iter().enumerate().rev() {
            let h = &work.acts[k];
            let delta = &work.delta;
            let (gw, gb) = grad[l.w..l.b + l.d_out].split_at_mut(l.d_in * l.d_out);
            if use_gemm(l, n) {
                // gW = hᵀ δ, gb = Σ_rows δ, δ_prev = (δ Wᵀ) ⊙ σ'(h), as below with blocked products.
                matmul(l.d_in, l.d_out, n, gw, false, h, true, delta, false);
                gb.fill(0.0);
                bias_grad(delta, l.d_out, gb);
                if k > 0 {
                    work.prev.clear();
                    work.prev.resize(n * l.d_in, 0.0);
                    matmul(n, l.d_in, l.d_out, &mut work.prev, false, delta, false, &params[l.w..l.b], true);
                    work.prev.iter_mut().zip(h).for_each(|(p, &hv)| *p *= act.derivative_from_output(hv));
                    std::mem::swap(&mut work.delta, &mut work.prev);
                }
                continue;
            }
            if l.d_out < 8 {
                narrow_backward(
                    &params[l.w..l.b],
                    h,
                    delta,
                    l.d_in,
                    l.d_out,
                    gw,
                    gb,
                    &mut work.wt,
                    &mut work.gwt,
                    (k > 0).then_some((&mut work.prev, act)),
                );
                if k > 0 {
                    std::mem::swap(&mut work.delta, &mut work.prev);
                }
                continue;
            }
            gw.fill(0.0);
            gb.fill(0.0);
            dense_backward_params(h, delta, l.d_in, l.d_out, gw, gb);
            if k > 0 {
                let w = &params[l.w..l.b];
                work.prev.clear();
                work.prev.resize(n * l.d_in, 0.0);
                for ((pr, dr), hr) in work
                    .prev
                    .chunks_exact_mut(l.d_in)
                    .zip(delta.chunks_exact(l.d_out))
                    .zip(h.chunks_exact(l.d_in))
                {
                    for (i, (p, &hv)) in pr.iter_mut().zip(hr).enumerate() {
                        *p = dot(&w[i * l.d_out..(i + 1) * l.d_out], dr) * act.derivative_from_output(hv);
                    }
                }
                std::mem::swap(&mut work.delta, &mut work.prev);
            }
        }
    }
}
