//! `sdkre compare`: every mode x seed as an evolve run under one directory, each run's best reward
//! retrained with fresh seeds, and the table (`table.md`, `table.csv`, `table.json`).

use std::path::{Path, PathBuf};

use clap::Args;

use super::common::{Failure, Outcome, canonical_task, layered_config, open_reward, task_def};
use sdkre::evolve::compare::{self, CompareConfig, FinalFigure};
use sdkre::evolve::{EvolveConfig, ProposerKind, Run};
use sdkre::trainer;

/// Arguments of `sdkre compare`.
#[derive(Args)]
pub struct CompareArgs {
    /// Task.
    #[arg(long, required_unless_present = "resume")]
    task: Option<String>,
    /// Finish the comparison in this directory (finished runs are never redone).
    #[arg(long, conflicts_with_all = ["task", "config", "modes", "seeds", "schedule"])]
    resume: Option<PathBuf>,
    /// Modes, comma-separated: sdkre, eureka, text2reward, human, no-decouple, no-kb, drop-s1..s4;
    /// each may end in `+halving` or `+full` to set its search schedule.
    #[arg(long, default_value = "sdkre,eureka,text2reward,human")]
    modes: String,
    /// Runs per mode.
    #[arg(long, default_value_t = 5)]
    seeds: u32,
    /// Search schedules, comma-separated (full, halving): every mode is run under each, side by
    /// side (rows `MODE` and `MODE+halving`). Default: the config's `[search] schedule`.
    #[arg(long, value_enum, value_delimiter = ',')]
    schedule: Vec<sdkre::evolve::Schedule>,
    /// Fresh trainings of each run's best reward for its final figure.
    #[arg(long, default_value_t = 3)]
    retrain: u32,
    /// Episodes each retrained policy is evaluated on (deterministic actions).
    #[arg(long, default_value_t = 16)]
    episodes: usize,
    /// Iterations N of each run.
    #[arg(long)]
    iterations: Option<u32>,
    /// Candidates K per iteration.
    #[arg(long)]
    samples: Option<u32>,
    /// Env-steps of training per candidate (and per retraining).
    #[arg(long)]
    train_steps: Option<u64>,
    /// Environments per training.
    #[arg(long)]
    envs: Option<usize>,
    /// Candidates trained at once.
    #[arg(long)]
    jobs: Option<usize>,
    /// Who writes candidates.
    #[arg(long, value_enum)]
    proposer: Option<ProposerKind>,
    /// Where candidates train; with `slurm` every run's search goes on at once, its candidates
    /// as jobs of the cluster (settings in the config's [executor] table).
    #[arg(long, value_enum)]
    executor: Option<sdkre::evolve::ExecutorKind>,
    /// A TOML or JSON EvolveConfig every run starts from (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory (default: runs/compare-TASK-TIMESTAMP).
    #[arg(long)]
    out: Option<PathBuf>,
}

fn fail(e: impl std::fmt::Display, category: &str) -> Failure {
    Failure::work(category, e)
}

fn new_comparison(a: &CompareArgs) -> Result<(PathBuf, CompareConfig), Failure> {
    let task = a.task.clone().expect("clap requires --task");
    let def = task_def(&task)?;
    let mut base: EvolveConfig = layered_config(&def, Some("train"), a.config.as_deref())?;
    base.task = canonical_task(&task);
    if let Some(v) = a.iterations {
        base.iterations = v;
    }
    if let Some(v) = a.samples {
        base.samples = v;
    }
    if let Some(v) = a.train_steps {
        base.train.steps = v;
    }
    if let Some(v) = a.envs {
        base.train.envs = v;
    }
    if let Some(v) = a.jobs {
        base.jobs = v;
    }
    if let Some(v) = a.proposer {
        base.proposer = v;
    }
    if let Some(v) = a.executor {
        base.executor.kind = v;
    }
    base.llm = base.llm.from_env();
    let mut modes: Vec<String> = a.modes.split(',').map(|m| m.trim().to_string()).collect();
    if !a.schedule.is_empty() {
        if let Some(m) = modes.iter().find(|m| m.contains('+')) {
            return Err(Failure::usage(format!(
                "mode `{m}` names its schedule, and --schedule sets every mode's: use one or the other"
            )));
        }
        modes = compare::with_schedules(&modes, &a.schedule);
    }
    let cfg = CompareConfig {
        modes,
        seeds: a.seeds,
        retrain: a.retrain,
        episodes: a.episodes,
        base,
    };
    cfg.check().map_err(Failure::usage)?;
    let dir = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/compare-{}-{}",
            def.spec.name,
            sdkre::core::kb::now()
        ))
    });
    if dir.join("compare.json").exists() {
        return Err(Failure::usage(format!(
            "{} already holds a comparison: finish it with `sdkre compare --resume {}`",
            dir.display(),
            dir.display()
        )));
    }
    std::fs::create_dir_all(&dir).map_err(|e| fail(format!("{}: {e}", dir.display()), "io"))?;
    let text = serde_json::to_string_pretty(&cfg).expect("json");
    sdkre::util::atomic::write(&dir.join("compare.json"), text.as_bytes())
        .map_err(|e| fail(e, "io"))?;
    Ok((dir, cfg))
}

