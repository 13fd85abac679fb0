//! The one-image pass of a CNN ([`CnnLayout::forward_one`]: what acting costs): a direct
//! convolution over the NHWC map with blocks of output channels held in registers, on weights
//! reordered once per parameter change (not per act), AVX2 where the CPU has it (chosen at run
//! time through the sealed [`Lanes`] tokens), then the head's one-row loop; thread-local buffers,
//! no allocation once warm.

use super::*;

#[cfg(test)]
thread_local! {
    /// Two ping-pong feature maps for the direct reference forward.
    static WORK: RefCell<(Vec<f32>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

thread_local! {
    pub(super) static ONE_WORK: RefCell<OneWork> = RefCell::new(OneWork::default());
}

/// Buffers of the one-image pass ([`CnnLayout::forward_one`]): two feature maps and the
/// reordered convolution weights.
#[derive(Debug, Default)]
pub(super) struct OneWork {
    a: Vec<f32>,
    b: Vec<f32>,
    packed: Packed,
}

/// Each convolution layer's weight reordered for [`conv_one`] (`wp[(u, v, ci), co]`, rows
/// zero-padded to a multiple of [`CONV_BLOCK`]), with the geometry and the exact parameter bits
/// they were made from. Acting compares the network's convolution parameters with `src` (a
/// memory compare: 5 KB for the small camera CNN, 19 KB for the default) and reorders only when
/// they differ, i.e. once after each update, not on every act; any change of the parameters,
/// by any path, is seen.
#[derive(Debug, Default)]
pub(super) struct Packed {
    geometry: Vec<ConvGeom>,
    src: Vec<u32>,
    pub(super) wps: Vec<Vec<f32>>,
}

impl Packed {
    pub(super) fn refresh(&mut self, convs: &[ConvGeom], conv_params: &[f32]) {
        let bits = f32_bits(conv_params);
        if self.geometry == convs && self.src == bits {
            return;
        }
        self.geometry.clear();
        self.geometry.extend_from_slice(convs);
        self.src.clear();
        self.src.extend_from_slice(bits);
        self.wps.resize_with(convs.len(), Vec::new);
        for (g, wp) in convs.iter().zip(&mut self.wps) {
            pack_conv(g, conv_params, wp);
        }
    }
}

/// The bit patterns of `x` (`f32` and `u32` have one size and alignment), so that a compare
/// tells `-0.0` from `0.0` and sees a NaN's bits.
pub(super) fn f32_bits(x: &[f32]) -> &[u32] {
    // SAFETY: f32 and u32 have the same size and alignment and every bit pattern is a valid
    // u32; the slice borrows `x` for its lifetime.
    unsafe { std::slice::from_raw_parts(x.as_ptr().cast::<u32>(), x.len()) }
}

/// Layer `g`'s weight `W[co, ci, u, v]` (in `params`, the network's convolution parameters)
/// as `wp[(u, v, ci), co]`, each row zero-padded to a multiple of [`CONV_BLOCK`].
pub(super) fn pack_conv(g: &ConvGeom, params: &[f32], wp: &mut Vec<f32>) {
    let (k, ci_n, co_n) = (g.k, g.c_in, g.c_out);
    let kk = k * k * ci_n;
    let cp = co_n.div_ceil(CONV_BLOCK) * CONV_BLOCK;
    wp.clear();
    wp.resize(kk * cp, 0.0);
    // Write the reordered rows in order (row (u, v, ci) gathers W[·, ci, u, v]).
    let wsrc = &params[g.w..g.w + g.n_weights()];
    for (r, row) in wp.chunks_exact_mut(cp).enumerate() {
        let (t, ci) = (r / ci_n, r % ci_n);
        let src = &wsrc[ci * k * k + t..];
        for (co, d) in row[..co_n].iter_mut().enumerate() {
            *d = src[co * kk];
        }
    }
}

/// One convolution layer on one image, by direct loops: `input` (NHWC without the batch axis,
/// `h_in × w_in × c_in`) to `out` (`h_out × w_out × c_out`): convolution, ReLU, max-pool.
/// `wp` is the layer's weight as [`pack_conv`] reorders it, so that each input value multiplies
/// a contiguous row of output channels. Output channels go in blocks of [`CONV_BLOCK`] held in local arrays (registers),
/// two output pixels at a time so that each weight row loaded serves both; each output is
/// `b[co] + Σ_{(u, v, ci) in order} x · W` with separate multiplies and adds (no FMA), so the
/// AVX2 and baseline builds give the same bits. Zero padding: taps outside the image are
/// skipped.
#[inline(always)]
pub(super) fn conv_one<L: Lanes>(
    lanes: L,
    g: &ConvGeom,
    params: &[f32],
    wp: &[f32],
    input: &[f32],
    out: &mut Vec<f32>,
) {
    let (k, ci_n, co_n) = (g.k, g.c_in, g.c_out);
    let cp = co_n.div_ceil(CONV_BLOCK) * CONV_BLOCK;
    let mut bias = [0.0f32; CONV_BLOCK];
    let (hc, wc) = (g.h_conv, g.w_conv);
    let row_len = k * ci_n;
    // The convolution (post-ReLU) into `out` at full resolution; pooled in place below.
    out.clear();
    out.resize(hc * wc * co_n, 0.0);
    for c0 in (0..co_n).step_by(CONV_BLOCK) {
        let nb = CONV_BLOCK.min(co_n - c0);
        bias[..nb].copy_from_slice(&params[g.b + c0..g.b + c0 + nb]);
        for y in 0..hc {
            for x in (0..wc).step_by(2) {
                let two = x + 1 < wc;
                let (mut acc0, mut acc1) = (bias, bias);
                for u in 0..k {
                    let Some(iy) = (g.s * y + u).checked_sub(g.pad).filter(|&iy| iy < g.h_in) else {
                        continue;
                    };
                    let w = &wp[u * row_len * cp + c0..];
                    let irow = &input[iy * g.w_in * ci_n..(iy + 1) * g.w_in * ci_n];
                    // Kernel row u of output pixel x: input columns s·x − pad .. + k, each
                    // with its ci_n channels, against weight rows (u, v, ci) in the same order.
                    let span = |x: usize| -> Option<&[f32]> {
                        let x0 = (g.s * x).checked_sub(g.pad)?;
                        (x0 + k <= g.w_in).then(|| &irow[x0 * ci_n..(x0 + k) * ci_n])
                    };
                    match (span(x), if two { span(x + 1) } else { None }) {
                        (Some(a0), Some(a1)) => taps2(lanes, a0, a1, w, cp, &mut acc0, &mut acc1),
                        (Some(a0), None) if !two => taps1(lanes, a0, w, cp, &mut acc0),
                        _ => {
                            // A window over the zero padding: the taps inside the image, one by one.
                            for (xi, acc) in
                                [(x, &mut acc0), (x + 1, &mut acc1)].into_iter().take(1 + two as usize)
                            {
                                for v in 0..k {
                                    let Some(ix) =
                                        (g.s * xi + v).checked_sub(g.pad).filter(|&ix| ix < g.w_in)
                                    else {
                                        continue;
                                    };
                                    taps1(
                                        lanes,
                                        &irow[ix * ci_n..(ix + 1) * ci_n],
                                        &w[v * ci_n * cp..],
                                        cp,
                                        acc,
                                    );
                                }
                            }
                        }
                    }
                }
                let o0 = (y * wc + x) * co_n + c0;
                out[o0..o0 + nb].iter_mut().zip(&acc0).for_each(|(o, a)| *o = relu(*a));
                if two {
                    let o1 = o0 + co_n;
                    out[o1..o1 + nb].iter_mut().zip(&acc1).for_each(|(o, a)| *o = relu(*a));
                }
            }
        }
    }
    if g.pool > 1 {
        // In place: output pixel (y, x) is written at or before the first input of its window.
        let p = g.pool;
        for y in 0..g.h_out {
            for x in 0..g.w_out {
                for co in 0..co_n {
                    let mut m = f32::NEG_INFINITY;
                    for u in 0..p {
                        for v in 0..p {
                            m = m.max(out[((y * p + u) * wc + x * p + v) * co_n + co]);
                        }
                    }
                    out[(y * g.w_out + x) * co_n + co] = m;
                }
            }
        }
        out.truncate(g.h_out * g.w_out * co_n);
    }
}

/// `acc0 += Σ_i a0[i] · w[i]` and `acc1 += Σ_i a1[i] · w[i]` in order of `i`, `w[i]` the
/// block's weight row `i` (rows `stride` apart): a multiply then an add per lane, as AVX2
/// intrinsics for an [`Avx2`] (the caller has AVX2 enabled) and plain loops otherwise, the same
/// IEEE operations either way.
#[inline(always)]
pub(super) fn taps2<L: Lanes>(
    _lanes: L,
    a0: &[f32],
    a1: &[f32],
    w: &[f32],
    stride: usize,
    acc0: &mut [f32; CONV_BLOCK],
    acc1: &mut [f32; CONV_BLOCK],
) {
    assert!(a1.len() == a0.len() && w.len() >= (a0.len().max(1) - 1) * stride + CONV_BLOCK);
    #[cfg(target_arch = "x86_64")]
    if L::AVX2 {
        use std::arch::x86_64::*;
        // SAFETY: `L::AVX2` holds only for `Avx2`, a value of which exists only on a CPU with
        // AVX2 (`Avx2::detect`; `Lanes` is sealed in this module); every load is inside `w`
        // (asserted above) and the stores are into the arrays.
        unsafe {
            let (mut p0, mut p1) = (_mm256_loadu_ps(acc0.as_ptr()), _mm256_loadu_ps(acc0.as_ptr().add(8)));
            let (mut q0, mut q1) = (_mm256_loadu_ps(acc1.as_ptr()), _mm256_loadu_ps(acc1.as_ptr().add(8)));
            let wptr = w.as_ptr();
            for (i, (&x0, &x1)) in a0.iter().zip(a1).enumerate() {
                let r = wptr.add(i * stride);
                let (w0, w1) = (_mm256_loadu_ps(r), _mm256_loadu_ps(r.add(8)));
                let (b0, b1) = (_mm256_set1_ps(x0), _mm256_set1_ps(x1));
                p0 = _mm256_add_ps(p0, _mm256_mul_ps(b0, w0));
                p1 = _mm256_add_ps(p1, _mm256_mul_ps(b0, w1));
                q0 = _mm256_add_ps(q0, _mm256_mul_ps(b1, w0));
                q1 = _mm256_add_ps(q1, _mm256_mul_ps(b1, w1));
            }
            _mm256_storeu_ps(acc0.as_mut_ptr(), p0);
            _mm256_storeu_ps(acc0.as_mut_ptr().add(8), p1);
            _mm256_storeu_ps(acc1.as_mut_ptr(), q0);
            _mm256_storeu_ps(acc1.as_mut_ptr().add(8), q1);
        }
        return;
    }
    for (i, (&x0, &x1)) in a0.iter().zip(a1).enumerate() {
        let row: &[f32; CONV_BLOCK] = w[i * stride..i * stride + CONV_BLOCK].try_into().expect("a block");
        for j in 0..CONV_BLOCK {
            acc0[j] += x0 * row[j];
            acc1[j] += x1 * row[j];
        }
    }
}

/// [`taps2`] for one pixel.
#[inline(always)]
pub(super) fn taps1<L: Lanes>(_lanes: L, a: &[f32], w: &[f32], stride: usize, acc: &mut [f32; CONV_BLOCK]) {
    assert!(w.len() >= (a.len().max(1) - 1) * stride + CONV_BLOCK);
    #[cfg(target_arch = "x86_64")]
    if L::AVX2 {
        use std::arch::x86_64::*;
        // SAFETY: as in `taps2`.
        unsafe {
            let (mut p0, mut p1) = (_mm256_loadu_ps(acc.as_ptr()), _mm256_loadu_ps(acc.as_ptr().add(8)));
            let wptr = w.as_ptr();
            for (i, &x) in a.iter().enumerate() {
                let r = wptr.add(i * stride);
                let b = _mm256_set1_ps(x);
                p0 = _mm256_add_ps(p0, _mm256_mul_ps(b, _mm256_loadu_ps(r)));
                p1 = _mm256_add_ps(p1, _mm256_mul_ps(b, _mm256_loadu_ps(r.add(8))));
            }
            _mm256_storeu_ps(acc.as_mut_ptr(), p0);
            _mm256_storeu_ps(acc.as_mut_ptr().add(8), p1);
        }
        return;
    }
    for (i, &x) in a.iter().enumerate() {
        let row: &[f32; CONV_BLOCK] = w[i * stride..i * stride + CONV_BLOCK].try_into().expect("a block");
        for j in 0..CONV_BLOCK {
            acc[j] += x * row[j];
        }
    }
}

/// Proof that the CPU runs AVX2: only [`Avx2::detect`] makes one, after asking the CPU.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2 {
    _checked: (),
}

impl Avx2 {
    /// `Some` where the CPU has AVX2.
    #[inline]
    pub(crate) fn detect() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some(Self { _checked: () });
        }
        None
    }
}

