//! Text helpers of the decoupler over masked source (comments and literal contents blanked):
//! brace depths, top-level items and assignments, and the identifiers a piece of code uses.

use std::collections::BTreeSet;

use super::{Item, RE_IDENT, RE_ITEM};
use crate::util::scan::matching_close;

/// Brace depth at every byte of the masked text (depth before the byte).
pub(super) fn brace_depths(m: &str) -> Vec<u32> {
    let mut d = 0u32;
    m.bytes()
        .map(|c| {
            let here = d;
            match c {
                b'{' => d += 1,
                b'}' => d = d.saturating_sub(1),
                _ => {}
            }
            here
        })
        .collect()
}

/// Top-level `fn` and `const` items, except the one spanning `skip`.
pub(super) fn top_level_items(m: &str, depth: &[u32], skip: (usize, usize)) -> Vec<Item> {
    let mut out = Vec::new();
    for c in RE_ITEM.captures_iter(m) {
        let whole = c.get(0).expect("group 0");
        if depth[whole.start()] != 0 || (skip.0 <= whole.start() && whole.start() <= skip.1) {
            continue;
        }
        let name = c[4].to_string();
        let is_fn = c.get(1).is_some() || c.get(2).is_some();
        let end = if is_fn {
            m[whole.end()..]
                .find('{')
                .map(|p| whole.end() + p)
                .and_then(|open| matching_close(m, open))
                .map(|e| e + 1)
        } else {
            find_top_level(m, whole.end(), b';').map(|e| e + 1)
        };
        let Some(end) = end else { continue };
        out.push(Item {
            name,
            is_fn,
            start: whole.start(),
            end,
            idents: idents(&m[whole.end()..end]),
        });
    }
    out
}

/// The first `c` at bracket depth 0 at or after `from`.
pub(super) fn find_top_level(m: &str, from: usize, c: u8) -> Option<usize> {
    let mut depth = 0i64;
    for (j, &x) in m.as_bytes().iter().enumerate().skip(from) {
        match x {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth -= 1,
            _ if x == c && depth == 0 => return Some(j),
            _ => {}
        }
    }
    None
}

/// The unmatched opening bracket enclosing position `at`, searching back to `floor`.
pub(super) fn enclosing_open(m: &str, at: usize, floor: usize) -> Option<usize> {
    let b = m.as_bytes();
    let mut depth = 0i64;
    for j in (floor..at).rev() {
        match b[j] {
            b')' | b']' | b'}' => depth += 1,
            b'(' | b'[' | b'{' => {
                if depth == 0 {
                    return Some(j);
                }
                depth -= 1;
            }
            _ => {}
        }
    }
    None
}

/// The index of the `=` of a `let` (not `==`, `=>`, `<=`, ...) at depth 0 in `text`.
pub(super) fn top_level_assign(text: &str) -> Option<usize> {
    let b = text.as_bytes();
    let mut depth = 0i64;
    for j in 0..b.len() {
        match b[j] {
            b'(' | b'[' | b'{' | b'<' => depth += 1,
            b')' | b']' | b'}' | b'>' => depth -= 1,
            b'=' if depth <= 0 => {
                let prev = if j > 0 { b[j - 1] } else { b' ' };
                let next = b.get(j + 1).copied().unwrap_or(b' ');
                if next != b'=' && next != b'>' && !b"=!<>+-*/%&|^".contains(&prev) {
                    return Some(j);
                }
            }
            _ => {}
        }
    }
    None
}

/// Identifiers a masked piece of code refers to: not field or method names after `.`, not macro
/// names.
pub(super) fn idents(m: &str) -> BTreeSet<String> {
    let b = m.as_bytes();
    RE_IDENT
        .find_iter(m)
        .filter(|i| {
            let before = m[..i.start()].trim_end();
            let after = &b[i.end()..];
            let is_digit_start = i.as_str().as_bytes()[0].is_ascii_digit();
            !before.ends_with('.') && after.first() != Some(&b'!') && !is_digit_start
        })
        .map(|i| i.as_str().to_string())
        .collect()
}

/// Does the masked statement assign to `name` (`name = `, `name += `, ...)?
pub(super) fn assigns(stmt: &str, name: &str) -> bool {
    let mut from = 0;
    while let Some(p) = stmt[from..].find(name) {
        let at = from + p;
        from = at + name.len();
        let before_ok = at == 0
            || !stmt.as_bytes()[at - 1].is_ascii_alphanumeric()
                && stmt.as_bytes()[at - 1] != b'_'
                && stmt.as_bytes()[at - 1] != b'.';
        let rest = stmt[from..].trim_start();
        let rb = rest.as_bytes();
        let op_len = if rb.first() == Some(&b'=') {
            1
        } else if rb.len() > 1 && b"+-*/%".contains(&rb[0]) && rb[1] == b'=' {
            2
        } else {
            0
        };
        if before_ok && op_len > 0 && rb.get(op_len) != Some(&b'=') {
            return true;
        }
    }
    false
}

/// A valid Rust function name for a unit name.
pub(super) fn sanitize_ident(name: &str) -> String {
    const KEYWORDS: &[&str] = &[
        "as", "break", "const", "continue", "crate", "else", "enum", "extern", "false", "fn",
        "for", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut", "pub", "ref",
        "return", "self", "Self", "static", "struct", "super", "trait", "true", "type", "unsafe",
        "use", "where", "while", "async", "await", "dyn", "abstract", "become", "box", "do",
        "final", "macro", "override", "priv", "typeof", "unsized", "virtual", "yield", "try",
        "gen",
    ];
    let starts_ok = name
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_');
    if starts_ok && !KEYWORDS.contains(&name) && name != "_" {
        name.to_string()
    } else {
        format!("unit_{name}")
    }
}
