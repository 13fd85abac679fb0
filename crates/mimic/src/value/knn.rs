//! k-nearest-neighbour regression on a k-d tree, behind [`BatchRegressor`].
//!
//! [`Knn`] predicts the mean target of the `k` training rows nearest to the query in the
//! Euclidean distance of standardised inputs (each input divided by its standard deviation over
//! the fit's rows, so that position in [−1, 1] and speed in [−3, 3] weigh alike). Ties in
//! distance go to the lower row index, so a prediction is a function of the rows alone.
//!
//! [`KdTree`] (Bentley 1975) splits on the widest dimension at the median, with leaves of at
//! most 8 points; it answers the `k` nearest points and all points within a radius (the kernel
//! averager of [`crate::value::kernel`] uses that).
//!
//! **Why not a crate.** kiddo's k-d trees take the dimension as a const generic (`KdTree<A, K>`),
//! fixed at compile time, while FQI's input width is the env's; linfa-nn brings ndarray. The tree
//! here is about 120 lines over flat `f32` rows.
//!
//! **FQI.** Fitted Q-iteration refits on the same inputs every iteration with new targets; a fit
//! on the same rows as the previous one keeps the tree and only replaces the targets.

use rayon::prelude::*;

use crate::nn::NnError;
use crate::value::regressor::{check_fit_rows, BatchRegressor};
use crate::rng::Rng;

const LEAF_SIZE: usize = 8;

/// A k-d tree over `n` points of dimension `d` (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct KdTree {
    d: usize,
    /// Points in tree order, row-major.
    points: Vec<f32>,
    /// Original row of each point in tree order.
    index: Vec<u32>,
    nodes: Vec<KdNode>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct KdNode {
    start: u32,
    end: u32,
    /// Split dimension, or `u32::MAX` for a leaf.
    dim: u32,
    split: f32,
    left: u32,
    right: u32,
}

impl KdTree {
    /// Build over `n` rows of `x` (`n × d`).
    pub fn build(x: &[f32], n: usize, d: usize) -> Self {
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n / LEAF_SIZE + 1);
        let mut stack = vec![(0usize, 0usize, n)];
        nodes.push(KdNode { start: 0, end: n as u32, dim: u32::MAX, split: 0.0, left: 0, right: 0 });
        while let Some((node, s, e)) = stack.pop() {
            if e - s <= LEAF_SIZE {
                continue;
            }
            let rows = &mut order[s..e];
            let (mut best, mut width) = (0, -1.0f32);
            for f in 0..d {
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for &r in rows.iter() {
                    let v = x[r as usize * d + f];
                    lo = lo.min(v);
                    hi = hi.max(v);
                }
                if hi - lo > width {
                    (best, width) = (f, hi - lo);
                }
            }
            if !(width > 0.0) {
                continue; // all points equal: one leaf
            }
            let mid = rows.len() / 2;
            rows.select_nth_unstable_by(mid, |&a, &b| {
                x[a as usize * d + best].total_cmp(&x[b as usize * d + best]).then(a.cmp(&b))
            });
            let split = x[rows[mid] as usize * d + best];
            let (l, r) = (nodes.len(), nodes.len() + 1);
            nodes.push(KdNode {
                start: s as u32,
                end: (s + mid) as u32,
                dim: u32::MAX,
                split: 0.0,
                left: 0,
                right: 0,
            });
            nodes.push(KdNode {
                start: (s + mid) as u32,
                end: e as u32,
                dim: u32::MAX,
                split: 0.0,
                left: 0,
                right: 0,
            });
            nodes[node] = KdNode {
                start: s as u32,
                end: e as u32,
                dim: best as u32,
                split,
                left: l as u32,
                right: r as u32,
            };
            stack.push((l, s, s + mid));
            stack.push((r, s + mid, e));
        }
        let mut points = Vec::with_capacity(n * d);
        for &r in &order {
            points.extend_from_slice(&x[r as usize * d..(r as usize + 1) * d]);
        }
        Self { d, points, index: order, nodes }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    #[inline]
    fn dist2(&self, i: usize, q: &[f32]) -> f32 {
        let p = &self.points[i * self.d..(i + 1) * self.d];
        let mut s = 0.0;
        for (a, b) in p.iter().zip(q) {
            s += (a - b) * (a - b);
        }
        s
    }

