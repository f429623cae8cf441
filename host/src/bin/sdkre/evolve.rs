//! `sdkre evolve`: the SD-KRE loop with progress bars and an end-of-run table.

use std::path::PathBuf;
use std::sync::Mutex;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use sdkre::evolve::{Event, EvolveConfig, Mode, ProposerKind, Run, Summary};
use sdkre::proposers::{Offline, Proposer};

use super::common::{Failure, Outcome};

/// Arguments of `sdkre evolve`.
#[derive(Args)]
pub struct EvolveArgs {
    /// Task.
    #[arg(long, required_unless_present = "resume")]
    task: Option<String>,
    /// Resume the run in this directory (every other flag is taken from its config.json).
    #[arg(long, conflicts_with_all = ["task", "config"])]
    resume: Option<PathBuf>,
    /// Iterations N (paper default 5).
    #[arg(long)]
    iterations: Option<u32>,
    /// Candidates per iteration K (paper default 16).
    #[arg(long)]
    samples: Option<u32>,
    /// Units retrieved into each prompt (paper default 3).
    #[arg(long)]
    k_unit: Option<usize>,
    /// Who writes candidates.
    #[arg(long, value_enum)]
    proposer: Option<ProposerKind>,
    /// Method: SD-KRE, or the Eureka, Text2Reward or human baselines.
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Ablation: keep whole rewards instead of decoupled units.
    #[arg(long)]
    no_decouple: bool,
    /// Ablation: drop a score dimension (s1..s4); repeatable.
    #[arg(long = "drop-score", value_parser = sdkre::evolve::parse_dim)]
    drop_score: Vec<sdkre::core::score::Dim>,
    /// Ablation: forget units after each iteration.
    #[arg(long)]
    no_kb: bool,
    /// Env-steps of training per candidate.
    #[arg(long)]
    train_steps: Option<u64>,
    /// Environments per candidate.
    #[arg(long)]
    envs: Option<usize>,
    /// Candidates trained at once (default: one per core).
    #[arg(long)]
    jobs: Option<usize>,
    /// Seed of the proposer and of training.
    #[arg(long)]
    seed: Option<u64>,
    /// With `--mode human`: train this reward instead of the task's human reward (a source, a
    /// component, or a composition from `sdkre compose`).
    #[arg(long)]
    reward: Option<PathBuf>,
    /// Start from the records of this knowledge base file (it is read, not changed); its units
    /// for the task feed the first prompt.
    #[arg(long)]
    kb: Option<PathBuf>,
    /// Seed the knowledge base with units pulled from a registry (REGISTRY/REPO:TAG;
    /// repeatable): signatures checked against --trust, units of another task recompiled for
    /// this one. The seed is kept as kb_seed.json in the run directory.
    #[arg(long = "kb-from", value_name = "REF")]
    kb_from: Vec<String>,
    #[command(flatten)]
    trust: super::share::TrustArgs,
    #[command(flatten)]
    remote: super::share::RemoteArgs,
    /// A TOML or JSON EvolveConfig (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// LLM model (or SDKRE_LLM_MODEL).
    #[arg(long)]
    model: Option<String>,
    /// LLM base URL up to /v1 (or SDKRE_LLM_BASE_URL).
    #[arg(long)]
    base_url: Option<String>,
    /// Where candidates train: here, or as jobs of a Slurm cluster (settings in the config's
    /// [executor] table; the run directory must be on a filesystem the nodes share).
    #[arg(long, value_enum)]
    executor: Option<sdkre::evolve::ExecutorKind>,
    /// How an iteration spends its budget: `full` (every candidate trains it all, the paper's
    /// method) or `halving` (successive halving over the config's [search] rungs).
    #[arg(long, value_enum)]
    schedule: Option<sdkre::evolve::Schedule>,
    /// Screen each candidate on the task's trajectory bank before it trains: `report` records
    /// the verdict (result.json, the next prompt), `order` trains the best screened first, `drop`
    /// trains only those whose Spearman correlation reaches [search] screen_min.
    #[arg(long, value_enum)]
    screen: Option<sdkre::evolve::ScreenMode>,
    /// The bank to screen on (default: the task's cached one, built on first use).
    #[arg(long)]
    bank: Option<PathBuf>,
    /// Run directory (default: runs/evolve-TASK-TIMESTAMP).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn config_from(a: &EvolveArgs) -> Result<EvolveConfig, Failure> {
    // The task first: its task file's [train] table is a layer of the config.
    let task = match (&a.task, &a.config) {
        (Some(t), _) => t.clone(),
        (None, Some(p)) => {
            sdkre::util::config::load::<EvolveConfig>(p)
                .map_err(|e| Failure::work(e.category(), e))?
                .task
        }
        (None, None) => EvolveConfig::default().task,
    };
    let def = super::common::task_def(&task)?;
    let mut c: EvolveConfig =
        super::common::layered_config(&def, Some("train"), a.config.as_deref())?;
    c.task = super::common::canonical_task(&task);
    macro_rules! set {
        ($field:expr, $v:expr) => {
            if let Some(v) = $v.clone() {
                $field = v;
            }
        };
    }
    set!(c.iterations, a.iterations);
    set!(c.samples, a.samples);
    set!(c.k_unit, a.k_unit);
    set!(c.proposer, a.proposer);
    set!(c.mode, a.mode);
    set!(c.train.steps, a.train_steps);
    set!(c.train.envs, a.envs);
    set!(c.jobs, a.jobs);
    set!(c.executor.kind, a.executor);
    set!(c.search.schedule, a.schedule);
    set!(c.search.screen, a.screen);
    if let Some(b) = &a.bank {
        c.search.bank = Some(b.clone());
    }
    if let Some(s) = a.seed {
        c.seed = s;
        c.train.seed = s;
    }
    if a.no_decouple {
        c.decouple = false;
    }
    if a.no_kb {
        c.use_kb = false;
    }
    if !a.drop_score.is_empty() {
        c.score.drop = a.drop_score.clone();
    }
    if a.kb.is_some() {
        c.kb_seed = a.kb.clone();
    }
    if let Some(r) = &a.reward {
        if c.mode != Mode::Human {
            return Err(Failure::usage(
                "--reward is the baseline of `--mode human`; other modes propose their own rewards",
            ));
        }
        c.baseline =
            Some(std::fs::canonicalize(r).map_err(|e| {
                Failure::work("input", format!("cannot read {}: {e}", r.display()))
            })?);
    }
    c.llm = c.llm.from_env();
    set!(c.llm.model, a.model);
    set!(c.llm.base_url, a.base_url);
    c.check().map_err(Failure::usage)?;
    Ok(c)
}

