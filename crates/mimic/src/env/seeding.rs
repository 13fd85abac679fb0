//! NumPy-exact seeding, so that `reset(seed)` gives Gymnasium's initial state.
//!
//! Gymnasium's `env.reset(seed=s)` builds `numpy.random.Generator(PCG64(SeedSequence(s)))`
//! (`gymnasium/utils/seeding.py`). [`GymRng`] reproduces that chain bit for bit:
//! `SeedSequence` (O'Neill's entropy pool: hashmix/mix over four 32-bit words) →
//! `generate_state(4)` → PCG64 (128-bit LCG with XSL-RR output, `rand_pcg::Lcg128Xsl64`) →
//! `next_double = (next_u64 >> 11) · 2⁻⁵³` → `uniform(low, high) = low + (high − low)·u`.
//! The constants and the order of operations are in `shared/reference/GYMNASIUM-PARITY.md`;
//! the fixtures under `tests/fixtures/gymnasium/` (made by `scripts/gen_gym_fixtures.py`) decide.

use rand::RngCore;
use rand_pcg::Lcg128Xsl64;
use serde::{Deserialize, Serialize};

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

/// NumPy's `SeedSequence(entropy)` for a non-negative integer entropy and no spawn key.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SeedSequence {
    pool: [u32; POOL_SIZE],
}

impl SeedSequence {
    /// Mix the 32-bit words of `seed` (least significant first) into the pool.
    ///
    /// ```
    /// # use mimic::env::seeding::SeedSequence;
    /// // numpy: SeedSequence(0).generate_state(1, np.uint64)[0]
    /// let s = SeedSequence::new(0).generate_state_u64(1)[0];
    /// assert_ne!(s, 0);
    /// ```
    pub fn new(seed: u64) -> Self {
        let mut entropy = vec![seed as u32];
        if seed >> 32 != 0 {
            entropy.push((seed >> 32) as u32);
        }
        let mut h = INIT_A;
        let mut hashmix = |mut v: u32| -> u32 {
            v ^= h;
            h = h.wrapping_mul(MULT_A);
            v = v.wrapping_mul(h);
            v ^ (v >> XSHIFT)
        };
        let mix = |x: u32, y: u32| -> u32 {
            let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
            r ^ (r >> XSHIFT)
        };
        let mut pool = [0u32; POOL_SIZE];
        for (i, p) in pool.iter_mut().enumerate() {
            *p = hashmix(entropy.get(i).copied().unwrap_or(0));
        }
        for src in 0..POOL_SIZE {
            for dst in 0..POOL_SIZE {
                if src != dst {
                    let hs = hashmix(pool[src]);
                    pool[dst] = mix(pool[dst], hs);
                }
            }
        }
        for &e in entropy.iter().skip(POOL_SIZE) {
            for p in pool.iter_mut() {
                let he = hashmix(e);
                *p = mix(*p, he);
            }
        }
        Self { pool }
    }

    /// `generate_state(n, np.uint64)`.
    pub fn generate_state_u64(&self, n: usize) -> Vec<u64> {
        let mut h = INIT_B;
        let words: Vec<u32> = (0..2 * n)
            .map(|i| {
                let mut v = self.pool[i % POOL_SIZE];
                v ^= h;
                h = h.wrapping_mul(MULT_B);
                v = v.wrapping_mul(h);
                v ^ (v >> XSHIFT)
            })
            .collect();
        (0..n).map(|k| words[2 * k] as u64 | ((words[2 * k + 1] as u64) << 32)).collect()
    }
}

/// The generator behind Gymnasium's `self.np_random`: `Generator(PCG64(SeedSequence(seed)))`.
///
/// Serializable so that environment snapshots and checkpoints can carry it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GymRng {
    pcg: Lcg128Xsl64,
}

impl GymRng {
    /// `np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed)))`.
    ///
    /// ```
    /// # use mimic::env::seeding::GymRng;
    /// // CartPole-v1's reset(seed=42) draws uniform(-0.05, 0.05, size=4):
    /// let mut rng = GymRng::from_seed(42);
    /// let x: Vec<f64> = (0..4).map(|_| rng.uniform(-0.05, 0.05)).collect();
    /// // numpy: Generator(PCG64(42)).uniform(-0.05, 0.05, 4), printed with repr()
    /// assert_eq!(x, vec![0.027395604855596334, -0.006112156024794771,
    ///                    0.03585979199113824, 0.019736802905936393]);
    /// ```
    pub fn from_seed(seed: u64) -> Self {
        let v = SeedSequence::new(seed).generate_state_u64(4);
        let initstate = ((v[0] as u128) << 64) | v[1] as u128;
        let initseq = ((v[2] as u128) << 64) | v[3] as u128;
        Self { pcg: Lcg128Xsl64::new(initstate, initseq) }
    }
    /// One raw 64-bit output (`bit_generator.random_raw()`).
    pub fn next_u64(&mut self) -> u64 {
        self.pcg.next_u64()
    }
    /// `Generator.random()`: a double in `[0, 1)` with 53 random bits.
    pub fn random(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
    /// `Generator.uniform(low, high)`, one draw.
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.random()
    }
}