    /// The `best.len()` nearest points to `q`, as `(squared distance, original row)` sorted
    /// nearest first (ties: lower row first), written into `best` (its length is `k`).
    pub fn nearest(&self, q: &[f32], best: &mut [(f32, u32)]) {
        best.fill((f32::INFINITY, u32::MAX));
        if !self.is_empty() {
            self.nearest_in(0, q, best);
        }
    }

    fn nearest_in(&self, node: usize, q: &[f32], best: &mut [(f32, u32)]) {
        let nd = self.nodes[node];
        if nd.dim == u32::MAX {
            for i in nd.start as usize..nd.end as usize {
                let cand = (self.dist2(i, q), self.index[i]);
                let k = best.len();
                if less(cand, best[k - 1]) {
                    let mut j = k - 1;
                    while j > 0 && less(cand, best[j - 1]) {
                        best[j] = best[j - 1];
                        j -= 1;
                    }
                    best[j] = cand;
                }
            }
            return;
        }
        let diff = q[nd.dim as usize] - nd.split;
        let (near, far) = if diff < 0.0 { (nd.left, nd.right) } else { (nd.right, nd.left) };
        self.nearest_in(near as usize, q, best);
        if diff * diff <= best[best.len() - 1].0 {
            self.nearest_in(far as usize, q, best);
        }
    }

    /// Call `f(squared distance, original row)` for every point within squared radius `r2` of `q`
    /// (in tree order, which is a function of the points alone).
    pub fn within(&self, q: &[f32], r2: f32, f: &mut impl FnMut(f32, u32)) {
        if !self.is_empty() {
            self.within_in(0, q, r2, f);
        }
    }

    fn within_in(&self, node: usize, q: &[f32], r2: f32, f: &mut impl FnMut(f32, u32)) {
        let nd = self.nodes[node];
        if nd.dim == u32::MAX {
            for i in nd.start as usize..nd.end as usize {
                let d2 = self.dist2(i, q);
                if d2 <= r2 {
                    f(d2, self.index[i]);
                }
            }
            return;
        }
        let diff = q[nd.dim as usize] - nd.split;
        if diff < 0.0 || diff * diff <= r2 {
            self.within_in(nd.left as usize, q, r2, f);
        }
        if diff >= 0.0 || diff * diff <= r2 {
            self.within_in(nd.right as usize, q, r2, f);
        }
    }
}

#[inline]
fn less(a: (f32, u32), b: (f32, u32)) -> bool {
    a.0 < b.0 || (a.0 == b.0 && a.1 < b.1)
}

/// Standardised points shared by [`Knn`] and the kernel averager: the raw rows (to tell a refit
/// on the same rows), the per-input scale and the tree over scaled rows.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Points {
    pub(crate) raw: Vec<f32>,
    pub(crate) n: usize,
    pub(crate) d: usize,
    pub(crate) scale: Vec<f32>,
    pub(crate) tree: KdTree,
}