pub fn proposer_for(c: &EvolveConfig) -> Result<Box<dyn Proposer>, Failure> {
    Ok(match c.proposer {
        // The human baseline proposes nothing; no endpoint is needed for it.
        _ if c.mode.is_baseline() => Box::new(Offline::new(c.seed)),
        ProposerKind::Offline => {
            sdkre::proposers::offline::check_task(&c.task)
                .map_err(|e| Failure::work(&e.category, e.message))?;
            Box::new(Offline::new(c.seed))
        }
        ProposerKind::Llm => Box::new(
            sdkre::proposers::llm::Llm::new(c.llm.clone()).map_err(|e| Failure::work("llm", e))?,
        ),
    })
}

/// Pulls `--kb-from` units into `OUT/kb_seed.json` (after the records of `--kb`, if given).
fn seed_from_registry(
    a: &EvolveArgs,
    c: &EvolveConfig,
    out: &std::path::Path,
) -> Result<PathBuf, Failure> {
    if out.join("config.json").exists() {
        return Err(Failure::usage(format!(
            "{} already holds a run: resume it with `sdkre evolve --resume {}` or pick another --out",
            out.display(),
            out.display()
        )));
    }
    let seed = out.join("kb_seed.json");
    let base = match &c.kb_seed {
        Some(k) => sdkre::core::kb::KnowledgeBase::load(k).map_err(|e| Failure::work("kb", e))?,
        None => sdkre::core::kb::KnowledgeBase::default(),
    };
    base.save(&seed).map_err(|e| Failure::work("kb", e))?;
    let opts = sdkre::share::registry::PullOptions {
        trust: a.trust.trust()?,
        allow_unsigned: a.trust.allow_unsigned,
        task: Some(c.task.clone()),
        transfer: true,
        out_dir: out.join("units"),
        remote: a.remote.remote(),
    };
    for r in &a.kb_from {
        let v = super::share::pull_one(r, &seed, &opts)?;
        super::share::print_pulled(&v, &seed);
    }
    Ok(seed)
}

