//! Tile coding (Sutton & Barto 2018, §9.5.4), laid out as Sutton's `tiles3` with asymmetric offsets.
//!
//! The observation is scaled into the unit box `[0,1]^d` (clipped) and covered by **T tilings**,
//! each a grid of `k_1 × ... × k_d` tiles of width `w_i = 1/k_i`. Tiling `t` is displaced by
//! `t · (1, 3, 5, ..., 2d−1) · w / T` (S&B's recommended displacement vector, as `tiles3` does),
//! reduced modulo one tile (a whole-tile shift gives the same partition). Exactly one tile per
//! tiling is active, so every observation has **exactly T active features** (value 1).
//!
//! Computation, per dimension `i` and tiling `t` (integer arithmetic, as in `tiles3`):
//!
//! ```text
//! q_i = ⌊s_i · k_i · T⌋                      (position in units of w_i / T)
//! coord_{t,i} = ⌊(q_i + (t·(2i+1) mod T)) / T⌋  ∈ {0, ..., k_i}
//! ```
//!
//! Because of the displacement each tiling needs `k_i + 1` tiles per dimension to cover the box,
//! so without hashing the index is `t · Π_i (k_i+1) + Σ_i coord_{t,i} · stride_i` (mixed radix,
//! dimension 0 most significant) and there are `T · Π_i (k_i+1)` features.
//!
//! **Hashing** (for large `d`): with a table of `M >= T` weights, tiling `t` owns the block
//! `[t·⌊M/T⌋, (t+1)·⌊M/T⌋)` and its tile goes to `t·⌊M/T⌋ + h mod ⌊M/T⌋`, where `h` is the 64-bit
//! FNV-1a hash of the little-endian bytes of the `u64`s `(t, coord_{t,0}, ..., coord_{t,d−1})`.
//! Distinct tiles may collide (share a weight), but the T active indices of one observation are
//! always distinct. There are `T · ⌊M/T⌋` features. (`tiles3` hashes into one shared table with an
//! index hash table that is collision-free until full; the block layout is stateless, so the map is
//! a pure function and `&self` suffices.)

use super::{FeatureBuf, FeatureVec, Features, Scaling};
use crate::value::ApproxError;

/// Most weights an unhashed tile coding may have (2^24); past that, hash.
pub const MAX_TILES: usize = 1 << 24;

/// Tile coding with T tilings (see the module docs).
#[derive(Clone, Debug)]
pub struct TileCoding {
    scaling: Scaling,
    tilings: usize,
    tiles: Vec<usize>,
    hash_size: Option<usize>,
    /// Π (k_i + 1)
    per_tiling: usize,
    /// features per tiling block: `per_tiling`, or ⌊M/T⌋ when hashed
    block: usize,
}

impl TileCoding {
    /// `tilings >= 1` tilings of `tiles[i] >= 1` tiles per dimension over `scaling`, optionally
    /// hashed into `hash_size >= tilings` weights.
    ///
    /// ```
    /// use mimic::value::{Features, Scaling, TileCoding};
    /// let t = TileCoding::new(Scaling::new(vec![0.0; 2], vec![1.0; 2]).unwrap(), 8, vec![8, 8], None).unwrap();
    /// assert_eq!(t.dim(), 8 * 9 * 9);
    /// ```
    pub fn new(
        scaling: Scaling,
        tilings: usize,
        tiles: Vec<usize>,
        hash_size: Option<usize>,
    ) -> Result<Self, ApproxError> {
        if tilings == 0 || tiles.contains(&0) {
            return Err(ApproxError::Config(format!(
                "tile coding needs at least one tiling and one tile per dimension, got {tilings} tilings of {tiles:?}"
            )));
        }
        if tiles.len() != scaling.dim() {
            return Err(ApproxError::Config(format!(
                "{} tile counts for a {}-dimensional observation",
                tiles.len(),
                scaling.dim()
            )));
        }
        let per_tiling = tiles
            .iter()
            .try_fold(1usize, |acc, &k| acc.checked_mul(k + 1))
            .filter(|&p| p.checked_mul(tilings).is_some_and(|n| n <= MAX_TILES));
        let block = match (hash_size, per_tiling) {
            (Some(m), _) if m < tilings => {
                return Err(ApproxError::Config(format!(
                    "hash size {m} is smaller than the number of tilings {tilings}"
                )))
            }
            (Some(m), _) => m / tilings,
            (None, Some(p)) => p,
            (None, None) => {
                return Err(ApproxError::Config(format!(
                    "{tilings} tilings of {tiles:?} tiles need more than {MAX_TILES} weights; \
                     hash them (tiles:...:HASH_SIZE)"
                )))
            }
        };
        Ok(Self { per_tiling: per_tiling.unwrap_or(0), scaling, tilings, tiles, hash_size, block })
    }

    /// Number of tilings T (= active features per observation).
    pub fn tilings(&self) -> usize {
        self.tilings
    }
}

fn fnv1a(h: &mut u64, x: u64) {
    for b in x.to_le_bytes() {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
}

impl Features for TileCoding {
    fn dim(&self) -> usize {
        self.tilings * self.block
    }
    fn obs_dim(&self) -> usize {
        self.scaling.dim()
    }
    fn is_sparse(&self) -> bool {
        true
    }
    fn eval<'b>(&self, obs: &[f32], buf: &'b mut FeatureBuf) -> Result<FeatureVec<'b>, ApproxError> {
        self.scaling.scale_into(obs, &mut buf.scaled)?;
        let t_count = self.tilings;
        // q_i = ⌊s_i · k_i · T⌋
        buf.ints.clear();
        for (s, &k) in buf.scaled.iter().zip(&self.tiles) {
            buf.ints.push((s * (k * t_count) as f64).floor() as usize);
        }
        buf.active.clear();
        for t in 0..t_count {
            let base = t * self.block;
            match self.hash_size {
                None => {
                    let mut idx = 0usize;
                    for (i, (&q, &k)) in buf.ints.iter().zip(&self.tiles).enumerate() {
                        let offset = (t * (2 * i + 1)) % t_count;
                        let coord = (q + offset) / t_count; // ∈ 0..=k
                        idx = idx * (k + 1) + coord;
                    }
                    buf.active.push(base + idx);
                }
                Some(_) => {
                    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
                    fnv1a(&mut h, t as u64);
                    for (i, &q) in buf.ints.iter().enumerate() {
                        let offset = (t * (2 * i + 1)) % t_count;
                        fnv1a(&mut h, ((q + offset) / t_count) as u64);
                    }
                    buf.active.push(base + (h % self.block as u64) as usize);
                }
            }
        }
        debug_assert!(self.hash_size.is_some() || self.per_tiling == self.block);
        Ok(FeatureVec::Sparse(&buf.active))
    }
    fn spec(&self) -> String {
        let mut s = format!("tiles:{}", self.tilings);
        for k in &self.tiles {
            s.push_str(&format!("x{k}"));
        }
        if let Some(m) = self.hash_size {
            s.push_str(&format!(":{m}"));
        }
        s
    }
}
