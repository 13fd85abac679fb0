//! Regression-tree ensembles for fitted Q-iteration: extremely randomized trees (Geurts, Ernst &
//! Wehenkel 2006) and random forests (Breiman 2001), behind [`BatchRegressor`].
//!
//! A [`Forest`] is `M` regression trees whose predictions are averaged. Each tree is grown from
//! its sample (the whole batch for extra-trees, a bootstrap draw for a forest) by splitting a node
//! of at least `n_min` rows and non-constant output on the best of `K` candidate tests `x_f < t`
//! over `K` attributes drawn without replacement among those not constant in the node:
//! - [`Splitter::Random`] (extra-trees): `t` uniform in `]min, max[` of the attribute in the node;
//! - [`Splitter::Best`] (CART, forests): `t` the best cut point between consecutive sorted values.
//!
//! The score is the variance reduction (maximising `S_L²/n_L + S_R²/n_R`); a leaf predicts the
//! mean of its rows. Ernst et al. (2005)'s FQI defaults, [`ForestConfig::extra_trees`], are
//! `M = 50`, `K` = the input dimension, `n_min = 2` (fully grown trees).
//!
//! **Why not a crate.** smartcore 0.7 has `ExtraTreesRegressor` and `RandomForestRegressor` with
//! a `u64` seed, but it works on its own `DenseMatrix<f64>`, predicts through its generic matrix
//! traits, and keeps trees as boxed node structs; FQI needs `f32` rows, a prediction path for one
//! row with no allocation (one greedy action per env step), batched prediction over `n × |A|`
//! rows each iteration, and trees that save as flat arrays ([`Forest::to_arrays`]). Growing a tree
//! is about 150 lines here, so mimic grows its own; the scikit-learn comparison is
//! `bench/sklearn_trees.py`.
//!
//! **Layout.** In memory all nodes of all trees are one array of packed 16-byte nodes (split
//! attribute, threshold, left child, value); an inner node's children sit at `left` and
//! `left + 1`, a leaf points at itself, and `roots[t]` is tree `t`'s root. For inputs of up to
//! 8 attributes the same nodes are also kept in 8 bytes each (threshold or leaf value, left
//! child and attribute in one word) for the AVX2 walk: half the cache a fully grown tree on
//! 50,000 rows takes (~460 KB, inside a 512 KiB L2). The saved form, [`ForestArrays`], is the
//! nodes as four flat arrays with leaves marked [`LEAF`].
//!
//! **Speed.** A tree grows on its own column-major copy of the sample that is partitioned in
//! place as nodes split, so every pass over a node's rows is a contiguous scan. Batched
//! prediction sorts the rows in Z-order (neighbours walk the same nodes), walks one tree over a
//! block of rows before the next tree (the tree stays in cache), and keeps many walks in flight
//! so their dependent loads overlap: 64 (8 × 8 vector lanes) with AVX2, chosen at run time, 16
//! without. `bench/sklearn_trees.py` compares both with scikit-learn.
//!
//! **Determinism.** Tree `t` grows from its own generator, seeded by the `t`-th draw from the
//! caller's `&mut Rng`, so a fit is a function of the data and that generator whatever the number
//! of threads (trees are grown in parallel with rayon; each row's prediction sums the trees in
//! order).

use rand::{Rng as _, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::nn::NnError;
use crate::value::regressor::{check_fit_rows, BatchRegressor};
use crate::rng::Rng;

/// `feature` of a leaf.
pub const LEAF: u32 = u32::MAX;

/// How a node's threshold is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Splitter {
    /// Uniform in `]min, max[` of the attribute in the node (extra-trees).
    Random,
    /// The best cut point (CART, random forests).
    Best,
}

/// A tree ensemble's settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForestConfig {
    /// Trees `M` (default 50, Ernst et al. 2005's FQI setting).
    pub n_trees: usize,
    /// Candidate attributes `K` per split; `null` = all inputs (default, Ernst et al. 2005's
    /// `K` = input dimension; also scikit-learn's `max_features=1.0`).
    pub max_features: Option<usize>,
    /// `n_min`: nodes with fewer rows become leaves (default 2: fully grown trees).
    pub min_samples_split: usize,
    /// Grow each tree on a bootstrap draw of the rows (default false for extra-trees, true for
    /// a forest).
    pub bootstrap: bool,
    /// Threshold choice (default `random`, extra-trees).
    pub splitter: Splitter,
}

impl Default for ForestConfig {
    fn default() -> Self {
        Self::extra_trees()
    }
}

impl ForestConfig {
    /// Extra-trees with Ernst et al. (2005)'s FQI defaults: M = 50, K = all inputs, n_min = 2.
    pub fn extra_trees() -> Self {
        Self {
            n_trees: 50,
            max_features: None,
            min_samples_split: 2,
            bootstrap: false,
            splitter: Splitter::Random,
        }
    }
    /// A random forest: bootstrap rows, best split among K = all inputs (scikit-learn's default
    /// `max_features=1.0`), M = 50, n_min = 2.
    pub fn random_forest() -> Self {
        Self {
            n_trees: 50,
            max_features: None,
            min_samples_split: 2,
            bootstrap: true,
            splitter: Splitter::Best,
        }
    }
    fn validate(&self) -> Result<(), NnError> {
        if self.n_trees == 0 {
            return Err(NnError::Config { name: "n_trees", value: "0".into(), why: "must be at least 1" });
        }
        if self.max_features == Some(0) {
            return Err(NnError::Config {
                name: "max_features",
                value: "0".into(),
                why: "must be at least 1",
            });
        }
        if self.min_samples_split < 2 {
            return Err(NnError::Config {
                name: "min_samples_split",
                value: self.min_samples_split.to_string(),
                why: "must be at least 2 (a node of one row cannot be split)",
            });
        }
        Ok(())
    }
}

