//! A unit's standalone snippet read back into its parts: the unit's own function (the last
//! `fn NAME(o: &Obs) -> f32`, which the decoupler writes after the items it needs) and those
//! items. Read with `syn`, so comments, strings and nesting cannot fool it; the offline proposer
//! recombines units from these parts and unit components are compiled around the function.

/// A snippet's parts, as slices of its text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SnippetParts<'a> {
    /// Name of the unit's own function.
    pub func: String,
    /// Name of its `&Obs` parameter.
    pub param: String,
    /// The function's body, inside its braces, trimmed.
    pub body: &'a str,
    /// The other top-level items, in order: (name, text).
    pub support: Vec<(String, &'a str)>,
}

/// Why a snippet has no unit function.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SnippetError {
    /// The snippet is not valid Rust.
    #[error("the snippet does not parse: {0}")]
    Parse(String),
    /// No top-level `fn NAME(o: &Obs) -> f32`.
    #[error("the snippet has no `fn NAME(o: &Obs) -> f32`")]
    NoUnitFn,
}

/// Splits `snippet` into its unit function (the last `fn` with one parameter returning `f32`)
/// and the items before and after it.
pub fn parts(snippet: &str) -> Result<SnippetParts<'_>, SnippetError> {
    let file = syn::parse_file(snippet).map_err(|e| SnippetError::Parse(e.to_string()))?;
    let text = |span: proc_macro2::Span| span.byte_range();
    let unit = file
        .items
        .iter()
        .rposition(|item| matches!(item, syn::Item::Fn(f) if unit_param(f).is_some()))
        .ok_or(SnippetError::NoUnitFn)?;
    let syn::Item::Fn(f) = &file.items[unit] else {
        unreachable!("rposition found a fn")
    };
    let param = unit_param(f).expect("checked above");
    let braces = &f.block.brace_token.span;
    let body = snippet[text(braces.open()).end..text(braces.close()).start].trim();
    let support = file
        .items
        .iter()
        .enumerate()
        .filter(|(k, _)| *k != unit)
        .filter_map(|(_, item)| {
            let name = match item {
                syn::Item::Fn(f) => f.sig.ident.to_string(),
                syn::Item::Const(c) => c.ident.to_string(),
                _ => return None,
            };
            Some((name, item_text(snippet, item)))
        })
        .collect();
    Ok(SnippetParts {
        func: f.sig.ident.to_string(),
        param,
        body,
        support,
    })
}

/// The reward source a unit's snippet is compiled as: the snippet, and a `compute_reward`
/// returning its unit function's value as both the total and the one unit `name`.
pub fn unit_source(name: &str, snippet: &str) -> Result<String, SnippetError> {
    let p = parts(snippet)?;
    Ok(format!(
        "{}\n\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n    let v = {}(o);\n    (v, rew_dict! {{ {name:?} => v }})\n}}\n",
        snippet.trim_end(),
        p.func
    ))
}

/// The parameter name of a `fn NAME(p: &T) -> f32`.
fn unit_param(f: &syn::ItemFn) -> Option<String> {
    let returns_f32 = matches!(&f.sig.output, syn::ReturnType::Type(_, t)
        if matches!(&**t, syn::Type::Path(p) if p.path.is_ident("f32")));
    if !returns_f32 || f.sig.inputs.len() != 1 {
        return None;
    }
    match &f.sig.inputs[0] {
        syn::FnArg::Typed(pt) if matches!(&*pt.ty, syn::Type::Reference(_)) => match &*pt.pat {
            syn::Pat::Ident(i) => Some(i.ident.to_string()),
            _ => None,
        },
        _ => None,
    }
}

/// An item's text from its first token (doc comments included) to its last.
fn item_text<'a>(snippet: &'a str, item: &syn::Item) -> &'a str {
    use syn::spanned::Spanned;
    let r = item.span().byte_range();
    snippet.get(r).unwrap_or("")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_last_unit_fn_is_the_unit_and_the_rest_is_support() {
        let s = "/// Tilt weight.\nconst W: f32 = 0.5; // trailing\n\nfn helper(x: f32) -> f32 {\n    x * W\n}\n\nfn tilt_penalty(obs: &Obs) -> f32 {\n    // \"}\" in a comment\n    let s = \"{\";\n    -helper(obs.tilt.abs())\n}\n";
        let p = parts(s).unwrap();
        assert_eq!(p.func, "tilt_penalty");
        assert_eq!(p.param, "obs");
        assert_eq!(
            p.body,
            "// \"}\" in a comment\n    let s = \"{\";\n    -helper(obs.tilt.abs())"
        );
        let names: Vec<&str> = p.support.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["W", "helper"]);
        assert_eq!(p.support[0].1, "/// Tilt weight.\nconst W: f32 = 0.5;");
        assert_eq!(p.support[1].1, "fn helper(x: f32) -> f32 {\n    x * W\n}");
    }

    #[test]
    fn a_snippet_without_a_unit_fn_is_refused() {
        assert_eq!(parts("const A: f32 = 1.0;"), Err(SnippetError::NoUnitFn));
        assert_eq!(
            parts("fn f(a: f32, b: f32) -> f32 { a }"),
            Err(SnippetError::NoUnitFn)
        );
        assert!(matches!(parts("fn ("), Err(SnippetError::Parse(_))));
    }
}
