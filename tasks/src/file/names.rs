//! What names in a task file may be: a task's name (it names run directories and the `Obs`
//! view's module) and a field's (a field of the Rust struct `Obs`).

/// Every word Rust reserves, in any edition (strict and reserved keywords), and `actions`, which
/// the `Obs` view defines itself.
const RESERVED: &[&str] = &[
    "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn", "for",
    "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref", "return",
    "self", "static", "struct", "super", "trait", "true", "type", "unsafe", "use", "where",
    "while", "async", "await", "dyn", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "typeof", "unsized", "virtual", "yield", "try", "gen", "actions",
];

/// A task name: lower-case letters, digits and `-`, at most 64 of them.
pub fn valid_task_name(n: &str) -> bool {
    !n.is_empty()
        && n.len() <= 64
        && n.bytes()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == b'-')
}

/// A field name: a lower-case Rust identifier that no edition reserves, not `_` alone, not
/// `actions`.
pub fn valid_field_name(n: &str) -> bool {
    n.chars()
        .next()
        .is_some_and(|c| c.is_ascii_lowercase() || c == '_')
        && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        && n != "_"
        && !RESERVED.contains(&n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reserved_words_and_a_lone_underscore_are_not_field_names() {
        for w in [
            "try", "gen", "yield", "box", "macro", "abstract", "final", "become", "do", "override",
            "priv", "typeof", "unsized", "virtual", "_", "fn", "actions", "Pos", "1x", "a-b", "",
        ] {
            assert!(!valid_field_name(w), "{w:?} was accepted");
        }
        for w in ["x", "_x", "pole_angle", "try_count", "gen2", "boxed"] {
            assert!(valid_field_name(w), "{w:?} was refused");
        }
    }
}
