//! `sdkre`: the command-line face of the library. Every failure prints one line
//! `error[CATEGORY]: message` first, then detail; exit status 1 for a failure of the work, 2 for
//! bad usage.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::json;

use sdkre::compile::{Compiler, Target};
use sdkre::kb::{self, KnowledgeBase};
use sdkre::ppo::{self, Policy, RunFiles, TrainConfig};
use sdkre::reward::RewardOutput;
use sdkre::rewards::{self, Opened};
use sdkre::sandbox::{Sandbox, SandboxLimits};
use sdkre::score::{Dim, ScoreConfig};

mod evolve_cli;

/// A failure: its category, a one-line message, detail, and the exit status.
struct Failure {
    category: String,
    message: String,
    detail: String,
    code: u8,
}

impl Failure {
    fn work(category: &str, message: impl std::fmt::Display) -> Failure {
        let full = message.to_string();
        let (first, rest) = full.split_once('\n').unwrap_or((&full, ""));
        Failure {
            category: category.into(),
            message: first.to_string(),
            detail: rest.to_string(),
            code: 1,
        }
    }

    fn usage(message: impl std::fmt::Display) -> Failure {
        Failure {
            code: 2,
            ..Failure::work("usage", message)
        }
    }
}

type Outcome = Result<(), Failure>;