/// The baseline x86-64 (or any CPU): plain loops.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Baseline;

mod sealed {
    pub trait Sealed {}
    impl Sealed for super::Avx2 {}
    impl Sealed for super::Baseline {}
}

/// Which kernels a pass may use: [`Baseline`] or [`Avx2`] (sealed: no other type can claim AVX2).
pub(crate) trait Lanes: Copy + sealed::Sealed {
    /// Whether the kernels use AVX2 intrinsics.
    const AVX2: bool;
}

impl Lanes for Avx2 {
    const AVX2: bool = true;
}

impl Lanes for Baseline {
    const AVX2: bool = false;
}

/// Output channels per register block of [`conv_one`] (two 8-wide AVX2 registers a pixel, four
/// for the pair).
pub(super) const CONV_BLOCK: usize = 16;

impl CnnLayout {
    /// Outputs for one input row (`[image | vector]`), on the host: each convolution by direct
    /// loops over the NHWC map (`conv_one`: no im2col, no matrix-product call, blocks of
    /// output channels held in registers), then the head by [`MlpLayout::forward_one`] (which
    /// reads the joined features where they lie). Thread-local buffers: no allocation once warm.
    /// The batched pass on one row (im2col and `gemm`, as training runs it) took 51.4 µs for
    /// the 32×32 camera CNN where this one takes the figure in docs/racing.md; the two agree to
    /// rounding (`tests::one_image_pass_matches_the_batched_pass`), not to the bit: the sums run
    /// in another order.
    pub fn forward_one(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        ONE_WORK.with(|w| {
            let mut w = w.borrow_mut();
            let OneWork { a, b, packed } = &mut *w;
            self.features_one(params, x, a, b, packed);
            self.mlp.forward_one(&params[self.n_conv..], a, out);
        });
    }

