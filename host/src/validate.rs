//! Validation of untrusted reward source against an allow-list, on a full `syn` syntax tree.
//!
//! A reward source may hold `fn` and `const` items and nothing else, must define
//! `pub fn compute_reward(o: &Obs) -> (f32, RewDict)`, and may only name the parts of `std` that
//! compute (`f32`, `cmp`, `iter`, `ops`, ...). Everything that could reach the host at compile
//! time or at run time is refused here with a rule name, a position and a one-line hint, before
//! rustc sees the source: attributes (doc comments excepted), `unsafe`, `mod`, `extern`, `use`
//! outside the SDK prelude, statics, `include*!`, `env!`, `asm!`, macros outside a small
//! allow-list, and paths into host facilities (`std::fs`, `net`, `process`, `env`, `thread`,
//! `io`, `os`, `ptr`, `mem`, `arch`, `time`, ...).
//!
//! `syn`'s visitor does not look inside macro invocations, so the arguments of every allowed macro
//! are parsed here in the shape that macro takes and visited like any other code; arguments that
//! do not parse in that shape are refused.

use std::collections::BTreeSet;
use std::fmt;

use proc_macro2::Span;
use syn::parse::{ParseStream, Parser};
use syn::punctuated::Punctuated;
use syn::spanned::Spanned;
use syn::visit::Visit;
use syn::{Expr, Token};

/// Largest reward source accepted, in bytes.
pub const MAX_SOURCE_BYTES: usize = 64 * 1024;

/// The most violations reported for one source.
const MAX_VIOLATIONS: usize = 8;

/// Macros reward code may call. Their arguments are checked like the rest of the source.
pub const ALLOWED_MACROS: &[&str] = &[
    "rew_dict",
    "vec",
    "matches",
    "assert",
    "assert_eq",
    "assert_ne",
    "debug_assert",
    "debug_assert_eq",
    "debug_assert_ne",
    "panic",
    "unreachable",
    "todo",
    "unimplemented",
    "format",
];

/// Modules of `std`/`core`/`alloc` reward code may name: arithmetic and plain data only.
const ALLOWED_STD_MODULES: &[&str] = &[
    "f32",
    "f64",
    "i8",
    "i16",
    "i32",
    "i64",
    "i128",
    "isize",
    "u8",
    "u16",
    "u32",
    "u64",
    "u128",
    "usize",
    "cmp",
    "iter",
    "ops",
    "num",
    "convert",
    "option",
    "result",
    "array",
    "slice",
    "default",
    "clone",
    "marker",
    "str",
    "string",
    "vec",
    "boxed",
    "char",
    "primitive",
];

/// Names under `sdkre_sdk` reward code may use.
const ALLOWED_SDK_PATHS: &[&str] = &[
    "prelude",
    "math",
    "Vec3",
    "Quat",
    "RewDict",
    "MAX_UNITS",
    "rew_dict",
];

/// One rule broken at one place.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Violation {
    /// Short rule name, such as `unsafe` or `host-path`.
    pub rule: &'static str,
    /// 1-based line in the reward source.
    pub line: usize,
    /// 1-based column in the reward source.
    pub column: usize,
    /// What was found.
    pub message: String,
    /// One line on how to write it instead.
    pub hint: &'static str,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}: [{}] {} (hint: {})",
            self.line, self.column, self.rule, self.message, self.hint
        )
    }
}

/// A source that was refused, with every violation found (up to a small limit).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Rejection {
    /// The violations, in source order.
    pub violations: Vec<Violation>,
}

impl Rejection {
    fn one(
        rule: &'static str,
        line: usize,
        column: usize,
        message: String,
        hint: &'static str,
    ) -> Rejection {
        Rejection {
            violations: vec![Violation {
                rule,
                line,
                column,
                message,
                hint,
            }],
        }
    }

    /// The rule of the first violation.
    pub fn first_rule(&self) -> &'static str {
        self.violations
            .first()
            .map(|v| v.rule)
            .unwrap_or("validate")
    }
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.violations.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Rejection {}

/// A source that passed validation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Validated {
    /// The source, unchanged.
    pub source: String,
    /// The unit names of every `rew_dict!` in the source, in order of first appearance.
    pub units: Vec<String>,
}