/// A fitted (or empty) tree ensemble; see the module docs.
#[derive(Clone, Debug, PartialEq)]
pub struct Forest {
    cfg: ForestConfig,
    input_dim: usize,
    nodes: Vec<Node>,
    roots: Vec<u32>,
    /// The nodes again in 8 bytes each for the AVX2 walk (see [`pack`]); empty where that
    /// walk does not apply (inputs wider than [`PACKED_MAX_DIM`], or 2^28 nodes or more).
    packed: Vec<u64>,
}

/// One node of the packed in-memory layout (16 bytes, four to a cache line). A leaf points at
/// itself with an infinite threshold, so a walk step `i ← left + [x_f ≥ t]` needs no branch and
/// stays put once it reaches a leaf (inputs are finite; a NaN input compares false and goes
/// left, as it does in [`ForestArrays`]' reading).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
struct Node {
    feature: u32,
    threshold: f32,
    left: u32,
    value: f32,
}

impl Node {
    #[inline(always)]
    fn is_leaf(&self, i: u32) -> bool {
        self.left == i
    }
}

/// The flat arrays of a forest (its saved form).
#[derive(Clone, Debug, PartialEq)]
pub struct ForestArrays {
    /// Input width.
    pub input_dim: usize,
    /// Split attribute of each node, [`LEAF`] for leaves.
    pub feature: Vec<u32>,
    /// Threshold `t` of each inner node (rows with `x_f < t` go left).
    pub threshold: Vec<f32>,
    /// Index of the left child of each inner node (the right child is `left + 1`).
    pub left: Vec<u32>,
    /// Mean target of each node's rows (a leaf's prediction).
    pub value: Vec<f32>,
    /// Root node of each tree.
    pub roots: Vec<u32>,
}

/// A tree as it grows: node indices are local (root 0); a leaf has `feature == LEAF`.
struct Tree {
    feature: Vec<u32>,
    threshold: Vec<f32>,
    left: Vec<u32>,
    value: Vec<f32>,
}

impl Tree {
    fn push_leaf(&mut self) {
        self.feature.push(LEAF);
        self.threshold.push(0.0);
        self.left.push(0);
        self.value.push(0.0);
    }
}

/// Walks in flight at once in [`Forest::predict_rows`]: independent chains of loads that the
/// core overlaps (16 measured fastest of 4, 8, 16, 32 on the car-on-the-hill bench).
const LANES: usize = 16;
/// Rows per block in [`Forest::predict_rows`]: each tree is walked for the whole block before the
/// next, so one tree's nodes (≈ 1 MB for a fully grown tree on 50,000 rows) stay in cache
/// (8,192 measured faster than 2,048).
const BLOCK: usize = 8192;

