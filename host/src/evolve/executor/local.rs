//! The local executor: candidates in threads of this process, `jobs` at a time.

use super::Work;
use crate::evolve::context::Ctx;
use crate::evolve::pool::in_parallel;
use crate::evolve::{CandidateResult, Event, EvolveError, Run};

impl Run {
    /// Candidates trained at once, of `n`: `jobs`, or one per core.
    pub(in crate::evolve) fn jobs(&self, n: usize) -> usize {
        if self.config.jobs == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            self.config.jobs
        }
        .min(n.max(1))
    }

    /// The full schedule: every candidate trained to the full budget, `jobs` at a time. After
    /// a stop request no candidate starts; those running stop themselves.
    pub(super) fn run_local(
        &self,
        ctx: &Ctx<'_>,
        work: Vec<(u32, Work)>,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let done = in_parallel(self.jobs(work.len()), work, |(j, w)| {
            let r = self.candidate_stage(ctx, j, w, 1);
            if let Ok(res) = &r {
                ctx.event(Event::Candidate(res));
            }
            r.map(|r| (j, r))
        });
        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        done.into_iter()
            .map(|r| r.expect("every candidate ran"))
            .collect()
    }
}