/// Checks `source` against the allow-list. Returns the declared unit names, or every violation.
pub fn validate(source: &str) -> Result<Validated, Rejection> {
    if source.len() > MAX_SOURCE_BYTES {
        return Err(Rejection::one(
            "size",
            1,
            1,
            format!(
                "the source is {} bytes; at most {} are accepted",
                source.len(),
                MAX_SOURCE_BYTES
            ),
            "write a shorter reward",
        ));
    }
    let file = syn::parse_file(source).map_err(|e| {
        let (line, column) = position(e.span());
        Rejection::one(
            "parse",
            line,
            column,
            format!("syntax error: {e}"),
            "write valid Rust in the reward format",
        )
    })?;
    let mut checker = Checker::default();
    if let Some(shebang) = &file.shebang {
        checker.report_at(
            "attribute",
            1,
            1,
            format!("`{shebang}` is not allowed"),
            "remove it",
        );
    }
    checker.visit_file(&file);
    checker.check_entry_point(&file);
    if checker.violations.is_empty() {
        Ok(Validated {
            source: source.to_string(),
            units: checker.units,
        })
    } else {
        checker.violations.sort_by_key(|v| (v.line, v.column));
        checker.violations.truncate(MAX_VIOLATIONS);
        Err(Rejection {
            violations: checker.violations,
        })
    }
}

fn position(span: Span) -> (usize, usize) {
    let start = span.start();
    (start.line.max(1), start.column + 1)
}

#[derive(Default)]
struct Checker {
    violations: Vec<Violation>,
    units: Vec<String>,
    /// Depth of fn bodies being visited; items at depth 0 are top level.
    fn_depth: usize,
}

impl Checker {
    fn report(&mut self, rule: &'static str, span: Span, message: String, hint: &'static str) {
        let (line, column) = position(span);
        self.report_at(rule, line, column, message, hint);
    }

    fn report_at(
        &mut self,
        rule: &'static str,
        line: usize,
        column: usize,
        message: String,
        hint: &'static str,
    ) {
        if self.violations.len() < 4 * MAX_VIOLATIONS {
            self.violations.push(Violation {
                rule,
                line,
                column,
                message,
                hint,
            });
        }
    }

    fn check_entry_point(&mut self, file: &syn::File) {
        let found = file.items.iter().find_map(|item| match item {
            syn::Item::Fn(f) if f.sig.ident == "compute_reward" => Some(f),
            _ => None,
        });
        let Some(f) = found else {
            self.report_at(
                "signature",
                1,
                1,
                "no `compute_reward` function at the top level".into(),
                "define `pub fn compute_reward(o: &Obs) -> (f32, RewDict)`",
            );
            return;
        };
        let hint =
            "the signature must be exactly `pub fn compute_reward(o: &Obs) -> (f32, RewDict)`";
        if !matches!(f.vis, syn::Visibility::Public(_)) {
            self.report(
                "signature",
                f.sig.span(),
                "`compute_reward` is not `pub`".into(),
                hint,
            );
        }
        if !f.sig.generics.params.is_empty() || f.sig.generics.where_clause.is_some() {
            self.report(
                "signature",
                f.sig.generics.span(),
                "`compute_reward` must not be generic".into(),
                hint,
            );
        }
        if f.sig.constness.is_some() || f.sig.asyncness.is_some() || f.sig.variadic.is_some() {
            self.report(
                "signature",
                f.sig.span(),
                "`compute_reward` must be a plain fn".into(),
                hint,
            );
        }
        let param_ok = f.sig.inputs.len() == 1
            && match &f.sig.inputs[0] {
                syn::FnArg::Typed(pt) => matches!(&*pt.ty,
                    syn::Type::Reference(r) if r.mutability.is_none() && r.lifetime.is_none() && is_single_ident(&r.elem, "Obs")),
                syn::FnArg::Receiver(_) => false,
            };
        if !param_ok {
            self.report(
                "signature",
                f.sig.inputs.span(),
                "`compute_reward` must take one parameter of type `&Obs`".into(),
                hint,
            );
        }
        let ret_ok = match &f.sig.output {
            syn::ReturnType::Type(_, ty) => match &**ty {
                syn::Type::Tuple(t) => {
                    t.elems.len() == 2
                        && is_single_ident(&t.elems[0], "f32")
                        && is_single_ident(&t.elems[1], "RewDict")
                }
                _ => false,
            },
            syn::ReturnType::Default => false,
        };
        if !ret_ok {
            self.report(
                "signature",
                f.sig.output.span(),
                "`compute_reward` must return `(f32, RewDict)`".into(),
                hint,
            );
        }
    }

