//! The SD-KRE loop (paper, Algorithm 1) as named stages per iteration, each a function in its
//! own file:
//!
//! 1. `prompt.rs`: the prompt (retrieve the top-K units, or the best reward for Eureka);
//! 2. `propose.rs`: K candidates from the proposer;
//! 3. `candidate.rs`: per candidate, decouple → compile → train (bounded parallelism) → fitness
//!    F = task TPS → score units;
//! 4. `kb_update.rs`: the knowledge-base update;
//! 5. `summary.rs`: the iteration's record, best tracking and the run summary.
//!
//! With a proposer whose samples are separate requests, stages 2 and 3 overlap per candidate
//! (`stream.rs`): each candidate's repair and training start as soon as its reply is in.
//!
//! `config.rs` holds the run's settings, `records.rs` what it writes, `dir.rs` the run directory.
//!
//! Everything a run produces lives in its directory, written atomically, so a run killed at any
//! point resumes from the last finished candidate with nothing lost or repeated:
//!
//! ```text
//! DIR/config.json                 the run's EvolveConfig
//! DIR/iter_NN/prompt.json         the messages, retrieved unit hashes and data given to proposers
//! DIR/iter_NN/prompt.md           the user message, readable
//! DIR/iter_NN/cand_MM/reply.md    the proposer's reply
//! DIR/iter_NN/cand_MM/reward.rs   the extracted source; reward.wasm the component
//! DIR/iter_NN/cand_MM/log.jsonl   its training log (plus config.json, policy.json)
//! DIR/iter_NN/cand_MM/result.json fitness, scored units, stage times, or the categorised error
//! DIR/iter_NN/kb.json             the knowledge base after the iteration
//! DIR/iter_NN/record.json         the iteration record (written last: the iteration's commit)
//! DIR/kb.json, DIR/summary.json, DIR/best_reward.rs
//! ```

mod candidate;
pub mod compare;
mod config;
mod context;
mod dir;
pub mod executor;
mod kb_update;
pub mod lock;
mod pool;
mod prompt;
mod propose;
mod records;
mod repair;
mod screen;
mod stream;
mod summary;

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::compiler::{Compiler, Target};
use crate::core::kb::KnowledgeBase;
use crate::proposers::Proposer;
use crate::sandbox::Sandbox;
use context::Ctx;
use dir::{io, iter_dir, load_results, read_json, read_result, write_bytes, write_json};
use summary::{Best, iteration_record, update_best};

pub use candidate::{Built, build_reply, source_of};
pub use config::{EvolveConfig, Mode, ProposerKind, Schedule, ScreenMode, SearchConfig, parse_dim};
pub use context::Tools;
pub use dir::EvolveError;
pub use executor::{ExecutorConfig, ExecutorKind, Work};
pub use propose::ReplyText;
pub use records::{
    CandidateError, CandidateResult, Event, INTERRUPTED, IterationRecord, PromptFile, ReplyMeta,
    ScoredUnit, Stage, StageTimes, Summary,
};

/// A Slurm job runs in its candidate's directory (`--chdir`): every path of the config it
/// reads is made absolute here, from where the run starts (the task file, the baseline, the
/// knowledge base it is seeded from, the `sdkre` the nodes run); one that does not exist is
/// refused now rather than on a node.
fn absolute_paths(config: &mut EvolveConfig) -> Result<(), EvolveError> {
    let abs = |p: &Path, what: &str| {
        std::fs::canonicalize(p).map_err(|e| {
            EvolveError::Config(format!(
                "{what} {}: {e} (a Slurm job runs in its candidate's directory, so every path \
                 is made absolute before the run starts)",
                p.display()
            ))
        })
    };
    // A built-in task's name is not a path.
    if sdkre_tasks::names().iter().all(|n| *n != config.task) {
        let task = abs(Path::new(&config.task), "the task file")?;
        config.task = task.to_string_lossy().into_owned();
        config.train.task = config.task.clone();
    }
    for (p, what) in [
        (&mut config.baseline, "the baseline"),
        (&mut config.kb_seed, "the knowledge base"),
        (&mut config.search.bank, "the trajectory bank"),
        (&mut config.executor.sdkre, "executor.sdkre"),
    ] {
        if let Some(path) = p {
            *path = abs(path, what)?;
        }
    }
    Ok(())
}

