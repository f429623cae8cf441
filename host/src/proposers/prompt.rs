//! Prompt building from the template files of `host/prompts/` (placeholders are `{name}`).

use std::fmt::Write as _;

use crate::core::score::Tier;
use crate::proposers::{Message, UnitRef};
use sdkre_tasks::TaskSpec;

/// The system message: output format and rules.
pub const SYSTEM: &str = include_str!("../../prompts/system.md");
/// First round of SD-KRE and Eureka.
pub const INITIAL: &str = include_str!("../../prompts/initial.md");
/// Later SD-KRE rounds: KB units with scores and guidance.
pub const ITERATIVE: &str = include_str!("../../prompts/iterative.md");
/// One KB unit inside [`ITERATIVE`].
pub const UNIT: &str = include_str!("../../prompts/unit.md");
/// Execution-error feedback appended to a round's prompt.
pub const ERROR_FEEDBACK: &str = include_str!("../../prompts/error_feedback.md");
/// Later Eureka rounds: best reward plus reward reflection.
pub const EUREKA: &str = include_str!("../../prompts/eureka.md");
/// Text2Reward: zero-shot, one round.
pub const TEXT2REWARD: &str = include_str!("../../prompts/text2reward.md");
/// A repair round: a candidate's errors, asking for the corrected reward.
pub const REPAIR: &str = include_str!("../../prompts/repair.md");

/// Fills `{key}` placeholders; unknown placeholders are left as written.
pub fn fill(template: &str, vars: &[(&str, String)]) -> String {
    let mut out = template.to_string();
    for (k, v) in vars {
        out = out.replace(&format!("{{{k}}}"), v);
    }
    out
}

fn task_vars(spec: &TaskSpec) -> Vec<(&'static str, String)> {
    vec![
        ("task", spec.name.to_string()),
        ("description", spec.description.to_string()),
        ("tps_doc", spec.tps_doc.to_string()),
        ("context", spec.context().trim_end().to_string()),
    ]
}

fn messages(user: String) -> Vec<Message> {
    vec![
        Message {
            role: "system".into(),
            content: SYSTEM.to_string(),
        },
        Message {
            role: "user".into(),
            content: user,
        },
    ]
}

/// The execution-error feedback block (empty without errors).
pub fn feedback(errors: &[String]) -> String {
    if errors.is_empty() {
        return String::new();
    }
    let list: String = errors
        .iter()
        .map(|e| format!("- {}\n", e.trim().replace('\n', "\n  ")))
        .collect();
    fill(ERROR_FEEDBACK, &[("errors", list)])
}

/// The follow-up message of a repair round for a candidate that failed with `category`.
pub fn repair(category: &str, message: &str) -> String {
    let errors: String = message.lines().take(24).map(|l| format!("{l}\n")).collect();
    fill(
        REPAIR,
        &[
            ("category", category.to_string()),
            ("errors", errors.trim_end().to_string()),
        ],
    )
}

/// The first-round prompt (also Text2Reward's when `zero_shot`).
pub fn initial(spec: &TaskSpec, zero_shot: bool) -> Vec<Message> {
    messages(fill(
        if zero_shot { TEXT2REWARD } else { INITIAL },
        &task_vars(spec),
    ))
}

/// A later SD-KRE round: the KB's top units with score×10 and tier guidance.
pub fn iterative(
    spec: &TaskSpec,
    units: &[UnitRef],
    times: &[u32],
    best_tps: Option<f64>,
    errors: &[String],
) -> Vec<Message> {
    let mut shown = String::new();
    for (u, n) in units.iter().zip(times) {
        shown.push_str(&fill(
            UNIT,
            &[
                ("name", u.name.clone()),
                ("score10", format!("{:.1}", u.score * 10.0)),
                ("tier", Tier::of(u.score).to_string()),
                ("times", n.to_string()),
                ("snippet", u.snippet.trim_end().to_string()),
            ],
        ));
        shown.push('\n');
    }
    if units.is_empty() {
        shown.push_str("(no unit has been scored yet)\n");
    }
    let example = units
        .iter()
        .find_map(|u| crate::core::snippet::parts(&u.snippet).ok().map(|p| p.func))
        .unwrap_or_else(|| "upright".into());
    let mut vars = task_vars(spec);
    vars.push(("example", example));
    vars.push(("units", shown.trim_end().to_string()));
    vars.push((
        "best",
        match best_tps {
            Some(t) => format!("The best reward so far reached TPS {t:.2}."),
            None => "No reward has finished training yet.".to_string(),
        },
    ));
    vars.push(("feedback", feedback(errors)));
    messages(fill(ITERATIVE, &vars))
}

