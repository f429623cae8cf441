//! The SD-KRE loop (paper, Algorithm 1) as named stages per iteration:
//!
//! propose K → decouple → compile → train (bounded parallelism) → fitness F = task TPS → score
//! units → KB update → best tracking → retrieve top-K units → next prompt.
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

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::compile::{Compiler, Target};
use crate::kb::{Finding, KnowledgeBase, Origin};
use crate::ppo::{RunFiles, TrainConfig};
use crate::propose::{Message, Proposal, ProposeError, Proposer, Request, UnitRef};
use crate::reward::RewardFn;
use crate::sandbox::{Sandbox, SandboxLimits};
use crate::score::{Dim, LogRow, ScoreConfig, UnitScore};

/// Which method the loop runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// SD-KRE: decoupled, scored units in a knowledge base feed the next prompt.
    Sdkre,
    /// Eureka: the best reward and a reward reflection feed the next prompt.
    Eureka,
    /// Text2Reward: zero-shot, one round.
    Text2reward,
    /// The task's human reward, trained K times (different seeds): the baseline.
    Human,
}

/// Which proposer writes candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ProposerKind {
    /// The deterministic offline proposer (not an LLM).
    Offline,
    /// An OpenAI-compatible chat-completions endpoint.
    Llm,
}

/// A whole run's settings (saved as `config.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvolveConfig {
    /// Run identifier (recorded in KB origins).
    pub run_id: String,
    /// Task identifier.
    pub task: String,
    /// Method.
    pub mode: Mode,
    /// Iterations N.
    pub iterations: u32,
    /// Candidates per iteration K.
    pub samples: u32,
    /// Units retrieved into each prompt, K_unit.
    pub k_unit: usize,
    /// Decouple rewards into units (off: the whole reward is one unit, the paper's ablation).
    pub decouple: bool,
    /// Keep units across iterations (off: only the last iteration's units are retrievable).
    pub use_kb: bool,
    /// Candidates trained at once (0: one per core).
    pub jobs: usize,
    /// Seed of the proposer (training uses `train.seed`).
    pub seed: u64,
    /// Proposer.
    pub proposer: ProposerKind,
    /// LLM endpoint settings.
    pub llm: crate::llm::LlmConfig,
    /// Training of every candidate.
    pub train: TrainConfig,
    /// Scoring (weights, ablation drops).
    pub score: ScoreConfig,
    /// Sandbox limits of every candidate.
    pub limits: SandboxLimits,
    /// A knowledge base file whose records the run starts from (read only).
    pub kb_seed: Option<PathBuf>,
    /// In human mode, the reward trained instead of the task's human reward: a source (`.rs`), a
    /// component (`.wasm`) or a composition of unit plugins (`.toml`).
    pub baseline: Option<PathBuf>,
}

impl Default for EvolveConfig {
    fn default() -> EvolveConfig {
        EvolveConfig {
            run_id: String::new(),
            task: "cart-pole".into(),
            mode: Mode::Sdkre,
            iterations: 5,
            samples: 16,
            k_unit: 3,
            decouple: true,
            use_kb: true,
            jobs: 0,
            seed: 0,
            proposer: ProposerKind::Offline,
            llm: crate::llm::LlmConfig::default(),
            train: TrainConfig::default(),
            score: ScoreConfig::default(),
            limits: SandboxLimits::default(),
            kb_seed: None,
            baseline: None,
        }
    }
}

/// Why a run could not go on (candidate failures are not errors: they are recorded).
#[derive(Debug, thiserror::Error)]
pub enum EvolveError {
    /// Bad configuration.
    #[error("{0}")]
    Config(String),
    /// The run directory could not be read or written.
    #[error("{0}")]
    Io(String),
    /// The compiler or sandbox could not be set up.
    #[error("{0}")]
    Setup(String),
    /// Every proposal of an iteration failed.
    #[error("{0}")]
    Propose(String),
}

