//! A linear-time, comment- and string-aware scanner over Rust-like source text.
//!
//! [`mask`] returns a copy of the text of the same byte length in which comments and the insides of
//! string, byte-string, raw-string and char literals are blanked to spaces (newlines kept), so
//! regular expressions and brace matching on the mask never see a brace in a string or a comment,
//! and every position found in the mask is a position in the original. Decoupling, code
//! normalisation and prompt building all read source through it.

/// Class of a byte of source: code, comment, or the inside of a literal.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Class {
    Code,
    Comment,
    Literal,
}

/// Blanks comments and literal contents; see the module docs. Never panics, whatever the input.
pub fn mask(src: &str) -> String {
    let classes = classify(src);
    let out: Vec<u8> = src
        .bytes()
        .zip(&classes)
        .map(|(c, class)| {
            if *class == Class::Code || c == b'\n' {
                c
            } else {
                b' '
            }
        })
        .collect();
    // Only whole characters were blanked, so the bytes are still UTF-8; be defensive anyway.
    String::from_utf8(out).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
}

fn classify(src: &str) -> Vec<Class> {
    let b = src.as_bytes();
    let n = b.len();
    let mut class = vec![Class::Code; n];
    let mut mark = |from: usize, to: usize, c: Class| {
        for x in &mut class[from.min(n)..to.min(n)] {
            *x = c;
        }
    };
    let is_ident = |c: u8| c.is_ascii_alphanumeric() || c == b'_' || c >= 0x80;
    let mut i = 0;
    while i < n {
        let c = b[i];
        if c == b'/' && i + 1 < n && b[i + 1] == b'/' {
            let end = b[i..].iter().position(|&x| x == b'\n').map_or(n, |p| i + p);
            mark(i, end, Class::Comment);
            i = end;
        } else if c == b'/' && i + 1 < n && b[i + 1] == b'*' {
            let mut depth = 1;
            let mut j = i + 2;
            while j < n && depth > 0 {
                if b[j] == b'/' && j + 1 < n && b[j + 1] == b'*' {
                    depth += 1;
                    j += 2;
                } else if b[j] == b'*' && j + 1 < n && b[j + 1] == b'/' {
                    depth -= 1;
                    j += 2;
                } else {
                    j += 1;
                }
            }
            mark(i, j, Class::Comment);
            i = j;
        } else if let Some((open, hashes)) = raw_string_start(b, i, is_ident) {
            // r"..", r#".."#, br#".."#: ends at a quote followed by the same number of hashes.
            let closes = |j: usize| {
                b[j] == b'"' && j + hashes < n && b[j + 1..=j + hashes].iter().all(|&h| h == b'#')
            };
            let end = (open + 1..n).find(|&j| closes(j)).unwrap_or(n);
            mark(open + 1, end, Class::Literal);
            i = (end + 1 + hashes).min(n);
        } else if c == b'"' {
            let mut j = i + 1;
            while j < n && b[j] != b'"' {
                j += if b[j] == b'\\' { 2 } else { 1 };
            }
            mark(i + 1, j, Class::Literal);
            i = (j + 1).min(n);
        } else if c == b'\'' {
            // A char literal, or a lifetime / label (`'a`), which is left alone.
            if i + 1 < n && b[i + 1] == b'\\' {
                let mut j = i + 2;
                while j < n && b[j] != b'\'' && b[j] != b'\n' {
                    j += 1;
                }
                mark(i + 1, j, Class::Literal);
                i = (j + 1).min(n);
            } else if let Some(ch) = src.get(i + 1..).and_then(|s| s.chars().next()) {
                let after = i + 1 + ch.len_utf8();
                if after < n && b[after] == b'\'' {
                    mark(i + 1, after, Class::Literal);
                    i = after + 1;
                } else {
                    i += 1;
                }
            } else {
                i += 1;
            }
        } else {
            i += 1;
        }
    }
    class
}

/// At `i`, the start of a raw string (`r`, `br` or `cr`, then hashes, then `"`)? Returns the index
/// of the opening quote and the number of hashes.
fn raw_string_start(b: &[u8], i: usize, is_ident: impl Fn(u8) -> bool) -> Option<(usize, usize)> {
    if i > 0 && is_ident(b[i - 1]) {
        return None;
    }
    let mut j = i;
    if j < b.len() && (b[j] == b'b' || b[j] == b'c') {
        j += 1;
    }
    if j >= b.len() || b[j] != b'r' {
        return None;
    }
    j += 1;
    let mut hashes = 0;
    while j < b.len() && b[j] == b'#' {
        hashes += 1;
        j += 1;
    }
    (j < b.len() && b[j] == b'"').then_some((j, hashes))
}

/// `&s[a..b]`, with `a` and `b` moved outward to character boundaries and clamped to the text.
pub fn slice(s: &str, a: usize, b: usize) -> &str {
    let mut a = a.min(s.len());
    let mut b = b.min(s.len()).max(a);
    while a > 0 && !s.is_char_boundary(a) {
        a -= 1;
    }
    while b < s.len() && !s.is_char_boundary(b) {
        b += 1;
    }
    &s[a..b]
}

