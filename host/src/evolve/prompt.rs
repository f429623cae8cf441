//! Stage 1 of an iteration: the prompt. SD-KRE shows the knowledge base's top units with their
//! scores; Eureka the best reward and its reward reflection; Text2Reward and the first round the
//! task alone. The last iteration's errors are fed back (execution-error feedback).

use sdkre_tasks::TaskSpec;

use super::dir::{cand_dir, io, iter_dir, read_json, write_bytes, write_json};
use super::{Best, CandidateResult, EvolveError, Mode, PromptFile, Run};
use crate::core::kb::KnowledgeBase;
use crate::proposers::{UnitRef, prompt};

/// At most this many distinct errors are fed back into a prompt.
const MAX_FEEDBACK: usize = 3;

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
        let p = self.build_prompt(spec, i, kb, best, last)?;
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
        };
        if cfg.mode == Mode::Human {
            return Ok(empty);
        }
        if i == 1 || cfg.mode == Mode::Text2reward {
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
                let top = kb.top_k_distinct(Some(&cfg.task), cfg.k_unit);
                let units: Vec<UnitRef> = top
                    .iter()
                    .map(|r| UnitRef {
                        name: r.name.clone(),
                        snippet: r.snippet.clone(),
                        score: r.mean.score,
                    })
                    .collect();
                let counts: Vec<u32> = top.iter().map(|r| r.times_scored()).collect();
                Ok(PromptFile {
                    messages: prompt::iterative(
                        spec,
                        &units,
                        &counts,
                        best.map(|b| b.tps),
                        &errors,
                    ),
                    used: top.iter().map(|r| r.hash.clone()).collect(),
                    units,
                    best_source: None,
                })
            }
        }
    }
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
    seen
}
