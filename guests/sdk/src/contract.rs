//! The rules of `wit/reward.wit` that both sides of the contract apply: the ABI version a
//! component reports and the unit-name rule. The host checks guests with these same definitions
//! (it links this crate natively), so the two cannot drift apart.

/// Version of the WIT contract (`reward-info.abi-version`, `unit-info.abi-version`).
pub const ABI_VERSION: u32 = 1;

/// The longest unit name, in bytes.
pub const MAX_UNIT_NAME_LEN: usize = 64;

/// Whether `name` may name a reward unit: 1 to [`MAX_UNIT_NAME_LEN`] characters of
/// `[A-Za-z0-9_]`.
pub fn is_valid_unit_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= MAX_UNIT_NAME_LEN
        && name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_names_are_1_to_64_word_characters() {
        assert!(is_valid_unit_name("a"));
        assert!(is_valid_unit_name("upright_reward_2"));
        assert!(is_valid_unit_name(&"x".repeat(64)));
        assert!(!is_valid_unit_name(&"x".repeat(65)));
        assert!(!is_valid_unit_name(""));
        assert!(!is_valid_unit_name("bad name"));
        assert!(!is_valid_unit_name("naïve"));
        assert!(!is_valid_unit_name("a-b"));
    }
}