/// In the masked text `m`, the index of the bracket closing the one at `open` (`(`, `[` or `{`),
/// counting all three kinds. `None` when unbalanced.
pub fn matching_close(m: &str, open: usize) -> Option<usize> {
    let b = m.as_bytes();
    let mut depth = 0usize;
    for (j, &c) in b.iter().enumerate().skip(open) {
        match c {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(j);
                }
            }
            _ => {}
        }
    }
    None
}

/// Splits the masked text `m[from..to]` at top-level commas (outside any brackets); returns the
/// ranges of the pieces, untrimmed.
pub fn split_top_level(m: &str, from: usize, to: usize, sep: u8) -> Vec<(usize, usize)> {
    let b = m.as_bytes();
    let mut out = Vec::new();
    let mut depth = 0i64;
    let mut start = from;
    for (j, &c) in b.iter().enumerate().take(to.min(b.len())).skip(from) {
        match c {
            b'(' | b'[' | b'{' => depth += 1,
            b')' | b']' | b'}' => depth -= 1,
            _ if c == sep && depth == 0 => {
                out.push((start, j));
                start = j + 1;
            }
            _ => {}
        }
    }
    out.push((start, to.min(b.len())));
    out
}

/// Source with its comments removed, as a person would: a line left empty by the removal goes,
/// trailing spaces go, everything else (string contents included) stays as written.
pub fn strip_comments(src: &str) -> String {
    let classes = classify(src);
    let mut out = String::with_capacity(src.len());
    let mut line = String::new();
    let mut had_comment = false;
    let flush = |line: &mut String, had_comment: &mut bool, out: &mut String, newline: bool| {
        let kept = line.trim_end();
        if !(kept.trim().is_empty() && *had_comment) {
            out.push_str(kept);
            if newline {
                out.push('\n');
            }
        }
        line.clear();
        *had_comment = false;
    };
    for (i, c) in src.char_indices() {
        if c == '\n' {
            flush(&mut line, &mut had_comment, &mut out, true);
        } else if classes[i] == Class::Comment {
            had_comment = true;
        } else {
            line.push(c);
        }
    }
    flush(&mut line, &mut had_comment, &mut out, false);
    out
}

/// Source with comments removed and whitespace reduced to what separates two identifier
/// characters: the same code written with other spacing or comments normalises identically.
pub fn normalize_code(src: &str) -> String {
    let classes = classify(src);
    let mut out = String::with_capacity(src.len());
    let mut pending_space = false;
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    for (i, c) in src.char_indices() {
        match classes[i] {
            Class::Comment => pending_space = true,
            Class::Literal => out.push(c),
            Class::Code if c.is_whitespace() => pending_space = true,
            Class::Code => {
                if pending_space && out.chars().last().is_some_and(ident) && ident(c) {
                    out.push(' ');
                }
                pending_space = false;
                out.push(c);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comments_are_stripped_and_strings_kept() {
        assert_eq!(
            strip_comments("a // one\n// two\n  b /* three */ + \"// not\"\n\nc"),
            "a\n  b  + \"// not\"\n\nc"
        );
        assert_eq!(strip_comments("x /* multi\nline */ y"), "x\n y");
    }

    #[test]
    fn masks_comments_and_literals_keeping_length() {
        let src =
            "let s = \"a { b\"; // }\n/* { /* } */ } */ let c = '{'; let l: &'a str = r#\"}\"#;";
        let m = mask(src);
        assert_eq!(m.len(), src.len());
        assert!(!m.contains('}') && !m.contains('{'), "{m}");
        assert!(m.contains("&'a str"), "lifetimes are kept: {m}");
        assert!(m.contains('\n'));
    }

    #[test]
    fn escaped_quotes_do_not_end_strings() {
        let m = mask(r#"let s = "x\"{"; let t = 1;"#);
        assert!(!m.contains('{'));
        assert!(m.ends_with("let t = 1;"));
    }

    #[test]
    fn unterminated_input_never_panics() {
        for s in [
            "\"abc", "/* open", "r#\"abc", "'", "'\\", "b", "br#", "é'", "'é",
        ] {
            let m = mask(s);
            assert_eq!(m.len(), s.len());
        }
    }

    #[test]
    fn matching_and_splitting() {
        let m = mask("f(a, (b, c), [d, e], {g, h}) x");
        let close = matching_close(&m, 1).unwrap();
        assert_eq!(&m[close..close + 1], ")");
        let parts: Vec<&str> = split_top_level(&m, 2, close, b',')
            .into_iter()
            .map(|(a, b)| m[a..b].trim())
            .collect();
        assert_eq!(parts, vec!["a", "(b, c)", "[d, e]", "{g, h}"]);
    }

    #[test]
    fn normalisation_ignores_whitespace_and_comments_only() {
        let a = normalize_code("let x = a + b; // why\nlet  y=\"a  b\";");
        let b = normalize_code("let x=a+b;\n/* note */ let y = \"a  b\" ;");
        assert_eq!(a, b);
        assert_ne!(
            normalize_code("let y = \"a b\";"),
            normalize_code("let y = \"ab\";")
        );
        assert_ne!(normalize_code("a b"), normalize_code("ab"));
    }

    #[test]
    fn slice_respects_char_boundaries() {
        let s = "aé";
        assert_eq!(slice(s, 0, 2), "aé");
        assert_eq!(slice(s, 2, 9), "é");
    }
}