impl Forest {
    /// An empty ensemble that [`BatchRegressor::fit_rows`] grows.
    pub fn new(cfg: ForestConfig) -> Self {
        Self { cfg, input_dim: 0, nodes: vec![], roots: vec![], packed: vec![] }
    }
    /// The settings.
    pub fn config(&self) -> &ForestConfig {
        &self.cfg
    }
    /// Trees grown.
    pub fn n_trees(&self) -> usize {
        self.roots.len()
    }
    /// Nodes over all trees.
    pub fn n_nodes(&self) -> usize {
        self.nodes.len()
    }
    /// The flat arrays (see [`ForestArrays`]).
    pub fn to_arrays(&self) -> ForestArrays {
        let mut a = ForestArrays {
            input_dim: self.input_dim,
            feature: Vec::with_capacity(self.nodes.len()),
            threshold: Vec::with_capacity(self.nodes.len()),
            left: Vec::with_capacity(self.nodes.len()),
            value: Vec::with_capacity(self.nodes.len()),
            roots: self.roots.clone(),
        };
        for (i, nd) in self.nodes.iter().enumerate() {
            let leaf = nd.is_leaf(i as u32);
            a.feature.push(if leaf { LEAF } else { nd.feature });
            a.threshold.push(if leaf { 0.0 } else { nd.threshold });
            a.left.push(if leaf { 0 } else { nd.left });
            a.value.push(nd.value);
        }
        a
    }
    /// A forest from saved arrays, checked: equal lengths, children and roots in range, split
    /// attributes below `input_dim`, every value finite, and every walk ends in a leaf (children
    /// come after their parent).
    pub fn from_arrays(cfg: ForestConfig, a: ForestArrays) -> Result<Self, String> {
        let n = a.feature.len();
        if a.threshold.len() != n || a.left.len() != n || a.value.len() != n {
            return Err(format!(
                "node arrays differ in length: feature {}, threshold {}, left {}, value {}",
                n,
                a.threshold.len(),
                a.left.len(),
                a.value.len()
            ));
        }
        if a.roots.is_empty() {
            return Err("no trees".into());
        }
        if n > u32::MAX as usize - 1 {
            return Err(format!("{n} nodes: at most 2^32 − 1"));
        }
        for (t, &r) in a.roots.iter().enumerate() {
            if r as usize >= n {
                return Err(format!("root of tree {t} is node {r}, but there are {n} nodes"));
            }
        }
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            if !a.value[i].is_finite() {
                return Err(format!("node {i} has a non-finite value {}", a.value[i]));
            }
            if a.feature[i] == LEAF {
                nodes.push(leaf_node(i as u32, a.value[i]));
                continue;
            }
            if a.feature[i] as usize >= a.input_dim {
                return Err(format!("node {i} splits on input {} of {}", a.feature[i], a.input_dim));
            }
            if a.threshold[i].is_nan() {
                return Err(format!("node {i} has a NaN threshold"));
            }
            let l = a.left[i] as usize;
            if l <= i || l + 1 >= n {
                return Err(format!(
                    "node {i} has children {l} and {} (must come after it, below {n})",
                    l + 1
                ));
            }
            nodes.push(Node {
                feature: a.feature[i],
                threshold: a.threshold[i],
                left: a.left[i],
                value: a.value[i],
            });
        }
        let packed = pack(&nodes, a.input_dim);
        Ok(Self { cfg, input_dim: a.input_dim, nodes, roots: a.roots, packed })
    }

    #[inline]
    fn walk(&self, root: u32, x: &[f32]) -> f32 {
        let mut i = root;
        loop {
            let nd = &self.nodes[i as usize];
            if nd.is_leaf(i) {
                return nd.value;
            }
            i = nd.left + u32::from(x[nd.feature as usize] >= nd.threshold);
        }
    }

    /// Adds every tree's prediction for each row of `xs` (`d` wide) to `acc`, tree by tree (so
    /// each row's sum is in tree order): with AVX2 where the CPU has it and the nodes are packed
    /// ([`Forest::add_tree_avx2`], on a column-major copy of the rows made once for all trees),
    /// else [`Forest::add_tree_lanes`]. Both add each row's leaf value, so the results are the
    /// same bits.
    fn add_trees(&self, xs: &[f32], d: usize, acc: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if !self.packed.is_empty() && acc.len() >= 8 && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above) and the nodes are packed, so
            // d ≤ PACKED_MAX_DIM = 8.
            unsafe { self.add_trees_avx2(xs, d, acc) };
            return;
        }
        for &r in &self.roots {
            self.add_tree_lanes(r, xs, d, acc);
        }
    }

    /// [`Forest::add_trees`] with AVX2: the rows' inputs column by column, then each tree.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_trees_avx2(&self, xs: &[f32], d: usize, acc: &mut [f32]) {
        let cols = columns(xs, d);
        for &r in &self.roots {
            self.add_tree_avx2_dim(d, r, xs, &cols, acc);
        }
    }

    /// [`Forest::add_tree_avx2`] for the input width `d` (one copy per width, 1 to 8).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_tree_avx2_dim(&self, d: usize, root: u32, xs: &[f32], cols: &[f32], acc: &mut [f32]) {
        match d {
            1 => self.add_tree_avx2::<1>(root, xs, cols, acc),
            2 => self.add_tree_avx2::<2>(root, xs, cols, acc),
            3 => self.add_tree_avx2::<3>(root, xs, cols, acc),
            4 => self.add_tree_avx2::<4>(root, xs, cols, acc),
            5 => self.add_tree_avx2::<5>(root, xs, cols, acc),
            6 => self.add_tree_avx2::<6>(root, xs, cols, acc),
            7 => self.add_tree_avx2::<7>(root, xs, cols, acc),
            _ => self.add_tree_avx2::<8>(root, xs, cols, acc),
        }
    }

    /// One tree of [`Forest::add_trees`] without SIMD. [`LANES`] walks are in flight at once; a lane that
    /// reaches its leaf adds its value and starts the next row at once, so no lane waits for a
    /// deeper one. (`walk` from an inner node finishes a walk begun here: a walk's result does
    /// not depend on where it is resumed.)
    fn add_tree_lanes(&self, root: u32, xs: &[f32], d: usize, acc: &mut [f32]) {
        let nodes = &self.nodes[..];
        let n = acc.len();
        if n < LANES {
            for (a, x) in acc.iter_mut().zip(xs.chunks_exact(d)) {
                *a += self.walk(root, x);
            }
            return;
        }
        let mut row: [usize; LANES] = std::array::from_fn(|l| l);
        let mut cur = [root; LANES];
        let mut next_row = LANES;
        // Every lane is live until the rows run out, so the hot loop checks no lane state.
        let done = 'walk: loop {
            for l in 0..LANES {
                let nd = nodes[cur[l] as usize];
                // A leaf is its own left child. (Testing `nx == cur` after the step instead
                // walked off a leaf on an input of +∞, which is ≥ the leaf's +∞ threshold: wrong
                // values, or an index past the last node.)
                if nd.is_leaf(cur[l]) {
                    acc[row[l]] += nd.value;
                    if next_row == n {
                        break 'walk l;
                    }
                    row[l] = next_row;
                    next_row += 1;
                    cur[l] = root;
                } else {
                    cur[l] = nd.left + u32::from(xs[row[l] * d + nd.feature as usize] >= nd.threshold);
                }
            }
        };
        // The other lanes finish their rows from where they stand.
        for l in (0..LANES).filter(|&l| l != done) {
            let r = row[l];
            acc[r] += self.walk(cur[l], &xs[r * d..(r + 1) * d]);
        }
    }

    /// One tree of [`Forest::add_trees`] with AVX2 on the packed nodes. Rows go in groups of 8, one per
    /// vector lane, and `G` groups (slots) are in flight so that their loads overlap. Each step
    /// loads every lane's current node (8 bytes: threshold, left child, split attribute), picks
    /// each lane's `x_f` by blends and moves the lane to `left + [x_f ≥ t]`. A packed leaf
    /// links to itself under an attribute no input has, so `x_f` is NaN there, the comparison
    /// false whatever the input (+∞ and NaN included) and the lane stays put; its threshold slot
    /// holds the leaf's value. A slot none of whose lanes moved over a round of steps is at its
    /// 8 leaves: it adds the values it read last and takes the next 8 rows, so no slot waits for
    /// another. Each row gets its leaf's value added, the same float addition in the same tree
    /// order as [`Forest::walk`], so the same bits. The input width is a constant (`D`, one
    /// copy per width up to 8) so that the blends unroll, and the inputs come column-major
    /// (`cols`, made once for all trees) so a slot loads them without a gather.
    ///
    /// Measured on the car-on-the-hill bench (max_a Q over 50 trees, one thread of the AMD
    /// EPYC): 0.205 s with [`Forest::add_tree_lanes`]; 0.166 s with the 8-byte nodes, AVX2
    /// gathers and 2 slots; 0.131 s with the leaf's value in its node; 0.115 s building each
    /// vector from 8 scalar loads instead of the gather instructions; 0.099 s with no
    /// lane-crossing shuffle; 0.078 s with `D` a constant; 0.071 s with the column-major
    /// inputs. 8 slots of 2 steps were as fast as 6 of 3 and faster than 3 or 4 slots.
    ///
    /// Safety: the CPU has AVX2, the nodes are packed (so `D` ≤ 8), `xs` holds `acc.len()`
    /// rows of `D` inputs and `cols` the same column by column. Node indices are read
    /// unchecked: they start at a root and follow `left`, which [`Forest::from_arrays`] and
    /// the fit keep in range.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_tree_avx2<const D: usize>(&self, root: u32, xs: &[f32], cols: &[f32], acc: &mut [f32]) {
        use std::arch::x86_64::*;
        const G: usize = 8;
        let n = acc.len();
        debug_assert_eq!(cols.len(), n * D);
        let packed = self.packed.as_ptr() as *const i64;
        let mask = _mm256_set1_epi32(PACKED_LEFT_MASK as i32);
        let nan = _mm256_set1_ps(f32::NAN);
        let full = n / 8 * 8;
        // Slot g walks rows start[g] .. start[g] + 8; a slot whose lanes have all reached their
        // leaves adds their values and takes the next 8 rows, so no slot waits for another.
        let mut xcol = [[_mm256_setzero_ps(); D]; G];
        let mut cur = [_mm256_set1_epi32(root as i32); G];
        let mut start = [usize::MAX; G];
        let mut next_row = 0;
        // A slot's 8 rows' inputs, from the column-major copy.
        let load = |r0: usize, col: &mut [__m256; D]| {
            for (f, c) in col.iter_mut().enumerate() {
                *c = _mm256_loadu_ps(cols.as_ptr().add(f * n + r0));
            }
        };
        for g in 0..G {
            if next_row < full {
                load(next_row, &mut xcol[g]);
                start[g] = next_row;
                next_row += 8;
            }
        }
        let mut live = start.iter().filter(|&&r| r != usize::MAX).count();
        while live > 0 {
            let mut moved = [_mm256_setzero_si256(); G];
            let mut last_thr = [_mm256_setzero_ps(); G];
            for _ in 0..STEPS {
                for g in 0..G {
                    // The 8 lanes' nodes as [threshold, link] pairs: lanes 0, 1, 4, 5 in `lo`
                    // and 2, 3, 6, 7 in `hi`, so that one in-lane shuffle of each kind gives
                    // the thresholds and the links in lane order.
                    let mut ix = [0u32; 8];
                    _mm256_storeu_si256(ix.as_mut_ptr() as *mut __m256i, cur[g]);
                    let q = |j: usize| *packed.add(ix[j] as usize);
                    let lo = _mm256_castsi256_ps(_mm256_set_epi64x(q(5), q(4), q(1), q(0)));
                    let hi = _mm256_castsi256_ps(_mm256_set_epi64x(q(7), q(6), q(3), q(2)));
                    let thr = _mm256_shuffle_ps::<0b10_00_10_00>(lo, hi);
                    let link = _mm256_castps_si256(_mm256_shuffle_ps::<0b11_01_11_01>(lo, hi));
                    let feat = _mm256_srli_epi32::<PACKED_LEFT_BITS>(link);
                    let left = _mm256_and_si256(link, mask);
                    // x_f, NaN for a leaf's attribute (so its step stays).
                    let v = select_input::<D>(feat, &xcol[g], nan);
                    // All ones (−1) where the step goes right: left + 1.
                    let ge = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(v, thr));
                    let next = _mm256_sub_epi32(left, ge);
                    moved[g] = _mm256_or_si256(moved[g], _mm256_xor_si256(next, cur[g]));
                    cur[g] = next;
                    last_thr[g] = thr;
                }
            }
            for g in 0..G {
                if start[g] == usize::MAX || _mm256_testz_si256(moved[g], moved[g]) == 0 {
                    continue;
                }
                // The last step read each lane's leaf, whose threshold slot holds its value.
                let val = last_thr[g];
                let a = acc.as_mut_ptr().add(start[g]);
                _mm256_storeu_ps(a, _mm256_add_ps(_mm256_loadu_ps(a), val));
                cur[g] = _mm256_set1_epi32(root as i32);
                if next_row < full {
                    load(next_row, &mut xcol[g]);
                    start[g] = next_row;
                    next_row += 8;
                } else {
                    start[g] = usize::MAX;
                    live -= 1;
                }
            }
        }
        for r in full..n {
            acc[r] += self.walk(root, &xs[r * D..(r + 1) * D]);
        }
    }
}