impl EvolveError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            EvolveError::Config(_) => "config",
            EvolveError::Io(_) => "io",
            EvolveError::Setup(_) => "setup",
            EvolveError::Propose(_) => "llm",
        }
    }
}

fn io(e: impl std::fmt::Display, p: &Path) -> EvolveError {
    EvolveError::Io(format!("{}: {e}", p.display()))
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), EvolveError> {
    crate::atomic::write(
        path,
        serde_json::to_string_pretty(v)
            .expect("serialises")
            .as_bytes(),
    )
    .map_err(|e| io(e, path))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, EvolveError> {
    match std::fs::read_to_string(path) {
        Ok(t) => serde_json::from_str(&t).map(Some).map_err(|e| {
            io(
                format!("unreadable ({e}); delete it to redo this step"),
                path,
            )
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io(e, path)),
    }
}

/// Seconds spent in each stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// Building the prompt.
    pub prompt: f64,
    /// Proposing (LLM round trip, or offline generation).
    pub propose: f64,
    /// Decoupling.
    pub decouple: f64,
    /// Validating and compiling.
    pub compile: f64,
    /// Training.
    pub train: f64,
    /// Scoring units.
    pub score: f64,
    /// Updating the knowledge base and retrieving.
    pub kb: f64,
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.prompt += o.prompt;
        self.propose += o.propose;
        self.decouple += o.decouple;
        self.compile += o.compile;
        self.train += o.train;
        self.score += o.score;
        self.kb += o.kb;
    }
}

/// A failed candidate's error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateError {
    /// Stage that failed: `propose`, `extract`, `compile`, `load`, `train`.
    pub stage: String,
    /// Category (`validate`, `compile`, `fuel`, `panic`, ...).
    pub category: String,
    /// The message, as fed back to the proposer.
    pub message: String,
}

/// A unit of a trained candidate with its scores.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ScoredUnit {
    /// Name.
    pub name: String,
    /// Expression.
    pub expr: String,
    /// Standalone snippet.
    pub snippet: String,
    /// Scores.
    pub score: UnitScore,
}

/// What became of one candidate (`result.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateResult {
    /// Candidate index within the iteration.
    pub index: u32,
    /// Fitness F: the task's TPS at the end of training (None when it failed).
    pub fitness: Option<f64>,
    /// Best iteration TPS during training.
    pub best_tps: Option<f64>,
    /// The error, when it failed.
    pub error: Option<CandidateError>,
    /// Scored units.
    pub units: Vec<ScoredUnit>,
    /// Decoupling stage that found the units (0 when not decoupled).
    pub decouple_stage: u8,
    /// Env-steps trained.
    pub env_steps: u64,
    /// Stage times.
    pub times: StageTimes,
}

/// One iteration's record (`record.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration, from 1.
    pub iteration: u32,
    /// Best fitness of the iteration.
    pub best_tps: Option<f64>,
    /// Candidate with the best fitness.
    pub best_candidate: Option<u32>,
    /// Mean fitness of the candidates that trained.
    pub mean_tps: Option<f64>,
    /// Candidates that trained.
    pub ok: u32,
    /// Candidates that failed.
    pub failed: u32,
    /// Failures by category.
    pub failures: std::collections::BTreeMap<String, u32>,
    /// Stage times: prompt, propose and kb for the iteration, the rest summed over candidates.
    pub times: StageTimes,
    /// Wall time of the iteration (since its first stage started, across resumes).
    pub wall: f64,
    /// Records in the knowledge base after the iteration.
    pub kb_records: usize,
}