impl Points {
    pub(crate) fn empty() -> Self {
        Self { raw: vec![], n: 0, d: 0, scale: vec![], tree: KdTree::build(&[], 0, 0) }
    }
    /// Rebuild unless `x` holds the same rows as last time.
    pub(crate) fn set(&mut self, x: &[f32], n: usize, d: usize) {
        if self.n == n && self.d == d && self.raw == x {
            return;
        }
        let mut scale = vec![1.0f32; d];
        for (f, s) in scale.iter_mut().enumerate() {
            let mean = (0..n).map(|i| x[i * d + f] as f64).sum::<f64>() / n as f64;
            let var = (0..n).map(|i| (x[i * d + f] as f64 - mean).powi(2)).sum::<f64>() / n as f64;
            if var > 0.0 {
                *s = (1.0 / var.sqrt()) as f32;
            }
        }
        self.set_scaled(x, n, d, scale);
    }
    /// Build with a given scale (a loaded model).
    pub(crate) fn set_scaled(&mut self, x: &[f32], n: usize, d: usize, scale: Vec<f32>) {
        let scaled: Vec<f32> =
            x.chunks_exact(d.max(1)).flat_map(|r| r.iter().zip(&scale).map(|(v, s)| v * s)).collect();
        self.tree = KdTree::build(&scaled, n, d);
        self.raw = x.to_vec();
        self.n = n;
        self.d = d;
        self.scale = scale;
    }
    #[inline]
    pub(crate) fn scaled_query(&self, x: &[f32], q: &mut [f32]) {
        for ((o, v), s) in q.iter_mut().zip(x).zip(&self.scale) {
            *o = v * s;
        }
    }
}

/// Largest supported `k`, and query width (the scratch buffers live on the stack).
pub const MAX_K: usize = 64;
const MAX_D: usize = 32;

/// k-nearest-neighbour regression (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Knn {
    k: usize,
    pub(crate) points: Points,
    pub(crate) values: Vec<f32>,
}

impl Knn {
    /// An empty regressor averaging `k` neighbours (`1 ≤ k ≤ 64`).
    pub fn new(k: usize) -> Result<Self, NnError> {
        if !(1..=MAX_K).contains(&k) {
            return Err(NnError::Config { name: "k", value: k.to_string(), why: "must be in 1..=64" });
        }
        Ok(Self { k, points: Points::empty(), values: vec![] })
    }
    /// Neighbours averaged.
    pub fn k(&self) -> usize {
        self.k
    }
    /// A fitted regressor from saved rows, scale and targets.
    pub fn from_parts(
        k: usize,
        x: &[f32],
        n: usize,
        d: usize,
        scale: Vec<f32>,
        values: Vec<f32>,
    ) -> Result<Self, NnError> {
        let mut s = Self::new(k)?;
        check_parts(x, n, d, &scale, &values)?;
        s.points.set_scaled(x, n, d, scale);
        s.values = values;
        Ok(s)
    }
    /// The fitted rows (row-major), the per-input scale and the targets.
    pub fn parts(&self) -> (&[f32], &[f32], &[f32]) {
        (&self.points.raw, &self.points.scale, &self.values)
    }
}

pub(crate) fn check_parts(
    x: &[f32],
    n: usize,
    d: usize,
    scale: &[f32],
    values: &[f32],
) -> Result<(), NnError> {
    if d == 0 || d > MAX_D {
        return Err(NnError::Config { name: "input_dim", value: d.to_string(), why: "must be in 1..=32" });
    }
    check_fit_rows(x, n, d, values)?;
    crate::nn::check_len("scale", scale.len(), d)?;
    if let Some(s) = scale.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(NnError::Config {
            name: "scale",
            value: s.to_string(),
            why: "must be positive and finite",
        });
    }
    Ok(())
}

impl BatchRegressor for Knn {
    fn input_dim(&self) -> usize {
        self.points.d
    }
    fn fit_rows(&mut self, x: &[f32], n: usize, y: &[f32], _rng: &mut Rng) -> Result<(), NnError> {
        let d = if n == 0 { 0 } else { x.len() / n };
        if d > MAX_D {
            return Err(NnError::Config {
                name: "input_dim",
                value: d.to_string(),
                why: "must be at most 32",
            });
        }
        check_fit_rows(x, n, d.max(1), y)?;
        self.points.set(x, n, d);
        self.values.clear();
        self.values.extend_from_slice(y);
        Ok(())
    }
    fn predict_one(&self, x: &[f32]) -> f32 {
        if self.values.is_empty() {
            return 0.0;
        }
        // A query with a NaN or infinite coordinate has no nearest neighbours: its value is NaN
        // (issue 28 item 8: it used to index `u32::MAX` and panic), as a network's would be.
        if x.iter().any(|v| !v.is_finite()) {
            return f32::NAN;
        }
        let mut q = [0.0f32; MAX_D];
        let q = &mut q[..self.points.d];
        self.points.scaled_query(x, q);
        let mut best = [(f32::INFINITY, u32::MAX); MAX_K];
        let k = self.k.min(self.values.len());
        let best = &mut best[..k];
        self.points.tree.nearest(q, best);
        // A distance that overflows f32 (points about 1e19 apart) finds no neighbour either.
        if best.iter().any(|&(_, i)| i == u32::MAX) {
            return f32::NAN;
        }
        best.iter().map(|&(_, i)| self.values[i as usize]).sum::<f32>() / k as f32
    }
    fn predict_rows(&self, x: &[f32], n: usize, out: &mut [f32]) -> Result<(), NnError> {
        par_predict(self, x, n, out)
    }
}

