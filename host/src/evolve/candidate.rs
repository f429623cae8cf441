//! Stage 3 of an iteration, once per candidate: decouple → compile → (train, by the executor's
//! rungs: [`super::executor`]) → score. Every way a candidate can fail is recorded in its
//! `result.json` with its stage and category, and the loop goes on; a reward that trains but
//! cannot be decoupled keeps its fitness and says why it has no scored units.

use std::path::Path;
use std::time::Instant;

use super::context::Ctx;
use super::dir::{cand_dir, write_bytes, write_json};
use super::executor::Work;
use super::propose::ReplyText;
use super::{
    CandidateError, CandidateResult, EvolveError, Mode, Run, ScoredUnit, Stage, StageTimes,
};
use crate::compiler::normalize::{Context, KnownUnit, Normalized, normalize};
use crate::compiler::{Compiler, Target};
use crate::core::decouple::Decoupled;
use crate::core::score::LogRow;
use crate::proposers::UnitRef;
use crate::reward::RewardFn;

/// What a candidate's reward is, ready to train.
pub(super) struct Ready {
    /// Its source (empty for a baseline component or composition).
    code: String,
    /// Its units, when it was decoupled.
    decoupled: Option<Decoupled>,
    /// The reward to call.
    pub(super) reward: Box<dyn RewardFn + Send>,
}

/// The reward source of a reply, as every candidate gets it: the code block taken out, then
/// normalised ([`crate::compiler::normalize`]) with the units the prompt showed and the task's
/// view (`Target::obs_view`). A reply cut at the token limit whose code block did not close is
/// the endpoint's limit (`llm`).
pub fn source_of(
    reply: &ReplyText,
    shown: &[UnitRef],
    target: &Target,
) -> Result<Normalized, CandidateError> {
    let code = crate::compiler::unwrap::extract_code(&reply.text).map_err(|e| {
        if reply.truncated {
            error(
                Stage::Extract,
                "llm",
                format!(
                    "the reply was truncated at the token limit before its code block closed ({e}); \
                     answer with one short code block first and no prose, or raise max_tokens"
                ),
            )
        } else {
            error(Stage::Extract, "extract", e)
        }
    })?;
    let known: Vec<KnownUnit<'_>> = shown
        .iter()
        .map(|u| KnownUnit {
            name: &u.name,
            snippet: &u.snippet,
        })
        .collect();
    Ok(normalize(
        &code,
        Context {
            known: &known,
            view: &target.obs_view,
        },
    ))
}

/// A reply built the way every candidate is.
pub struct Built {
    /// The code that was compiled: normalised, and with the fixes applied.
    pub code: String,
    /// Every rewrite made on the way, in order.
    pub edits: Vec<String>,
    /// The component, or why there is none.
    pub result: Result<crate::compiler::Compiled, CandidateError>,
}

/// Builds a reply as every candidate is built: [`source_of`], then the compiler; when rustc's
/// errors have fixes with one clear meaning ([`crate::compiler::diagnostics::fixes`]) they are
/// applied and the code is compiled once more. `Err` only when the reply has no code.
pub fn build_reply(
    reply: &ReplyText,
    shown: &[UnitRef],
    target: &Target,
    compiler: &Compiler,
) -> Result<Built, CandidateError> {
    let Normalized {
        mut code,
        mut edits,
    } = source_of(reply, shown, target)?;
    let mut result = compiler.compile(&code, target);
    if let Err(crate::compiler::CompileError::Rustc { fixes, .. }) = &result
        && !fixes.is_empty()
    {
        code = crate::compiler::diagnostics::apply_fixes(&code, fixes);
        for f in fixes {
            if !edits.contains(&f.note) {
                edits.push(f.note.clone());
            }
        }
        result = compiler.compile(&code, target);
    }
    Ok(Built {
        code,
        edits,
        result: result.map_err(|e| error(Stage::Compile, e.category(), e)),
    })
}

pub(super) fn error(stage: Stage, category: &str, message: impl ToString) -> CandidateError {
    CandidateError {
        stage,
        category: category.into(),
        message: message.to_string(),
    }
}