    fn check_path(&mut self, path: &syn::Path) {
        let segs: Vec<String> = path.segments.iter().map(|s| s.ident.to_string()).collect();
        let Some(first) = segs.first() else { return };
        let second = segs.get(1).map(String::as_str);
        match first.as_str() {
            "std" | "core" | "alloc" if segs.len() > 1 => {
                let second = second.unwrap_or_default();
                if !ALLOWED_STD_MODULES.contains(&second) {
                    self.report(
                        "host-path",
                        path.span(),
                        format!("`{}` reaches outside pure computation", segs.join("::")),
                        "rewards may use only arithmetic parts of std such as `f32`, `cmp`, `iter`; no I/O, threads, pointers or clocks",
                    );
                }
            }
            "sdkre_sdk"
                if segs.len() > 1 && !ALLOWED_SDK_PATHS.contains(&second.unwrap_or_default()) =>
            {
                self.report(
                    "host-path",
                    path.span(),
                    format!("`{}` is not part of the SDK prelude", segs.join("::")),
                    "use the prelude names directly: Vec3, Quat, RewDict, rew_dict!",
                );
            }
            "crate" | "super" => self.report(
                "host-path",
                path.span(),
                format!("`{}` paths are not allowed", first),
                "refer to your own fns and consts by their plain names",
            ),
            "wit_bindgen" | "sdkre" => self.report(
                "host-path",
                path.span(),
                format!("`{}` is not available to rewards", segs.join("::")),
                "rewards see only the SDK prelude",
            ),
            _ => {}
        }
    }

    fn check_macro(&mut self, mac: &syn::Macro) {
        self.check_path(&mac.path);
        let name = mac
            .path
            .segments
            .last()
            .map(|s| s.ident.to_string())
            .unwrap_or_default();
        let span = mac.path.span();
        match name.as_str() {
            "include" | "include_str" | "include_bytes" => {
                self.report(
                    "include",
                    span,
                    format!("`{name}!` reads host files"),
                    "put the data in a const",
                );
                return;
            }
            "env" | "option_env" => {
                self.report(
                    "env",
                    span,
                    format!("`{name}!` reads the build environment"),
                    "use a const",
                );
                return;
            }
            "asm" | "global_asm" | "naked_asm" => {
                self.report(
                    "asm",
                    span,
                    format!("`{name}!` is inline assembly"),
                    "write plain Rust",
                );
                return;
            }
            "print" | "println" | "eprint" | "eprintln" | "dbg" | "write" | "writeln" => {
                self.report(
                    "macro",
                    span,
                    format!("`{name}!` does I/O"),
                    "return values through rew_dict! instead of printing",
                );
                return;
            }
            _ => {}
        }
        if !ALLOWED_MACROS.contains(&name.as_str()) {
            self.report(
                "macro",
                span,
                format!("macro `{name}!` is not allowed"),
                "allowed macros: rew_dict!, vec!, matches!, assert!, assert_eq!, panic!, format!",
            );
            return;
        }
        let tokens = mac.tokens.clone();
        let parsed = match name.as_str() {
            "rew_dict" => parse_rew_dict.parse2(tokens).map(|entries| {
                self.check_rew_dict(&entries, span);
                entries.into_iter().map(|(_, e)| e).collect::<Vec<_>>()
            }),
            "vec" => parse_vec_args.parse2(tokens),
            "matches" => parse_matches_args.parse2(tokens).map(|(expr, pat, guard)| {
                self.visit_pat(&pat);
                let mut v = vec![expr];
                v.extend(guard);
                v
            }),
            _ => Punctuated::<Expr, Token![,]>::parse_terminated
                .parse2(tokens)
                .map(|p| p.into_iter().collect()),
        };
        match parsed {
            Ok(exprs) => {
                for e in &exprs {
                    self.visit_expr(e);
                }
            }
            Err(e) => self.report(
                "macro",
                e.span(),
                format!("could not check the arguments of `{name}!`: {e}"),
                "write the macro's arguments as plain expressions",
            ),
        }
    }