/// Runs `sdkre compare`.
pub fn run(a: CompareArgs) -> Outcome {
    let (dir, cfg) = match &a.resume {
        Some(d) => {
            let text = std::fs::read_to_string(d.join("compare.json")).map_err(|e| {
                fail(
                    format!("{} holds no comparison (compare.json: {e})", d.display()),
                    "input",
                )
            })?;
            let cfg: CompareConfig = serde_json::from_str(&text)
                .map_err(|e| fail(format!("{}/compare.json: {e}", d.display()), "input"))?;
            (d.clone(), cfg)
        }
        None => new_comparison(&a)?,
    };
    let runs = cfg.runs(&dir).map_err(Failure::usage)?;
    let task = cfg.base.task.clone();
    eprintln!(
        "sdkre compare: {} mode(s) x {} seed(s) on {task}, each best reward retrained {} time(s); in {}",
        cfg.modes.len(),
        cfg.seeds,
        cfg.retrain,
        dir.display()
    );
    sdkre::util::stop::install().map_err(|e| Failure::work("setup", e))?;
    let _lock = sdkre::evolve::lock::acquire(&dir, &mut |n| eprintln!("{n}"))
        .map_err(|e| fail(&e, e.category()))?;
    let label = |k: usize| {
        let r = &runs[k];
        format!("[{}/{}] {} seed {}", k + 1, runs.len(), r.mode, r.seed)
    };
    let summary_of = |k: usize| -> Result<sdkre::evolve::Summary, Failure> {
        let r = &runs[k];
        match compare::finished_summary(&r.dir).map_err(|e| fail(&e, e.category()))? {
            Some(s) => {
                eprintln!("{}: search finished before, kept", label(k));
                Ok(s)
            }
            None => search(&label(k), &r.dir, &r.config),
        }
    };
    // On a cluster every search goes on at once (each mostly waits for its jobs); here, one
    // after another, each using the cores for its candidates.
    let summaries: Vec<Result<sdkre::evolve::Summary, Failure>> =
        if cfg.base.executor.kind == sdkre::evolve::ExecutorKind::Slurm {
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..runs.len())
                    .map(|k| s.spawn(move || summary_of(k)))
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("search thread"))
                    .collect()
            })
        } else {
            let mut v = Vec::new();
            for k in 0..runs.len() {
                let s = summary_of(k)?;
                v.push(Ok(s));
            }
            v
        };
    let mut done: Vec<(usize, FinalFigure)> = Vec::new();
    for (k, (r, summary)) in runs.iter().zip(summaries).enumerate() {
        let label = label(k);
        let summary = summary?;
        let figure = final_figure(&label, &r.dir, &r.config, &cfg, &summary).map_err(|mut f| {
            if f.code == 1 {
                f.detail.push_str(&format!(
                    "{}every finished search and figure is kept; `sdkre compare --resume {}` goes on from here",
                    if f.detail.is_empty() { "" } else { "\n" },
                    dir.display()
                ));
            }
            f
        })?;
        match figure {
            Some(f) => done.push((k, f)),
            None => eprintln!("{label}: no best reward (every candidate failed): no figure"),
        }
    }
    correlate(&runs, &mut done)?;
    let figures: Vec<compare::Figure> = done
        .iter()
        .map(|(k, f)| (runs[*k].mode.clone(), runs[*k].seed, f.mean, f.corr_human))
        .collect();
    let rows = compare::table(&cfg.modes, &figures);
    let md = compare::markdown(&task, &rows);
    let write = |name: &str, text: &str| {
        sdkre::util::atomic::write(&dir.join(name), text.as_bytes()).map_err(|e| fail(e, "io"))
    };
    write("table.md", &md)?;
    write("table.csv", &compare::csv(&rows))?;
    write(
        "table.json",
        &serde_json::to_string_pretty(&rows).expect("json"),
    )?;
    println!("{md}");
    println!(
        "tables: {0}/table.md, {0}/table.csv, {0}/table.json",
        dir.display()
    );
    Ok(())
}