/// The `n × d` rows `xs` column by column (`d × n`).
fn columns(xs: &[f32], d: usize) -> Vec<f32> {
    let n = xs.len() / d;
    let mut c = vec![0.0f32; xs.len()];
    for (i, row) in xs.chunks_exact(d).enumerate() {
        for (f, &v) in row.iter().enumerate() {
            c[f * n + i] = v;
        }
    }
    c
}

/// Each lane's input `x_f` from the columns `x` (`f` = `feat`, below `D`), NaN where `f` is
/// no input ([`PACKED_LEAF`]). (A multiplexer on the bits of `f`, two or three blends deep
/// instead of `D`, measured no faster.)
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn select_input<const D: usize>(
    feat: std::arch::x86_64::__m256i,
    x: &[std::arch::x86_64::__m256; D],
    nan: std::arch::x86_64::__m256,
) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let mut v = nan;
    for (f, &c) in x.iter().enumerate() {
        let is = _mm256_castsi256_ps(_mm256_cmpeq_epi32(feat, _mm256_set1_epi32(f as i32)));
        v = _mm256_blendv_ps(v, c, is);
    }
    v
}

/// Steps of every slot between two checks for finished slots in [`Forest::add_tree_avx2`].
const STEPS: usize = 2;
/// Bits of a packed node's link that hold the left child (the split attribute is above them).
const PACKED_LEFT_BITS: i32 = 28;
/// The left child's bits of a packed link.
const PACKED_LEFT_MASK: u32 = (1 << PACKED_LEFT_BITS) - 1;
/// Widest input the packed nodes (and the AVX2 walk's blends) take.
const PACKED_MAX_DIM: usize = 8;
/// The split attribute of a packed leaf: no input has it, so the walk's `x_f` is NaN there and
/// its step stays put.
const PACKED_LEAF: u32 = 15;