    fn check_rew_dict(&mut self, entries: &[(syn::LitStr, Expr)], span: Span) {
        let mut seen = BTreeSet::new();
        for (key, _) in entries {
            let k = key.value();
            let valid = !k.is_empty()
                && k.len() <= 64
                && k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
            if !valid {
                self.report(
                    "rew-dict",
                    key.span(),
                    format!("unit name {k:?} is not 1-64 characters of [A-Za-z0-9_]"),
                    "name units like \"distance_reward\"",
                );
                continue;
            }
            if !seen.insert(k.clone()) {
                self.report(
                    "rew-dict",
                    key.span(),
                    format!("unit \"{k}\" appears twice in one rew_dict!"),
                    "give every unit its own name",
                );
            }
            if !self.units.contains(&k) {
                self.units.push(k);
            }
        }
        if self.units.len() > sdkre_sdk::MAX_UNITS {
            self.report(
                "rew-dict",
                span,
                format!(
                    "{} distinct units; at most {} are allowed",
                    self.units.len(),
                    sdkre_sdk::MAX_UNITS
                ),
                "merge or drop some units",
            );
        }
    }

    fn check_item(&mut self, item: &syn::Item) {
        let span = item.span();
        match item {
            syn::Item::Fn(f) => {
                if let Some(u) = &f.sig.unsafety {
                    self.report(
                        "unsafe",
                        u.span(),
                        "`unsafe fn` is not allowed".into(),
                        "write safe Rust",
                    );
                }
                if let Some(abi) = &f.sig.abi {
                    self.report(
                        "extern",
                        abi.span(),
                        "`extern` functions are not allowed".into(),
                        "write a plain `fn`",
                    );
                }
                if let Some(a) = &f.sig.asyncness {
                    self.report(
                        "item",
                        a.span(),
                        "`async fn` is not allowed".into(),
                        "write a plain `fn`",
                    );
                }
            }
            syn::Item::Const(_) => {}
            syn::Item::Static(s) => {
                if matches!(s.mutability, syn::StaticMutability::Mut(_)) {
                    self.report(
                        "static-mut",
                        span,
                        "`static mut` is not allowed".into(),
                        "use a `const` or a local variable",
                    );
                } else {
                    self.report(
                        "item",
                        span,
                        "`static` items are not allowed".into(),
                        "use a `const`",
                    );
                }
            }
            syn::Item::Mod(_) => self.report(
                "mod",
                span,
                "`mod` is not allowed".into(),
                "put helpers beside compute_reward as plain fns",
            ),
            syn::Item::ForeignMod(_) | syn::Item::ExternCrate(_) => self.report(
                "extern",
                span,
                "`extern` blocks and crates are not allowed".into(),
                "rewards link only the SDK",
            ),
            syn::Item::Use(u) => {
                if !use_is_allowed(&u.tree) {
                    self.report("use", span, "`use` of anything outside the SDK prelude and std's arithmetic modules".into(),
                        "the prelude is already in scope; `use std::f32::consts::PI` style imports are fine");
                }
            }
            syn::Item::Macro(m) => {
                let name = m
                    .mac
                    .path
                    .segments
                    .last()
                    .map(|s| s.ident.to_string())
                    .unwrap_or_default();
                if name == "macro_rules" {
                    self.report(
                        "macro",
                        span,
                        "defining macros is not allowed".into(),
                        "write a helper fn",
                    );
                } else {
                    self.check_macro(&m.mac);
                    self.report(
                        "item",
                        span,
                        format!("item-level macro `{name}!` is not allowed"),
                        "only fn and const items",
                    );
                }
            }
            syn::Item::Impl(i) if i.unsafety.is_some() => self.report(
                "unsafe",
                span,
                "`unsafe impl` is not allowed".into(),
                "write safe Rust",
            ),
            syn::Item::Trait(t) if t.unsafety.is_some() => self.report(
                "unsafe",
                span,
                "`unsafe trait` is not allowed".into(),
                "write safe Rust",
            ),
            other => {
                let kind = match other {
                    syn::Item::Struct(_) => "struct",
                    syn::Item::Enum(_) => "enum",
                    syn::Item::Union(_) => "union",
                    syn::Item::Impl(_) => "impl",
                    syn::Item::Trait(_) | syn::Item::TraitAlias(_) => "trait",
                    syn::Item::Type(_) => "type alias",
                    _ => "this item",
                };
                self.report(
                    "item",
                    span,
                    format!("{kind} items are not allowed"),
                    "a reward holds only fn and const items",
                )
            }
        }
    }
}

