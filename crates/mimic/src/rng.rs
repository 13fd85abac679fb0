//! Explicit randomness: every stochastic component takes a `&mut Rng` split from a config's seed.
//!
//! [`Rng`] is ChaCha8 (`rand_chacha`): fast, portable, serializable (checkpoints carry it) and with
//! independent streams, so [`split`] derives one generator per purpose (`"env"`, `"policy"`,
//! `"replay"`, ...) from one seed. Same seed, same streams, same run. There is no global generator.

use rand::SeedableRng;

/// The generator every stochastic mimic component takes.
pub type Rng = rand_chacha::ChaCha8Rng;

/// A generator for one purpose, derived from a run's seed: `split(seed, "replay")`.
///
/// Different purposes give independent streams; the same `(seed, purpose)` always gives the same
/// stream.
///
/// ```
/// use rand::Rng as _;
/// let mut a = mimic::rng::split(7, "policy");
/// let mut b = mimic::rng::split(7, "policy");
/// let mut c = mimic::rng::split(7, "replay");
/// let (x, y, z): (u64, u64, u64) = (a.random(), b.random(), c.random());
/// assert_eq!(x, y);
/// assert_ne!(x, z);
/// ```
pub fn split(seed: u64, purpose: &str) -> Rng {
    let mut r = Rng::seed_from_u64(seed);
    // The stream id is a 64-bit FNV-1a hash of the purpose: stable across platforms and versions.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in purpose.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    r.set_stream(h);
    r
}
