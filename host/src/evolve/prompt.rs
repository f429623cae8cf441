//! Stage 1 of an iteration: the prompt. SD-KRE shows the knowledge base's top units with their
//! scores; Eureka the best reward and its reward reflection; Text2Reward and the first round the
//! task alone. The last iteration's errors are fed back (execution-error feedback).

use sdkre_tasks::TaskSpec;

use super::dir::{cand_dir, io, iter_dir, read_json, write_bytes, write_json};
use super::{Best, CandidateResult, EvolveError, Mode, PromptFile, ProposerKind, Run};
use crate::core::kb::KnowledgeBase;
use crate::proposers::{UnitRef, prompt};

/// At most this many distinct errors are fed back into a prompt.
const MAX_FEEDBACK: usize = 3;

/// Characters per token before an endpoint has reported usage: measured on the recorded
/// prompts of `tests/llm-replies/` (3.52 and 3.68 for Qwen2.5's tokenizer), rounded down so the
/// estimate errs towards more tokens.
const CHARS_PER_TOKEN: f64 = 3.5;

impl Run {
    /// Iteration `i`'s prompt: read back when a run resumes, else built and saved
    /// (`prompt.json`, and the user message as `prompt.md`).
    pub(super) fn prompt_stage(
        &self,
        spec: &TaskSpec,
        i: u32,
        kb: &KnowledgeBase,
        best: Option<Best>,
        last: &[CandidateResult],
    ) -> Result<PromptFile, EvolveError> {
        let idir = iter_dir(&self.dir, i);
        if let Some(p) = read_json::<PromptFile>(&idir.join("prompt.json"))? {
            return Ok(p);
        }
        let mut p = self.build_prompt(spec, i, kb, best, last)?;
        p.estimated_tokens = estimate_tokens(&p, self.chars_per_token(i));
        write_json(&idir.join("prompt.json"), &p)?;
        let user = p
            .messages
            .iter()
            .rev()
            .find(|m| m.role == "user")
            .map(|m| m.content.clone())
            .unwrap_or_default();
        write_bytes(&idir.join("prompt.md"), user.as_bytes())?;
        Ok(p)
    }

    fn build_prompt(
        &self,
        spec: &TaskSpec,
        i: u32,
        kb: &KnowledgeBase,
        best: Option<Best>,
        last: &[CandidateResult],
    ) -> Result<PromptFile, EvolveError> {
        let cfg = &self.config;
        let errors = feedback(last);
        let empty = PromptFile {
            messages: Vec::new(),
            used: Vec::new(),
            units: Vec::new(),
            best_source: None,
            trimmed: Vec::new(),
            estimated_tokens: 0,
        };
        if cfg.mode.is_baseline() {
            return Ok(empty);
        }
        // A knowledge base seeded with this task's units (`--kb`, `--kb-from`) feeds the first
        // SD-KRE prompt already; an empty one leaves it the initial prompt.
        let seeded =
            cfg.mode == Mode::Sdkre && cfg.use_kb && !kb.top_k(Some(&spec.name), 1).is_empty();
        if (i == 1 && !seeded) || cfg.mode == Mode::Text2reward {
            return Ok(PromptFile {
                messages: prompt::initial(spec, cfg.mode == Mode::Text2reward),
                ..empty
            });
        }
        match cfg.mode {
            Mode::Eureka => {
                let Some(b) = best else {
                    let mut m = prompt::initial(spec, false);
                    m[1].content.push_str(&prompt::feedback(&errors));
                    return Ok(PromptFile {
                        messages: m,
                        ..empty
                    });
                };
                let cdir = cand_dir(&self.dir, b.iteration, b.candidate);
                let src =
                    std::fs::read_to_string(cdir.join("reward.rs")).map_err(|e| io(e, &cdir))?;
                let log = crate::core::score::read_log(&cdir.join("log.jsonl"))
                    .map_err(|e| io(e, &cdir))?;
                let refl = prompt::reflection(&log);
                Ok(PromptFile {
                    messages: prompt::eureka(spec, &src, &refl, &errors),
                    best_source: Some(src),
                    ..empty
                })
            }
            _ => {
                let top = kb.top_k_distinct(Some(&spec.name), cfg.k_unit);
                let mut units: Vec<UnitRef> = top
                    .iter()
                    .map(|r| UnitRef {
                        name: r.name.clone(),
                        snippet: r.snippet.clone(),
                        score: r.mean.score,
                    })
                    .collect();
                let mut counts: Vec<u32> = top.iter().map(|r| r.times_scored()).collect();
                let mut used: Vec<String> = top.iter().map(|r| r.hash.clone()).collect();
                let mut errors = errors;
                let mut trimmed = Vec::new();
                let ratio = self.chars_per_token(i);
                let build = |units: &[UnitRef], counts: &[u32], errors: &[String]| PromptFile {
                    messages: prompt::iterative(spec, units, counts, best.map(|b| b.tps), errors),
                    ..empty.clone()
                };
                // Over the budget, the least useful parts go first: all but one fed-back error,
                // then the lowest-scored units (one stays), then the last error.
                if let Some(budget) = cfg
                    .llm
                    .prompt_tokens
                    .filter(|_| cfg.proposer == ProposerKind::Llm)
                {
                    let over = |p: &PromptFile| estimate_tokens(p, ratio) > budget as u64;
                    while over(&build(&units, &counts, &errors)) {
                        if errors.len() > 1 {
                            let gone = errors.len() - 1;
                            errors.truncate(1);
                            trimmed.push(format!("{gone} of the fed-back errors"));
                        } else if units.len() > 1 {
                            let k = (0..units.len())
                                .min_by(|&a, &b| units[a].score.total_cmp(&units[b].score))
                                .expect("non-empty");
                            trimmed.push(format!("the unit `{}`", units[k].name));
                            units.remove(k);
                            counts.remove(k);
                            used.remove(k);
                        } else if !errors.is_empty() {
                            errors.clear();
                            trimmed.push("the fed-back error".into());
                        } else {
                            trimmed.push(
                                "nothing more to leave out: the prompt stays over budget".into(),
                            );
                            break;
                        }
                    }
                }
                Ok(PromptFile {
                    used,
                    units: units.clone(),
                    trimmed,
                    ..build(&units, &counts, &errors)
                })
            }
        }
    }

