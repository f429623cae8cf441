//! A unit's standalone snippet: a function named after the unit holding the statements, constants
//! and helper functions its value depends on, so it compiles on its own.

use std::collections::BTreeSet;

use super::Context;
use super::text::{assigns, idents, sanitize_ident};

impl Context<'_> {
    /// A standalone `fn` computing `value`, with the statements before index `before` and the
    /// top-level items it depends on.
    pub(super) fn snippet(&self, name: &str, before: usize, value: &str) -> String {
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
        // A unit that is a call of one of the reward's unit functions, `f(o)`, with nothing else
        // around it, is that function: its snippet is the function itself (last, after what it
        // needs), so a knowledge-base unit reused by a call is the same record again.
        let only_call = if include.iter().all(|x| !x) {
            value
                .strip_suffix(&format!("({})", self.param))
                .filter(|f| {
                    !f.is_empty() && f.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                })
                .and_then(|f| self.items.iter().position(|it| it.name == f && it.is_fn))
        } else {
            None
        };
        let mut out = String::new();
        for (k, it) in self.items.iter().enumerate() {
            if used[k] && Some(k) != only_call {
                out.push_str(&self.text(it.start, it.end));
                out.push_str("\n\n");
            }
        }
        if let Some(k) = only_call {
            let it = &self.items[k];
            out.push_str(&self.text(it.start, it.end));
            out.push('\n');
            return out;
        }
        let mut fname = sanitize_ident(name);
        if self.items.iter().any(|it| it.name == fname) {
            fname.push_str("_unit");
        }
        out.push_str(&format!("fn {fname}({}: &Obs) -> f32 {{\n", self.param));
        for (i, s) in self.stmts.iter().enumerate() {
            if include[i] {
                out.push_str("    ");
                out.push_str(&self.text(s.start, s.end));
                out.push('\n');
            }
        }
        out.push_str("    ");
        out.push_str(&value);
        out.push_str("\n}\n");
        out
    }
}
