//! What language models write that has one clear meaning, rewritten into the reward format
//! before validation, each rewrite recorded so a run shows which ones fired.
//!
//! The rewrites splice the text at `syn` span byte ranges and keep every line where it was
//! (deleted text is blanked, insertions stay on their line, injected code goes at the end), so
//! rustc's and the validator's line numbers are still the model's own:
//!
//! - `use sdkre_sdk::...;` lines are blanked (the prelude is already in scope); the invented names
//!   `RewardDict` and `reward_dict!` become `RewDict` and `rew_dict!`;
//! - `fn compute_reward` without `pub` gets it;
//! - a reward that returns only its dictionary gets the total the prompt promises: the sum of its
//!   units (`(d.total(), d)`), whether the signature says `-> RewDict` or a bare `rew_dict!` is
//!   returned;
//! - dictionary entries written `"name": value`, `name => value` or `"name" = value` become
//!   `"name" => value`;
//! - `std::clamp(x, lo, hi)` (no such function) becomes `f32::clamp(x, lo, hi)`;
//! - knowledge-base units the prompt showed and the reward calls without defining are appended
//!   (a function the reward defines itself wins);
//! - a unit function used as a value (`let total = upright + tilt_penalty;`) is called with the
//!   observation: `upright(o)`.
//!
//! Anything that does not parse is left alone: the validator then reports it precisely.

use std::collections::{BTreeMap, BTreeSet};

use proc_macro2::Span;
use syn::parse::{ParseStream, Parser};
use syn::spanned::Spanned;
use syn::visit::Visit;
use syn::{Expr, Token};

/// A unit the prompt showed: its name and its standalone snippet (`fn NAME(o: &Obs) -> f32`
/// last, the items it needs before it).
#[derive(Clone, Copy, Debug)]
pub struct KnownUnit<'a> {
    /// The unit's name in the knowledge base.
    pub name: &'a str,
    /// Its snippet, as the prompt showed it.
    pub snippet: &'a str,
}

/// A normalised reward source and what was changed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Normalized {
    /// The source to validate and compile.
    pub code: String,
    /// One line per rewrite, in source order.
    pub edits: Vec<String>,
}

/// One splice: replace `range` of the source by `text`.
struct Edit {
    start: usize,
    end: usize,
    text: String,
}