    /// Characters per token of this run's endpoint: from the last iteration's reported usage
    /// when there is one, else [`CHARS_PER_TOKEN`].
    fn chars_per_token(&self, i: u32) -> f64 {
        if i < 2 {
            return CHARS_PER_TOKEN;
        }
        let idir = iter_dir(&self.dir, i - 1);
        let prompt: Option<PromptFile> = read_json(&idir.join("prompt.json")).ok().flatten();
        let meta: Option<crate::evolve::ReplyMeta> =
            read_json(&cand_dir(&self.dir, i - 1, 0).join("usage.json"))
                .ok()
                .flatten();
        match (prompt, meta.and_then(|m| m.prompt_tokens)) {
            (Some(p), Some(t)) if t > 0 => {
                let chars: usize = p.messages.iter().map(|m| m.content.len()).sum();
                chars as f64 / t as f64
            }
            _ => CHARS_PER_TOKEN,
        }
    }
}

/// A prompt's size in tokens at `chars_per_token`.
fn estimate_tokens(p: &PromptFile, chars_per_token: f64) -> u64 {
    let chars: usize = p.messages.iter().map(|m| m.content.len()).sum();
    (chars as f64 / chars_per_token.max(0.5)).ceil() as u64
}

/// The distinct errors (and decoupling warnings) of the last iteration's candidates, as the
/// prompt shows them: category, stage and the first lines of the message.
fn feedback(last: &[CandidateResult]) -> Vec<String> {
    let mut seen = Vec::new();
    for e in last.iter().flat_map(|r| r.error.iter().chain(&r.warnings)) {
        let line = format!(
            "error[{}] ({} stage): {}",
            e.category,
            e.stage,
            e.message.lines().take(6).collect::<Vec<_>>().join("\n")
        );
        if !seen.contains(&line) && seen.len() < MAX_FEEDBACK {
            seen.push(line);
        }
    }
    // What the screen found: the probes each reward paid for, and the units that paid them.
    for r in last {
        for note in r.screen.iter().flat_map(|s| &s.notes) {
            let line = format!(
                "screen of candidate {} on the trajectory bank: {note}",
                r.index
            );
            if seen.len() < MAX_FEEDBACK {
                seen.push(line);
            }
        }
    }
    seen
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evolve::records::ScreenResult;

    #[test]
    fn the_screens_paid_probes_reach_the_next_prompts_feedback() {
        let mut r: CandidateResult = serde_json::from_str(
            r#"{"index": 3, "fitness": 1.0, "best_tps": 1.0, "error": null, "units": [],
                "decouple_stage": 0, "env_steps": 10, "times": {"prompt": 0, "propose": 0,
                "decouple": 0, "compile": 0, "train": 0, "score": 0, "kb": 0}}"#,
        )
        .unwrap();
        assert!(feedback(std::slice::from_ref(&r)).is_empty());
        r.screen = Some(ScreenResult {
            spearman: Some(0.2),
            kendall: Some(0.1),
            paid: vec!["standing_still".into()],
            notes: vec!["it pays 'standing_still' ...; paid by: alive_bonus (80 %)".into()],
            bank: "ab".into(),
            dropped: false,
        });
        let f = feedback(&[r]);
        assert_eq!(f.len(), 1);
        assert!(
            f[0].starts_with(
                "screen of candidate 3 on the trajectory bank: it pays 'standing_still'"
            ) && f[0].contains("alive_bonus (80 %)"),
            "{f:?}"
        );
    }
}