/// The nodes in 8 bytes each, for [`Forest::add_tree_avx2`]: the threshold's bits in the low
/// half, `left | feature << 28` in the high half; a leaf holds its value in the low half and
/// links to itself with the attribute [`PACKED_LEAF`]. Empty when the inputs are wider than [`PACKED_MAX_DIM`] or the nodes do not fit 28 bits.
fn pack(nodes: &[Node], d: usize) -> Vec<u64> {
    if d > PACKED_MAX_DIM || nodes.len() > PACKED_LEFT_MASK as usize {
        return vec![];
    }
    nodes
        .par_iter()
        .enumerate()
        .map(|(i, nd)| {
            let (t, link) = if nd.is_leaf(i as u32) {
                (nd.value, i as u32 | PACKED_LEAF << PACKED_LEFT_BITS)
            } else {
                (nd.threshold, nd.left | nd.feature << PACKED_LEFT_BITS)
            };
            u64::from(t.to_bits()) | u64::from(link) << 32
        })
        .collect()
}

fn leaf_node(i: u32, value: f32) -> Node {
    Node { feature: 0, threshold: f32::INFINITY, left: i, value }
}

impl BatchRegressor for Forest {
    fn input_dim(&self) -> usize {
        self.input_dim
    }

    fn fit_rows(&mut self, x: &[f32], n: usize, y: &[f32], rng: &mut Rng) -> Result<(), NnError> {
        self.cfg.validate()?;
        let d = if n == 0 { 0 } else { x.len() / n };
        check_fit_rows(x, n, d.max(1), y)?;
        if n > u32::MAX as usize / 4 {
            return Err(NnError::Config { name: "rows", value: n.to_string(), why: "at most 2^30 rows" });
        }
        let seeds: Vec<u64> = (0..self.cfg.n_trees).map(|_| rng.random()).collect();
        let cfg = &self.cfg;
        let trees: Vec<Tree> =
            seeds.par_iter().map(|&s| grow(x, y, n, d, cfg, &mut Rng::seed_from_u64(s))).collect();
        // The trees' nodes into one array, tree by tree in order, each tree's part written by
        // its own task (2.7 million nodes for the car-on-the-hill bench: done serially this
        // and the packing below were 6% of a two-thread fit).
        let mut roots = Vec::with_capacity(trees.len());
        let mut total = 0usize;
        for t in &trees {
            roots.push(total as u32);
            total += t.feature.len();
        }
        let mut nodes: Vec<Node> = Vec::with_capacity(total);
        let mut rest = &mut nodes.spare_capacity_mut()[..total];
        let mut parts = Vec::with_capacity(trees.len());
        for t in &trees {
            let (part, tail) = rest.split_at_mut(t.feature.len());
            parts.push(part);
            rest = tail;
        }
        parts.into_par_iter().zip(trees.par_iter().zip(&roots)).for_each(|(part, (t, &off))| {
            for (i, slot) in part.iter_mut().enumerate() {
                let g = off + i as u32;
                slot.write(if t.feature[i] == LEAF {
                    leaf_node(g, t.value[i])
                } else {
                    Node {
                        feature: t.feature[i],
                        threshold: t.threshold[i],
                        left: t.left[i] + off,
                        value: t.value[i],
                    }
                });
            }
        });
        // SAFETY: the parts cover the first `total` slots exactly and each was written above.
        unsafe { nodes.set_len(total) };
        self.input_dim = d;
        self.packed = pack(&nodes, d);
        self.nodes = nodes;
        self.roots = roots;
        Ok(())
    }