/// A run in its directory, holding the directory's lock ([`lock`]) while it exists.
pub struct Run {
    /// The directory.
    pub dir: PathBuf,
    /// Its settings.
    pub config: EvolveConfig,
    lock: Option<lock::RunLock>,
    /// What taking the lock said (a stale lock taken over), told as the run's first event.
    lock_note: Option<String>,
}

impl Run {
    /// Creates a run directory (refusing one that already holds a run) and takes its lock.
    pub fn create(dir: &Path, mut config: EvolveConfig) -> Result<Run, EvolveError> {
        std::fs::create_dir_all(dir).map_err(|e| io(e, dir))?;
        let (lock, lock_note) = Self::lock(dir)?;
        if dir.join("config.json").exists() {
            return Err(EvolveError::Config(format!(
                "{} already holds a run: resume it with `sdkre evolve --resume {}` or pick another --out",
                dir.display(),
                dir.display()
            )));
        }
        let def =
            sdkre_tasks::resolve(&config.task).map_err(|e| EvolveError::Config(e.to_string()))?;
        def.probe()
            .map_err(|e| EvolveError::Config(e.to_string()))?;
        config.train.task = config.task.clone();
        config
            .train
            .check()
            .map_err(|e| EvolveError::Config(e.to_string()))?;
        config.check().map_err(EvolveError::Config)?;
        if def.trainer.is_some() && config.search.schedule == Schedule::Halving {
            return Err(EvolveError::Config(format!(
                "search.schedule = \"halving\" stops and resumes sdkre's own trainings at each \
                 rung; {} is trained by its [trainer] command, which cannot be: use the full \
                 schedule",
                config.task
            )));
        }
        if config.search.screen != ScreenMode::Off {
            if def.trainer.is_some() && config.search.bank.is_none() {
                return Err(EvolveError::Config(format!(
                    "search.screen: {} is trained by its [trainer] command, and a bank is built \
                     from sdkre's own training of the task: give one with search.bank",
                    config.task
                )));
            }
            let ranks = matches!(config.search.screen, ScreenMode::Order | ScreenMode::Drop);
            if ranks && config.executor.kind == ExecutorKind::Slurm {
                return Err(EvolveError::Config(
                    "search.screen = \"order\" and \"drop\" rank the candidates before any \
                     trains, on this host; the Slurm executor screens with \"report\" only"
                        .into(),
                ));
            }
        }
        if config.mode == Mode::Text2reward || config.mode.is_baseline() {
            config.iterations = 1;
        }
        if config.executor.kind == ExecutorKind::Slurm {
            absolute_paths(&mut config)?;
            // The jobs read the bank this host builds, wherever their own cache is.
            if config.search.screen != ScreenMode::Off && config.search.bank.is_none() {
                let layout = def.spec.layout().hash;
                config.search.bank = Some(crate::screen::bank::cache_path(&config.task, &layout));
            }
        }
        if config.run_id.is_empty() {
            // A task file is named by its task's name, not its path.
            config.run_id = format!(
                "{}-{}-{}",
                def.spec.name,
                crate::core::kb::now(),
                std::process::id()
            );
        }
        write_json(&dir.join("config.json"), &config)?;
        Ok(Run {
            dir: dir.to_path_buf(),
            config,
            lock: Some(lock),
            lock_note,
        })
    }

    /// Opens an existing run to resume it, taking its lock: `error[busy]` while another
    /// process holds it.
    pub fn open(dir: &Path) -> Result<Run, EvolveError> {
        let mut run = Self::open_unlocked(dir)?;
        let (lock, note) = Self::lock(dir)?;
        run.lock = Some(lock);
        run.lock_note = note;
        Ok(run)
    }

    /// Opens a run without its lock, to work on one candidate whose files the lock holder
    /// wrote (`sdkre candidate`, the Slurm executor's jobs); never to run the loop.
    pub fn open_unlocked(dir: &Path) -> Result<Run, EvolveError> {
        let config: EvolveConfig = read_json(&dir.join("config.json"))?.ok_or_else(|| {
            EvolveError::Config(format!("{} holds no run (no config.json)", dir.display()))
        })?;
        Ok(Run {
            dir: dir.to_path_buf(),
            config,
            lock: None,
            lock_note: None,
        })
    }

    fn lock(dir: &Path) -> Result<(lock::RunLock, Option<String>), EvolveError> {
        let mut note = None;
        let l = lock::acquire(dir, &mut |n| note = Some(n))?;
        Ok((l, note))
    }