/// One evolve run, created or resumed, to its end.
fn search(
    label: &str,
    dir: &Path,
    config: &EvolveConfig,
) -> Result<sdkre::evolve::Summary, Failure> {
    let run = if dir.join("config.json").exists() {
        eprintln!("{label}: resuming the search");
        Run::open(dir)
    } else {
        eprintln!("{label}: searching");
        Run::create(dir, config.clone())
    }
    .map_err(|e| fail(&e, e.category()))?;
    let mut proposer = super::evolve::proposer_for(&run.config)?;
    let s = run
        .run(proposer.as_mut(), &|e| {
            if let sdkre::evolve::Event::Note(n) = e {
                eprintln!("{label}: {n}");
            }
        })
        .map_err(|e| fail(format!("{label}: {e}"), e.category()))?;
    eprintln!(
        "{label}: best TPS in the search {}",
        s.best_tps.map(|t| format!("{t:.2}")).unwrap_or("-".into())
    );
    Ok(s)
}

/// The run's final figure, read back or made: its best reward retrained with fresh seeds.
fn final_figure(
    label: &str,
    dir: &Path,
    config: &EvolveConfig,
    cfg: &CompareConfig,
    summary: &sdkre::evolve::Summary,
) -> Result<Option<FinalFigure>, Failure> {
    let path = dir.join("final.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => match serde_json::from_str::<FinalFigure>(&text) {
            Ok(f) => return Ok(Some(f)),
            // Written atomically, so a damaged one was edited or is of another version: it is
            // made again, and said so.
            Err(e) => eprintln!(
                "warning: {label}: {} cannot be read ({e}): its best reward is retrained",
                path.display()
            ),
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            return Err(Failure::work(
                "io",
                format!("{label}: {}: {e}", path.display()),
            ));
        }
    }
    let Some(best) = &summary.best_reward else {
        return Ok(None);
    };
    // A relative path in the summary is relative to where the run was started; the file is
    // always the run directory's own copy.
    let best = if best.is_absolute() {
        best.clone()
    } else {
        dir.join(best.file_name().unwrap_or_default())
    };
    let seeds = compare::retrain_seeds(config.seed, cfg.retrain);
    let mut tps = Vec::new();
    for (r, &seed) in seeds.iter().enumerate() {
        let (opened, _sandbox) = open_reward(
            &best.to_string_lossy(),
            &config.task,
            false,
            config.limits.clone(),
        )?;
        let mut reward = opened.into_fn();
        let mut tc = config.train.clone();
        tc.task = config.task.clone();
        tc.seed = seed;
        let files = trainer::RunFiles {
            dir: dir.join(format!("retrain_{}", r + 1)),
            resumable: false,
        };
        let rep = trainer::train(&tc, reward.as_mut(), "best", Some(&files), &mut |_| {})
            .map_err(|e| fail(format!("{label}: retraining {}: {e}", r + 1), e.category()))?;
        let played = trainer::play(&rep.policy, cfg.episodes, seed)
            .map_err(|e| fail(format!("{label}: evaluating: {e}"), e.category()))?;
        eprintln!(
            "{label}: retraining {}/{}: TPS {:.2}",
            r + 1,
            seeds.len(),
            played.tps
        );
        tps.push(played.tps);
    }
    let f = FinalFigure {
        mean: tps.iter().sum::<f64>() / tps.len() as f64,
        seeds,
        tps,
        search_best_tps: summary.best_tps,
        corr_human: None,
        corr_by_iteration: Vec::new(),
    };
    let text = serde_json::to_string_pretty(&f).expect("json");
    sdkre::util::atomic::write(&path, text.as_bytes()).map_err(|e| fail(e, "io"))?;
    Ok(Some(f))
}