/// The run summary (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Run identifier.
    pub run_id: String,
    /// Task.
    pub task: String,
    /// Mode.
    pub mode: Mode,
    /// The proposer's description.
    pub proposer: String,
    /// Iterations finished.
    pub iterations_done: u32,
    /// Iterations planned.
    pub iterations: u32,
    /// Best fitness over the run.
    pub best_tps: Option<f64>,
    /// Where the best reward's source is.
    pub best_reward: Option<PathBuf>,
    /// (iteration, candidate) of the best reward.
    pub best_at: Option<(u32, u32)>,
    /// Per-iteration records.
    pub per_iteration: Vec<IterationRecord>,
    /// Stage times summed over the run.
    pub times: StageTimes,
    /// Whether the run finished every iteration.
    pub finished: bool,
}

/// Progress events, for progress bars.
#[derive(Clone, Debug)]
pub enum Event<'a> {
    /// An iteration starts.
    Iteration {
        /// Iteration.
        iteration: u32,
        /// Of.
        of: u32,
        /// Candidates already finished (on resume).
        done: u32,
    },
    /// A candidate started training.
    Training {
        /// Candidate.
        candidate: u32,
        /// Training iterations planned.
        iterations: u64,
    },
    /// A training iteration of a candidate finished.
    TrainStep {
        /// Candidate.
        candidate: u32,
        /// Its TPS.
        tps: f64,
    },
    /// A candidate finished.
    Candidate(&'a CandidateResult),
    /// An iteration finished.
    IterationDone(&'a IterationRecord),
}

/// What the proposers are given for an iteration (`prompt.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PromptFile {
    /// The messages.
    pub messages: Vec<Message>,
    /// Hashes of the KB records shown.
    pub used: Vec<String>,
    /// The units shown, as data.
    pub units: Vec<UnitRef>,
    /// The best source shown (Eureka).
    pub best_source: Option<String>,
}

/// A run in its directory.
pub struct Run {
    /// The directory.
    pub dir: PathBuf,
    /// Its settings.
    pub config: EvolveConfig,
}

fn iter_dir(dir: &Path, i: u32) -> PathBuf {
    dir.join(format!("iter_{i:02}"))
}

fn cand_dir(dir: &Path, i: u32, j: u32) -> PathBuf {
    iter_dir(dir, i).join(format!("cand_{j:02}"))
}

impl Run {
    /// Creates a run directory (refusing one that already holds a run).
    pub fn create(dir: &Path, mut config: EvolveConfig) -> Result<Run, EvolveError> {
        if dir.join("config.json").exists() {
            return Err(EvolveError::Config(format!(
                "{} already holds a run: resume it with `sdkre evolve --resume {}` or pick another --out",
                dir.display(),
                dir.display()
            )));
        }
        sdkre_tasks::entry(&config.task).map_err(|e| EvolveError::Config(e.to_string()))?;
        config.train.task = config.task.clone();
        config
            .train
            .check()
            .map_err(|e| EvolveError::Config(e.to_string()))?;
        if config.iterations == 0 || config.samples == 0 {
            return Err(EvolveError::Config(
                "iterations and samples must be positive".into(),
            ));
        }
        if config.mode == Mode::Text2reward || config.mode == Mode::Human {
            config.iterations = 1;
        }
        if config.run_id.is_empty() {
            config.run_id = format!(
                "{}-{}-{}",
                config.task,
                crate::kb::now(),
                std::process::id()
            );
        }
        std::fs::create_dir_all(dir).map_err(|e| io(e, dir))?;
        write_json(&dir.join("config.json"), &config)?;
        Ok(Run {
            dir: dir.to_path_buf(),
            config,
        })
    }

    /// Opens an existing run to resume it.
    pub fn open(dir: &Path) -> Result<Run, EvolveError> {
        let config: EvolveConfig = read_json(&dir.join("config.json"))?.ok_or_else(|| {
            EvolveError::Config(format!("{} holds no run (no config.json)", dir.display()))
        })?;
        Ok(Run {
            dir: dir.to_path_buf(),
            config,
        })
    }

    fn initial_kb(&self) -> Result<KnowledgeBase, EvolveError> {
        match &self.config.kb_seed {
            Some(p) => KnowledgeBase::load(p).map_err(|e| EvolveError::Config(e.to_string())),
            None => Ok(KnowledgeBase::default()),
        }
    }

