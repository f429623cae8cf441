//! `sdkre kb`: list, show, prune, export and import knowledge-base records, and share units
//! (as files here; through registries in `share.rs`).

use std::path::{Path, PathBuf};

use clap::Subcommand;
use serde_json::json;

use super::common::{Failure, Outcome, compiler, print_json};
use sdkre::core::kb::{self, KnowledgeBase};

/// `sdkre kb` subcommands.
#[derive(Subcommand)]
pub enum KbCmd {
    /// Records by mean score; or, given REGISTRY/REPO, the units shared there.
    List {
        /// A registry repository to list instead of a knowledge base.
        #[arg(conflicts_with = "kb")]
        repo: Option<String>,
        /// The knowledge base file.
        #[arg(long)]
        kb: Option<PathBuf>,
        /// How to reach the registry (with REPO).
        #[command(flatten)]
        remote: super::share::RemoteArgs,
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
    /// Push a unit to an OCI registry, signed (`kb push U.wasm REF`, or `kb push REF --kb F --unit NAME`).
    Push(super::share::PushArgs),
    /// Pull a unit from an OCI registry into a knowledge base, its signature checked.
    Pull(super::share::PullArgs),
    /// Push every record of a tier or better to a registry repository.
    PushAll(super::share::PushAllArgs),
    /// The units in a registry repository, filtered by task, name or score.
    Search(super::share::SearchArgs),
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

/// A record by hash prefix, or else by unit name.
pub(super) fn find_record<'a>(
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

/// `kb list --kb FILE`: the records by mean score.
fn list_local(kb: &Path, task: Option<&str>, top: Option<usize>, json: bool) -> Outcome {
    let base = KnowledgeBase::load(kb).map_err(kb_err)?;
    let recs = base.top_k(task, top.unwrap_or(usize::MAX));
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

/// Runs `sdkre kb`.
pub fn run(k: KbCmd) -> Outcome {
    match k {
        KbCmd::List {
            repo: Some(repo),
            task,
            json,
            remote,
            ..
        } => super::share::search(super::share::SearchArgs {
            repo,
            task,
            name: None,
            min_score: None,
            remote,
            json,
        }),
        KbCmd::List {
            repo: None,
            kb,
            task,
            top,
            json,
            ..
        } => match kb {
            Some(kb) => list_local(&kb, task.as_deref(), top, json),
            None => Err(Failure::usage(
                "kb list needs a knowledge base (--kb FILE) or a registry repository (REGISTRY/REPO)",
            )),
        },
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
                sdkre::share::export(r, &c, &out).map_err(|e| Failure::work(e.category(), e))?;
            println!(
                "exported unit `{}` ({} on {}, S {:.3}) to {} with manifest {}",
                m.name,
                &m.content_hash[..12],
                m.task,
                m.scores.score,
                out.display(),
                sdkre::share::manifest_path(&out).display()
            );
            Ok(())
        }
        KbCmd::ImportUnit { file, kb } => {
            let (m, _) =
                sdkre::share::read_manifest(&file).map_err(|e| Failure::work(e.category(), e))?;
            let other = KnowledgeBase::from_records(vec![sdkre::share::record_of(&m)]);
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
        KbCmd::Push(a) => super::share::push(a),
        KbCmd::Pull(a) => super::share::pull(a),
        KbCmd::PushAll(a) => super::share::push_all(a),
        KbCmd::Search(a) => super::share::search(a),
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