/// Rows predicted in parallel chunks (each row on its own, so the result is thread-independent).
pub(crate) fn par_predict<R: BatchRegressor + Sync>(
    r: &R,
    x: &[f32],
    n: usize,
    out: &mut [f32],
) -> Result<(), NnError> {
    let d = r.input_dim().max(1);
    crate::nn::check_len("input rows", x.len(), n * r.input_dim())?;
    crate::nn::check_len("predictions", out.len(), n)?;
    const CHUNK: usize = 256;
    out.par_chunks_mut(CHUNK).zip(x.par_chunks(CHUNK * d)).for_each(|(o, xs)| {
        for (oi, row) in o.iter_mut().zip(xs.chunks_exact(d)) {
            *oi = r.predict_one(row);
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn kd_tree_matches_brute_force() {
        let mut rng = crate::rng::split(5, "pts");
        let (n, d) = (2000, 3);
        let x: Vec<f32> = (0..n * d).map(|_| rng.random::<f32>()).collect();
        let t = KdTree::build(&x, n, d);
        for _ in 0..50 {
            let q: Vec<f32> = (0..d).map(|_| rng.random::<f32>()).collect();
            let mut all: Vec<(f32, u32)> = (0..n)
                .map(|i| ((0..d).map(|f| (x[i * d + f] - q[f]).powi(2)).sum::<f32>(), i as u32))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let mut best = vec![(0.0, 0); 7];
            t.nearest(&q, &mut best);
            assert_eq!(
                best.iter().map(|b| b.1).collect::<Vec<_>>(),
                all[..7].iter().map(|b| b.1).collect::<Vec<_>>()
            );
            let r2 = all[40].0;
            let mut got = Vec::new();
            t.within(&q, r2, &mut |_, i| got.push(i));
            got.sort();
            let mut want: Vec<u32> = all.iter().filter(|a| a.0 <= r2).map(|a| a.1).collect();
            want.sort();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn knn_averages_the_k_nearest_targets() {
        // Points 0, 1, 2, 10 on a line with targets 0, 10, 20, 100.
        let mut k = Knn::new(2).unwrap();
        k.fit_rows(&[0.0, 1.0, 2.0, 10.0], 4, &[0.0, 10.0, 20.0, 100.0], &mut crate::rng::split(0, "t"))
            .unwrap();
        assert_eq!(k.predict_one(&[0.1]), 5.0);
        assert_eq!(k.predict_one(&[9.0]), 60.0);
        // A refit on the same rows keeps the tree and takes the new targets.
        k.fit_rows(&[0.0, 1.0, 2.0, 10.0], 4, &[1.0, 1.0, 3.0, 3.0], &mut crate::rng::split(0, "t")).unwrap();
        assert_eq!(k.predict_one(&[9.0]), 3.0);
        assert_eq!(k.predict_one(&[2.1]), 2.0);
        assert!(Knn::new(0).is_err() && Knn::new(65).is_err());
        let mut out = vec![0.0; 2];
        k.predict_rows(&[0.0, 10.0], 2, &mut out).unwrap();
        assert_eq!(out, vec![1.0, 3.0]);
    }
}