/// Rewrites `code` (see the module docs); `known` are the units the prompt showed.
pub fn normalize(code: &str, known: &[KnownUnit<'_>]) -> Normalized {
    let mut out = Normalized {
        code: code.to_string(),
        edits: Vec::new(),
    };
    // Each pass re-parses the result of the one before, so spans always fit the text.
    for pass in [syntax_pass as Pass, calls_pass] {
        let Ok(file) = syn::parse_file(&out.code) else {
            break;
        };
        let (edits, notes) = pass(&out.code, &file, known);
        out.code = apply(&out.code, edits);
        for n in notes {
            if !out.edits.contains(&n) {
                out.edits.push(n);
            }
        }
    }
    out
}

type Pass = fn(&str, &syn::File, &[KnownUnit<'_>]) -> (Vec<Edit>, Vec<String>);

/// Applies non-overlapping splices (a splice overlapping an earlier one is dropped).
fn apply(code: &str, mut edits: Vec<Edit>) -> String {
    edits.sort_by_key(|e| (e.start, e.end));
    let mut out = String::with_capacity(code.len() + 64);
    let mut at = 0;
    for e in edits {
        if e.start < at || e.end > code.len() {
            continue;
        }
        out.push_str(&code[at..e.start]);
        out.push_str(&e.text);
        at = e.end;
    }
    out.push_str(&code[at..]);
    out
}

fn range(span: Span) -> (usize, usize) {
    let r = span.byte_range();
    (r.start, r.end)
}

/// The text of `code` in `(start, end)` with everything but newlines blanked.
fn blank(code: &str, start: usize, end: usize) -> String {
    code[start..end]
        .chars()
        .map(|c| if c == '\n' { '\n' } else { ' ' })
        .collect()
}

fn first_line(s: &str) -> String {
    let l = s.lines().next().unwrap_or("").trim();
    if l.len() > 60 {
        format!("{}...", &l[..l.floor_char_boundary(57)])
    } else {
        l.to_string()
    }
}

fn compute_reward(file: &syn::File) -> Option<&syn::ItemFn> {
    file.items.iter().find_map(|i| match i {
        syn::Item::Fn(f) if f.sig.ident == "compute_reward" => Some(f),
        _ => None,
    })
}

/// Pass 1: imports, names, `pub`, the dictionary-only return, dictionary entries, `std::clamp`.
fn syntax_pass(code: &str, file: &syn::File, _known: &[KnownUnit<'_>]) -> (Vec<Edit>, Vec<String>) {
    let mut edits = Vec::new();
    let mut notes = Vec::new();
    for item in &file.items {
        if let syn::Item::Use(u) = item
            && use_root(&u.tree) == Some("sdkre_sdk")
            && !use_leaves(&u.tree)
                .iter()
                .any(|l| l == "math" || l == "MAX_UNITS")
        {
            let (s, e) = range(u.span());
            notes.push(format!(
                "removed `{}` (the SDK prelude is already in scope)",
                first_line(&code[s..e])
            ));
            edits.push(Edit {
                start: s,
                end: e,
                text: blank(code, s, e),
            });
        }
    }
    let mut names = Names::default();
    names.visit_file(file);
    for (span, from, to) in names.found {
        let (s, e) = range(span);
        edits.push(Edit {
            start: s,
            end: e,
            text: to.to_string(),
        });
        notes.push(format!("renamed `{from}` to `{to}`"));
    }
    if let Some(f) = compute_reward(file) {
        match &f.vis {
            syn::Visibility::Public(_) => {}
            syn::Visibility::Inherited => {
                let (s, _) = range(f.sig.fn_token.span);
                edits.push(Edit {
                    start: s,
                    end: s,
                    text: "pub ".into(),
                });
                notes.push("made `compute_reward` `pub`".into());
            }
            syn::Visibility::Restricted(r) => {
                let (s, e) = range(r.span());
                edits.push(Edit {
                    start: s,
                    end: e,
                    text: "pub".into(),
                });
                notes.push("made `compute_reward` `pub`".into());
            }
        }
        dictionary_only(f, &mut edits, &mut notes);
    }
    let mut entries = Entries::default();
    entries.visit_file(file);
    if entries.fixed > 0 {
        notes.push(format!(
            "rewrote {} dictionary entr{} as `\"name\" => value`",
            entries.fixed,
            if entries.fixed == 1 { "y" } else { "ies" }
        ));
    }
    edits.extend(entries.edits);
    let mut clamp = Clamp::default();
    clamp.visit_file(file);
    for (s, e) in clamp.found {
        notes.push(format!(
            "rewrote `{}` as `f32::clamp` (std has no free `clamp`)",
            &code[s..e]
        ));
        edits.push(Edit {
            start: s,
            end: e,
            text: "f32::clamp".into(),
        });
    }
    (edits, notes)
}

/// The first segment of a `use` tree (`sdkre_sdk` for `use ::sdkre_sdk::X;`).
fn use_root(tree: &syn::UseTree) -> Option<&str> {
    match tree {
        syn::UseTree::Path(p) if p.ident == "sdkre_sdk" => Some("sdkre_sdk"),
        _ => None,
    }
}

/// Every leaf name of a `use` tree (`*` for globs).
fn use_leaves(tree: &syn::UseTree) -> Vec<String> {
    match tree {
        syn::UseTree::Path(p) => {
            let mut v = use_leaves(&p.tree);
            v.push(p.ident.to_string());
            v
        }
        syn::UseTree::Name(n) => vec![n.ident.to_string()],
        syn::UseTree::Rename(r) => vec![r.ident.to_string()],
        syn::UseTree::Glob(_) => vec!["*".into()],
        syn::UseTree::Group(g) => g.items.iter().flat_map(use_leaves).collect(),
    }
}

/// The invented SDK names with one meaning: `RewardDict` (a type) and `reward_dict!`.
#[derive(Default)]
struct Names {
    found: Vec<(Span, &'static str, &'static str)>,
}

impl<'ast> Visit<'ast> for Names {
    // `use` lines of the SDK are blanked whole.
    fn visit_item_use(&mut self, _: &'ast syn::ItemUse) {}

    fn visit_path_segment(&mut self, s: &'ast syn::PathSegment) {
        if s.ident == "RewardDict" {
            self.found.push((s.ident.span(), "RewardDict", "RewDict"));
        }
        syn::visit::visit_path_segment(self, s);
    }

    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        if let Some(last) = m.path.segments.last()
            && last.ident == "reward_dict"
        {
            self.found
                .push((last.ident.span(), "reward_dict!", "rew_dict"));
        }
    }
}

/// Wraps every expression `compute_reward` returns when it returns only its dictionary.
fn dictionary_only(f: &syn::ItemFn, edits: &mut Vec<Edit>, notes: &mut Vec<String>) {
    let returns_dict =
        matches!(&f.sig.output, syn::ReturnType::Type(_, t) if is_ident_type(t, "RewDict"));
    let mut returned = Vec::new();
    tail_exprs(&f.block, &mut returned);
    let mut rets = Returns::default();
    rets.visit_block(&f.block);
    returned.extend(rets.found);
    if returns_dict && let syn::ReturnType::Type(_, t) = &f.sig.output {
        let (s, e) = range(t.span());
        edits.push(Edit {
            start: s,
            end: e,
            text: "(f32, RewDict)".into(),
        });
    }
    let wrap: Vec<Returned> = returned
        .into_iter()
        .filter(|r| returns_dict || r.is_dict)
        .collect();
    for r in &wrap {
        edits.push(Edit {
            start: r.start,
            end: r.start,
            text: "{ let __dict: RewDict = ".into(),
        });
        edits.push(Edit {
            start: r.end,
            end: r.end,
            text: "; (__dict.total(), __dict) }".into(),
        });
    }
    if !wrap.is_empty() {
        notes.push(
            "the reward returns only its dictionary: its total is the sum of its units".into(),
        );
    }
}

/// Where a returned expression is, and whether it is a `rew_dict!` itself.
struct Returned {
    start: usize,
    end: usize,
    is_dict: bool,
}

impl Returned {
    fn of(e: &Expr) -> Returned {
        let (start, end) = range(e.span());
        Returned {
            start,
            end,
            is_dict: matches!(e, Expr::Macro(m) if is_rew_dict(&m.mac)),
        }
    }
}

fn is_ident_type(t: &syn::Type, name: &str) -> bool {
    match t {
        syn::Type::Path(p) => p.qself.is_none() && p.path.is_ident(name),
        syn::Type::Paren(p) => is_ident_type(&p.elem, name),
        _ => false,
    }
}

fn is_rew_dict(m: &syn::Macro) -> bool {
    m.path
        .segments
        .last()
        .is_some_and(|s| s.ident == "rew_dict")
}

/// The expressions a block evaluates to: its tail, through `if`, `match` and nested blocks (a
/// brace-delimited macro in tail position is a statement to syn, but still the value).
fn tail_exprs(b: &syn::Block, out: &mut Vec<Returned>) {
    match b.stmts.last() {
        Some(syn::Stmt::Expr(e, None)) => tail_of(e, out),
        Some(syn::Stmt::Macro(m)) if m.semi_token.is_none() => {
            let (start, end) = range(m.span());
            out.push(Returned {
                start,
                end,
                is_dict: is_rew_dict(&m.mac),
            });
        }
        _ => {}
    }
}

fn tail_of(e: &Expr, out: &mut Vec<Returned>) {
    match e {
        Expr::If(i) => {
            tail_exprs(&i.then_branch, out);
            if let Some((_, els)) = &i.else_branch {
                tail_of(els, out);
            }
        }
        Expr::Match(m) => {
            for arm in &m.arms {
                tail_of(&arm.body, out);
            }
        }
        Expr::Block(b) => tail_exprs(&b.block, out),
        Expr::Paren(p) => tail_of(&p.expr, out),
        // Returns are collected on their own; a tail that diverges returns nothing.
        Expr::Return(_) => {}
        e => out.push(Returned::of(e)),
    }
}

/// The values of `return` expressions, outside closures and nested items.
#[derive(Default)]
struct Returns {
    found: Vec<Returned>,
}

impl<'a> Visit<'a> for Returns {
    fn visit_expr_return(&mut self, r: &'a syn::ExprReturn) {
        if let Some(e) = &r.expr {
            self.found.push(Returned::of(e));
        }
    }
    fn visit_expr_closure(&mut self, _: &'a syn::ExprClosure) {}
    fn visit_item(&mut self, _: &'a syn::Item) {}
}

/// `rew_dict!` entries in the forms models write instead of `"name" => value`.
#[derive(Default)]
struct Entries {
    edits: Vec<Edit>,
    fixed: usize,
}

enum Key {
    Str,
    Ident(syn::Ident),
}

enum Sep {
    Arrow,
    Other(Span),
}

fn parse_loose_entries(input: ParseStream) -> syn::Result<Vec<(Key, Sep, Expr)>> {
    let mut out = Vec::new();
    while !input.is_empty() {
        let key = if input.peek(syn::LitStr) {
            input.parse::<syn::LitStr>()?;
            Key::Str
        } else {
            Key::Ident(input.parse::<syn::Ident>()?)
        };
        let sep = if input.peek(Token![=>]) {
            input.parse::<Token![=>]>()?;
            Sep::Arrow
        } else if input.peek(Token![:]) && !input.peek(Token![::]) {
            Sep::Other(input.parse::<Token![:]>()?.span)
        } else if input.peek(Token![=]) {
            Sep::Other(input.parse::<Token![=]>()?.span)
        } else {
            return Err(input.error("expected `=>`"));
        };
        out.push((key, sep, input.parse()?));
        if input.is_empty() {
            break;
        }
        input.parse::<Token![,]>()?;
    }
    Ok(out)
}

impl<'ast> Visit<'ast> for Entries {
    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        if !is_rew_dict(m) {
            return;
        }
        let Ok(entries) = parse_loose_entries.parse2(m.tokens.clone()) else {
            return;
        };
        for (key, sep, _) in entries {
            let mut fixed = false;
            if let Key::Ident(i) = key {
                let (s, e) = range(i.span());
                self.edits.push(Edit {
                    start: s,
                    end: e,
                    text: format!("\"{i}\""),
                });
                fixed = true;
            }
            if let Sep::Other(span) = sep {
                let (s, e) = range(span);
                self.edits.push(Edit {
                    start: s,
                    end: e,
                    text: "=>".into(),
                });
                fixed = true;
            }
            self.fixed += usize::from(fixed);
        }
    }
}

/// `std::clamp(x, lo, hi)`, `core::clamp`, `std::cmp::clamp`: no such functions.
#[derive(Default)]
struct Clamp {
    found: Vec<(usize, usize)>,
}

impl<'ast> Visit<'ast> for Clamp {
    fn visit_expr_call(&mut self, c: &'ast syn::ExprCall) {
        if let Expr::Path(p) = &*c.func
            && c.args.len() == 3
        {
            let segs: Vec<String> = p
                .path
                .segments
                .iter()
                .map(|s| s.ident.to_string())
                .collect();
            let named = matches!(
                segs.iter().map(String::as_str).collect::<Vec<_>>()[..],
                ["std" | "core", "clamp"] | ["std" | "core", "cmp", "clamp"]
            );
            if named {
                self.found.push(range(p.span()));
            }
        }
        syn::visit::visit_expr_call(self, c);
    }
}

/// Pass 2: knowledge-base units the reward calls, and unit functions used as values.
fn calls_pass(code: &str, file: &syn::File, known: &[KnownUnit<'_>]) -> (Vec<Edit>, Vec<String>) {
    let mut edits = Vec::new();
    let mut notes = Vec::new();
    let defined: BTreeSet<String> = file
        .items
        .iter()
        .filter_map(|i| match i {
            syn::Item::Fn(f) => Some(f.sig.ident.to_string()),
            syn::Item::Const(c) => Some(c.ident.to_string()),
            _ => None,
        })
        .collect();
    // Unit functions: the reward's own and the shown units', by function name.
    let mut unit_fns: BTreeMap<String, Option<&KnownUnit<'_>>> = file
        .items
        .iter()
        .filter_map(|i| match i {
            syn::Item::Fn(f) if f.sig.ident != "compute_reward" && is_unit_fn(f) => {
                Some((f.sig.ident.to_string(), None))
            }
            _ => None,
        })
        .collect();
    let shown: BTreeMap<String, (&KnownUnit<'_>, crate::core::snippet::SnippetParts<'_>)> = known
        .iter()
        .filter_map(|k| {
            crate::core::snippet::parts(k.snippet)
                .ok()
                .map(|p| (p.func.clone(), (k, p)))
        })
        .collect();
    for (name, (k, _)) in &shown {
        unit_fns.entry(name.clone()).or_insert(Some(*k));
    }
    let Some(f) = compute_reward(file) else {
        return (edits, notes);
    };
    let param = match f.sig.inputs.first() {
        Some(syn::FnArg::Typed(pt)) => match &*pt.pat {
            syn::Pat::Ident(i) => i.ident.to_string(),
            _ => return (edits, notes),
        },
        _ => return (edits, notes),
    };
    // Unit functions used as values in `compute_reward`.
    let mut values = Values::default();
    values.visit_block(&f.block);
    let mut locals = Locals::default();
    locals.visit_block(&f.block);
    let mut called_as_value = Vec::new();
    for (name, end) in &values.found {
        if unit_fns.contains_key(name) && !locals.names.contains(name) {
            edits.push(Edit {
                start: *end,
                end: *end,
                text: format!("({param})"),
            });
            notes.push(format!(
                "called the unit function `{name}` as `{name}({param})`"
            ));
            called_as_value.push(name.clone());
        }
    }
    let mut calls = Calls::default();
    calls.visit_file(file);
    // Shown units the reward uses but does not define, and what those use in turn.
    let mut wanted: Vec<String> = Vec::new();
    let mut todo: Vec<String> = calls
        .names
        .iter()
        .chain(&called_as_value)
        .filter(|n| shown.contains_key(*n) && !defined.contains(*n))
        .cloned()
        .collect();
    while let Some(n) = todo.pop() {
        if wanted.contains(&n) || defined.contains(&n) {
            continue;
        }
        let (k, _) = &shown[&n];
        if let Ok(sf) = syn::parse_file(k.snippet) {
            let mut inner = Calls::default();
            inner.visit_file(&sf);
            todo.extend(
                inner
                    .names
                    .into_iter()
                    .filter(|c| shown.contains_key(c) && c != &n),
            );
        }
        wanted.push(n);
    }
    if !wanted.is_empty() {
        wanted.sort();
        let mut text =
            String::from("\n\n// Units from the knowledge base that the reward calls.\n");
        let mut taken = defined.clone();
        for n in &wanted {
            let (k, p) = &shown[n];
            let mut snippet = k.snippet.trim().to_string();
            // A helper of the snippet whose name the reward (or an earlier snippet) already
            // uses keeps its own definition under another name.
            for (helper, _) in &p.support {
                if taken.contains(helper) {
                    let renamed = format!("{helper}_{}", p.func);
                    snippet = crate::core::kb::replace_ident(&snippet, helper, &renamed);
                    taken.insert(renamed);
                } else {
                    taken.insert(helper.clone());
                }
            }
            taken.insert(n.clone());
            text.push_str(&snippet);
            text.push_str("\n\n");
            notes.push(format!(
                "added the knowledge-base unit `{}` that the reward calls as `{n}`",
                k.name
            ));
        }
        let end = code.len();
        edits.push(Edit {
            start: end,
            end,
            text: text.trim_end().to_string() + "\n",
        });
    }
    (edits, notes)
}

/// `fn NAME(p: &T) -> f32`.
fn is_unit_fn(f: &syn::ItemFn) -> bool {
    let returns_f32 =
        matches!(&f.sig.output, syn::ReturnType::Type(_, t) if is_ident_type(t, "f32"));
    returns_f32
        && f.sig.inputs.len() == 1
        && matches!(&f.sig.inputs[0], syn::FnArg::Typed(pt) if matches!(&*pt.ty, syn::Type::Reference(_)))
}

/// Plain names called as functions, in code and in `rew_dict!` values.
#[derive(Default)]
struct Calls {
    names: BTreeSet<String>,
}

impl<'ast> Visit<'ast> for Calls {
    fn visit_expr_call(&mut self, c: &'ast syn::ExprCall) {
        if let Expr::Path(p) = &*c.func
            && p.qself.is_none()
            && let Some(id) = p.path.get_ident()
        {
            self.names.insert(id.to_string());
        }
        syn::visit::visit_expr_call(self, c);
    }

    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        for e in rew_dict_values(m) {
            self.visit_expr(&e);
        }
    }
}

/// The value expressions of a `rew_dict!` (none for other macros or unreadable entries).
fn rew_dict_values(m: &syn::Macro) -> Vec<Expr> {
    if !is_rew_dict(m) {
        return Vec::new();
    }
    parse_loose_entries
        .parse2(m.tokens.clone())
        .map(|v| v.into_iter().map(|(_, _, e)| e).collect())
        .unwrap_or_default()
}

/// Plain names in the positions where only an `f32` makes sense: operands of arithmetic, `let`
/// initialisers, tuple elements and `rew_dict!` values; with where each ends.
#[derive(Default)]
struct Values {
    found: Vec<(String, usize)>,
}

impl Values {
    fn value(&mut self, e: &Expr) {
        if let Expr::Path(p) = e
            && p.qself.is_none()
            && let Some(id) = p.path.get_ident()
        {
            self.found.push((id.to_string(), range(p.span()).1));
        }
    }
}

impl<'ast> Visit<'ast> for Values {
    fn visit_expr_binary(&mut self, b: &'ast syn::ExprBinary) {
        self.value(&b.left);
        self.value(&b.right);
        syn::visit::visit_expr_binary(self, b);
    }

    fn visit_expr_unary(&mut self, u: &'ast syn::ExprUnary) {
        self.value(&u.expr);
        syn::visit::visit_expr_unary(self, u);
    }

    fn visit_local(&mut self, l: &'ast syn::Local) {
        if let Some(init) = &l.init {
            self.value(&init.expr);
        }
        syn::visit::visit_local(self, l);
    }

    fn visit_expr_tuple(&mut self, t: &'ast syn::ExprTuple) {
        for e in &t.elems {
            self.value(e);
        }
        syn::visit::visit_expr_tuple(self, t);
    }

    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        for e in rew_dict_values(m) {
            self.value(&e);
            self.visit_expr(&e);
        }
    }

    fn visit_expr_closure(&mut self, _: &'ast syn::ExprClosure) {}
}

/// Every name a pattern binds inside a body (lets, closure parameters, loops, match arms).
#[derive(Default)]
struct Locals {
    names: BTreeSet<String>,
}

impl<'ast> Visit<'ast> for Locals {
    fn visit_pat_ident(&mut self, p: &'ast syn::PatIdent) {
        self.names.insert(p.ident.to_string());
        syn::visit::visit_pat_ident(self, p);
    }
}

#[cfg(test)]
mod tests;