    /// The joined features of one input row into `a` (the flattened last map in CHW order, then
    /// the vector), through [`conv_one`] for each layer; `b` is a work buffer, `packed` the
    /// reordered weights (rebuilt here when `params` differ from the ones they were made from).
    pub(super) fn features_one(
        &self,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = Avx2::detect() {
            // SAFETY: the CPU supports AVX2 (an `Avx2` exists only where it does).
            unsafe { self.features_one_avx2(avx2, params, x, a, b, packed) };
            return;
        }
        self.features_one_generic(Baseline, params, x, a, b, packed)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn features_one_avx2(
        &self,
        avx2: Avx2,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        self.features_one_generic(avx2, params, x, a, b, packed)
    }

    /// `lanes`: [`Baseline`], or an [`Avx2`] (proof that the CPU has AVX2; the kernels then use
    /// its intrinsics, the same multiplies and adds lane by lane as the baseline loops).
    #[inline(always)]
    pub(super) fn features_one_generic<L: Lanes>(
        &self,
        lanes: L,
        params: &[f32],
        x: &[f32],
        a: &mut Vec<f32>,
        b: &mut Vec<f32>,
        packed: &mut Packed,
    ) {
        let [c, h, wd] = self.spec.image;
        let n_img = c * h * wd;
        packed.refresh(&self.convs, &params[..self.n_conv]);
        let mut wps = packed.wps.iter();
        // CHW to HWC; a one-channel image is read where it lies.
        let mut layers = self.convs.iter();
        if c == 1 {
            if let Some(g) = layers.next() {
                conv_one(lanes, g, params, wps.next().expect("a layer"), &x[..n_img], a);
            } else {
                a.clear();
                a.extend_from_slice(&x[..n_img]);
            }
        } else {
            b.clear();
            b.resize(n_img, 0.0);
            for ch in 0..c {
                for p in 0..h * wd {
                    b[p * c + ch] = x[ch * h * wd + p];
                }
            }
            match layers.next() {
                Some(g) => conv_one(lanes, g, params, wps.next().expect("a layer"), b, a),
                None => std::mem::swap(a, b),
            }
        }
        for g in layers {
            conv_one(lanes, g, params, wps.next().expect("a layer"), a, b);
            std::mem::swap(a, b);
        }
        // Flatten in CHW order (nn.Flatten on NCHW) and join the vector.
        let (ho, wo, co) = self.convs.last().map_or((h, wd, c), |g| (g.h_out, g.w_out, g.c_out));
        let plane = ho * wo;
        b.clear();
        b.resize(co * plane, 0.0);
        for p in 0..plane {
            for ch in 0..co {
                b[ch * plane + p] = a[p * co + ch];
            }
        }
        b.extend_from_slice(&x[n_img..]);
        std::mem::swap(a, b);
    }

    /// [`forward_one`](Self::forward_one) by direct convolution loops (the tests' reference).
    #[cfg(test)]
    pub(super) fn forward_one_direct(&self, params: &[f32], x: &[f32], out: &mut [f32]) {
        let n_img = self.image_len();
        WORK.with(|w| {
            let mut w = w.borrow_mut();
            let (cur, next) = &mut *w;
            cur.clear();
            cur.extend_from_slice(&x[..n_img]);
            for g in &self.convs {
                conv_layer_host(g, params, cur, next);
                std::mem::swap(cur, next);
            }
            cur.extend_from_slice(&x[n_img..]);
            self.mlp.forward_one(&params[self.n_conv..], cur, out);
        });
    }
}