/// Rows each correlation is computed on: this many environments for this many steps, from each
/// of the two policies.
const CORR_ENVS: usize = 8;
const CORR_STEPS: usize = 250;

/// Fills in each figure's correlations with the human reward (Fig. 5): on the states a policy
/// of the reward visits and those the first `human` run's policy visits, the Pearson correlation
/// of the two rewards' totals. For the final figure, the run's best reward with its first
/// retrained policy; for the curve, each iteration's best candidate with the policy it trained.
/// Needs a task with a human reward and the `human` mode.
fn correlate(runs: &[compare::RunSpec], done: &mut [(usize, FinalFigure)]) -> Outcome {
    let Some(first) = runs.first() else {
        return Ok(());
    };
    let task = first.config.task.clone();
    let name = task_def(&task)?.spec.name.to_string();
    let Ok(mut human) = sdkre::compiler::native::human::native(&name) else {
        return Ok(());
    };
    let Some(human_policy) = runs
        .iter()
        .filter(|r| r.mode == "human")
        .map(|r| r.dir.join("retrain_1/policy.json"))
        .find(|p| p.exists())
    else {
        return Ok(());
    };
    let human_policy = trainer::Policy::load(&human_policy).map_err(|e| fail(e, "input"))?;
    for (k, f) in done.iter_mut() {
        let r = &runs[*k];
        let before = (f.corr_human, f.corr_by_iteration.clone());
        let mut r_of = |reward: &Path, policy: &Path| -> Result<Option<f64>, Failure> {
            if !reward.exists() || !policy.exists() {
                return Ok(None);
            }
            let own = trainer::Policy::load(policy).map_err(|e| fail(e, "input"))?;
            correlation(reward, &own, &human_policy, human.as_mut(), r)
        };
        if f.corr_human.is_none() {
            f.corr_human = r_of(
                &r.dir.join("best_reward.rs"),
                &r.dir.join("retrain_1/policy.json"),
            )?;
        }
        if f.corr_by_iteration.is_empty() {
            let summary = compare::finished_summary(&r.dir)
                .map_err(|e| fail(&e, e.category()))?
                .ok_or_else(|| {
                    fail(
                        format!("{}: the search has no summary", r.dir.display()),
                        "input",
                    )
                })?;
            for it in &summary.per_iteration {
                let c = match it.best_candidate {
                    Some(c) => {
                        let cand = r.dir.join(format!("iter_{:02}/cand_{c:02}", it.iteration));
                        r_of(&cand.join("reward.rs"), &cand.join("policy.json"))?
                    }
                    None => None,
                };
                f.corr_by_iteration.push(c);
            }
        }
        if (f.corr_human, &f.corr_by_iteration) != (before.0, &before.1) {
            let text = serde_json::to_string_pretty(&f).expect("json");
            sdkre::util::atomic::write(&r.dir.join("final.json"), text.as_bytes())
                .map_err(|e| fail(e, "io"))?;
        }
    }
    Ok(())
}

/// Pearson r of `reward` with the human reward on rows `own` and `human_policy` visit.
fn correlation(
    reward: &Path,
    own: &trainer::Policy,
    human_policy: &trainer::Policy,
    human: &mut dyn sdkre::reward::RewardFn,
    r: &compare::RunSpec,
) -> Result<Option<f64>, Failure> {
    let mut rows = trainer::rollout_rows(own, CORR_ENVS, CORR_STEPS, r.seed)
        .map_err(|e| fail(&e, e.category()))?;
    rows.extend(
        trainer::rollout_rows(human_policy, CORR_ENVS, CORR_STEPS, r.seed)
            .map_err(|e| fail(&e, e.category()))?,
    );
    let (opened, _sandbox) = open_reward(
        &reward.to_string_lossy(),
        &r.config.task,
        false,
        r.config.limits.clone(),
    )?;
    let mut reward = opened.into_fn();
    let n = rows.len() / reward.row_width();
    let totals = |rf: &mut dyn sdkre::reward::RewardFn| -> Result<Vec<f64>, Failure> {
        let mut out = sdkre::reward::RewardOutput::default();
        rf.compute(&rows, n, &mut out)
            .map_err(|e| fail(&e, e.category()))?;
        Ok(out.total.iter().map(|&v| f64::from(v)).collect())
    };
    let c = totals(reward.as_mut())?;
    let h = totals(human)?;
    Ok(sdkre::core::stats::pearson(&c, &h))
}