    /// Runs (or resumes) the loop to the end.
    pub fn run(
        &self,
        proposer: &mut dyn Proposer,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) -> Result<Summary, EvolveError> {
        let cfg = &self.config;
        let spec = (sdkre_tasks::entry(&cfg.task)
            .map_err(|e| EvolveError::Config(e.to_string()))?
            .spec)();
        let target = Target::of(&spec);
        let sandbox = Sandbox::new().map_err(|e| EvolveError::Setup(e.to_string()))?;
        let compiler = Compiler::new().map_err(|e| EvolveError::Setup(e.to_string()))?;
        let mut kb = self.initial_kb()?;
        let mut records: Vec<IterationRecord> = Vec::new();
        let mut best: Option<(f64, u32, u32)> = None;
        let mut last_results: Vec<CandidateResult> = Vec::new();
        let mut times = StageTimes::default();
        let describe = proposer.describe();
        for i in 1..=cfg.iterations {
            let idir = iter_dir(&self.dir, i);
            if let Some(rec) = read_json::<IterationRecord>(&idir.join("record.json"))? {
                kb = KnowledgeBase::load(&idir.join("kb.json"))
                    .map_err(|e| EvolveError::Io(e.to_string()))?;
                last_results = self.load_results(i)?;
                update_best(&mut best, i, &last_results);
                times.add(&rec.times);
                records.push(rec);
                continue;
            }
            let started = Instant::now();
            let mut it_times = StageTimes::default();
            // Prompt (reused from disk when resuming).
            let t = Instant::now();
            let prompt = match read_json::<PromptFile>(&idir.join("prompt.json"))? {
                Some(p) => p,
                None => {
                    let p = self.build_prompt(&spec, i, &kb, best, &last_results)?;
                    write_json(&idir.join("prompt.json"), &p)?;
                    let user = p
                        .messages
                        .iter()
                        .rev()
                        .find(|m| m.role == "user")
                        .map(|m| m.content.clone())
                        .unwrap_or_default();
                    crate::atomic::write(&idir.join("prompt.md"), user.as_bytes())
                        .map_err(|e| io(e, &idir))?;
                    p
                }
            };
            it_times.prompt += t.elapsed().as_secs_f64();
            let mut results: Vec<Option<CandidateResult>> = (0..cfg.samples)
                .map(|j| {
                    read_json(&cand_dir(&self.dir, i, j).join("result.json"))
                        .ok()
                        .flatten()
                })
                .collect();
            events(Event::Iteration {
                iteration: i,
                of: cfg.iterations,
                done: results.iter().filter(|r| r.is_some()).count() as u32,
            });
            // Propose the candidates that have neither a result nor a saved reply.
            let t = Instant::now();
            let mut replies: Vec<Option<Result<String, CandidateError>>> =
                vec![None; cfg.samples as usize];
            let mut missing = Vec::new();
            for j in 0..cfg.samples {
                if results[j as usize].is_some() {
                    continue;
                }
                match std::fs::read_to_string(cand_dir(&self.dir, i, j).join("reply.md")) {
                    Ok(r) => replies[j as usize] = Some(Ok(r)),
                    Err(_) => missing.push(j),
                }
            }
            if !missing.is_empty() {
                let proposals: Vec<Result<Proposal, ProposeError>> = if cfg.mode == Mode::Human {
                    let reply = match &cfg.baseline {
                        Some(p) if p.extension().is_some_and(|e| e == "rs") => {
                            let src = std::fs::read_to_string(p).map_err(|e| io(e, p))?;
                            format!(
                                "The baseline reward {}.\n\n```rust\n{src}```\n",
                                p.display()
                            )
                        }
                        Some(p) => format!(
                            "The baseline reward {} (a component or composition; no source).\n",
                            p.display()
                        ),
                        None => {
                            let src = crate::native::human::source(&cfg.task).ok_or_else(|| {
                                EvolveError::Config(format!("no human reward for {}", cfg.task))
                            })?;
                            format!("The task's human-designed reward.\n\n```rust\n{src}```\n")
                        }
                    };
                    missing
                        .iter()
                        .map(|_| {
                            Ok(Proposal {
                                reply: reply.clone(),
                                usage: None,
                            })
                        })
                        .collect()
                } else {
                    let req = Request {
                        task: cfg.task.clone(),
                        iteration: i,
                        messages: prompt.messages.clone(),
                        units: prompt.units.clone(),
                        best_source: prompt.best_source.clone(),
                    };
                    proposer.propose(&req, &missing)
                };
                for (j, p) in missing.iter().zip(proposals) {
                    let cdir = cand_dir(&self.dir, i, *j);
                    replies[*j as usize] = Some(match p {
                        Ok(p) => {
                            crate::atomic::write(&cdir.join("reply.md"), p.reply.as_bytes())
                                .map_err(|e| io(e, &cdir))?;
                            if let Some(u) = p.usage {
                                write_json(&cdir.join("usage.json"), &u)?;
                            }
                            Ok(p.reply)
                        }
                        Err(e) => Err(CandidateError {
                            stage: "propose".into(),
                            category: "llm".into(),
                            message: e.message,
                        }),
                    });
                }
            }
            it_times.propose += t.elapsed().as_secs_f64();
            // Decouple, compile, train and score, `jobs` candidates at a time.
            let todo: Vec<u32> = (0..cfg.samples)
                .filter(|j| results[*j as usize].is_none())
                .collect();
            let jobs = if cfg.jobs == 0 {
                std::thread::available_parallelism()
                    .map(|n| n.get())
                    .unwrap_or(1)
            } else {
                cfg.jobs
            }
            .min(todo.len().max(1));
            let next = AtomicUsize::new(0);
            let done: Mutex<Vec<(u32, Result<CandidateResult, EvolveError>)>> =
                Mutex::new(Vec::new());
            std::thread::scope(|s| {
                for _ in 0..jobs {
                    s.spawn(|| {
                        loop {
                            let k = next.fetch_add(1, Ordering::SeqCst);
                            let Some(&j) = todo.get(k) else { break };
                            let reply = replies[j as usize]
                                .clone()
                                .expect("every candidate has a reply or an error");
                            let r =
                                self.candidate(i, j, reply, &target, &compiler, &sandbox, events);
                            if let Ok(res) = &r {
                                events(Event::Candidate(res));
                            }
                            done.lock().expect("lock").push((j, r));
                        }
                    });
                }
            });
            for (j, r) in done.into_inner().expect("lock") {
                results[j as usize] = Some(r?);
            }
            let results: Vec<CandidateResult> =
                results.into_iter().map(|r| r.expect("all done")).collect();
            if results
                .iter()
                .all(|r| r.error.as_ref().is_some_and(|e| e.stage == "propose"))
            {
                return Err(EvolveError::Propose(format!(
                    "every proposal of iteration {i} failed: {}",
                    results[0]
                        .error
                        .as_ref()
                        .map(|e| e.message.clone())
                        .unwrap_or_default()
                )));
            }
            // KB update, in candidate order (deterministic), then the iteration's commit.
            let t = Instant::now();
            if !cfg.use_kb {
                kb = KnowledgeBase::default();
            }
            kb.mark_used(&prompt.used);
            for r in &results {
                for u in r.units.iter().filter(|u| !u.snippet.is_empty()) {
                    let origin = Origin {
                        run: cfg.run_id.clone(),
                        iteration: i,
                        candidate: Some(r.index),
                        at: crate::kb::now(),
                    };
                    kb.upsert(&Finding {
                        name: &u.name,
                        task: &cfg.task,
                        snippet: &u.snippet,
                        expr: &u.expr,
                        score: &u.score,
                        origin,
                    });
                }
            }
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
            if let Some((_, bi, bj)) = best
                && let Ok(src) = std::fs::read(cand_dir(&self.dir, bi, bj).join("reward.rs"))
            {
                crate::atomic::write(&self.dir.join("best_reward.rs"), &src)
                    .map_err(|e| io(e, &self.dir))?;
            }
            write_json(&idir.join("record.json"), &rec)?;
            kb.save(&self.dir.join("kb.json"))
                .map_err(|e| EvolveError::Io(e.to_string()))?;
            events(Event::IterationDone(&rec));
            times.add(&rec.times);
            records.push(rec);
            last_results = results;
            self.write_summary(&describe, &records, best, times)?;
        }
        self.write_summary(&describe, &records, best, times)
    }

