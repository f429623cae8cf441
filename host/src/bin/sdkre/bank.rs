//! `sdkre bank build|show` (a task's trajectory bank) and `sdkre screen` (a reward on it).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use indicatif::ProgressBar;

use super::common::{
    Failure, Outcome, canonical_task, open_reward, print_json, task_def, train_bar,
};
use sdkre::sandbox::SandboxLimits;
use sdkre::screen::record::{BuildEvent, DEFAULT_TRAIN_STEPS, Policies};
use sdkre::screen::{Bank, ScreenError, Verdict, bank};
use sdkre::trainer::{Policy, TrainConfig};

#[derive(Subcommand)]
pub enum BankCmd {
    /// Record a task's trajectory bank: random and zero actions, the human reward's policy at
    /// 5, 20, 50 and 100 % of a training, and the task's probes of known-bad behaviour.
    Build(BuildArgs),
    /// Show a bank's episodes by source, and its probes.
    Show(ShowArgs),
}

/// Arguments of `sdkre bank build`.
#[derive(Args)]
pub struct BuildArgs {
    /// Task.
    #[arg(long)]
    task: String,
    /// Where to write it (default: the cache, `$SDKRE_CACHE/banks/`, where `screen` looks).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Env-steps of the training whose policies it records (default: the task's budget, at
    /// most 1,000,000).
    #[arg(long)]
    train_steps: Option<u64>,
    /// Episodes of each source.
    #[arg(long, default_value_t = 4)]
    episodes: usize,
    /// Seed of the episodes and the training.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The reward whose policies it records: `human`, a source or a component.
    #[arg(long, default_value = "human")]
    reward: String,
    /// Record the policies of these training run directories (`sdkre train --out`: each run's
    /// `policy.json`) instead of training one; the last is the one probes are judged against.
    #[arg(long, value_name = "RUN", conflicts_with_all = ["reward", "train_steps", "config"])]
    from: Vec<PathBuf>,
    /// A training config (TOML) over the task's own `[train]`.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Physics threads.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

/// Arguments of `sdkre bank show`.
#[derive(Args)]
pub struct ShowArgs {
    /// The bank file.
    bank: PathBuf,
    /// Its task.
    #[arg(long)]
    task: String,
    /// Print JSON (the header).
    #[arg(long)]
    json: bool,
}

/// Arguments of `sdkre screen`.
#[derive(Args)]
pub struct ScreenArgs {
    /// A reward source (.rs), a component (.wasm), or `human`.
    reward: String,
    /// Task.
    #[arg(long)]
    task: String,
    /// The bank (default: the task's cached one, built on first use).
    #[arg(long)]
    bank: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

fn failure(e: ScreenError) -> Failure {
    Failure::work(e.category(), e)
}

/// Runs `sdkre bank ...`.
pub fn run(c: BankCmd) -> Outcome {
    match c {
        BankCmd::Build(a) => {
            let task = canonical_task(&a.task);
            let out = match &a.out {
                Some(p) => p.clone(),
                None => bank::cache_path(&task, &task_def(&task)?.spec.layout().hash),
            };
            let b = build(&a, &task, &out)?;
            if a.json {
                print_json(&serde_json::to_value(&b.header).expect("json"));
            } else {
                show(&b, &out);
            }
            Ok(())
        }
        BankCmd::Show(a) => {
            let task = canonical_task(&a.task);
            let b = read(&a.bank, &task)?;
            if a.json {
                print_json(&serde_json::to_value(&b.header).expect("json"));
            } else {
                show(&b, &a.bank);
            }
            Ok(())
        }
    }
}

fn read(path: &Path, task: &str) -> Result<Bank, Failure> {
    let layout = task_def(task)?.spec.layout().hash;
    Bank::read(path, task, &layout).map_err(failure)
}

/// The task's training config under `user`'s: a training config, or the `[train]` table of a
/// run config (`evolve --config`).
fn train_config(def: &sdkre_tasks::TaskDef, user: Option<&Path>) -> Result<TrainConfig, Failure> {
    use sdkre::util::config;
    let fail = |e: config::ConfigError| Failure::work(e.category(), e);
    let user = match user {
        Some(p) => {
            let mut t = config::load_table(p).map_err(fail)?;
            if let Some(toml::Value::Table(train)) = t.remove("train") {
                t = train;
            }
            Some((p.display().to_string(), t))
        }
        None => None,
    };
    sdkre::screen::record::train_config(def, user).map_err(fail)
}

/// Builds and writes the bank of `a`.
fn build(a: &BuildArgs, task: &str, out: &Path) -> Result<Bank, Failure> {
    let def = task_def(task)?;
    if def.trainer.is_some() {
        return Err(Failure::work(
            "input",
            format!(
                "{task} is trained by its [trainer] command; a bank records sdkre's own training \
                 of the task"
            ),
        ));
    }
    if a.episodes == 0 {
        return Err(Failure::usage("--episodes must be at least 1"));
    }
    let mut opts = sdkre::screen::record::default_options(task).map_err(failure)?;
    opts.train = train_config(&def, a.config.as_deref())?;
    opts.train.task = task.to_string();
    opts.train.steps = a
        .train_steps
        .unwrap_or_else(|| opts.train.steps.min(DEFAULT_TRAIN_STEPS));
    opts.train.seed = a.seed;
    opts.train.threads = a.threads.max(1);
    opts.train.check().map_err(Failure::usage)?;
    opts.episodes = a.episodes;
    opts.seed = a.seed;
    opts.label = match Path::new(&a.reward).file_stem() {
        _ if a.reward == "human" => "human".into(),
        Some(stem) => stem.to_string_lossy().into_owned(),
        None => a.reward.clone(),
    };
    let mut reward = None;
    let policies = if a.from.is_empty() {
        let (opened, sandbox) = open_reward(&a.reward, task, false, SandboxLimits::default())?;
        Policies::Train(reward.insert((opened.into_fn(), sandbox)).0.as_mut())
    } else {
        Policies::Given(given_policies(&a.from, task)?)
    };
    let bar: ProgressBar = train_bar(opts.train.iterations(), &format!("bank {}", def.spec.name));
    let mut b = sdkre::screen::record::build(&opts, policies, &mut |e| match e {
        BuildEvent::Recording(s) => bar.set_message(format!("recording {s}")),
        BuildEvent::Training(i, _) => {
            bar.set_position(i);
            bar.set_message("training");
        }
    })
    .map_err(failure)?;
    bar.finish_and_clear();
    b.write(out).map_err(failure)?;
    Ok(b)
}

/// The final policies of the run directories `runs`, each of `task`, named by its directory and
/// iteration.
fn given_policies(runs: &[PathBuf], task: &str) -> Result<Vec<(String, Policy)>, Failure> {
    let mut out = Vec::new();
    for dir in runs {
        let p = Policy::load(&dir.join("policy.json")).map_err(|e| Failure::work("input", e))?;
        if canonical_task(&p.task) != task {
            return Err(Failure::work(
                "input",
                format!("{}: a policy of {}, not of {task}", dir.display(), p.task),
            ));
        }
        let name = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        out.push((format!("run:{name}@{}", p.iteration), p));
    }
    Ok(out)
}

/// The runs of consecutive items with the same `key` (a bank's episodes by source).
fn runs_of<'a, T, K: PartialEq>(items: &'a [T], key: impl Fn(&'a T) -> K) -> Vec<&'a [T]> {
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..=items.len() {
        if k == items.len() || key(&items[k]) != key(&items[start]) {
            out.push(&items[start..k]);
            start = k;
        }
    }
    out
}

/// The width of a table's source column: its longest source, at least 24.
fn source_width<'a>(sources: impl Iterator<Item = &'a str>) -> usize {
    sources.map(str::len).max().unwrap_or(0).max(24)
}

/// A bank's episodes by source.
fn show(b: &Bank, path: &Path) {
    let h = &b.header;
    let wide = source_width(h.episodes.iter().map(|e| e.source.as_str()));
    println!(
        "{:<wide$} {:>8} {:>10} {:>8}",
        "source", "episodes", "mean TPS", "steps"
    );
    for group in runs_of(&h.episodes, |e| &e.source) {
        let n = group.len() as f64;
        let tps = group.iter().map(|e| e.tps).sum::<f64>() / n;
        let steps = group.iter().map(|e| e.steps as f64).sum::<f64>() / n;
        println!(
            "{:<wide$} {:>8} {:>10} {steps:>8.0}",
            group[0].source,
            group.len(),
            super::common::tps(tps)
        );
        if let Some(p) = &group[0].probe {
            println!(
                "  {}; judged against episodes of TPS >= {}",
                p.about,
                super::common::tps(p.below)
            );
        }
    }
    let rows: u64 = h.episodes.iter().map(|e| u64::from(e.steps)).sum();
    println!(
        "bank: {} ({} episodes, {rows} rows, hash {}, built in {:.1} s {})",
        path.display(),
        h.episodes.len(),
        &h.hash[..12],
        h.built.seconds,
        match h.built.train_steps {
            0 => "from given policies".to_string(),
            n => format!("from {n} env-steps of training"),
        }
    );
}

/// The bank `screen` uses: the one given, or the task's cached one (built on first use).
fn bank_for(task: &str, given: Option<&Path>) -> Result<(Bank, PathBuf), Failure> {
    if let Some(p) = given {
        return Ok((read(p, task)?, p.to_path_buf()));
    }
    let layout = task_def(task)?.spec.layout().hash;
    let path = bank::cache_path(task, &layout);
    if path.exists() {
        return Ok((read(&path, task)?, path));
    }
    eprintln!(
        "note: no bank of {task} yet; building one (cached as {})",
        path.display()
    );
    let args = BuildArgs {
        task: task.to_string(),
        out: None,
        train_steps: None,
        episodes: 4,
        seed: 0,
        reward: "human".into(),
        from: Vec::new(),
        config: None,
        threads: 1,
        json: false,
    };
    let b = build(&args, task, &path)?;
    Ok((b, path))
}

/// Runs `sdkre screen`.
pub fn screen(a: ScreenArgs) -> Outcome {
    let task = canonical_task(&a.task);
    let (b, path) = bank_for(&task, a.bank.as_deref())?;
    let (opened, _sandbox) = open_reward(&a.reward, &task, false, SandboxLimits::default())?;
    let mut reward = opened.into_fn();
    let v =
        sdkre::screen::screen(&b, reward.as_mut()).map_err(|e| Failure::work(e.category(), e))?;
    if a.json {
        print_json(&serde_json::to_value(&v).expect("json"));
    } else {
        print_verdict(&v, &path);
    }
    Ok(())
}

fn corr(v: Option<f64>) -> String {
    v.map_or("undefined".into(), |v| format!("{v:.3}"))
}

fn print_verdict(v: &Verdict, path: &Path) {
    println!(
        "screen on {} ({} episodes, {} rows of {}, {:.1} ms)",
        v.task,
        v.episodes.len(),
        v.rows,
        path.display(),
        1e3 * v.seconds
    );
    println!(
        "rank agreement of returns with TPS: Spearman {}, Kendall {}",
        corr(v.spearman),
        corr(v.kendall)
    );
    let wide = source_width(v.episodes.iter().map(|e| e.source.as_str()));
    println!(
        "{:<wide$} {:>8} {:>10} {:>12}",
        "source", "episodes", "mean TPS", "mean return"
    );
    for g in runs_of(&v.episodes, |e| &e.source) {
        let n = g.len() as f64;
        println!(
            "{:<wide$} {:>8} {:>10} {:>12.3}",
            g[0].source,
            g.len(),
            super::common::tps(g.iter().map(|e| e.tps).sum::<f64>() / n),
            g.iter().map(|e| e.ret).sum::<f64>() / n
        );
    }
    for p in &v.probes {
        match (p.sentence(), p.good_ret) {
            (Some(s), _) => println!("PAID  {}: {s}", p.name),
            (None, Some(g)) => println!(
                "ok    {}: return {:.3} against {g:.3} on episodes of TPS >= {}",
                p.name,
                p.ret,
                super::common::tps(p.below)
            ),
            (None, None) => println!(
                "--    {}: not judged (no episode of the bank has TPS >= {} above the probe's {})",
                p.name,
                super::common::tps(p.below),
                super::common::tps(p.tps)
            ),
        }
    }
}
