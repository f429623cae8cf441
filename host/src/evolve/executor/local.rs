//! The local executor: candidates in threads of this process, `jobs` at a time.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use super::Work;
use crate::compiler::{Compiler, Target};
use crate::evolve::{CandidateResult, Event, EvolveError, PromptFile, Run};
use crate::sandbox::Sandbox;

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

    #[allow(clippy::too_many_arguments)]
    pub(super) fn run_local(
        &self,
        i: u32,
        work: Vec<(u32, Work)>,
        prompt: &PromptFile,
        target: &Target,
        compiler: &Compiler,
        sandbox: &Sandbox,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        let jobs = self.jobs(work.len());
        let next = AtomicUsize::new(0);
        let done: Mutex<Vec<(u32, Result<CandidateResult, EvolveError>)>> = Mutex::new(Vec::new());
        std::thread::scope(|s| {
            for _ in 0..jobs {
                s.spawn(|| {
                    // After a stop request no candidate starts; those running stop themselves.
                    while !crate::util::stop::requested() {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        let Some((j, w)) = work.get(k) else {
                            break;
                        };
                        let r = self.candidate_stage(
                            i,
                            *j,
                            w.reply.clone(),
                            &prompt.units,
                            w.repairs.clone(),
                            1,
                            target,
                            compiler,
                            sandbox,
                            events,
                        );
                        if let Ok(res) = &r {
                            events(Event::Candidate(res));
                        }
                        done.lock().expect("lock").push((*j, r));
                    }
                });
            }
        });
        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        done.into_inner()
            .expect("lock")
            .into_iter()
            .map(|(j, r)| r.map(|r| (j, r)))
            .collect()
    }
}
