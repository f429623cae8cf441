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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_separated() {
        assert_ne!(sha256_hex(&[b"ab", b"c"]), sha256_hex(&[b"a", b"bc"]));
        assert_eq!(sha256_hex(&[b"x"]).len(), 64);
    }
}
