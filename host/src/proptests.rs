//! Property tests: no input makes decoupling, code extraction, validation, log parsing or
//! knowledge-base loading panic, and decoupling finds every unit of a reward written in any of
//! the forms language models write.

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    /// Fragments of reward code, recombined into arbitrary (mostly broken) sources.
    const PIECES: &[&str] = &[
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {",
        "}",
        "{",
        "(",
        ")",
        "rew_dict!",
        "rew_dict! {",
        "\"a\" => ",
        "\"b\"=>x",
        ",",
        ";",
        "let ",
        "let rew_dict = ",
        "reward_x",
        "x_penalty",
        " = ",
        "1.0",
        "o.x",
        "return ",
        "(total, ",
        "total",
        "\"}\"",
        "'{'",
        "// }\n",
        "/* { */",
        "r#\"}\"#",
        "|v| { v }",
        "if a { b } else { c }",
        "\n",
        "```rust\n",
        "```",
        "fn h(o: &Obs) -> f32 {",
        "const K: f32 = 2.0;",
        "=>",
        "é",
        "\\",
        "\"",
        "'",
        "b'",
        "r#",
    ];

    fn source() -> impl Strategy<Value = String> {
        prop::collection::vec(prop::sample::select(PIECES), 0..60).prop_map(|v| v.concat())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

        #[test]
        fn decoupling_never_panics_on_code_like_text(s in source()) {
            let _ = crate::core::decouple::decouple(&s);
            let _ = crate::compiler::unwrap::extract_code(&s);
            let _ = crate::util::scan::normalize_code(&s);
        }

        #[test]
        fn decoupling_never_panics_on_any_text(s in "\\PC{0,400}") {
            let _ = crate::core::decouple::decouple(&s);
            let _ = crate::compiler::validate::validate(&s);
        }

        #[test]
        fn found_units_have_snippets_that_name_them(s in source()) {
            if let Ok(d) = crate::core::decouple::decouple(&s) {
                prop_assert!(!d.units.is_empty());
                for u in d.units {
                    prop_assert!(u.snippet.contains("-> f32 {"), "snippet {}", u.snippet);
                }
            }
        }

        #[test]
        fn kb_and_log_parsing_never_panic(s in "\\PC{0,300}", v in 0u32..5) {
            let _ = crate::core::kb::KnowledgeBase::parse(&s, std::path::Path::new("x.json"));
            let doc = format!("{{\"version\": {v}, \"records\": {s}}}");
            let _ = crate::core::kb::KnowledgeBase::parse(&doc, std::path::Path::new("x.json"));
            let _ = crate::core::score::parse_log(&s);
        }
    }

    /// One unit of a generated reward: its name, and its value in one of the shapes models write.
    fn unit_value() -> impl Strategy<Value = String> {
        prop::sample::select(vec![
            "o.cart_pos * 2.0".to_string(),
            "helper(o) - 1.0".to_string(),
            "(o.pole_angle\n            + 0.5 * o.cart_vel)".to_string(),
            "{ let t = o.pole_vel; t * t }".to_string(),
            "-0.5 * o.cart_vel.abs()".to_string(),
            "K * (1.0 - o.pole_angle.abs()).max(0.0)".to_string(),
            "if o.cart_pos.abs() > 2.0 { -1.0 } else { 0.0 }".to_string(),
        ])
    }

    /// A comment, or none, as models put between and after dictionary entries.
    fn comment() -> impl Strategy<Value = String> {
        prop::sample::select(vec![
            String::new(),
            " // keeps the pole up".to_string(),
            " /* weight, tuned */".to_string(),
            " // a comment with \"quotes\" and , commas => arrows".to_string(),
        ])
    }

    /// A whole reward with `n` units in a random form: dictionary inline in the returned tuple,
    /// returned with `return`, or bound to a variable and returned later; values bound first
    /// or written in the dictionary; any bracket style; comments between and after entries; a
    /// trailing comma or not.
    fn llm_reward() -> impl Strategy<Value = (String, Vec<String>)> {
        (
            prop::collection::vec((unit_value(), comment(), any::<bool>()), 1..6),
            0..3usize,
            0..3usize,
            any::<bool>(),
        )
            .prop_map(|(units, form, bracket, trailing)| {
                let names: Vec<String> = (0..units.len()).map(|k| format!("part_{k}_reward")).collect();
                let (open, close) = [("{", "}"), ("(", ")"), ("[", "]")][bracket];
                let mut body = String::new();
                let mut entries = Vec::new();
                for (k, (value, note, bind)) in units.iter().enumerate() {
                    let name = &names[k];
                    let shown = if *bind {
                        body.push_str(&format!("    let {name} = {value};{note}\n"));
                        name.clone()
                    } else {
                        value.clone()
                    };
                    let comma = if k + 1 < units.len() || trailing { "," } else { "" };
                    entries.push(format!("        \"{name}\" => {shown}{comma}{note}"));
                }
                let dict = format!("rew_dict!{open}\n{}\n    {close}", entries.join("\n"));
                body.push_str("    let total = 1.0;\n");
                let tail = match form {
                    0 => format!("    (total, {dict})\n"),
                    1 => format!("    return (total, {dict});\n"),
                    _ => format!("    let rew_dict = {dict};\n    // done\n    (total, rew_dict)\n"),
                };
                let src = format!(
                    "const K: f32 = 0.5;\n\nfn helper(o: &Obs) -> f32 {{\n    o.cart_pos * K\n}}\n\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n{body}{tail}}}\n"
                );
                (src, names)
            })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

        #[test]
        fn decoupling_finds_every_unit_in_the_forms_models_write((src, names) in llm_reward()) {
            prop_assert!(crate::compiler::validate::validate(&src).is_ok(), "{src}");
            let d = crate::core::decouple::decouple(&src).map_err(|e| TestCaseError::fail(format!("{e}\n{src}")))?;
            let found: Vec<&str> = d.units.iter().map(|u| u.name.as_str()).collect();
            prop_assert_eq!(found, names.iter().map(String::as_str).collect::<Vec<_>>(), "{}", src);
            for u in &d.units {
                prop_assert!(!u.expr.contains("//") && !u.expr.contains("/*"), "comment in expr {:?}\n{}", u.expr, src);
                let standalone = crate::core::snippet::unit_source(&u.name, &u.snippet)
                    .map_err(|e| TestCaseError::fail(format!("{e}\n{}", u.snippet)))?;
                prop_assert!(
                    crate::compiler::validate::validate(&standalone).is_ok(),
                    "snippet of {} does not stand alone:\n{}\nfrom\n{}", u.name, standalone, src
                );
            }
        }
    }
}