    fn initial_kb(&self) -> Result<KnowledgeBase, EvolveError> {
        match &self.config.kb_seed {
            Some(p) => KnowledgeBase::load(p).map_err(|e| EvolveError::Config(e.to_string())),
            None => Ok(KnowledgeBase::default()),
        }
    }

    /// Runs (or resumes) the loop to the end, with the default compiler cache and a sandbox of
    /// its own.
    pub fn run(
        &self,
        proposer: &mut dyn Proposer,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) -> Result<Summary, EvolveError> {
        let sandbox = Sandbox::new().map_err(|e| EvolveError::Setup(e.to_string()))?;
        let compiler = Compiler::new().map_err(|e| EvolveError::Setup(e.to_string()))?;
        self.run_with(proposer, events, &compiler, &sandbox)
    }

    /// Stages 2 and 3 for the candidates in `todo`: streamed (proposing, repairing and
    /// training overlap, and the propose time is the wait for the last answer), or propose →
    /// repair → execute in turn. Adds their times to `times`.
    fn candidates_stage(
        &self,
        ctx: &Ctx<'_>,
        proposer: &mut dyn Proposer,
        todo: &[u32],
        times: &mut StageTimes,
    ) -> Result<Vec<(u32, CandidateResult)>, EvolveError> {
        if let Some(asker) = self.streams(proposer.asker()) {
            let (done, timing) = self.stream_stage(ctx, asker, proposer.can_repair(), todo)?;
            times.propose += timing.answers;
            if let Some(first) = timing.first_training {
                ctx.event(Event::Note(format!(
                    "streaming: the first training started {first:.1} s into the iteration, \
                     the last reply came in at {:.1} s",
                    timing.answers
                )));
            }
            return Ok(done);
        }
        let t = Instant::now();
        let replies = self.propose_stage(proposer, ctx.i, ctx.prompt, todo)?;
        times.propose += t.elapsed().as_secs_f64();

        let t = Instant::now();
        let replies = self.repair_stage(
            proposer,
            ctx.i,
            ctx.prompt,
            replies,
            ctx.target,
            ctx.tools.compiler,
        )?;
        times.repair += t.elapsed().as_secs_f64();

        if crate::util::stop::requested() {
            return Err(EvolveError::Interrupted);
        }
        self.execute(ctx, replies)
    }

