//! Seed derivation: every random stream of every run is a ChaCha8 stream whose 32-byte
//! key is `sha256("crowdspec/seed/v1" || master_seed || len(name) || name || run || stream)`
//! (integers little-endian, `len` as u64). Streams are independent of thread count,
//! sharding and of which other runs exist, so a run can be recomputed alone.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use sha2::{Digest, Sha256};

/// Stream 0: the sampled scene (robot start and goal, pedestrian parameters, replay window).
pub const STREAM_SCENE: u64 = 0;
/// Stream 1: per-step draws of the episode that belong to no noise model (reserved).
pub const STREAM_EPISODE: u64 = 1;
/// Noise model `i` (index in [`crate::scenario::ScenarioPlan::noise`]) draws from stream `16 + i`.
pub const STREAM_NOISE_BASE: u64 = 16;

/// The 32-byte key of one stream.
pub fn stream_key(master_seed: u64, scenario: &str, run: u32, stream: u64) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(b"crowdspec/seed/v1");
    h.update(master_seed.to_le_bytes());
    h.update((scenario.len() as u64).to_le_bytes());
    h.update(scenario.as_bytes());
    h.update(u64::from(run).to_le_bytes());
    h.update(stream.to_le_bytes());
    h.finalize().into()
}

/// The random stream `stream` of run `run` of scenario `scenario`.
pub fn stream_rng(master_seed: u64, scenario: &str, run: u32, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::from_seed(stream_key(master_seed, scenario, run, stream))
}

/// A short, printable identifier of a run's scene seed (first 8 bytes of stream 0's key, hex),
/// shown next to failing runs so that they can be found again.
pub fn run_seed_hex(master_seed: u64, scenario: &str, run: u32) -> String {
    hex::encode(&stream_key(master_seed, scenario, run, STREAM_SCENE)[..8])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_differ_and_repeat() {
        let a: u64 = stream_rng(7, "s", 0, 0).random();
        let b: u64 = stream_rng(7, "s", 0, 0).random();
        let c: u64 = stream_rng(7, "s", 1, 0).random();
        let d: u64 = stream_rng(7, "s", 0, 1).random();
        let e: u64 = stream_rng(8, "s", 0, 0).random();
        let f: u64 = stream_rng(7, "t", 0, 0).random();
        assert_eq!(a, b);
        for x in [c, d, e, f] {
            assert_ne!(a, x);
        }
    }

    #[test]
    fn name_length_is_part_of_the_key() {
        // Without the length prefix ("ab", run) and ("a", ...) could collide.
        assert_ne!(stream_key(1, "ab", 0, 0), stream_key(1, "a", 0, 0));
        assert_eq!(run_seed_hex(1, "a", 3).len(), 16);
    }
}