/// Eureka's reward reflection: each unit's and the TPS's values over training, subsampled to
/// about ten, with max, mean and min.
pub fn reflection(log: &[crate::core::score::LogRow]) -> String {
    let pick: Vec<usize> = if log.len() <= 10 {
        (0..log.len()).collect()
    } else {
        (0..10).map(|i| i * (log.len() - 1) / 9).collect()
    };
    let mut names: Vec<&String> = log.iter().flat_map(|r| r.units.keys()).collect();
    names.sort();
    names.dedup();
    let mut s = String::new();
    let mut series = |label: &str, vals: Vec<f64>| {
        if vals.is_empty() {
            return;
        }
        let shown: Vec<String> = pick
            .iter()
            .filter_map(|&i| vals.get(i))
            .map(|v| format!("{v:.3}"))
            .collect();
        let max = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min = vals.iter().cloned().fold(f64::INFINITY, f64::min);
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let _ = writeln!(
            s,
            "{label}: [{}], Max: {max:.3}, Mean: {mean:.3}, Min: {min:.3}",
            shown.join(", ")
        );
    };
    for n in names {
        series(
            n,
            log.iter()
                .map(|r| r.units.get(n).copied().unwrap_or(f64::NAN))
                .collect(),
        );
    }
    series("task_score (TPS)", log.iter().map(|r| r.tps).collect());
    s
}

/// A later Eureka round.
pub fn eureka(
    spec: &TaskSpec,
    best_source: &str,
    reflection: &str,
    errors: &[String],
) -> Vec<Message> {
    let mut vars = task_vars(spec);
    vars.push(("best_source", best_source.trim_end().to_string()));
    vars.push(("reflection", reflection.to_string()));
    vars.push(("feedback", feedback(errors)));
    messages(fill(EUREKA, &vars))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> TaskSpec {
        sdkre_tasks::resolve("cart-pole").unwrap().spec
    }

    #[test]
    fn every_placeholder_is_filled() {
        let u = UnitRef {
            name: "upright".into(),
            snippet: "fn upright(o: &Obs) -> f32 { 1.0 }".into(),
            score: 0.83,
        };
        let all = [
            initial(&spec(), false),
            initial(&spec(), true),
            iterative(
                &spec(),
                &[u],
                &[2],
                Some(412.0),
                &["compile: `foo` not found".into()],
            ),
            eureka(&spec(), "pub fn compute_reward..", "x: [1.0]", &[]),
        ];
        let re = regex::Regex::new(r"\{[a-z_0-9]+\}").unwrap();
        for m in all.iter().flatten() {
            assert!(
                re.find(&m.content).is_none(),
                "unfilled placeholder in {}",
                m.content
            );
        }
        let it = &all[2][1].content;
        assert!(
            it.contains("score 8.3/10 (core)")
                && it.contains("TPS 412.00")
                && it.contains("`foo` not found"),
            "{it}"
        );
        assert!(all[0][1].content.contains("pub pole_angle: f32"));
    }

    #[test]
    fn units_carry_the_tier_names_of_the_scores_and_the_guidance_uses_them() {
        let units: Vec<UnitRef> = [("a", 0.9), ("b", 0.5), ("c", 0.2)]
            .iter()
            .map(|(n, s)| UnitRef {
                name: n.to_string(),
                snippet: format!("fn {n}(o: &Obs) -> f32 {{ 1.0 }}"),
                score: *s,
            })
            .collect();
        let m = iterative(&spec(), &units, &[1, 1, 1], Some(3.0), &[]);
        let text = &m[1].content;
        for u in &units {
            let tier = Tier::of(u.score).to_string();
            assert!(
                text.contains(&format!(
                    "Unit `{}`: score {:.1}/10 ({tier})",
                    u.name,
                    u.score * 10.0
                )),
                "{text}"
            );
            assert!(
                text.contains(&format!("are {tier}:")),
                "guidance for {tier}: {text}"
            );
        }
    }

    #[test]
    fn the_first_iterative_prompt_says_nothing_has_trained_instead_of_nan() {
        let m = iterative(&spec(), &[], &[], None, &[]);
        let text = &m[1].content;
        assert!(!text.contains("NaN"), "{text}");
        assert!(
            text.contains("No reward has finished training yet."),
            "{text}"
        );
    }

    #[test]
    fn reflection_subsamples_to_ten_with_stats() {
        let rows: Vec<crate::core::score::LogRow> = (0..25)
            .map(|i| crate::core::score::LogRow {
                iteration: i,
                env_steps: 0,
                tps: i as f64,
                total_reward: 0.0,
                units: [("a".to_string(), i as f64 * 2.0)].into_iter().collect(),
            })
            .collect();
        let r = reflection(&rows);
        let line = r.lines().next().unwrap();
        assert!(line.starts_with("a: [0.000, "), "{line}");
        assert_eq!(line.matches(',').count(), 9 + 3, "{line}");
        assert!(
            line.ends_with("Max: 48.000, Mean: 24.000, Min: 0.000"),
            "{line}"
        );
    }
}
