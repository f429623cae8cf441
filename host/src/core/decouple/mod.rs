//! Structural decoupling: the Reward Structural Units of a reward source (paper §3.1).
//!
//! Three stages, tried in order, each a linear scan of the masked source (see `util/scan.rs`):
//!
//! 1. the returned dictionary: the last `( total, rew_dict!{..} )` in `compute_reward`, whether it
//!    is the tail expression, a `return`, or the tail of a branch;
//! 2. a bound dictionary: the last `let rew_dict = rew_dict!{..};`;
//! 3. when no dictionary is written: `let` bindings named `reward_*`, `penalty_*`, `*_reward` or
//!    `*_penalty`, except the one returned as the total.
//!
//! Every unit comes with its expression and a standalone snippet: a function named after the unit
//! that holds the `let` statements, constants and helper functions the unit depends on, so the
//! snippet can be stored in the knowledge base, shown in a prompt, or compiled on its own
//! (`snippet.rs`). The text helpers the stages share are in `text.rs`.

mod snippet;
#[cfg(test)]
mod tests;
mod text;

use std::collections::BTreeSet;
use std::fmt;
use std::sync::LazyLock;

use regex::Regex;
use serde::{Deserialize, Serialize};

use crate::util::scan::{mask, matching_close, slice, split_top_level, strip_comments};
use text::{brace_depths, enclosing_open, idents, top_level_assign, top_level_items};

/// One Reward Structural Unit found in a reward.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Unit {
    /// The unit's name (its `rew_dict!` key or binding name).
    pub name: String,
    /// The expression that computes it, as written.
    pub expr: String,
    /// A standalone function computing the unit, with the statements, constants and helpers it
    /// depends on.
    pub snippet: String,
}

/// The result of decoupling one reward.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Decoupled {
    /// Which stage found the units: 1, 2 or 3.
    pub stage: u8,
    /// The units, in source order.
    pub units: Vec<Unit>,
}

/// Why decoupling found nothing.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecoupleError {
    /// The code has no `fn compute_reward` with a body.
    NoFunction,
    /// None of the three stages found a unit.
    NoUnits,
}

impl fmt::Display for DecoupleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecoupleError::NoFunction => write!(f, "no `fn compute_reward` with a body was found"),
            DecoupleError::NoUnits => write!(
                f,
                "no reward units found: return `(total, rew_dict! {{ \"name\" => value, .. }})`, bind `let rew_dict = rew_dict! {{..}};`, \
                 or name bindings reward_*, penalty_*, *_reward, *_penalty"
            ),
        }
    }
}

impl std::error::Error for DecoupleError {}

static RE_COMPUTE: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"\bfn\s+compute_reward\b").unwrap());
static RE_PARAM: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"^\(\s*(?:mut\s+)?([A-Za-z_][A-Za-z0-9_]*)\s*:").unwrap());
static RE_DICT: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"\brew_dict\s*!\s*[\{\(\[]").unwrap());
static RE_BOUND: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"\blet\s+(?:mut\s+)?([A-Za-z_][A-Za-z0-9_]*)\s*(?::\s*RewDict\s*)?=\s*rew_dict\s*!\s*[\{\(\[]").unwrap()
});
static RE_ITEM: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(
        r"(?:\bpub(?:\s*\([^)]*\))?\s+)?\b(?:(const)\s+fn|(fn)|(const))\s+([A-Za-z_][A-Za-z0-9_]*)",
    )
    .unwrap()
});
static RE_LET: LazyLock<Regex> = LazyLock::new(|| Regex::new(r"^let\s+(mut\s+)?").unwrap());
static RE_IDENT: LazyLock<Regex> = LazyLock::new(|| Regex::new(r"[A-Za-z_][A-Za-z0-9_]*").unwrap());
static RE_HEURISTIC: LazyLock<Regex> = LazyLock::new(|| {
    Regex::new(r"^(?:reward_[A-Za-z0-9_]+|penalty_[A-Za-z0-9_]+|[A-Za-z0-9_]+_reward|[A-Za-z0-9_]+_penalty)$").unwrap()
});

/// Decouples reward source code (a reply's code block is taken out first by
/// `compiler::unwrap::extract_code`).
pub fn decouple(src: &str) -> Result<Decoupled, DecoupleError> {
    let m = mask(src);
    let ctx = Context::new(src, &m)?;
    if let Some(units) = ctx.stage1() {
        return Ok(Decoupled { stage: 1, units });
    }
    if let Some(units) = ctx.stage2() {
        return Ok(Decoupled { stage: 2, units });
    }
    if let Some(units) = ctx.stage3() {
        return Ok(Decoupled { stage: 3, units });
    }
    Err(DecoupleError::NoUnits)
}

/// A top-level `fn` or `const` of the source.
pub(super) struct Item {
    name: String,
    /// A `fn` (not a `const`).
    is_fn: bool,
    start: usize,
    end: usize,
    idents: BTreeSet<String>,
}

