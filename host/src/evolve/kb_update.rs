//! Stage 4 of an iteration: the knowledge-base update. Every scored unit with a snippet is
//! upserted in candidate order (so the result does not depend on which candidate finished
//! first), the records the prompt showed are marked used, and the ablation without a knowledge
//! base forgets everything older than this iteration.

use super::{CandidateResult, EvolveConfig};
use crate::core::kb::{Finding, KnowledgeBase, Origin};

/// Updates `kb` with iteration `i`'s results; `shown` are the hashes of the records its prompt
/// showed; units are filed under `task`, the task's name (not the path of its task file).
pub(super) fn update_kb(
    cfg: &EvolveConfig,
    task: &str,
    kb: &mut KnowledgeBase,
    i: u32,
    shown: &[String],
    results: &[CandidateResult],
) {
    if !cfg.use_kb {
        *kb = KnowledgeBase::default();
    }
    kb.mark_used(shown);
    for r in results {
        for u in r.units.iter().filter(|u| !u.snippet.is_empty()) {
            kb.upsert(&Finding {
                name: &u.name,
                task,
                snippet: &u.snippet,
                expr: &u.expr,
                score: &u.score,
                origin: Origin {
                    run: cfg.run_id.clone(),
                    iteration: i,
                    candidate: Some(r.index),
                    at: crate::core::kb::now(),
                },
            });
        }
    }
}