    fn write_summary(
        &self,
        describe: &str,
        records: &[IterationRecord],
        best: Option<(f64, u32, u32)>,
        times: StageTimes,
    ) -> Result<Summary, EvolveError> {
        let s = Summary {
            run_id: self.config.run_id.clone(),
            task: self.config.task.clone(),
            mode: self.config.mode,
            proposer: if self.config.mode == Mode::Human {
                "none (human reward)".into()
            } else {
                describe.to_string()
            },
            iterations_done: records.len() as u32,
            iterations: self.config.iterations,
            best_tps: best.map(|b| b.0),
            best_reward: best.and_then(|_| {
                let copied = self.dir.join("best_reward.rs");
                if copied.exists() {
                    Some(copied)
                } else {
                    self.config.baseline.clone()
                }
            }),
            best_at: best.map(|b| (b.1, b.2)),
            per_iteration: records.to_vec(),
            times,
            finished: records.len() as u32 == self.config.iterations,
        };
        write_json(&self.dir.join("summary.json"), &s)?;
        Ok(s)
    }

    fn load_results(&self, i: u32) -> Result<Vec<CandidateResult>, EvolveError> {
        (0..self.config.samples)
            .map(|j| {
                let p = cand_dir(&self.dir, i, j).join("result.json");
                read_json(&p)?
                    .ok_or_else(|| io("missing although the iteration is recorded as finished", &p))
            })
            .collect()
    }

