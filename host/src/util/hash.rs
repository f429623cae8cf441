//! Content hashes: lower-case hex SHA-256 over length-prefixed parts, so `("ab", "c")` and
//! `("a", "bc")` differ.

use sha2::{Digest, Sha256};

/// Hex SHA-256 of the parts, each prefixed by its length.
pub fn sha256_hex(parts: &[&[u8]]) -> String {
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    hex::encode(h.finalize())
}

/// The training seed of candidate `candidate` of iteration `iteration` in a run seeded `run`: the
/// first 8 bytes of a SHA-256 of the three, so no two (run, iteration, candidate) share one (runs
/// with seeds 2 and 3 never train a candidate alike, as `seed + j` did). The top bit is dropped:
/// a seed below 2^63 fits TOML's signed integers, so a candidate's `config.json` loads as a
/// `--config` layer.
pub fn training_seed(run: u64, iteration: u32, candidate: u32) -> u64 {
    let h = sha256_hex(&[
        b"sdkre-training-seed",
        &run.to_le_bytes(),
        &iteration.to_le_bytes(),
        &candidate.to_le_bytes(),
    ]);
    u64::from_str_radix(&h[..16], 16).expect("hex") >> 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_seeds_of_different_runs_never_coincide() {
        let mut seen = std::collections::HashSet::new();
        for run in 0..20u64 {
            for i in 1..=5u32 {
                for j in 0..16u32 {
                    let s = training_seed(run, i, j);
                    assert!(seen.insert(s), "({run}, {i}, {j})");
                    assert!(i64::try_from(s).is_ok(), "{s} does not fit TOML");
                }
            }
        }
        assert_eq!(
            training_seed(2, 1, 1),
            training_seed(2, 1, 1),
            "deterministic"
        );
    }

    #[test]
    fn parts_are_separated() {
        assert_ne!(sha256_hex(&[b"ab", b"c"]), sha256_hex(&[b"a", b"bc"]));
        assert_eq!(sha256_hex(&[b"x"]).len(), 64);
    }
}