impl Run {
    /// A candidate's result so far and its reward ready to train (decoupled, compiled and
    /// loaded), or why it cannot train.
    pub(super) fn begin_candidate(
        &self,
        ctx: &Ctx<'_>,
        j: u32,
        work: Work,
    ) -> Result<(CandidateResult, Result<Ready, CandidateError>), EvolveError> {
        let Work { reply, repairs } = work;
        let cdir = cand_dir(&self.dir, ctx.i, j);
        let mut res = CandidateResult {
            index: j,
            fitness: None,
            best_tps: None,
            error: None,
            units: Vec::new(),
            decouple_stage: 0,
            env_steps: 0,
            times: StageTimes::default(),
            warnings: Vec::new(),
            edits: Vec::new(),
            repairs,
            stopped_at_rung: None,
            screen: None,
        };
        let ready = match reply {
            Ok(reply) => self.prepare(ctx, &cdir, &reply, &mut res)?,
            Err(e) => Err(e),
        };
        Ok((res, ready))
    }

    /// Records how a candidate ended in its `result.json`; a stop request leaves no result, so a
    /// resume trains it again. So does any failure while a stop is under way: the signal that
    /// stops the run may have reached the candidate's tools too (`scancel` signals every process
    /// of a Slurm job, rustc included), and a compiler killed that way says nothing of the reward.
    pub(super) fn end_candidate(
        &self,
        cdir: &Path,
        mut res: CandidateResult,
        outcome: Result<(), CandidateError>,
    ) -> Result<CandidateResult, EvolveError> {
        if let Err(e) = outcome {
            if e.interrupted() || crate::util::stop::requested() {
                return Err(EvolveError::Interrupted);
            }
            res.error = Some(e);
        }
        write_json(&cdir.join("result.json"), &res)?;
        Ok(res)
    }

    /// Decouple, validate, compile and load (or open the baseline component or composition).
    /// The outer error stops the run (the run directory cannot be written); the inner one is the
    /// candidate's.
    fn prepare(
        &self,
        ctx: &Ctx<'_>,
        cdir: &Path,
        reply: &ReplyText,
        res: &mut CandidateResult,
    ) -> Result<Result<Ready, CandidateError>, EvolveError> {
        let cfg = &self.config;
        let (compiler, sandbox) = (ctx.tools.compiler, ctx.tools.sandbox);
        // The human baseline may be given as a component or a composition of unit plugins.
        if let (Mode::Human, Some(p)) = (&cfg.mode, &cfg.baseline)
            && p.extension().is_none_or(|e| e != "rs")
        {
            let t = Instant::now();
            let opened = crate::share::open_reward(
                &p.to_string_lossy(),
                &cfg.task,
                false,
                sandbox,
                || Ok(compiler.clone()),
                cfg.limits.clone(),
            );
            res.times.compile = t.elapsed().as_secs_f64();
            return Ok(opened
                .map(|o| Ready {
                    code: String::new(),
                    decoupled: None,
                    reward: o.into_fn(),
                })
                .map_err(|e| error(Stage::Load, e.category(), e)));
        }
        let t = Instant::now();
        let built = match build_reply(reply, &ctx.prompt.units, ctx.target, compiler) {
            Ok(b) => b,
            Err(e) => return Ok(Err(e)),
        };
        res.times.compile = t.elapsed().as_secs_f64();
        let Built {
            code,
            edits,
            result,
        } = built;
        res.edits = edits;
        write_bytes(&cdir.join("reward.rs"), code.as_bytes())?;
        let compiled = match result {
            Ok(c) => c,
            Err(e) => return Ok(Err(e)),
        };
        write_bytes(&cdir.join("reward.wasm"), &compiled.wasm)?;
        let t = Instant::now();
        let decoupled = if cfg.decouple {
            match crate::core::decouple::decouple(&code) {
                Ok(d) => Some(d),
                Err(e) => {
                    res.warnings.push(error(
                        Stage::Decouple,
                        "decouple",
                        format!("the reward trains, but none of its units can be scored: {e}"),
                    ));
                    None
                }
            }
        } else {
            None
        };
        res.times.decouple = t.elapsed().as_secs_f64();
        Ok(sandbox
            .load_as(
                &compiled.wasm,
                cfg.limits.clone(),
                crate::sandbox::Provenance::Sdkre,
            )
            .map(|plugin| Ready {
                code,
                decoupled,
                reward: Box::new(plugin.instance()),
            })
            .map_err(|e| error(Stage::Load, e.category(), e)))
    }