#[derive(Parser)]
#[command(
    name = "sdkre",
    version,
    about = "Reward design by SD-KRE, with every reward run in a WebAssembly sandbox"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the tasks or show one: its observation view, layout and LLM context.
    #[command(subcommand)]
    Task(TaskCmd),
    /// Validate and compile a reward source into a `reward` component.
    Build {
        /// Reward source file (or an LLM reply holding a fenced block).
        source: PathBuf,
        /// Task the reward is for.
        #[arg(long)]
        task: String,
        /// Where to write the component.
        #[arg(short, long)]
        out: PathBuf,
        /// Print the result as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run a reward in the sandbox on rollouts with random actions and summarise its units.
    Eval(EvalArgs),
    /// Extract a reward's structural units (the paper's three-stage decoupling).
    Decouple {
        /// Reward source file or LLM reply.
        file: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Score every unit of a training log on the four SD-KRE dimensions.
    Score(ScoreArgs),
    /// Inspect and maintain a knowledge base.
    #[command(subcommand)]
    Kb(KbCmd),
    /// Train a PPO policy on a task with a sandboxed reward.
    Train(TrainArgs),
    /// Evaluate a trained policy.
    Play {
        /// A training output directory (with policy.json and config.json).
        dir: PathBuf,
        /// Episodes to run.
        #[arg(long, default_value_t = 16)]
        episodes: usize,
        /// Seed of the initial states.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Run the SD-KRE loop: propose, decouple, compile, train, score, remember, repeat.
    Evolve(evolve_cli::EvolveArgs),
    /// Compose a reward from unit plugins (`kb export-unit`), usable wherever a reward is.
    Compose {
        /// Task.
        #[arg(long)]
        task: String,
        /// A unit component, optionally with a weight: `u.wasm` or `u.wasm=0.5` (repeatable).
        #[arg(long = "unit", required = true)]
        units: Vec<String>,
        /// Where to write the composition (TOML); printed when left out.
        #[arg(short, long)]
        out: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum TaskCmd {
    /// The tasks, one per line.
    List {
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// One task: its description, actions, and the `Obs` view reward code sees.
    Show {
        /// Task identifier.
        task: String,
        /// Only the `Obs` view (Rust).
        #[arg(long)]
        view: bool,
        /// Only the flat row layout (offsets, widths) for other component toolchains.
        #[arg(long)]
        layout: bool,
        /// Only the text given to a language model as environment code.
        #[arg(long)]
        context: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct EvalArgs {
    /// A component (.wasm), a reward source (.rs), or `human`.
    reward: String,
    /// Task.
    #[arg(long)]
    task: String,
    /// Environments per call.
    #[arg(long, default_value_t = 64)]
    envs: usize,
    /// Steps (calls).
    #[arg(long, default_value_t = 200)]
    steps: usize,
    /// Fuel per environment per call (default: the sandbox default).
    #[arg(long)]
    fuel: Option<u64>,
    /// Seed of the rollouts.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Run `human` natively instead of sandboxed.
    #[arg(long)]
    native: bool,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ScoreArgs {
    /// A training log (JSON Lines).
    log: PathBuf,
    /// Drop a dimension (s1..s4) and renormalise the rest; repeatable.
    #[arg(long = "drop")]
    drop: Vec<String>,
    /// The CV at which S2 peaks.
    #[arg(long)]
    cv_target: Option<f64>,
    /// Segments of the trend score S4.
    #[arg(long)]
    segments: Option<usize>,
    /// Weights of S1..S4, comma-separated.
    #[arg(long)]
    weights: Option<String>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum KbCmd {
    /// Records by mean score.
    List {
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// Only this task's records.
        #[arg(long)]
        task: Option<String>,
        /// At most this many.
        #[arg(long)]
        top: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// One record (by hash prefix or name).
    Show {
        /// Hash prefix or unit name.
        id: String,
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Remove records whose mean score is below a threshold.
    Prune {
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// Threshold on the mean score S.
        #[arg(long, default_value_t = 0.4)]
        below: f64,
        /// Only this task's records.
        #[arg(long)]
        task: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write a copy of the knowledge base (optionally one task's records) to a file.
    Export {
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// Output file.
        #[arg(short, long)]
        out: PathBuf,
        /// Only this task's records.
        #[arg(long)]
        task: Option<String>,
    },
    /// Compile a record into a shareable `unit` component with a manifest beside it.
    ExportUnit {
        /// Hash prefix or unit name.
        id: String,
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// The component to write (its manifest goes beside it as .json).
        #[arg(short, long)]
        out: PathBuf,
    },
    /// Add a shared unit (its manifest's record) to a knowledge base.
    ImportUnit {
        /// The unit component (its manifest beside it).
        file: PathBuf,
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
    },
    /// Merge another knowledge base file into this one.
    Import {
        /// The file to merge in.
        file: PathBuf,
        /// The knowledge base file.
        #[arg(long)]
        kb: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Args)]
struct TrainArgs {
    /// Task.
    #[arg(long)]
    task: String,
    /// A component (.wasm), a reward source (.rs), or `human`.
    #[arg(long)]
    reward: String,
    /// Env-steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Parallel environments.
    #[arg(long)]
    envs: Option<usize>,
    /// Seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Physics threads (1 is bit-for-bit reproducible).
    #[arg(long)]
    threads: Option<usize>,
    /// A TOML or JSON training config (flags override it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "runs/train")]
    out: PathBuf,
    /// Run `human` natively instead of sandboxed.
    #[arg(long)]
    native: bool,
    /// Replace a training run already in the output directory.
    #[arg(long)]
    force: bool,
    /// Print the final report as JSON.
    #[arg(long)]
    json: bool,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            if code == 2 {
                let text = e.to_string();
                let first = text
                    .lines()
                    .next()
                    .unwrap_or("")
                    .trim_start_matches("error: ")
                    .to_string();
                eprintln!("error[usage]: {first}");
                for line in text.lines().skip(1) {
                    eprintln!("{line}");
                }
            } else {
                let _ = e.print();
            }
            return ExitCode::from(code);
        }
    };
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("error[{}]: {}", f.category, f.message);
            if !f.detail.trim().is_empty() {
                eprintln!("{}", f.detail.trim_end());
            }
            ExitCode::from(f.code)
        }
    }
}

fn run(command: Command) -> Outcome {
    match command {
        Command::Task(t) => task_cmd(t),
        Command::Build {
            source,
            task,
            out,
            json,
        } => build(&source, &task, &out, json),
        Command::Eval(a) => eval(a),
        Command::Decouple { file, json } => decouple(&file, json),
        Command::Score(a) => score(a),
        Command::Kb(k) => kb_cmd(k),
        Command::Train(a) => train(a),
        Command::Play {
            dir,
            episodes,
            seed,
            json,
        } => play(&dir, episodes, seed, json),
        Command::Evolve(a) => evolve_cli::run(a),
        Command::Compose { task, units, out } => compose(&task, &units, out.as_deref()),
    }
}

fn spec_of(task: &str) -> Result<sdkre_tasks::TaskSpec, Failure> {
    sdkre_tasks::entry(task)
        .map(|e| (e.spec)())
        .map_err(Failure::usage)
}

fn print_json(v: &serde_json::Value) {
    println!("{}", serde_json::to_string_pretty(v).expect("json"));
}

fn read_text(path: &Path) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .map_err(|e| Failure::work("input", format!("cannot read {}: {e}", path.display())))
}

fn task_cmd(t: TaskCmd) -> Outcome {
    match t {
        TaskCmd::List { json } => {
            if json {
                let list: Vec<_> = sdkre_tasks::TASKS
                    .iter()
                    .map(|e| {
                        let s = (e.spec)();
                        json!({"name": s.name, "description": s.description, "obs_width": s.obs_width(), "act_dim": s.act_dim, "row_width": s.row_width()})
                    })
                    .collect();
                print_json(&json!(list));
            } else {
                for e in sdkre_tasks::TASKS {
                    let s = (e.spec)();
                    println!(
                        "{:<14} obs {:>2}  act {:>2}  {}",
                        s.name,
                        s.obs_width(),
                        s.act_dim,
                        s.description
                    );
                }
            }
            Ok(())
        }
        TaskCmd::Show {
            task,
            view,
            layout,
            context,
            json,
        } => {
            let s = spec_of(&task)?;
            if json {
                let l = s.layout();
                let fields: Vec<_> = l
                    .fields
                    .iter()
                    .map(|p| json!({"name": p.field.name, "offset": p.offset, "width": p.field.width, "kind": format!("{:?}", p.field.kind).to_lowercase(), "unit": p.field.unit, "doc": p.field.doc}))
                    .collect();
                print_json(&json!({
                    "name": s.name, "description": s.description, "act_dim": s.act_dim, "act_doc": s.act_doc,
                    "max_episode_steps": s.max_episode_steps, "control_dt": s.control_dt, "tps": s.tps_doc,
                    "layout_hash": l.hash, "row_width": l.row_width, "fields": fields, "obs_view": s.obs_view(),
                }));
            } else if view {
                print!("{}", s.obs_view());
            } else if layout {
                print!("{}", s.layout_text());
            } else if context {
                print!("{}", s.context());
            } else {
                println!("{}: {}", s.name, s.description);
                println!("TPS: {}\n", s.tps_doc);
                print!("{}", s.context());
            }
            Ok(())
        }
    }
}

fn compiler() -> Result<Compiler, sdkre::compile::CompileError> {
    Compiler::new()
}

fn build(source: &Path, task: &str, out: &Path, json: bool) -> Outcome {
    let spec = spec_of(task)?;
    let text = read_text(source)?;
    let c = compiler().map_err(|e| Failure::work(e.category(), e))?;
    let compiled = c
        .compile_text(&text, &Target::of(&spec))
        .map_err(|e| Failure::work(e.category(), e))?;
    sdkre::atomic::write(out, &compiled.wasm)
        .map_err(|e| Failure::work("io", format!("cannot write {}: {e}", out.display())))?;
    if json {
        print_json(
            &json!({"out": out, "bytes": compiled.wasm.len(), "units": compiled.units, "cached": compiled.cached, "rustc_secs": compiled.rustc_time.as_secs_f64(), "key": compiled.key}),
        );
    } else {
        let how = if compiled.cached {
            "from cache".to_string()
        } else {
            format!("rustc {:.2} s", compiled.rustc_time.as_secs_f64())
        };
        println!(
            "built {} ({} bytes, {how}) for {task}; units: {}",
            out.display(),
            compiled.wasm.len(),
            compiled.units.join(", ")
        );
    }
    Ok(())
}

fn open_reward(
    what: &str,
    task: &str,
    native: bool,
    limits: SandboxLimits,
) -> Result<(Opened, Sandbox), Failure> {
    let sandbox = Sandbox::new().map_err(|e| Failure::work(e.category(), e))?;
    let opened = rewards::open(what, task, native, &sandbox, compiler, limits)
        .map_err(|e| Failure::work(e.category(), e))?;
    Ok((opened, sandbox))
}

fn eval(a: EvalArgs) -> Outcome {
    spec_of(&a.task)?;
    if a.envs == 0 || a.steps == 0 {
        return Err(Failure::usage("--envs and --steps must be positive"));
    }
    let mut limits = SandboxLimits::default();
    if let Some(f) = a.fuel {
        limits.fuel_per_env = f;
    }
    let (opened, _sandbox) = open_reward(&a.reward, &a.task, a.native, limits)?;
    let units = opened.units();
    let mut reward = opened.into_fn();
    let mut roll =
        sdkre_tasks::RandomRollout::new(&a.task, a.envs, a.seed).map_err(Failure::usage)?;
    let mut out = RewardOutput::default();
    let mut stats: Vec<(f64, f64, f64)> =
        vec![(0.0, f64::INFINITY, f64::NEG_INFINITY); units.len() + 1];
    let mut call_time = 0.0;
    for step in 0..a.steps {
        let sr = roll.step().map_err(|e| Failure::work("task", e))?;
        let t = Instant::now();
        reward
            .compute(&sr.rows, a.envs, &mut out)
            .map_err(|e| Failure::work(e.category(), format!("step {step}: {e}")))?;
        call_time += t.elapsed().as_secs_f64();
        for (u, s) in stats.iter_mut().enumerate() {
            let vals = if u == 0 {
                &out.total[..]
            } else {
                out.unit(u - 1)
            };
            for &v in vals {
                s.0 += v as f64;
                s.1 = s.1.min(v as f64);
                s.2 = s.2.max(v as f64);
            }
        }
    }
    let samples = (a.envs * a.steps) as f64;
    let names: Vec<String> = std::iter::once("total".to_string())
        .chain(units.iter().cloned())
        .collect();
    let per_call_us = call_time / a.steps as f64 * 1e6;
    if a.json {
        let m: BTreeMap<_, _> = names
            .iter()
            .zip(&stats)
            .map(|(n, s)| {
                (
                    n.clone(),
                    json!({"mean": s.0 / samples, "min": s.1, "max": s.2}),
                )
            })
            .collect();
        print_json(
            &json!({"task": a.task, "envs": a.envs, "steps": a.steps, "per_call_us": per_call_us, "values": m}),
        );
    } else {
        println!(
            "{} calls x {} envs of {} ({:.1} us per call)",
            a.steps, a.envs, a.task, per_call_us
        );
        println!("{:<24} {:>12} {:>12} {:>12}", "unit", "mean", "min", "max");
        for (n, s) in names.iter().zip(&stats) {
            println!(
                "{:<24} {:>12.5} {:>12.5} {:>12.5}",
                n,
                s.0 / samples,
                s.1,
                s.2
            );
        }
    }
    Ok(())
}

fn decouple(file: &Path, json: bool) -> Outcome {
    let text = read_text(file)?;
    let d = sdkre::decouple::decouple(&text).map_err(|e| Failure::work("decouple", e))?;
    if json {
        print_json(&serde_json::to_value(&d).expect("json"));
    } else {
        println!("stage {}: {} unit(s)", d.stage, d.units.len());
        for u in &d.units {
            println!("\n== {} = {}\n{}", u.name, u.expr, u.snippet.trim_end());
        }
    }
    Ok(())
}

fn score(a: ScoreArgs) -> Outcome {
    let mut cfg = ScoreConfig::default();
    for d in &a.drop {
        cfg.drop.push(
            Dim::parse(d).ok_or_else(|| {
                Failure::usage(format!("--drop takes s1, s2, s3 or s4, not `{d}`"))
            })?,
        );
    }
    if let Some(c) = a.cv_target {
        if c.is_nan() || c <= 0.0 {
            return Err(Failure::usage("--cv-target must be positive"));
        }
        cfg.cv_target = c;
    }
    if let Some(k) = a.segments {
        if k == 0 {
            return Err(Failure::usage("--segments must be positive"));
        }
        cfg.trend_segments = k;
    }
    if let Some(w) = &a.weights {
        let ws: Vec<f64> = w
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|_| Failure::usage("--weights takes four numbers, e.g. 0.4,0.2,0.2,0.2"))?;
        if ws.len() != 4 || ws.iter().any(|x| *x < 0.0) {
            return Err(Failure::usage("--weights takes four non-negative numbers"));
        }
        cfg.weights = [ws[0], ws[1], ws[2], ws[3]];
    }
    if cfg.drop.len() >= 4 {
        return Err(Failure::usage("at least one dimension must remain"));
    }
    let rows = sdkre::score::read_log(&a.log)
        .map_err(|e| Failure::work("log", format!("{}: {e}", a.log.display())))?;
    let scores = sdkre::score::score_log(&rows, &cfg);
    if scores.is_empty() {
        return Err(Failure::work(
            "log",
            format!("{}: no row has any unit values", a.log.display()),
        ));
    }
    if a.json {
        print_json(&serde_json::to_value(&scores).expect("json"));
    } else {
        println!(
            "{} iterations; weights {:?}{}",
            rows.len(),
            cfg.weights,
            if cfg.drop.is_empty() {
                String::new()
            } else {
                format!(", dropped {:?}", cfg.drop)
            }
        );
        println!(
            "{:<24} {:>6} {:>6} {:>6} {:>6} {:>6}  tier",
            "unit", "S1", "S2", "S3", "S4", "S"
        );
        for (name, s) in &scores {
            println!(
                "{:<24} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:>6.3}  {}",
                name, s.s1, s.s2, s.s3, s.s4, s.score, s.tier
            );
        }
    }
    Ok(())
}

/// A record by hash prefix, or else by unit name.
fn find_record<'a>(
    base: &'a KnowledgeBase,
    id: &str,
    kb: &Path,
) -> Result<&'a kb::Record, Failure> {
    base.get(id)
        .or_else(|| base.records.iter().find(|r| r.name == id))
        .ok_or_else(|| Failure::work("kb", format!("no record `{id}` in {}", kb.display())))
}

fn kb_err(e: kb::KbError) -> Failure {
    Failure::work("kb", e)
}

fn kb_cmd(k: KbCmd) -> Outcome {
    match k {
        KbCmd::List {
            kb,
            task,
            top,
            json,
        } => {
            let base = KnowledgeBase::load(&kb).map_err(kb_err)?;
            let recs = base.top_k(task.as_deref(), top.unwrap_or(usize::MAX));
            if json {
                print_json(&serde_json::to_value(&recs).expect("json"));
            } else {
                println!("{} record(s) in {}", base.len(), kb.display());
                println!(
                    "{:<10} {:<14} {:<24} {:>6} {:>6}  {:<9} reuse",
                    "hash", "task", "unit", "S", "last", "tier"
                );
                for r in recs {
                    println!(
                        "{:<10} {:<14} {:<24} {:>6.3} {:>6.3}  {:<9} {}",
                        &r.hash[..10],
                        r.task,
                        r.name,
                        r.mean.score,
                        r.last.score,
                        r.tier().to_string(),
                        r.reuse_count
                    );
                }
            }
            Ok(())
        }
        KbCmd::Show { id, kb, json } => {
            let base = KnowledgeBase::load(&kb).map_err(kb_err)?;
            let r = find_record(&base, &id, &kb)?;
            if json {
                print_json(&serde_json::to_value(r).expect("json"));
            } else {
                println!(
                    "{} ({}) on {}: S {:.3} mean over {} scoring(s), tier {}",
                    r.name,
                    &r.hash[..16],
                    r.task,
                    r.mean.score,
                    r.times_scored(),
                    r.tier()
                );
                println!(
                    "S1 {:.3}  S2 {:.3}  S3 {:.3}  S4 {:.3}",
                    r.mean.s1, r.mean.s2, r.mean.s3, r.mean.s4
                );
                println!(
                    "first found in run {} iteration {}; last in run {} iteration {}; shown in {} prompt(s)\n",
                    r.first_found.run,
                    r.first_found.iteration,
                    r.last_found.run,
                    r.last_found.iteration,
                    r.prompt_uses
                );
                println!("{}", r.snippet.trim_end());
            }
            Ok(())
        }
        KbCmd::Prune {
            kb,
            below,
            task,
            json,
        } => {
            let (removed, left) =
                kb::update(&kb, |b| (b.prune(below, task.as_deref()), b.len())).map_err(kb_err)?;
            if json {
                print_json(&json!({"removed": removed, "left": left}));
            } else {
                println!("removed {removed} record(s) below {below}; {left} left");
            }
            Ok(())
        }
        KbCmd::Export { kb, out, task } => {
            let base = KnowledgeBase::load(&kb).map_err(kb_err)?;
            let copy = base.subset(task.as_deref());
            copy.save(&out).map_err(kb_err)?;
            println!("exported {} record(s) to {}", copy.len(), out.display());
            Ok(())
        }
        KbCmd::ExportUnit { id, kb, out } => {
            let base = KnowledgeBase::load(&kb).map_err(kb_err)?;
            let r = find_record(&base, &id, &kb)?;
            let c = compiler().map_err(|e| Failure::work(e.category(), e))?;
            let m =
                sdkre::units::export(r, &c, &out).map_err(|e| Failure::work(e.category(), e))?;
            println!(
                "exported unit `{}` ({} on {}, S {:.3}) to {} with manifest {}",
                m.name,
                &m.content_hash[..12],
                m.task,
                m.scores.score,
                out.display(),
                sdkre::units::manifest_path(&out).display()
            );
            Ok(())
        }
        KbCmd::ImportUnit { file, kb } => {
            let (m, _) =
                sdkre::units::read_manifest(&file).map_err(|e| Failure::work(e.category(), e))?;
            let other = KnowledgeBase::from_records(vec![sdkre::units::record_of(&m)]);
            let (added, merged) = kb::update(&kb, |b| b.merge(&other)).map_err(kb_err)?;
            let how = if added == 1 {
                "added as a new record"
            } else if merged == 1 {
                "merged into the existing record"
            } else {
                "already present"
            };
            println!(
                "unit `{}` for {}: {how} in {}",
                m.name,
                m.task,
                kb.display()
            );
            Ok(())
        }
        KbCmd::Import { file, kb, json } => {
            let other = KnowledgeBase::load(&file).map_err(kb_err)?;
            let (added, merged) = kb::update(&kb, |b| b.merge(&other)).map_err(kb_err)?;
            if json {
                print_json(&json!({"added": added, "merged": merged}));
            } else {
                println!(
                    "imported {} record(s) from {}: {added} new, {merged} merged into existing ones",
                    other.len(),
                    file.display()
                );
            }
            Ok(())
        }
    }
}

/// A training progress bar over iterations.
pub(crate) fn train_bar(iterations: u64, prefix: &str) -> ProgressBar {
    let bar = ProgressBar::new(iterations);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} it {msg} ({elapsed} < {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_prefix(prefix.to_string());
    bar
}

fn load_train_config(path: &Path) -> Result<TrainConfig, Failure> {
    let text = read_text(path)?;
    let parsed = if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).map_err(|e| e.to_string())
    } else {
        toml::from_str(&text).map_err(|e| e.to_string())
    };
    parsed.map_err(|e| Failure::work("config", format!("{}: {e}", path.display())))
}

fn train(a: TrainArgs) -> Outcome {
    let mut cfg = match &a.config {
        Some(p) => load_train_config(p)?,
        None => TrainConfig::default(),
    };
    spec_of(&a.task)?;
    cfg.task = a.task.clone();
    if let Some(v) = a.steps {
        cfg.steps = v;
    }
    if let Some(v) = a.envs {
        cfg.envs = v;
    }
    if let Some(v) = a.seed {
        cfg.seed = v;
    }
    if let Some(v) = a.threads {
        cfg.threads = v;
    }
    cfg.check().map_err(Failure::usage)?;
    if a.out.join("log.jsonl").exists() && !a.force {
        return Err(Failure::usage(format!(
            "{} already holds a training run; pass --force to replace it, or pick another --out",
            a.out.display()
        )));
    }
    let (opened, _sandbox) = open_reward(&a.reward, &a.task, a.native, SandboxLimits::default())?;
    let mut reward = opened.into_fn();
    let bar = train_bar(cfg.iterations(), &a.task);
    let files = RunFiles { dir: a.out.clone() };
    let reward_name = if a.native {
        format!("{} (native)", a.reward)
    } else {
        a.reward.clone()
    };
    let result = ppo::train(
        &cfg,
        reward.as_mut(),
        &reward_name,
        Some(&files),
        &mut |row| {
            bar.set_message(format!(
                "TPS {:.1}  reward {:.3}  {:.0} steps/s",
                row.tps, row.total_reward, row.fps
            ));
            bar.inc(1);
        },
    );
    bar.finish_and_clear();
    let report = result.map_err(|e| {
        Failure::work(
            e.category(),
            format!(
                "training stopped: {e}\nthe log so far is in {}",
                a.out.join("log.jsonl").display()
            ),
        )
    })?;
    let t = report.timing();
    let total = (t.physics + t.reward + t.policy + t.update).max(1e-9);
    let steps = report.log.last().map(|r| r.env_steps).unwrap_or(0);
    if a.json {
        print_json(&json!({
            "task": cfg.task, "iterations": report.log.len(), "env_steps": steps, "final_tps": report.final_tps(),
            "best_tps": report.best_tps(), "wall_secs": report.wall, "env_steps_per_sec": steps as f64 / report.wall,
            "share": {"physics": t.physics / total, "reward": t.reward / total, "policy": t.policy / total, "update": t.update / total},
            "out": a.out,
        }));
    } else {
        println!(
            "trained {} for {} env-steps in {:.1} s ({:.0} env-steps/s): TPS {:.1} (best {:.1})",
            cfg.task,
            steps,
            report.wall,
            steps as f64 / report.wall,
            report.final_tps(),
            report.best_tps()
        );
        println!(
            "time: physics {:.0}%, reward {:.0}%, policy {:.0}%, update {:.0}%",
            100.0 * t.physics / total,
            100.0 * t.reward / total,
            100.0 * t.policy / total,
            100.0 * t.update / total
        );
        println!(
            "log {}, policy {}",
            a.out.join("log.jsonl").display(),
            a.out.join("policy.json").display()
        );
    }
    Ok(())
}

fn play(dir: &Path, episodes: usize, seed: u64, json: bool) -> Outcome {
    let policy = Policy::load(&dir.join("policy.json")).map_err(|e| Failure::work("input", e))?;
    let report = ppo::play(&policy, episodes, seed).map_err(|e| Failure::work(e.category(), e))?;
    if json {
        print_json(&serde_json::to_value(&report).expect("json"));
    } else {
        println!(
            "{}: TPS {:.2} over {} episode(s) (policy after {} env-steps)",
            report.task,
            report.tps,
            report.episodes.len(),
            policy.env_steps
        );
    }
    let _ = std::io::stdout().flush();
    Ok(())
}

fn compose(task: &str, units: &[String], out: Option<&Path>) -> Outcome {
    spec_of(task)?;
    let mut parts = Vec::new();
    for u in units {
        let (path, weight) = match u.rsplit_once('=') {
            Some((p, w)) => (
                p,
                w.parse::<f32>().map_err(|_| {
                    Failure::usage(format!("--unit {u}: the weight after `=` must be a number"))
                })?,
            ),
            None => (u.as_str(), 1.0),
        };
        let path = std::fs::canonicalize(path)
            .map_err(|e| Failure::work("input", format!("cannot read {path}: {e}")))?;
        parts.push(sdkre::units::ComposedUnit { path, weight });
    }
    let c = sdkre::units::Composition {
        task: task.to_string(),
        unit: parts,
    };
    let sandbox = Sandbox::new().map_err(|e| Failure::work(e.category(), e))?;
    let composed =
        sdkre::units::Composed::open(&c, Path::new("."), &sandbox, SandboxLimits::default())
            .map_err(|e| Failure::work(e.category(), e))?;
    let text = toml::to_string(&c).expect("composition serialises");
    match out {
        Some(p) => {
            sdkre::atomic::write(p, text.as_bytes())
                .map_err(|e| Failure::work("io", format!("cannot write {}: {e}", p.display())))?;
            use sdkre::reward::RewardFn;
            println!(
                "composed {} unit(s) for {task}: {}; use it as `--reward {}`",
                c.unit.len(),
                composed.units().join(", "),
                p.display()
            );
        }
        None => print!("{text}"),
    }
    Ok(())
}