    fn predict_one(&self, x: &[f32]) -> f32 {
        if self.roots.is_empty() {
            return 0.0;
        }
        let mut s = 0.0f32;
        for &r in &self.roots {
            s += self.walk(r, x);
        }
        s / self.roots.len() as f32
    }

    /// Tree by tree over blocks of `BLOCK` rows (blocks in parallel): the same sums in the same
    /// (tree) order as [`BatchRegressor::predict_one`], so both give the same bits.
    fn predict_rows(&self, x: &[f32], n: usize, out: &mut [f32]) -> Result<(), NnError> {
        let d = self.input_dim.max(1);
        crate::nn::check_len("input rows", x.len(), n * self.input_dim)?;
        crate::nn::check_len("predictions", out.len(), n)?;
        if self.roots.is_empty() {
            out.fill(0.0);
            return Ok(());
        }
        let m = self.roots.len() as f32;
        let run = |x: &[f32], out: &mut [f32]| {
            out.par_chunks_mut(BLOCK).zip(x.par_chunks(BLOCK * d)).for_each(|(o, xs)| {
                o.fill(0.0);
                self.add_trees(xs, d, o);
                for v in o.iter_mut() {
                    *v /= m;
                }
            });
        };
        if n < SORT_MIN_ROWS || d > 16 {
            run(x, out);
            return Ok(());
        }
        // Walk the rows in Z-order (Morton) of their inputs, so that consecutive walks share
        // most of their path and find its nodes in cache; each row's sum is the same (tree
        // order), so the outputs are the same bits in any row order.
        let order = morton_order(x, n, d);
        let mut xs = Vec::with_capacity(n * d);
        for &i in &order {
            xs.extend_from_slice(&x[i as usize * d..(i as usize + 1) * d]);
        }
        let mut sorted = vec![0.0f32; n];
        run(&xs, &mut sorted);
        for (&i, &v) in order.iter().zip(&sorted) {
            out[i as usize] = v;
        }
        Ok(())
    }
}

/// From this many rows [`Forest::predict_rows`] walks them in Z-order (see [`morton_order`]).
const SORT_MIN_ROWS: usize = 4096;

/// The row indices of `x` (`n × d`) sorted by the Morton (Z-order) key of their inputs: each
/// input scaled to `⌊64/d⌋` bits over the batch's finite range (non-finite values take the ends),
/// bits interleaved from the most significant; ties keep row order. (Putting an integral input,
/// FQI's action index, below the others so that a state's rows sit side by side was measured
/// slower: 0.226 s against 0.216 s CPU on the car-on-the-hill bench.)
fn morton_order(x: &[f32], n: usize, d: usize) -> Vec<u32> {
    let bits = (64 / d).min(21) as u32;
    let top = ((1u64 << bits) - 1) as f32;
    let mut lo = vec![f32::INFINITY; d];
    let mut hi = vec![f32::NEG_INFINITY; d];
    for row in x.chunks_exact(d) {
        for j in 0..d {
            if row[j].is_finite() {
                lo[j] = lo[j].min(row[j]);
                hi[j] = hi[j].max(row[j]);
            }
        }
    }
    let scale: Vec<f32> = (0..d).map(|j| if hi[j] > lo[j] { top / (hi[j] - lo[j]) } else { 0.0 }).collect();
    let mut keyed: Vec<(u64, u32)> = x
        .chunks_exact(d)
        .enumerate()
        .map(|(i, row)| {
            let mut q = [0u64; 16];
            for j in 0..d {
                let v = ((row[j] - lo[j]) * scale[j]).clamp(0.0, top);
                q[j] = if v.is_nan() { 0 } else { v as u64 };
            }
            let key = match d {
                1 => q[0],
                2 => spread2(q[0]) << 1 | spread2(q[1]),
                3 => spread3(q[0]) << 2 | spread3(q[1]) << 1 | spread3(q[2]),
                _ => {
                    let mut key = 0u64;
                    for b in (0..bits).rev() {
                        for qj in &q[..d] {
                            key = (key << 1) | ((qj >> b) & 1);
                        }
                    }
                    key
                }
            };
            (key, i as u32)
        })
        .collect();
    keyed.sort_unstable();
    debug_assert_eq!(keyed.len(), n);
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// The low 21 bits of `x` moved to bits 0, 2, 4, …: the Morton key of two inputs is
/// `spread2(q₀) << 1 | spread2(q₁)`, the same key as interleaving bit by bit.
fn spread2(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | x << 16) & 0x0000_ffff_0000_ffff;
    x = (x | x << 8) & 0x00ff_00ff_00ff_00ff;
    x = (x | x << 4) & 0x0f0f_0f0f_0f0f_0f0f;
    x = (x | x << 2) & 0x3333_3333_3333_3333;
    (x | x << 1) & 0x5555_5555_5555_5555
}