    fn build_prompt(
        &self,
        spec: &sdkre_tasks::TaskSpec,
        i: u32,
        kb: &KnowledgeBase,
        best: Option<(f64, u32, u32)>,
        last: &[CandidateResult],
    ) -> Result<PromptFile, EvolveError> {
        let cfg = &self.config;
        let errors: Vec<String> = {
            let mut seen = Vec::new();
            for r in last {
                if let Some(e) = &r.error {
                    let line = format!(
                        "error[{}] ({} stage): {}",
                        e.category,
                        e.stage,
                        e.message.lines().take(6).collect::<Vec<_>>().join("\n")
                    );
                    if !seen.contains(&line) && seen.len() < 3 {
                        seen.push(line);
                    }
                }
            }
            seen
        };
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
                messages: crate::prompt::initial(spec, cfg.mode == Mode::Text2reward),
                ..empty
            });
        }
        match cfg.mode {
            Mode::Eureka => {
                let Some((_, bi, bj)) = best else {
                    let mut m = crate::prompt::initial(spec, false);
                    m[1].content.push_str(&crate::prompt::feedback(&errors));
                    return Ok(PromptFile {
                        messages: m,
                        ..empty
                    });
                };
                let cdir = cand_dir(&self.dir, bi, bj);
                let src =
                    std::fs::read_to_string(cdir.join("reward.rs")).map_err(|e| io(e, &cdir))?;
                let log =
                    crate::score::read_log(&cdir.join("log.jsonl")).map_err(|e| io(e, &cdir))?;
                let refl = crate::prompt::reflection(&log);
                Ok(PromptFile {
                    messages: crate::prompt::eureka(spec, &src, &refl, &errors),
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
                let best_tps = best.map(|b| b.0).unwrap_or(f64::NAN);
                Ok(PromptFile {
                    messages: crate::prompt::iterative(spec, &units, &counts, best_tps, &errors),
                    used: top.iter().map(|r| r.hash.clone()).collect(),
                    units,
                    best_source: None,
                })
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn candidate(
        &self,
        i: u32,
        j: u32,
        reply: Result<String, CandidateError>,
        target: &Target,
        compiler: &Compiler,
        sandbox: &Sandbox,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) -> Result<CandidateResult, EvolveError> {
        let cfg = &self.config;
        let cdir = cand_dir(&self.dir, i, j);
        let mut res = CandidateResult {
            index: j,
            fitness: None,
            best_tps: None,
            error: None,
            units: Vec::new(),
            decouple_stage: 0,
            env_steps: 0,
            times: StageTimes::default(),
        };
        let fail = |mut res: CandidateResult,
                    stage: &str,
                    category: &str,
                    message: String|
         -> Result<CandidateResult, EvolveError> {
            res.error = Some(CandidateError {
                stage: stage.into(),
                category: category.into(),
                message,
            });
            write_json(&cdir.join("result.json"), &res)?;
            Ok(res)
        };
        let reply = match reply {
            Ok(r) => r,
            Err(e) => {
                res.error = Some(e);
                write_json(&cdir.join("result.json"), &res)?;
                return Ok(res);
            }
        };
        // The human baseline may be given as a component or a composition of unit plugins.
        let baseline = match (&cfg.mode, &cfg.baseline) {
            (Mode::Human, Some(p)) if p.extension().is_none_or(|e| e != "rs") => Some(p.clone()),
            _ => None,
        };
        let (code, decoupled, mut reward): (
            String,
            Option<crate::decouple::Decoupled>,
            Box<dyn RewardFn + Send>,
        ) = if let Some(path) = &baseline {
            let t = Instant::now();
            let opened = crate::rewards::open(
                &path.to_string_lossy(),
                &cfg.task,
                false,
                sandbox,
                || Ok(compiler.clone()),
                cfg.limits.clone(),
            );
            res.times.compile = t.elapsed().as_secs_f64();
            match opened {
                Ok(o) => (String::new(), None, o.into_fn()),
                Err(e) => return fail(res, "load", e.category(), e.to_string()),
            }
        } else {
            let code = match crate::source::extract_code(&reply) {
                Ok(c) => c,
                Err(e) => return fail(res, "extract", "extract", e.to_string()),
            };
            crate::atomic::write(&cdir.join("reward.rs"), code.as_bytes())
                .map_err(|e| io(e, &cdir))?;
            let t = Instant::now();
            let decoupled = if cfg.decouple {
                crate::decouple::decouple_source(&code).ok()
            } else {
                None
            };
            res.times.decouple = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let compiled = compiler.compile(&code, target);
            res.times.compile = t.elapsed().as_secs_f64();
            let compiled = match compiled {
                Ok(c) => c,
                Err(e) => return fail(res, "compile", e.category(), e.to_string()),
            };
            crate::atomic::write(&cdir.join("reward.wasm"), &compiled.wasm)
                .map_err(|e| io(e, &cdir))?;
            let plugin = match sandbox.load(&compiled.wasm, cfg.limits.clone()) {
                Ok(p) => p,
                Err(e) => return fail(res, "load", e.category(), e.to_string()),
            };
            (code, decoupled, Box::new(plugin.instance()))
        };
        let t = Instant::now();
        let mut train_cfg = cfg.train.clone();
        train_cfg.task = cfg.task.clone();
        train_cfg.threads = 1;
        if cfg.mode == Mode::Human {
            train_cfg.seed = cfg.train.seed + j as u64;
        }
        events(Event::Training {
            candidate: j,
            iterations: train_cfg.iterations(),
        });
        let files = RunFiles { dir: cdir.clone() };
        let trained = crate::ppo::train(
            &train_cfg,
            reward.as_mut(),
            "reward.wasm",
            Some(&files),
            &mut |row| {
                events(Event::TrainStep {
                    candidate: j,
                    tps: row.tps,
                });
            },
        );
        res.times.train = t.elapsed().as_secs_f64();
        let report = match trained {
            Ok(r) => r,
            Err(e) => return fail(res, "train", e.category(), e.to_string()),
        };
        res.fitness = Some(report.final_tps());
        res.best_tps = Some(report.best_tps());
        res.env_steps = report.log.last().map(|r| r.env_steps).unwrap_or(0);
        // Score units from the log.
        let t = Instant::now();
        let rows: Vec<LogRow> = report
            .log
            .iter()
            .map(|r| LogRow {
                iteration: r.iteration,
                env_steps: r.env_steps,
                tps: r.tps,
                total_reward: r.total_reward,
                units: r.units.clone(),
            })
            .collect();
        if let Some(d) = &decoupled {
            res.decouple_stage = d.stage;
            let scores = crate::score::score_log(&rows, &cfg.score);
            for u in &d.units {
                if let Some(s) = scores.get(&u.name) {
                    res.units.push(ScoredUnit {
                        name: u.name.clone(),
                        expr: u.expr.clone(),
                        snippet: u.snippet.clone(),
                        score: *s,
                    });
                }
            }
        } else if baseline.is_some() {
            // A baseline component or composition: its units are scored, but without source
            // they do not go into the knowledge base.
            for (name, sc) in crate::score::score_log(&rows, &cfg.score) {
                res.units.push(ScoredUnit {
                    name,
                    expr: String::new(),
                    snippet: String::new(),
                    score: sc,
                });
            }
        } else if !cfg.decouple {
            // The ablation without decoupling: the whole reward is one unit, its series the total.
            let p: Vec<f64> = rows.iter().map(|r| r.tps).collect();
            let u: Vec<f64> = rows.iter().map(|r| r.total_reward).collect();
            let s = crate::score::score_series(&p, &u, &u, &cfg.score);
            res.units.push(ScoredUnit {
                name: "reward".into(),
                expr: "compute_reward(o).0".into(),
                snippet: code.clone(),
                score: s,
            });
        }
        res.times.score = t.elapsed().as_secs_f64();
        write_json(&cdir.join("result.json"), &res)?;
        Ok(res)
    }
}

fn update_best(best: &mut Option<(f64, u32, u32)>, i: u32, results: &[CandidateResult]) {
    for r in results {
        if let Some(f) = r.fitness
            && f.is_finite()
            && best.is_none_or(|b| f > b.0)
        {
            *best = Some((f, i, r.index));
        }
    }
}

fn iteration_record(
    i: u32,
    results: &[CandidateResult],
    times: StageTimes,
    wall: f64,
    kb_records: usize,
) -> IterationRecord {
    let ok: Vec<&CandidateResult> = results.iter().filter(|r| r.fitness.is_some()).collect();
    let mut failures = std::collections::BTreeMap::new();
    for r in results {
        if let Some(e) = &r.error {
            *failures.entry(e.category.clone()).or_insert(0) += 1;
        }
    }
    let best = ok.iter().max_by(|a, b| {
        a.fitness
            .partial_cmp(&b.fitness)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    IterationRecord {
        iteration: i,
        best_tps: best.and_then(|b| b.fitness),
        best_candidate: best.map(|b| b.index),
        mean_tps: (!ok.is_empty())
            .then(|| ok.iter().filter_map(|r| r.fitness).sum::<f64>() / ok.len() as f64),
        ok: ok.len() as u32,
        failed: (results.len() - ok.len()) as u32,
        failures,
        times,
        wall,
        kb_records,
    }
}

/// Parses `s1`..`s4` for `--drop-score`.
pub fn parse_dim(s: &str) -> Result<Dim, String> {
    Dim::parse(s).ok_or_else(|| format!("expected s1, s2, s3 or s4, not `{s}`"))
}
