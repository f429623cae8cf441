//! Structural decoupling: the Reward Structural Units of a reward source (paper §3.1).
//!
//! Three stages, tried in order, each a linear scan of the masked source (see `host/src/scan.rs`):
//!
//! 1. the returned dictionary: the last `( total, rew_dict!{..} )` in `compute_reward`, whether it
//!    is the tail expression, a `return`, or the tail of a branch;
//! 2. a bound dictionary: the last `let rew_dict = rew_dict!{..};`;
//! 3. when no dictionary is written: `let` bindings named `reward_*`, `penalty_*`, `*_reward` or
//!    `*_penalty`, except the one returned as the total.
//!
//! Every unit comes with its expression and a standalone snippet: a function named after the unit
//! that holds the `let` statements, constants and helper functions the unit depends on, so the
//! snippet can be stored in the knowledge base, shown in a prompt, or compiled on its own.

use std::collections::BTreeSet;
use std::fmt;
use std::sync::LazyLock;

use regex::Regex;
use serde::{Deserialize, Serialize};

use crate::scan::{mask, matching_close, slice, split_top_level};
use crate::source::{ExtractError, extract_code};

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
    /// No code could be taken from the text.
    Extract(ExtractError),
    /// The code has no `fn compute_reward` with a body.
    NoFunction,
    /// None of the three stages found a unit.
    NoUnits,
}

impl fmt::Display for DecoupleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecoupleError::Extract(e) => write!(f, "{e}"),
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

/// Decouples a reward source or a whole reply (its fenced code block is taken first).
pub fn decouple(text: &str) -> Result<Decoupled, DecoupleError> {
    let code = extract_code(text).map_err(DecoupleError::Extract)?;
    decouple_source(&code)
}

/// Decouples reward source code.
pub fn decouple_source(src: &str) -> Result<Decoupled, DecoupleError> {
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
struct Item {
    name: String,
    start: usize,
    end: usize,
    idents: BTreeSet<String>,
}

/// A statement at the top level of `compute_reward`'s body.
struct Stmt {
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

    fn text(&self, a: usize, b: usize) -> &'a str {
        slice(self.src, a, b).trim()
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
            let key = self.text(a, a + arrow);
            let name = key.trim_matches('"').trim().to_string();
            let valid =
                !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !valid || units.iter().any(|u| u.name == name) {
                continue;
            }
            let value = self.text(a + arrow + 2, b).to_string();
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

    /// A standalone `fn` computing `value`, with the statements before index `before` and the
    /// top-level items it depends on.
    fn snippet(&self, name: &str, before: usize, value: &str) -> String {
        let mut needed = idents(value);
        let mut include = vec![false; self.stmts.len()];
        for i in (0..before.min(self.stmts.len())).rev() {
            let s = &self.stmts[i];
            let binds_needed = s.binds.iter().any(|b| needed.contains(b));
            let assigns_needed =
                s.init.is_none() && needed.iter().any(|n| assigns(&self.m[s.start..s.end], n));
            if binds_needed || assigns_needed {
                include[i] = true;
                if binds_needed {
                    for b in &s.binds {
                        needed.remove(b);
                    }
                }
                needed.extend(s.idents.iter().cloned());
            }
        }
        // Items referenced by the value or included statements, and transitively by items.
        let mut want: BTreeSet<String> = needed;
        let mut used = vec![false; self.items.len()];
        loop {
            let mut grew = false;
            for (k, it) in self.items.iter().enumerate() {
                if !used[k] && want.contains(&it.name) {
                    used[k] = true;
                    want.extend(it.idents.iter().cloned());
                    grew = true;
                }
            }
            if !grew {
                break;
            }
        }
        // A value that is just the binding of the last included `let` reads better as that
        // let's initialiser: `fn u(o) -> f32 { e }` rather than `{ let u = e; u }`.
        let mut value = value.trim().to_string();
        if let Some(last) = include.iter().rposition(|&x| x) {
            let s = &self.stmts[last];
            let plain_let = s.binds.len() == 1
                && s.binds[0] == value
                && !self.m[s.start..s.end].contains("mut ");
            if let (true, Some(init)) = (plain_let, s.init) {
                value = self
                    .text(init, s.end)
                    .trim()
                    .trim_end_matches(';')
                    .trim()
                    .to_string();
                include[last] = false;
            }
        }
        let mut out = String::new();
        for (k, it) in self.items.iter().enumerate() {
            if used[k] {
                out.push_str(self.text(it.start, it.end));
                out.push_str("\n\n");
            }
        }
        let mut fname = sanitize_ident(name);
        if self.items.iter().any(|it| it.name == fname) {
            fname.push_str("_unit");
        }
        out.push_str(&format!("fn {fname}({}: &Obs) -> f32 {{\n", self.param));
        for (i, s) in self.stmts.iter().enumerate() {
            if include[i] {
                out.push_str("    ");
                out.push_str(self.text(s.start, s.end));
                out.push('\n');
            }
        }
        out.push_str("    ");
        out.push_str(&value);
        out.push_str("\n}\n");
        out
    }
}

/// Brace depth at every byte of the masked text (depth before the byte).
fn brace_depths(m: &str) -> Vec<u32> {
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
fn top_level_items(m: &str, depth: &[u32], skip: (usize, usize)) -> Vec<Item> {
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
            start: whole.start(),
            end,
            idents: idents(&m[whole.end()..end]),
        });
    }
    out
}