/// The low 21 bits of `x` moved to bits 0, 3, 6, …: the Morton key of three inputs is
/// `spread3(q₀) << 2 | spread3(q₁) << 1 | spread3(q₂)`.
fn spread3(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | x << 32) & 0x001f_0000_0000_ffff;
    x = (x | x << 16) & 0x001f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    (x | x << 2) & 0x1249_2492_4924_9249
}

/// `lo + u·(hi − lo)` in f32 where the span is finite (the bits every fit had before), in f64
/// where it is not: inputs spanning more than `f32::MAX` (−3e38 and 3e38) made the f32 span
/// infinite, the threshold infinite, every row go left and the split panic (issue 28 item 8).
#[inline]
fn lerp(lo: f32, hi: f32, u: f32) -> f32 {
    let span = hi - lo;
    if span.is_finite() {
        lo + u * span
    } else {
        (lo as f64 + u as f64 * (hi as f64 - lo as f64)) as f32
    }
}

/// A threshold strictly above `lo` and at most `hi` (for `lo < hi`): rows `x < t` go left, so
/// both sides are non-empty.
#[inline]
fn cut(lo: f32, hi: f32, t: f32) -> f32 {
    if t > lo && t <= hi {
        t
    } else {
        let m = lerp(lo, hi, 0.5);
        if m > lo {
            m
        } else {
            hi
        }
    }
}

/// `(min, max)` of a contiguous slice (eight accumulators, so the loop vectorises).
#[inline]
fn min_max(v: &[f32]) -> (f32, f32) {
    let mut lo = [f32::INFINITY; 8];
    let mut hi = [f32::NEG_INFINITY; 8];
    let mut it = v.chunks_exact(8);
    for c in &mut it {
        for j in 0..8 {
            lo[j] = lo[j].min(c[j]);
            hi[j] = hi[j].max(c[j]);
        }
    }
    let (mut a, mut b) = (f32::INFINITY, f32::NEG_INFINITY);
    for j in 0..8 {
        a = a.min(lo[j]);
        b = b.max(hi[j]);
    }
    for &x in it.remainder() {
        a = a.min(x);
        b = b.max(x);
    }
    (a, b)
}

/// Nodes of at most this many rows take the plain loops ([`min_max_small`], [`left_sum_small`]):
/// most nodes of a fully grown tree are this small, and the blocked loops' set-up costs more
/// than their rows.
const SMALL: usize = 16;

#[inline]
fn min_max_small(v: &[f32]) -> (f32, f32) {
    let (mut a, mut b) = (v[0], v[0]);
    for &x in &v[1..] {
        a = a.min(x);
        b = b.max(x);
    }
    (a, b)
}

#[inline]
fn left_sum_small(x: &[f32], y: &[f32], t: f32) -> (f64, usize) {
    let (mut s, mut c) = (0.0f32, 0usize);
    for (&xv, &yv) in x.iter().zip(y) {
        let mask = u32::from(xv < t).wrapping_neg();
        s += f32::from_bits(yv.to_bits() & mask);
        c += (mask & 1) as usize;
    }
    (s as f64, c)
}

/// The sum of `y` and the count of rows where `x < t`, over contiguous slices. Blocks of 256
/// rows are summed in eight `f32` lanes (so the loop vectorises) and each block's sum is added
/// in `f64`: the relative error stays at `f32`'s over 256 terms, not over the whole node.
#[inline]
fn left_sum(x: &[f32], y: &[f32], t: f32) -> (f64, usize) {
    let (mut total, mut count) = (0.0f64, 0usize);
    for (xb, yb) in x.chunks(256).zip(y.chunks(256)) {
        let (mut s, mut c) = ([0.0f32; 8], [0u32; 8]);
        let mut xi = xb.chunks_exact(8);
        let mut yi = yb.chunks_exact(8);
        for (xc, yc) in (&mut xi).zip(&mut yi) {
            for j in 0..8 {
                // A mask, not a branch: all ones where x < t (the compiler keeps `if` a branch,
                // which mispredicts on half the rows, and does not vectorise it).
                let mask = u32::from(xc[j] < t).wrapping_neg();
                s[j] += f32::from_bits(yc[j].to_bits() & mask);
                c[j] += mask & 1;
            }
        }
        for (&xv, &yv) in xi.remainder().iter().zip(yi.remainder()) {
            if xv < t {
                s[0] += yv;
                c[0] += 1;
            }
        }
        total += s.iter().map(|&v| v as f64).sum::<f64>();
        count += c.iter().sum::<u32>() as usize;
    }
    (total, count)
}