/// The run to go on with: the one `--resume` names (no other flag allowed), or a new one made
/// from the flags (its `--kb-from` units pulled first), with its proposer.
fn open_or_create(a: &EvolveArgs) -> Result<(Run, Box<dyn Proposer>), Failure> {
    Ok(match &a.resume {
        Some(dir) => {
            let others = a.iterations.is_some()
                || a.samples.is_some()
                || a.k_unit.is_some()
                || a.proposer.is_some()
                || a.mode.is_some()
                || a.no_decouple
                || !a.drop_score.is_empty()
                || a.no_kb
                || a.train_steps.is_some()
                || a.envs.is_some()
                || a.jobs.is_some()
                || a.seed.is_some()
                || a.kb.is_some()
                || !a.kb_from.is_empty()
                || a.reward.is_some()
                || a.model.is_some()
                || a.base_url.is_some()
                || a.executor.is_some()
                || a.out.is_some();
            if others {
                return Err(Failure::usage(format!(
                    "--resume takes no other flags: the run continues with the settings in {}",
                    dir.join("config.json").display()
                )));
            }
            let run = Run::open(dir).map_err(failure)?;
            let proposer = proposer_for(&run.config)?;
            (run, proposer)
        }
        None => {
            let mut c = config_from(a)?;
            // The proposer first: a run that cannot propose leaves no directory behind.
            let proposer = proposer_for(&c)?;
            let out = a.out.clone().unwrap_or_else(|| {
                PathBuf::from(format!("runs/evolve-{}-{}", c.task, sdkre::core::kb::now()))
            });
            if !a.kb_from.is_empty() {
                c.kb_seed = Some(seed_from_registry(a, &c, &out)?);
            }
            (Run::create(&out, c).map_err(failure)?, proposer)
        }
    })
}

/// Runs `sdkre evolve`.
pub fn run(a: EvolveArgs) -> Outcome {
    let (run, mut proposer) = open_or_create(&a)?;
    sdkre::util::stop::install().map_err(|e| Failure::work("setup", e))?;
    let c = run.config.clone();
    let who = if c.mode.is_baseline() {
        match &c.baseline {
            Some(p) => format!("none: the baseline {} is trained K times", p.display()),
            None if c.mode == Mode::Sparse => {
                "none: the task's own performance signal is trained K times".to_string()
            }
            None => "none: the task's human reward is trained K times".to_string(),
        }
    } else {
        proposer.describe()
    };
    eprintln!(
        "sdkre evolve: {} on {}, {} iteration(s) x {} candidate(s), {} env-steps each",
        format!("{:?}", c.mode).to_lowercase(),
        c.task,
        c.iterations,
        c.samples,
        c.train.iterations() * c.train.ppo.batch_steps as u64
    );
    eprintln!("proposer: {who}");
    eprintln!("run directory: {}", run.dir.display());
    if c.executor.kind == sdkre::evolve::ExecutorKind::Slurm {
        eprintln!(
            "executor: slurm ({} cpu(s) per candidate job{})",
            c.executor.cpus_per_task,
            c.executor
                .partition
                .as_ref()
                .map(|p| format!(", partition {p}"))
                .unwrap_or_default()
        );
    }

    let multi = MultiProgress::new();
    let style = |t: &str| {
        ProgressStyle::with_template(t)
            .expect("template")
            .progress_chars("=> ")
    };
    let iters = multi.add(ProgressBar::new(c.iterations as u64));
    iters.set_style(style("iterations [{bar:20}] {pos}/{len} {msg}"));
    let cands = multi.add(ProgressBar::new(c.samples as u64));
    cands.set_style(style("candidates [{bar:20}] {pos}/{len} {msg}"));
    let training: Mutex<std::collections::BTreeMap<u32, ProgressBar>> =
        Mutex::new(Default::default());
    let best = Mutex::new(f64::NEG_INFINITY);
    let on_event = |e: Event<'_>| match e {
        Event::Iteration {
            iteration, done, ..
        } => {
            iters.set_position(iteration as u64 - 1);
            cands.set_position(done as u64);
        }
        Event::Training {
            candidate,
            iterations,
        } => {
            let mut bars = training.lock().expect("lock");
            // Successive halving trains a candidate rung by rung: one bar, lengthened.
            match bars.get(&candidate) {
                Some(b) => b.set_length(iterations),
                None => {
                    let b = multi.add(ProgressBar::new(iterations));
                    b.set_style(style("  training #{prefix} [{bar:20}] {pos}/{len} {msg}"));
                    b.set_prefix(candidate.to_string());
                    bars.insert(candidate, b);
                }
            }
        }
        Event::TrainStep { candidate, tps } => {
            if let Some(b) = training.lock().expect("lock").get(&candidate) {
                b.inc(1);
                b.set_message(format!("TPS {tps:.1}"));
            }
        }
        Event::Candidate(r) => {
            if let Some(b) = training.lock().expect("lock").remove(&r.index) {
                b.finish_and_clear();
                multi.remove(&b);
            }
            cands.inc(1);
            let mut bst = best.lock().expect("lock");
            if let Some(f) = r.fitness {
                *bst = bst.max(f);
            }
            let stopped = r
                .stopped_at_rung
                .map(|k| format!(", stopped after rung {k}"))
                .unwrap_or_default();
            let line = match (&r.fitness, &r.error) {
                (Some(f), _) => format!(
                    "candidate {:>2}: TPS {f:>8.2}, {} unit(s){stopped}",
                    r.index,
                    r.units.len()
                ),
                (None, Some(e)) => format!(
                    "candidate {:>2}: failed at {} with error[{}]: {}",
                    r.index,
                    e.stage,
                    e.category,
                    e.message.lines().next().unwrap_or("")
                ),
                _ => format!("candidate {:>2}: no result", r.index),
            };
            multi.suspend(|| eprintln!("{line}"));
            cands.set_message(format!("best TPS {:.2}", *bst));
        }
        Event::IterationDone(rec) => {
            iters.inc(1);
            iters.set_message(format!(
                "best TPS {}",
                rec.best_tps
                    .map(|b| format!("{b:.2}"))
                    .unwrap_or("-".into())
            ));
            cands.set_position(0);
        }
        Event::Note(n) => multi.suspend(|| eprintln!("{n}")),
    };
    let summary = run.run(proposer.as_mut(), &on_event);
    iters.finish_and_clear();
    cands.finish_and_clear();
    let summary = summary.map_err(|e| match e {
        // Another writer holds the directory: nothing of this process's to resume.
        sdkre::evolve::EvolveError::Busy(_) => failure(e),
        e => Failure::work(
            e.category(),
            format!(
                "{e}\nthe run so far is kept; continue it with `sdkre evolve --resume {}`",
                run.dir.display()
            ),
        ),
    })?;
    print_summary(&summary, &run.dir);
    // What the figure means, in the task's own words.
    if let Ok(spec) = super::common::spec_of(&run.config.task) {
        println!("TPS on {}: {}", spec.name, spec.tps_doc);
    }
    Ok(())
}

