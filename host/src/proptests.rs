//! Property tests: no input makes decoupling, code extraction, validation, log parsing or
//! knowledge-base loading panic.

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
}