fn is_single_ident(ty: &syn::Type, name: &str) -> bool {
    match ty {
        syn::Type::Path(p) => {
            p.qself.is_none() && p.path.leading_colon.is_none() && p.path.is_ident(name)
        }
        _ => false,
    }
}

/// `use` trees allowed in a reward: the SDK prelude and names from std's arithmetic modules.
fn use_is_allowed(tree: &syn::UseTree) -> bool {
    fn inner(prefix: &mut Vec<String>, tree: &syn::UseTree) -> bool {
        match tree {
            syn::UseTree::Path(p) => {
                prefix.push(p.ident.to_string());
                let ok = inner(prefix, &p.tree);
                prefix.pop();
                ok
            }
            syn::UseTree::Group(g) => g.items.iter().all(|t| inner(prefix, t)),
            syn::UseTree::Name(_) | syn::UseTree::Rename(_) | syn::UseTree::Glob(_) => {
                let first = prefix.first().map(String::as_str);
                let second = prefix.get(1).map(String::as_str).unwrap_or_default();
                match first {
                    Some("std" | "core") => ALLOWED_STD_MODULES.contains(&second),
                    Some("sdkre_sdk") => prefix.len() == 1 || ALLOWED_SDK_PATHS.contains(&second),
                    _ => false,
                }
            }
        }
    }
    inner(&mut Vec::new(), tree)
}

fn parse_rew_dict(input: ParseStream) -> syn::Result<Vec<(syn::LitStr, Expr)>> {
    let mut out = Vec::new();
    while !input.is_empty() {
        let key: syn::LitStr = input.parse()?;
        input.parse::<Token![=>]>()?;
        let value: Expr = input.parse()?;
        out.push((key, value));
        if input.is_empty() {
            break;
        }
        input.parse::<Token![,]>()?;
    }
    Ok(out)
}

fn parse_vec_args(input: ParseStream) -> syn::Result<Vec<Expr>> {
    if input.is_empty() {
        return Ok(Vec::new());
    }
    let first: Expr = input.parse()?;
    if input.peek(Token![;]) {
        input.parse::<Token![;]>()?;
        let count: Expr = input.parse()?;
        return Ok(vec![first, count]);
    }
    let mut out = vec![first];
    while !input.is_empty() {
        input.parse::<Token![,]>()?;
        if input.is_empty() {
            break;
        }
        out.push(input.parse()?);
    }
    Ok(out)
}

fn parse_matches_args(input: ParseStream) -> syn::Result<(Expr, syn::Pat, Option<Expr>)> {
    let expr: Expr = input.parse()?;
    input.parse::<Token![,]>()?;
    let pat = syn::Pat::parse_multi_with_leading_vert(input)?;
    let guard = if input.peek(Token![if]) {
        input.parse::<Token![if]>()?;
        Some(input.parse()?)
    } else {
        None
    };
    if input.peek(Token![,]) {
        input.parse::<Token![,]>()?;
    }
    Ok((expr, pat, guard))
}

impl<'ast> Visit<'ast> for Checker {
    fn visit_attribute(&mut self, attr: &'ast syn::Attribute) {
        // Doc comments (`///`, `//!`) are `#[doc = "..."]` attributes; those are harmless when the
        // value is a plain string literal. Everything else, `#[doc = include_str!(..)]` included, is refused.
        if let syn::Meta::NameValue(nv) = &attr.meta
            && nv.path.is_ident("doc")
            && matches!(&nv.value, Expr::Lit(l) if matches!(l.lit, syn::Lit::Str(_)))
        {
            return;
        }
        self.report(
            "attribute",
            attr.span(),
            "attributes (`#[..]`, `#![..]`) are not allowed".into(),
            "remove the attribute; rewards need none",
        );
    }

    fn visit_item(&mut self, item: &'ast syn::Item) {
        self.check_item(item);
        match item {
            // Item macros were checked in check_item; nothing of theirs to descend into.
            syn::Item::Macro(m) => {
                for a in &m.attrs {
                    self.visit_attribute(a);
                }
            }
            syn::Item::Fn(f) => {
                self.fn_depth += 1;
                syn::visit::visit_item_fn(self, f);
                self.fn_depth -= 1;
            }
            _ => syn::visit::visit_item(self, item),
        }
    }