fn print_summary(s: &Summary, dir: &std::path::Path) {
    println!(
        "\n{:>4} {:>10} {:>10} {:>4} {:>6}  {:>8} {:>8} {:>8} {:>8} {:>7}  {:>5}",
        "iter",
        "best TPS",
        "mean TPS",
        "ok",
        "failed",
        "propose",
        "compile",
        "train",
        "score",
        "kb",
        "units"
    );
    for r in &s.per_iteration {
        let f = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or("-".into());
        println!(
            "{:>4} {:>10} {:>10} {:>4} {:>6}  {:>7.2}s {:>7.2}s {:>7.1}s {:>6.1}ms {:>5.1}ms  {:>5}",
            r.iteration,
            f(r.best_tps),
            f(r.mean_tps),
            r.ok,
            r.failed,
            r.times.propose,
            r.times.compile,
            r.times.train,
            r.times.score * 1e3,
            r.times.kb * 1e3,
            r.kb_records
        );
    }
    let stopped: u32 = s.per_iteration.iter().map(|r| r.stopped).sum();
    if stopped > 0 {
        let steps: u64 = s.per_iteration.iter().map(|r| r.env_steps).sum();
        let per: Vec<String> = s
            .per_iteration
            .iter()
            .map(|r| format!("{} ({} stopped)", r.env_steps, r.stopped))
            .collect();
        println!(
            "successive halving: {stopped} candidate(s) stopped at a rung; env-steps trained {steps} in all, per iteration {}",
            per.join(", ")
        );
    }
    let repaired: u32 = s.per_iteration.iter().map(|r| r.repaired).sum();
    if repaired > 0 {
        let ok: u32 = s.per_iteration.iter().map(|r| r.ok).sum();
        println!(
            "{repaired} of the {ok} candidates that trained did after a repair round ({} without)",
            ok - repaired
        );
    }
    match (&s.best_tps, &s.best_reward, &s.best_at) {
        (Some(b), Some(p), Some((i, j))) => println!(
            "\nbest TPS {b:.2} (iteration {i}, candidate {j}); best reward: {}",
            p.display()
        ),
        _ => println!("\nno candidate trained successfully"),
    }
    println!(
        "summary: {}; knowledge base: {}",
        dir.join("summary.json").display(),
        dir.join("kb.json").display()
    );
}

fn failure(e: sdkre::evolve::EvolveError) -> Failure {
    let category = e.category().to_string();
    Failure::work(&category, e)
}