    /// Runs (or resumes) the loop to the end with the given compiler and sandbox.
    pub fn run_with(
        &self,
        proposer: &mut dyn Proposer,
        events: &(dyn Fn(Event<'_>) + Sync),
        compiler: &Compiler,
        sandbox: &Sandbox,
    ) -> Result<Summary, EvolveError> {
        let cfg = &self.config;
        if self.lock.is_none() {
            return Err(EvolveError::Config(
                "a run opened without its lock cannot run the loop".into(),
            ));
        }
        if let Some(n) = &self.lock_note {
            events(Event::Note(n.clone()));
        }
        let def =
            sdkre_tasks::resolve(&cfg.task).map_err(|e| EvolveError::Config(e.to_string()))?;
        let spec = &def.spec;
        let target = Target::of(spec);
        let tools = Tools {
            compiler,
            sandbox,
            events,
        };
        if let Some(n) = self.stream_refusal(proposer.asker().is_some()) {
            events(Event::Note(n));
        }
        let bank = self.screen_bank(tools)?;
        let mut kb = self.initial_kb()?;
        let mut records: Vec<IterationRecord> = Vec::new();
        let mut best: Option<Best> = None;
        let mut last: Vec<CandidateResult> = Vec::new();
        let mut times = StageTimes::default();
        let describe = proposer.describe();
        for i in 1..=cfg.iterations {
            let idir = iter_dir(&self.dir, i);
            if let Some(rec) = read_json::<IterationRecord>(&idir.join("record.json"))? {
                // Finished before a resume: read back, not redone.
                kb = KnowledgeBase::load(&idir.join("kb.json"))
                    .map_err(|e| EvolveError::Io(e.to_string()))?;
                last = load_results(&self.dir, i, cfg.samples)?;
                update_best(&mut best, i, &last);
                times.add(&rec.times);
                records.push(rec);
                continue;
            }
            if crate::util::stop::requested() {
                return Err(EvolveError::Interrupted);
            }
            let started = Instant::now();
            let mut it_times = StageTimes::default();

            let t = Instant::now();
            let prompt = self.prompt_stage(spec, i, &kb, best, &last)?;
            let ctx = Ctx {
                i,
                prompt: &prompt,
                target: &target,
                trainer: def.trainer.as_ref(),
                tools,
                bank: bank.as_ref(),
            };
            it_times.prompt += t.elapsed().as_secs_f64();

            let mut results: Vec<Option<CandidateResult>> = (0..cfg.samples)
                .map(|j| read_result(&self.dir, i, j))
                .collect::<Result<_, _>>()?;
            events(Event::Iteration {
                iteration: i,
                of: cfg.iterations,
                done: results.iter().filter(|r| r.is_some()).count() as u32,
            });
            let todo: Vec<u32> = (0..cfg.samples)
                .filter(|j| results[*j as usize].is_none())
                .collect();

            let done = self.candidates_stage(&ctx, proposer, &todo, &mut it_times)?;
            for (j, r) in done {
                results[j as usize] = Some(r);
            }
            let results: Vec<CandidateResult> =
                results.into_iter().map(|r| r.expect("all done")).collect();
            if let Some(e) = every_proposal_failed(&results) {
                return Err(EvolveError::Propose {
                    category: e.category.clone(),
                    message: format!("every proposal of iteration {i} failed: {}", e.message),
                });
            }

            let t = Instant::now();
            kb_update::update_kb(cfg, &spec.name, &mut kb, i, &prompt.used, &results);
            kb.save(&idir.join("kb.json"))
                .map_err(|e| EvolveError::Io(e.to_string()))?;
            it_times.kb += t.elapsed().as_secs_f64();

            for r in &results {
                it_times.decouple += r.times.decouple;
                it_times.compile += r.times.compile;
                it_times.train += r.times.train;
                it_times.score += r.times.score;
            }
            let rec = iteration_record(
                i,
                &results,
                it_times,
                started.elapsed().as_secs_f64(),
                kb.len(),
            );
            update_best(&mut best, i, &results);
            // A baseline component or composition has no source to copy; the summary names it.
            if let Some(b) = best
                && let Ok(src) = std::fs::read(
                    dir::cand_dir(&self.dir, b.iteration, b.candidate).join("reward.rs"),
                )
            {
                write_bytes(&self.dir.join("best_reward.rs"), &src)?;
            }
            // The iteration's commit: written last, so a resume redoes nothing before it.
            write_json(&idir.join("record.json"), &rec)?;
            kb.save(&self.dir.join("kb.json"))
                .map_err(|e| EvolveError::Io(e.to_string()))?;
            events(Event::IterationDone(&rec));
            times.add(&rec.times);
            records.push(rec);
            last = results;
            self.write_summary(&describe, &records, best, times)?;
        }
        self.write_summary(&describe, &records, best, times)
    }
}

/// The first error when no candidate of an iteration got past proposing.
fn every_proposal_failed(results: &[CandidateResult]) -> Option<&CandidateError> {
    let all = results
        .iter()
        .all(|r| r.error.as_ref().is_some_and(|e| e.stage == Stage::Propose));
    if all {
        results.first().and_then(|r| r.error.as_ref())
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_slurm_run_reads_no_relative_path_under_its_jobs_chdir() {
        let d = tempfile::tempdir().unwrap();
        // Unit tests run in the package's directory: the path is relative to it.
        let rel = "../tasks/models/arm/reach.toml";
        assert!(Path::new(rel).exists());
        let mut config = EvolveConfig {
            task: rel.into(),
            ..EvolveConfig::default()
        };
        config.executor.kind = ExecutorKind::Slurm;
        let run = Run::create(&d.path().join("run"), config.clone()).unwrap();
        let task = Path::new(&run.config.task);
        assert!(task.is_absolute() && task.exists(), "{task:?}");
        assert_eq!(run.config.train.task, run.config.task);
        // A built-in's name stays a name; a path that is not there is refused at the start.
        let mut builtin = config.clone();
        builtin.task = "cart-pole".into();
        assert_eq!(
            Run::create(&d.path().join("b"), builtin)
                .unwrap()
                .config
                .task,
            "cart-pole"
        );
        config.kb_seed = Some("no/such/kb.json".into());
        let e = Run::create(&d.path().join("c"), config)
            .err()
            .expect("refused");
        assert!(
            matches!(&e, EvolveError::Config(m) if m.contains("no/such/kb.json")),
            "{e}"
        );
    }
}
