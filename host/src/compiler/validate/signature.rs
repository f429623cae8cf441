//! The entry point: `pub fn compute_reward(o: &Obs) -> (f32, RewDict)`, exactly.

use syn::spanned::Spanned;

use super::Checker;

impl Checker {
    pub(super) fn check_entry_point(&mut self, file: &syn::File) {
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
}

fn is_single_ident(ty: &syn::Type, name: &str) -> bool {
    match ty {
        syn::Type::Path(p) => {
            p.qself.is_none() && p.path.leading_colon.is_none() && p.path.is_ident(name)
        }
        _ => false,
    }
}
