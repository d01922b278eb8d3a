//! The seeded counter-based generator of the small-world draws `η ∈ (0, 1]`.
//!
//! NEST's formation `Ω` compares a uniform draw `η_ij` with the connection probability `β_i`
//! for every uncertain vertex-hyperedge pair. For evaluation to be reproducible the draws must
//! not depend on the order in which scenes are processed, on the thread count or on the
//! machine. They are therefore a pure function of `(seed, stream, index)`:
//!
//! - the generator is ChaCha8 (`rand_chacha::ChaCha8Rng`) keyed by the 64-bit `seed`
//!   (little-endian in the first 8 key bytes, the other 24 bytes zero);
//! - `stream` (the scene id) selects the ChaCha stream (its 64-bit nonce);
//! - draw `index` is the 32-bit output word at word position `index` of that stream, so for an
//!   `[n, s]` score matrix the draw of pair `(i, j)` is at `index = i * s + j`;
//! - the word `u` becomes `η = ((u >> 8) + 1) / 2^24`, exactly representable in `f32`, in `(0, 1]`.
//!
//! Because `η > 0`, `β = 0` never adds a shortcut, and because `η ≤ 1`, `β = 1` always does.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The key of one scene's draws: the global `seed` and the scene's `stream` id.
///
/// # Example
/// ```
/// use nest_hypergraph::EtaKey;
/// let key = EtaKey::new(7, 42);
/// let mut eta = vec![0.0; 6];
/// key.fill(0, &mut eta);
/// assert_eq!(eta[4], key.eta(4)); // random access agrees with the sequential fill
/// assert!(eta.iter().all(|&e| e > 0.0 && e <= 1.0));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct EtaKey {
    /// The global seed (for example the evaluation seed of a run).
    pub seed: u64,
    /// The stream: the id of the scene or sample the draws belong to.
    pub stream: u64,
}

impl EtaKey {
    /// A key from a seed and a numeric scene id.
    pub fn new(seed: u64, stream: u64) -> Self {
        EtaKey { seed, stream }
    }

    /// A key from a seed and a textual scene id (for example a nuScenes sample token), using
    /// the 64-bit FNV-1a hash of its UTF-8 bytes as the stream. The hash is fixed by its
    /// published definition, so the key is the same on every machine and version.
    pub fn from_name(seed: u64, scene: &str) -> Self {
        const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
        const PRIME: u64 = 0x0000_0100_0000_01b3;
        let stream = scene
            .bytes()
            .fold(OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(PRIME));
        EtaKey { seed, stream }
    }

    fn rng_at(&self, index: u64) -> ChaCha8Rng {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&self.seed.to_le_bytes());
        let mut rng = ChaCha8Rng::from_seed(key);
        rng.set_stream(self.stream);
        rng.set_word_pos(u128::from(index));
        rng
    }

    /// The draw at position `index`.
    ///
    /// # Complexity
    /// `O(1)` (one ChaCha block); use [`EtaKey::fill`] for runs of consecutive draws.
    pub fn eta(&self, index: u64) -> f32 {
        word_to_eta(self.rng_at(index).next_u32())
    }

    /// Writes the draws `start, start + 1, ...` into `out`.
    ///
    /// # Complexity
    /// `O(len)`.
    pub fn fill(&self, start: u64, out: &mut [f32]) {
        let mut rng = self.rng_at(start);
        for slot in out {
            *slot = word_to_eta(rng.next_u32());
        }
    }

    /// The `len` draws starting at position 0, for example the `[n, s]` matrix `η`.
    pub fn draws(&self, len: usize) -> Vec<f32> {
        let mut out = vec![0.0; len];
        self.fill(0, &mut out);
        out
    }
}

/// Maps a 32-bit word to `(0, 1]` with 24 bits of resolution.
fn word_to_eta(u: u32) -> f32 {
    ((u >> 8) + 1) as f32 * (1.0 / 16_777_216.0)
}