    fn visit_expr_unsafe(&mut self, e: &'ast syn::ExprUnsafe) {
        self.report(
            "unsafe",
            e.unsafe_token.span(),
            "`unsafe` blocks are not allowed".into(),
            "write safe Rust",
        );
        syn::visit::visit_expr_unsafe(self, e);
    }

    fn visit_expr_async(&mut self, e: &'ast syn::ExprAsync) {
        self.report(
            "item",
            e.async_token.span(),
            "`async` blocks are not allowed".into(),
            "write plain code",
        );
        syn::visit::visit_expr_async(self, e);
    }

    fn visit_type_bare_fn(&mut self, t: &'ast syn::TypeBareFn) {
        if t.unsafety.is_some() {
            self.report(
                "unsafe",
                t.span(),
                "`unsafe fn` types are not allowed".into(),
                "write safe Rust",
            );
        }
        if t.abi.is_some() {
            self.report(
                "extern",
                t.span(),
                "`extern` fn types are not allowed".into(),
                "use plain `fn` types",
            );
        }
        syn::visit::visit_type_bare_fn(self, t);
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        if f.sig.unsafety.is_some() || f.sig.abi.is_some() {
            self.report(
                "unsafe",
                f.sig.span(),
                "`unsafe`/`extern` fns are not allowed".into(),
                "write safe Rust",
            );
        }
        syn::visit::visit_impl_item_fn(self, f);
    }

    fn visit_macro(&mut self, mac: &'ast syn::Macro) {
        self.check_macro(mac);
    }

    fn visit_path(&mut self, path: &'ast syn::Path) {
        self.check_path(path);
        syn::visit::visit_path(self, path);
    }

    fn visit_lit_str(&mut self, _lit: &'ast syn::LitStr) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
/// Ball-balance reward after IsaacGymEnvs.
const VEL_WEIGHT: f32 = 0.05;

fn dist(o: &Obs) -> f32 {
    (o.ball_pos - o.target_pos).norm()
}

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let d = dist(o);
    let scale = |x: f32| x * 2.0;
    let v = vec![1.0f32, 2.0];
    let distance_reward = (-d / 0.5).exp() + scale(0.0) * v[0];
    let velocity_penalty = -VEL_WEIGHT * o.ball_vel.norm_squared();
    assert!(d >= 0.0, "distance {d} must be non-negative");
    if matches!(d, x if x > 100.0) {
        return (0.0, rew_dict! { "distance_reward" => 0.0 });
    }
    let total = distance_reward + velocity_penalty + std::f32::consts::PI * 0.0;
    (total, rew_dict! { "distance_reward" => distance_reward, "velocity_penalty" => velocity_penalty, })
}
"#;