    /// The training settings of candidate `j` of iteration `i`, its physics on `threads`.
    pub(super) fn training_config(
        &self,
        i: u32,
        j: u32,
        threads: usize,
    ) -> crate::trainer::TrainConfig {
        let cfg = &self.config;
        let mut train_cfg = cfg.train.clone();
        train_cfg.task = cfg.task.clone();
        train_cfg.threads = threads;
        // Every candidate of every run trains on its own seed (see `training_seed`).
        train_cfg.seed = crate::util::hash::training_seed(cfg.train.seed, i, j);
        train_cfg
    }

    /// The fitness, the env-steps and the scored units of a candidate from what it trained.
    pub(super) fn finish_candidate(
        &self,
        ready: &Ready,
        report: &crate::trainer::TrainReport,
        res: &mut CandidateResult,
    ) {
        let rows: Vec<LogRow> = report.log.iter().map(LogRow::from).collect();
        self.finish_rows(ready, rows, report.reward_retries(), res);
    }

    /// [`Run::finish_candidate`] from the rows of a training log, and the reward calls it
    /// retried.
    pub(super) fn finish_rows(
        &self,
        ready: &Ready,
        rows: Vec<LogRow>,
        retries: u64,
        res: &mut CandidateResult,
    ) {
        if retries > 0 {
            res.warnings.push(error(
                Stage::Train,
                "timeout",
                format!(
                    "{retries} reward call(s) ran past the wall-clock limit and succeeded when run \
                     again on the same rows (a timeout is retried once; a second one in a row fails \
                     the candidate)"
                ),
            ));
        }
        res.fitness = Some(rows.last().map_or(f64::NAN, |r| r.tps));
        res.best_tps = Some(rows.iter().map(|r| r.tps).fold(f64::NEG_INFINITY, f64::max));
        res.env_steps = rows.last().map(|r| r.env_steps).unwrap_or(0);
        let t = Instant::now();
        res.units = self.score_units(ready, &rows);
        res.decouple_stage = ready.decoupled.as_ref().map_or(0, |d| d.stage);
        res.times.score = t.elapsed().as_secs_f64();
    }

    /// The scored units of a trained candidate: its decoupled units; for a baseline component
    /// or composition, its reported units (scored, but without source they never reach the
    /// knowledge base); without decoupling (the ablation), the whole reward as one unit whose
    /// series is the total.
    fn score_units(&self, ready: &Ready, rows: &[LogRow]) -> Vec<ScoredUnit> {
        let cfg = &self.config;
        let score = &cfg.score;
        if let Some(d) = &ready.decoupled {
            let scores = crate::core::score::score_log(rows, score);
            return d
                .units
                .iter()
                .filter_map(|u| {
                    scores.get(&u.name).map(|s| ScoredUnit {
                        name: u.name.clone(),
                        expr: u.expr.clone(),
                        snippet: u.snippet.clone(),
                        score: *s,
                    })
                })
                .collect();
        }
        if ready.code.is_empty() {
            return crate::core::score::score_log(rows, score)
                .into_iter()
                .map(|(name, s)| ScoredUnit {
                    name,
                    expr: String::new(),
                    snippet: String::new(),
                    score: s,
                })
                .collect();
        }
        if cfg.decouple {
            // Decoupling failed: recorded as a warning; there is nothing to score.
            return Vec::new();
        }
        let p: Vec<f64> = rows.iter().map(|r| r.tps).collect();
        let u: Vec<f64> = rows.iter().map(|r| r.total_reward).collect();
        vec![ScoredUnit {
            name: "reward".into(),
            expr: "compute_reward(o).0".into(),
            snippet: ready.code.clone(),
            score: crate::core::score::score_series(&p, &u, &u, score),
        }]
    }
}

impl From<&crate::trainer::IterationLog> for LogRow {
    fn from(r: &crate::trainer::IterationLog) -> LogRow {
        LogRow {
            iteration: r.iteration,
            env_steps: r.env_steps,
            tps: r.tps,
            total_reward: r.total_reward,
            units: r.units.clone(),
        }
    }
}
