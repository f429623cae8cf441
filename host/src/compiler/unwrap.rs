//! Taking reward source out of a file or a language model's reply.
//!
//! A reply usually wraps the code in a fenced block (```` ```rust ````); a `.rs` file is the code
//! itself. [`extract_code`] accepts both and says plainly when a reply has no code.

use std::fmt;

/// Why no reward source could be taken from a text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExtractError {
    /// The text is empty or whitespace.
    Empty,
    /// A fenced block was opened and never closed: the reply was probably cut off.
    Unterminated {
        /// 1-based line of the opening fence.
        line: usize,
    },
    /// No fenced Rust block and no `compute_reward` in the text.
    NoCode,
}

impl fmt::Display for ExtractError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExtractError::Empty => write!(f, "the reply is empty"),
            ExtractError::Unterminated { line } => write!(
                f,
                "the code block opened at line {line} is never closed with ``` (the reply looks truncated)"
            ),
            ExtractError::NoCode => write!(
                f,
                "the reply has no ```rust code block and no `fn compute_reward`; answer with one ```rust block holding the reward"
            ),
        }
    }
}

impl std::error::Error for ExtractError {}

/// The reward source in `text`: the fenced Rust block that defines `fn compute_reward` (else
/// one that mentions it, else the first fenced Rust block), or the whole text when it has no
/// fences but defines `compute_reward`.
pub fn extract_code(text: &str) -> Result<String, ExtractError> {
    if text.trim().is_empty() {
        return Err(ExtractError::Empty);
    }
    let blocks = fenced_blocks(text)?;
    let rusty: Vec<&Block> = blocks.iter().filter(|b| b.is_rust()).collect();
    if let Some(b) = rusty
        .iter()
        .find(|b| defines_compute_reward(&b.body))
        .or_else(|| rusty.iter().find(|b| b.body.contains("compute_reward")))
        .or(rusty.first())
    {
        return Ok(b.body.clone());
    }
    if text.contains("fn compute_reward") {
        return Ok(text.to_string());
    }
    Err(ExtractError::NoCode)
}

fn defines_compute_reward(code: &str) -> bool {
    let m = crate::util::scan::mask(code);
    let mut rest = m.as_str();
    while let Some(p) = rest.find("fn") {
        let before_ok = rest[..p]
            .chars()
            .last()
            .is_none_or(|c| !(c.is_alphanumeric() || c == '_'));
        let after = rest[p + 2..].trim_start();
        if before_ok
            && rest[p + 2..].starts_with(char::is_whitespace)
            && after.starts_with("compute_reward")
        {
            let tail = &after["compute_reward".len()..];
            if !tail.starts_with(|c: char| c.is_alphanumeric() || c == '_') {
                return true;
            }
        }
        rest = &rest[p + 2..];
    }
    false
}

struct Block {
    lang: String,
    body: String,
}

impl Block {
    fn is_rust(&self) -> bool {
        matches!(self.lang.as_str(), "rust" | "rs" | "")
    }
}

fn fenced_blocks(text: &str) -> Result<Vec<Block>, ExtractError> {
    let mut blocks = Vec::new();
    let mut open: Option<(usize, String, usize)> = None; // (line, lang, fence length)
    let mut body = String::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let ticks = trimmed.chars().take_while(|&c| c == '`').count();
        match &open {
            None if ticks >= 3 => {
                let lang = trimmed[ticks..]
                    .trim()
                    .split(|c: char| c.is_whitespace() || c == ',')
                    .next()
                    .unwrap_or("");
                open = Some((i + 1, lang.to_ascii_lowercase(), ticks));
                body.clear();
            }
            Some((_, lang, n)) if ticks >= *n && trimmed[ticks..].trim().is_empty() => {
                blocks.push(Block {
                    lang: lang.clone(),
                    body: std::mem::take(&mut body),
                });
                open = None;
            }
            // A fence with a language tag while a block is open: the first block was never
            // closed and a new one starts.
            Some((_, lang, n)) if ticks >= *n => {
                blocks.push(Block {
                    lang: lang.clone(),
                    body: std::mem::take(&mut body),
                });
                let tag = trimmed[ticks..]
                    .trim()
                    .split(|c: char| c.is_whitespace() || c == ',')
                    .next()
                    .unwrap_or("");
                open = Some((i + 1, tag.to_ascii_lowercase(), ticks));
            }
            Some(_) => {
                body.push_str(line);
                body.push('\n');
            }
            None => {}
        }
    }
    if let Some((line, lang, _)) = open {
        let block = Block { lang, body };
        // An unclosed block whose code is whole (the model only forgot the closing fence) is the
        // code; a cut-off one matters only when no other Rust block closed.
        if block.is_rust()
            && syn::parse_file(&block.body).is_ok()
            && defines_compute_reward(&block.body)
        {
            blocks.push(block);
        } else if block.is_rust() && !blocks.iter().any(|b| b.is_rust()) {
            return Err(ExtractError::Unterminated { line });
        }
    }
    Ok(blocks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn takes_the_rust_block_with_compute_reward() {
        let reply = "Here is a helper:\n```rust\nfn helper() {}\n```\nAnd the reward:\n```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) { todo!() }\n```\nDone.";
        assert_eq!(
            extract_code(reply).unwrap(),
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { todo!() }\n"
        );
    }

    #[test]
    fn the_block_that_defines_the_reward_wins_over_one_that_calls_it() {
        let reply = "Usage:\n```rust\nlet (t, d) = compute_reward(&o);\n```\n```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict!{}) }\n```";
        assert!(
            extract_code(reply)
                .unwrap()
                .starts_with("pub fn compute_reward")
        );
    }

    #[test]
    fn an_unclosed_block_that_is_whole_is_used_and_a_new_fence_ends_the_last() {
        let whole = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    (0.0, rew_dict!{})\n}\n";
        assert!(extract_code(whole).unwrap().contains("rew_dict!{}"));
        let two = "```rust\nconst K: f32 = 1.0;\n```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) { (K, rew_dict!{}) }\n```";
        assert!(
            extract_code(two)
                .unwrap()
                .starts_with("pub fn compute_reward")
        );
    }

    #[test]
    fn skips_blocks_in_other_languages() {
        let reply =
            "```python\ndef compute_reward(): pass\n```\n```rs\nfn compute_reward() {}\n```";
        assert_eq!(extract_code(reply).unwrap(), "fn compute_reward() {}\n");
    }

    #[test]
    fn plain_source_is_taken_whole() {
        let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict!{}) }\n";
        assert_eq!(extract_code(src).unwrap(), src);
    }

    #[test]
    fn says_why_there_is_no_code() {
        assert_eq!(extract_code("  \n"), Err(ExtractError::Empty));
        assert_eq!(
            extract_code("I cannot help with that."),
            Err(ExtractError::NoCode)
        );
        let cut = "Sure!\n```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x =";
        assert_eq!(
            extract_code(cut),
            Err(ExtractError::Unterminated { line: 2 })
        );
        assert!(
            extract_code(cut)
                .unwrap_err()
                .to_string()
                .contains("truncated")
        );
    }
}