/// The first `c` at bracket depth 0 at or after `from`.
fn find_top_level(m: &str, from: usize, c: u8) -> Option<usize> {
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
fn enclosing_open(m: &str, at: usize, floor: usize) -> Option<usize> {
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
fn top_level_assign(text: &str) -> Option<usize> {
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
fn idents(m: &str) -> BTreeSet<String> {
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
fn assigns(stmt: &str, name: &str) -> bool {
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
fn sanitize_ident(name: &str) -> String {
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

#[cfg(test)]
mod tests {
    use super::*;

    const STAGE1: &str = r#"
const DIST_SCALE: f32 = 0.5; // metres
const VEL_W: f32 = 0.05;

fn dist(o: &Obs) -> f32 {
    (o.ball_pos - o.target_pos).norm()
}

fn unused() -> f32 { 1.0 }

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let d = dist(o);
    let label = "not { a brace }"; // } in a comment {
    let distance_reward = (-d / DIST_SCALE).exp();
    let velocity_penalty = -VEL_W
        * o.ball_vel.norm_squared();
    let shaped = if d < 0.1 { 1.0 } else { 0.0 };
    let total = distance_reward + velocity_penalty + shaped;
    (total, rew_dict! {
        "distance_reward" => distance_reward,
        "velocity_penalty" => velocity_penalty,
        "near_bonus" => { let k = 2.0; k * shaped },
    })
}
"#;

    #[test]
    fn stage1_finds_the_returned_dictionary() {
        let d = decouple(STAGE1).unwrap();
        assert_eq!(d.stage, 1);
        let names: Vec<_> = d.units.iter().map(|u| u.name.as_str()).collect();
        assert_eq!(
            names,
            vec!["distance_reward", "velocity_penalty", "near_bonus"]
        );
        assert_eq!(d.units[0].expr, "(-d / DIST_SCALE).exp()");
        assert_eq!(
            d.units[1].expr,
            "-VEL_W\n        * o.ball_vel.norm_squared()"
        );
        assert_eq!(d.units[2].expr, "{ let k = 2.0; k * shaped }");
    }

    #[test]
    fn snippets_hold_exactly_their_dependencies() {
        let d = decouple(STAGE1).unwrap();
        let s = &d.units[0].snippet;
        assert!(s.contains("const DIST_SCALE: f32 = 0.5;"), "{s}");
        assert!(s.contains("fn dist(o: &Obs) -> f32"), "{s}");
        assert!(s.contains("let d = dist(o);"), "{s}");
        assert!(s.contains("fn distance_reward(o: &Obs) -> f32 {"), "{s}");
        assert!(
            !s.contains("VEL_W") && !s.contains("unused") && !s.contains("label"),
            "{s}"
        );
        let s = &d.units[2].snippet;
        assert!(s.contains("let shaped = if d < 0.1"), "{s}");
        assert!(
            s.contains("let d = dist(o);") && !s.contains("DIST_SCALE"),
            "{s}"
        );
    }

    #[test]
    fn a_bound_value_becomes_the_snippets_tail() {
        let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let k = 2.0;\n    let up_reward = k * o.x;\n    (up_reward, rew_dict! { \"up_reward\" => up_reward })\n}\n";
        let d = decouple(src).unwrap();
        assert_eq!(
            d.units[0].snippet,
            "fn up_reward(o: &Obs) -> f32 {\n    let k = 2.0;\n    k * o.x\n}\n"
        );
    }

    #[test]
    fn stage1_takes_the_last_return_and_accepts_return_statements() {
        let src = r#"pub fn compute_reward(obs: &Obs) -> (f32, RewDict) {
            if obs.x > 1.0 { return (0.0, rew_dict!{ "early" => 0.0 }); }
            let a_reward = obs.x;
            return (a_reward, rew_dict!{ "a_reward" => a_reward, });
        }"#;
        let d = decouple(src).unwrap();
        assert_eq!(d.stage, 1);
        assert_eq!(d.units.len(), 1);
        assert_eq!(d.units[0].name, "a_reward");
        assert!(
            d.units[0]
                .snippet
                .starts_with("fn a_reward(obs: &Obs) -> f32 {"),
            "{}",
            d.units[0].snippet
        );
    }

    #[test]
    fn stage2_finds_a_bound_dictionary() {
        let src = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n  let up = o.up.z;\n  let rew_dict = rew_dict!{ \"upright\" => up };\n  (up, rew_dict)\n}\n```";
        let d = decouple(src).unwrap();
        assert_eq!(d.stage, 2);
        assert_eq!(d.units[0].name, "upright");
        assert_eq!(d.units[0].expr, "o.up.z");
    }

    #[test]
    fn stage3_uses_names_and_skips_the_total() {
        let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let reward_upright = o.pole_angle.cos();
            let cart_penalty = -0.1 *
                o.cart_pos.abs();
            let helper = 3.0;
            let mut total_reward = reward_upright + cart_penalty;
            total_reward += helper;
            (total_reward, RewDict::empty())
        }"#;
        let d = decouple(src).unwrap();
        assert_eq!(d.stage, 3);
        let names: Vec<_> = d.units.iter().map(|u| u.name.as_str()).collect();
        assert_eq!(names, vec!["reward_upright", "cart_penalty"]);
        assert_eq!(d.units[1].expr, "-0.1 *\n                o.cart_pos.abs()");
    }

    #[test]
    fn mutations_of_dependencies_are_kept() {
        let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let mut bonus = 0.0;
            if o.x > 0.0 { bonus += 1.0; }
            bonus *= 2.0;
            let t = bonus;
            (t, rew_dict!{ "bonus" => bonus })
        }"#;
        let d = decouple(src).unwrap();
        let s = &d.units[0].snippet;
        assert!(
            s.contains("let mut bonus = 0.0;")
                && s.contains("bonus *= 2.0;")
                && s.contains("if o.x > 0.0"),
            "{s}"
        );
        assert!(!s.contains("let t"), "{s}");
    }

    #[test]
    fn nothing_found_is_an_error() {
        assert_eq!(
            decouple(
                "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { let x = 1.0; (x, RewDict::empty()) }"
            ),
            Err(DecoupleError::NoUnits)
        );
        assert_eq!(
            decouple("```rust\nfn other() {}\n```"),
            Err(DecoupleError::NoFunction)
        );
        assert!(matches!(
            decouple("no code here"),
            Err(DecoupleError::Extract(_))
        ));
    }

    #[test]
    fn closures_and_strings_with_braces_inside_values() {
        let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let f = |x: f32| { x * 2.0 };
            let s = "}{";
            (f(1.0), rew_dict!{ "closure_reward" => f(o.x), "str_reward" => if s.len() > 1 { 1.0 } else { 0.0 } })
        }"#;
        let d = decouple(src).unwrap();
        assert_eq!(d.units.len(), 2);
        assert!(
            d.units[0].snippet.contains("let f = |x: f32| { x * 2.0 };"),
            "{}",
            d.units[0].snippet
        );
        assert!(
            d.units[1].snippet.contains(r#"let s = "}{";"#),
            "{}",
            d.units[1].snippet
        );
    }
}