/// A statement at the top level of `compute_reward`'s body.
pub(super) struct Stmt {
    start: usize,
    end: usize,
    /// Names bound when this is a `let`.
    binds: Vec<String>,
    /// For a `let`: where the initialiser starts (after `=`).
    init: Option<usize>,
    idents: BTreeSet<String>,
}

struct Context<'a> {
    src: &'a str,
    m: &'a str,
    body: (usize, usize),
    param: String,
    items: Vec<Item>,
    stmts: Vec<Stmt>,
}

impl<'a> Context<'a> {
    fn new(src: &'a str, m: &'a str) -> Result<Context<'a>, DecoupleError> {
        let depth = brace_depths(m);
        let f = RE_COMPUTE
            .find_iter(m)
            .find(|f| depth[f.start()] == 0)
            .ok_or(DecoupleError::NoFunction)?;
        let open = m[f.end()..]
            .find('{')
            .map(|p| f.end() + p)
            .ok_or(DecoupleError::NoFunction)?;
        let close = matching_close(m, open).ok_or(DecoupleError::NoFunction)?;
        let sig = &m[f.end()..open];
        let param = sig
            .find('(')
            .and_then(|p| RE_PARAM.captures(&sig[p..]))
            .map(|c| c[1].to_string())
            .unwrap_or_else(|| "o".to_string());
        let items = top_level_items(m, &depth, (f.start(), close));
        let mut ctx = Context {
            src,
            m,
            body: (open + 1, close),
            param,
            items,
            stmts: Vec::new(),
        };
        ctx.stmts = ctx.split_statements();
        Ok(ctx)
    }

    /// The source between two positions of the mask (never inside a comment or a literal),
    /// with its comments stripped and trimmed.
    fn text(&self, a: usize, b: usize) -> String {
        strip_comments(slice(self.src, a, b)).trim().to_string()
    }

    /// Splits the body into top-level statements; the tail expression is the last one.
    fn split_statements(&self) -> Vec<Stmt> {
        let b = self.m.as_bytes();
        let (from, to) = self.body;
        let mut out = Vec::new();
        let mut depth = 0i64;
        let mut start = from;
        let mut j = from;
        while j < to {
            let c = b[j];
            match c {
                b'(' | b'[' | b'{' => depth += 1,
                b')' | b']' | b'}' => {
                    depth -= 1;
                    if depth == 0 && c == b'}' && self.block_statement_ends(start, j + 1) {
                        self.push_stmt(&mut out, start, j + 1);
                        start = j + 1;
                    }
                }
                b';' if depth == 0 => {
                    self.push_stmt(&mut out, start, j + 1);
                    start = j + 1;
                }
                _ => {}
            }
            j += 1;
        }
        self.push_stmt(&mut out, start, to);
        out
    }

    /// Does a statement starting at `start` end with the block closing at `end`? True for `if`,
    /// `for`, `while`, `loop`, `match` and plain blocks not followed by `else` or an operator.
    fn block_statement_ends(&self, start: usize, end: usize) -> bool {
        let head = self.m[start..end].trim_start();
        let block_like = [
            "if ", "if(", "for ", "while ", "loop", "match ", "{", "unsafe",
        ]
        .iter()
        .any(|k| head.starts_with(k));
        if !block_like {
            return false;
        }
        let rest = self.m[end..self.body.1].trim_start();
        !(rest.starts_with("else")
            || rest.starts_with('.')
            || rest.starts_with('?')
            || rest.starts_with(';')
            || rest.starts_with(|c: char| "+-*/%&|^<>=".contains(c)))
    }

    fn push_stmt(&self, out: &mut Vec<Stmt>, start: usize, end: usize) {
        let text = &self.m[start..end];
        let lead = text.len() - text.trim_start().len();
        let start = start + lead;
        let text = text.trim();
        if text.is_empty() || text == ";" {
            return;
        }
        let mut binds = Vec::new();
        let mut init = None;
        if let Some(l) = RE_LET.find(text) {
            // Pattern up to `=` (not `==`, `=>`) at depth 0; for `let x: T = e`, up to `:`.
            if let Some(eq) = top_level_assign(text) {
                let pattern = &text[l.end()..eq];
                let pattern = pattern.split(':').next().unwrap_or(pattern);
                binds = RE_IDENT
                    .find_iter(pattern)
                    .map(|i| i.as_str().to_string())
                    .filter(|i| i != "mut" && i != "ref" && i != "_")
                    .collect();
                init = Some(start + eq + 1);
            }
        }
        out.push(Stmt {
            start,
            end: start + text.len(),
            binds,
            init,
            idents: idents(text),
        });
    }

    /// Stage 1: the last `( total, rew_dict!{..} )` tuple in the body.
    fn stage1(&self) -> Option<Vec<Unit>> {
        let (from, to) = self.body;
        let body = &self.m[from..to];
        let mut best = None;
        for d in RE_DICT.find_iter(body) {
            let at = from + d.start();
            let before = self.m[from..at].trim_end();
            if !before.ends_with(',') {
                continue;
            }
            // The enclosing group must be a 2-tuple whose second element is this dictionary.
            let Some(open) = enclosing_open(self.m, at, from) else {
                continue;
            };
            if self.m.as_bytes()[open] != b'(' {
                continue;
            }
            let Some(close) = matching_close(self.m, open) else {
                continue;
            };
            let parts = split_top_level(self.m, open + 1, close, b',');
            let parts: Vec<_> = parts
                .into_iter()
                .filter(|(a, b)| !self.m[*a..*b].trim().is_empty())
                .collect();
            if parts.len() == 2
                && self.m[parts[1].0..parts[1].1]
                    .trim_start()
                    .starts_with("rew_dict")
            {
                best = Some(from + d.end() - 1);
            }
        }
        let open = best?;
        let units = self.dict_units(open);
        (!units.is_empty()).then_some(units)
    }

    /// Stage 2: the last `let rew_dict = rew_dict!{..};` (any binding name; `rew_dict` preferred).
    fn stage2(&self) -> Option<Vec<Unit>> {
        let (from, to) = self.body;
        let body = &self.m[from..to];
        let found: Vec<_> = RE_BOUND.captures_iter(body).collect();
        let pick = found
            .iter()
            .rev()
            .find(|c| &c[1] == "rew_dict")
            .or(found.last())?;
        let open = from + pick.get(0)?.end() - 1;
        let units = self.dict_units(open);
        (!units.is_empty()).then_some(units)
    }

    /// Stage 3: heuristically named bindings, leaving out the one returned as the total.
    fn stage3(&self) -> Option<Vec<Unit>> {
        let total = self.returned_total();
        let mut units: Vec<Unit> = Vec::new();
        for (i, s) in self.stmts.iter().enumerate() {
            let (Some(init), [name]) = (s.init, s.binds.as_slice()) else {
                continue;
            };
            if !RE_HEURISTIC.is_match(name) || total.as_deref() == Some(name.as_str()) {
                continue;
            }
            let expr = self
                .text(init, s.end)
                .trim_end_matches(';')
                .trim()
                .to_string();
            let snippet = self.snippet(name, i + 1, name);
            units.retain(|u| &u.name != name);
            units.push(Unit {
                name: name.clone(),
                expr,
                snippet,
            });
        }
        (!units.is_empty()).then_some(units)
    }

    /// The identifier returned as the total: `(x, ..)` or `return (x, ..)` or a tail `x`.
    fn returned_total(&self) -> Option<String> {
        let tail = self.stmts.last()?;
        let t = self.m[tail.start..tail.end]
            .trim()
            .trim_end_matches(';')
            .trim();
        let t = t.strip_prefix("return").map(str::trim).unwrap_or(t);
        let inner = t.strip_prefix('(').unwrap_or(t);
        let first = inner.split(',').next()?.trim();
        RE_IDENT
            .find(first)
            .filter(|m| m.as_str() == first)
            .map(|m| m.as_str().to_string())
    }

    /// Units of the dictionary whose opening bracket is at `open`.
    fn dict_units(&self, open: usize) -> Vec<Unit> {
        let Some(close) = matching_close(self.m, open) else {
            return Vec::new();
        };
        // Statements strictly before the one holding the dictionary may be dependencies.
        let stmt_index = self
            .stmts
            .iter()
            .position(|s| s.start <= open && open < s.end)
            .unwrap_or(self.stmts.len());
        let mut units: Vec<Unit> = Vec::new();
        for (a, b) in split_top_level(self.m, open + 1, close, b',') {
            let entry = &self.m[a..b];
            let Some(arrow) = entry.find("=>") else {
                continue;
            };
            // The key is the string literal before `=>`: its quotes survive masking, so comments
            // around it (the mask blanks them) cannot be mistaken for it.
            let key = &entry[..arrow];
            let (Some(q1), Some(q2)) = (key.find('"'), key.rfind('"')) else {
                continue;
            };
            if q2 <= q1 {
                continue;
            }
            let name = slice(self.src, a + q1 + 1, a + q2).to_string();
            if !crate::reward::is_valid_unit_name(&name) || units.iter().any(|u| u.name == name) {
                continue;
            }
            let value = self.text(a + arrow + 2, b);
            let expr = self
                .resolve_bare_ident(&value, stmt_index)
                .unwrap_or_else(|| value.clone());
            let snippet = self.snippet(&name, stmt_index, &value);
            units.push(Unit {
                name,
                expr,
                snippet,
            });
        }
        units
    }

    /// For a value that is a bare identifier bound by a single-name `let`, that let's initialiser.
    fn resolve_bare_ident(&self, value: &str, before: usize) -> Option<String> {
        let s = self.stmts[..before.min(self.stmts.len())]
            .iter()
            .rev()
            .find(|s| s.binds.iter().any(|b| b == value))?;
        if s.binds.len() != 1 {
            return None;
        }
        Some(
            self.text(s.init?, s.end)
                .trim_end_matches(';')
                .trim()
                .to_string(),
        )
    }
}