/// Grows one tree. The tree's own copy of the data (column-major, `d` columns and `y`) is
/// partitioned in place as nodes split, so every node's rows are one contiguous range of each
/// column and every pass over them is a sequential scan.
fn grow(x: &[f32], y: &[f32], n: usize, d: usize, cfg: &ForestConfig, rng: &mut Rng) -> Tree {
    // The sample: every row (extra-trees) or a bootstrap draw (forests).
    let rows: Vec<u32> = if cfg.bootstrap {
        (0..n).map(|_| rng.random_range(0..n as u32)).collect()
    } else {
        (0..n as u32).collect()
    };
    let mut cols = vec![0.0f32; n * d];
    let mut ys = vec![0.0f32; n];
    for (i, &r) in rows.iter().enumerate() {
        let row = &x[r as usize * d..(r as usize + 1) * d];
        for (f, &v) in row.iter().enumerate() {
            cols[f * n + i] = v;
        }
        ys[i] = y[r as usize];
    }
    drop(rows);
    let cap = 2 * n / cfg.min_samples_split.max(1) + 1;
    let mut t = Tree {
        feature: Vec::with_capacity(cap),
        threshold: Vec::with_capacity(cap),
        left: Vec::with_capacity(cap),
        value: Vec::with_capacity(cap),
    };
    t.push_leaf();
    let mut stack: Vec<(usize, usize, usize)> = vec![(0, 0, n)];
    let mut lo = vec![0.0f32; d];
    let mut hi = vec![0.0f32; d];
    let mut cands: Vec<usize> = Vec::with_capacity(d);
    let mut pairs: Vec<(f32, f32)> = Vec::new();
    let k_max = cfg.max_features.unwrap_or(d).min(d);
    while let Some((node, s, e)) = stack.pop() {
        let m = e - s;
        let yn = &ys[s..e];
        let mut sum = 0.0f64;
        for &v in yn {
            sum += v as f64;
        }
        t.value[node] = (sum / m as f64) as f32;
        if m < cfg.min_samples_split {
            continue;
        }
        let (ylo, yhi) = if m <= SMALL { min_max_small(yn) } else { min_max(yn) };
        if ylo == yhi {
            continue;
        }
        cands.clear();
        for f in 0..d {
            let c = &cols[f * n + s..f * n + e];
            (lo[f], hi[f]) = if m <= SMALL { min_max_small(c) } else { min_max(c) };
            if lo[f] < hi[f] {
                cands.push(f);
            }
        }
        if cands.is_empty() {
            continue;
        }
        // K attributes without replacement among the non-constant ones (partial Fisher–Yates).
        let k = k_max.min(cands.len());
        for i in 0..k {
            let j = rng.random_range(i..cands.len());
            cands.swap(i, j);
        }
        let (mut best_score, mut best_f, mut best_t) = (f64::NEG_INFINITY, usize::MAX, 0.0f32);
        for &f in &cands[..k] {
            let c = &cols[f * n + s..f * n + e];
            match cfg.splitter {
                Splitter::Random => {
                    // Geurts et al. 2006, Alg. "Pick a random split": t uniform in ]min, max[.
                    let u: f32 = rng.random();
                    let th = cut(lo[f], hi[f], lerp(lo[f], hi[f], u));
                    let (sl, nl) = if m <= SMALL { left_sum_small(c, yn, th) } else { left_sum(c, yn, th) };
                    let (sr, nr) = (sum - sl, m - nl);
                    let score = sl * sl / nl as f64 + sr * sr / nr as f64;
                    if score > best_score {
                        (best_score, best_f, best_t) = (score, f, th);
                    }
                }
                Splitter::Best => {
                    pairs.clear();
                    pairs.extend(c.iter().copied().zip(yn.iter().copied()));
                    pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
                    let mut sl = 0.0f64;
                    for i in 0..m - 1 {
                        sl += pairs[i].1 as f64;
                        if pairs[i].0 == pairs[i + 1].0 {
                            continue;
                        }
                        let (nl, sr) = ((i + 1) as f64, sum - sl);
                        let score = sl * sl / nl + sr * sr / (m as f64 - nl);
                        if score > best_score {
                            let (a, b) = (pairs[i].0, pairs[i + 1].0);
                            (best_score, best_f, best_t) = (score, f, cut(a, b, lerp(a, b, 0.5)));
                        }
                    }
                }
            }
        }
        // Partition the node's rows, x_f < t to the front, moving every column and y together.
        // Lomuto's scheme without a branch: rows in [mid, i) all go right, so swapping row i
        // with row mid is harmless when row i goes right too, and the swap is unconditional
        // (the 50/50 branch it replaces mispredicted on every other row).
        let mut mid = s;
        for i in s..e {
            let go_left = cols[best_f * n + i] < best_t;
            for f in 0..d {
                cols.swap(f * n + i, f * n + mid);
            }
            ys.swap(i, mid);
            mid += usize::from(go_left);
        }
        let child = t.feature.len();
        t.feature[node] = best_f as u32;
        t.threshold[node] = best_t;
        t.left[node] = child as u32;
        t.push_leaf();
        t.push_leaf();
        stack.push((child + 1, mid, e));
        stack.push((child, s, mid));
    }
    t
}

#[cfg(test)]
mod tests;