    fn rules(src: &str) -> Vec<&'static str> {
        match validate(src) {
            Ok(_) => Vec::new(),
            Err(r) => r.violations.iter().map(|v| v.rule).collect(),
        }
    }

    fn wrap(body: &str) -> String {
        format!(
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n{body}\n(0.0, rew_dict!{{}})\n}}\n"
        )
    }

    #[test]
    fn good_reward_passes_with_units_in_order() {
        let v = validate(GOOD).unwrap();
        assert_eq!(v.units, vec!["distance_reward", "velocity_penalty"]);
    }

    #[test]
    fn each_rule_is_refused_with_its_name() {
        let cases: &[(&str, &str)] = &[
            ("unsafe", "let x = unsafe { 1.0 };"),
            ("attribute", "#[allow(unused)] let x = 1.0;"),
            ("include", "let s = include_str!(\"/etc/passwd\");"),
            ("include", "let s = include_bytes!(\"x\");"),
            ("env", "let s = env!(\"HOME\");"),
            ("env", "let s = option_env!(\"HOME\");"),
            ("asm", "asm!(\"nop\");"),
            ("macro", "println!(\"hi\");"),
            ("macro", "let x = concat!(\"a\", \"b\");"),
            ("host-path", "let f = std::fs::read(\"/etc/passwd\");"),
            ("host-path", "let f = ::std::fs::read(\"/etc/passwd\");"),
            ("host-path", "let v = std::env::var(\"HOME\");"),
            ("host-path", "std::process::exit(0);"),
            ("host-path", "let t = std::time::Instant::now();"),
            (
                "host-path",
                "let s = std::net::TcpStream::connect(\"1.1.1.1:80\");",
            ),
            ("host-path", "std::thread::spawn(|| ());"),
            ("host-path", "let x: f32 = core::mem::transmute(1u32);"),
            ("host-path", "let p = std::ptr::null::<u8>();"),
            ("host-path", "let _ = std::io::stdout();"),
            ("host-path", "let _ = crate::compute_reward;"),
            ("mod", "mod inner {}"),
            ("extern", "extern \"C\" { fn getpid() -> i32; }"),
            ("extern", "extern \"C\" fn f() {}"),
            ("use", "use std::fs::File;"),
            ("static-mut", "static mut X: f32 = 0.0;"),
            ("item", "static BIG: [u8; 4] = [0; 4];"),
            ("item", "struct S;"),
            ("macro", "macro_rules! m { () => {} }"),
            ("host-path", "let v = vec![std::fs::read(\"x\")];"),
            ("unsafe", "let v = vec![unsafe { 1 }; 3];"),
            ("unsafe", "let ok = matches!(1, x if unsafe { true });"),
            ("unsafe", "assert!(unsafe { true }, \"m\");"),
            (
                "host-path",
                "let d = rew_dict! { \"a\" => std::env::args().count() as f32 };",
            ),
            (
                "rew-dict",
                "let d = rew_dict! { \"a\" => 1.0, \"a\" => 2.0 };",
            ),
            ("rew-dict", "let d = rew_dict! { \"bad name\" => 1.0 };"),
            ("macro", "let d = rew_dict! { name => 1.0 };"),
            ("unsafe", "fn g() { let f: unsafe fn() = g; }"),
            (
                "attribute",
                "#[doc = include_str!(\"/etc/passwd\")] fn g() {}",
            ),
        ];
        for (rule, body) in cases {
            let src = wrap(body);
            let got = rules(&src);
            assert!(
                got.contains(rule),
                "expected rule {rule} for {body:?}, got {got:?}"
            );
        }
    }

    #[test]
    fn violations_carry_source_positions() {
        let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x = unsafe { 1.0 };\n    (x, rew_dict!{})\n}\n";
        let r = validate(src).unwrap_err();
        assert_eq!(r.violations[0].rule, "unsafe");
        assert_eq!((r.violations[0].line, r.violations[0].column), (2, 13));
        assert!(r.to_string().starts_with("2:13: [unsafe]"), "{r}");
    }

    #[test]
    fn signature_is_checked() {
        assert_eq!(rules("fn helper() {}"), vec!["signature"]);
        assert_eq!(
            rules("fn compute_reward(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict!{}) }"),
            vec!["signature"]
        );
        assert_eq!(
            rules("pub fn compute_reward(o: Obs) -> (f32, RewDict) { (0.0, rew_dict!{}) }"),
            vec!["signature"]
        );
        assert_eq!(
            rules("pub fn compute_reward(o: &Obs) -> f32 { 0.0 }"),
            vec!["signature"]
        );
        assert_eq!(
            rules("pub fn compute_reward<T>(o: &Obs) -> (f32, RewDict) { (0.0, rew_dict!{}) }"),
            vec!["signature"]
        );
    }

    #[test]
    fn doc_comments_and_prelude_uses_are_fine() {
        let src = "//! top\nuse sdkre_sdk::prelude::*;\nuse std::f32::consts::{PI, E};\n/// doc\n"
            .to_string()
            + &wrap("let a = PI + E;");
        assert!(validate(&src).is_ok(), "{:?}", validate(&src));
    }

    #[test]
    fn parse_errors_and_size_are_reported() {
        let r = validate("pub fn compute_reward(o: &Obs) -> (f32, RewDict) {").unwrap_err();
        assert_eq!(r.first_rule(), "parse");
        let big = "//".to_string() + &"x".repeat(MAX_SOURCE_BYTES);
        assert_eq!(validate(&big).unwrap_err().first_rule(), "size");
    }

    #[test]
    fn too_many_units_are_refused() {
        let entries: Vec<String> = (0..17).map(|i| format!("\"u{i}\" => 0.0")).collect();
        let src = format!(
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {{ (0.0, rew_dict!{{ {} }}) }}",
            entries.join(", ")
        );
        assert_eq!(rules(&src), vec!["rew-dict"]);
    }
}
