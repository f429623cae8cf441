//! `sdkre kb push|pull|push-all|search`, `kb list REPO`, and `sdkre key`: knowledge-base units
//! shared through OCI registries, signed.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use serde_json::json;

use super::common::{Failure, Outcome, compiler, print_json};
use sdkre::core::kb::KnowledgeBase;
use sdkre::core::score::Tier;
use sdkre::share::registry::{
    self, PullOptions, Remote, ShareError,
    sign::{Key, Trust, default_key_path, default_trust_path},
};

/// How to reach a registry.
#[derive(Args, Clone, Debug, Default)]
pub struct RemoteArgs {
    /// Plain HTTP to a registry that is not on loopback (loopback registries use it unless
    /// --tls).
    #[arg(long, conflicts_with = "tls")]
    pub plain_http: bool,
    /// HTTPS to a loopback registry too.
    #[arg(long)]
    pub tls: bool,
    /// Connect and read timeout in seconds (default 20, or SDKRE_REGISTRY_TIMEOUT).
    #[arg(long)]
    pub timeout: Option<f64>,
}

impl RemoteArgs {
    /// The registry options.
    pub fn remote(&self) -> Remote {
        let mut r = Remote {
            plain_http: self.plain_http,
            tls: self.tls,
            ..Remote::default()
        };
        if let Some(t) = self.timeout.filter(|t| *t > 0.0) {
            r.timeout = std::time::Duration::from_secs_f64(t);
        }
        r
    }
}

/// How a pushed unit is signed.
#[derive(Args, Clone, Debug, Default)]
pub struct SignArgs {
    /// The signing key (default: SDKRE_SIGNING_KEY, else ~/.config/sdkre/key.toml).
    #[arg(long)]
    pub key: Option<PathBuf>,
    /// Push without a signature (pullers then need --allow-unsigned).
    #[arg(long, conflicts_with = "key")]
    pub unsigned: bool,
}

impl SignArgs {
    fn key(&self) -> Result<Option<Key>, Failure> {
        if self.unsigned {
            return Ok(None);
        }
        let path = self
            .key
            .clone()
            .or_else(|| std::env::var_os("SDKRE_SIGNING_KEY").map(PathBuf::from))
            .unwrap_or_else(default_key_path);
        Key::load(&path).map(Some).map_err(share_err)
    }
}

/// How a pulled unit is trusted.
#[derive(Args, Clone, Debug, Default)]
pub struct TrustArgs {
    /// The trust file of accepted public keys (default: ~/.config/sdkre/trust.toml).
    #[arg(long)]
    pub trust: Option<PathBuf>,
    /// Take units without a signature (marked unsigned in the knowledge base).
    #[arg(long)]
    pub allow_unsigned: bool,
}

impl TrustArgs {
    /// The trust file's keys.
    pub fn trust(&self) -> Result<Trust, Failure> {
        let p = self.trust.clone().unwrap_or_else(default_trust_path);
        Trust::load(&p).map_err(share_err)
    }
}

/// `sdkre key` subcommands.
#[derive(Subcommand)]
pub enum KeyCmd {
    /// Make an ed25519 signing key (and its public half, NAME.pub.toml, to share).
    New {
        /// The name signatures carry (default: USER@HOST).
        #[arg(long)]
        name: Option<String>,
        /// The key file (default: ~/.config/sdkre/key.toml).
        #[arg(short, long)]
        out: Option<PathBuf>,
    },
    /// Add the public keys of a NAME.pub.toml to a trust file.
    Trust {
        /// A public key file (`sdkre key new` writes one beside each key).
        public: PathBuf,
        /// The trust file (default: ~/.config/sdkre/trust.toml).
        #[arg(long)]
        trust: Option<PathBuf>,
    },
}

/// `sdkre kb push`.
#[derive(Args)]
pub struct PushArgs {
    /// `[U.wasm] REGISTRY/REPO:TAG`: a component from `kb export-unit` (its manifest beside it),
    /// or only the reference with --kb and --unit.
    #[arg(num_args = 1..=2, required = true)]
    pub targets: Vec<String>,
    /// A knowledge base to push a record of (with --unit).
    #[arg(long, requires = "unit")]
    pub kb: Option<PathBuf>,
    /// The record (hash prefix or unit name).
    #[arg(long, requires = "kb")]
    pub unit: Option<String>,
    #[command(flatten)]
    pub sign: SignArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sdkre kb pull`.
#[derive(Args)]
pub struct PullArgs {
    /// REGISTRY/REPO:TAG or REGISTRY/REPO@sha256:DIGEST.
    pub reference: String,
    /// The knowledge base to add the unit to (created when missing).
    #[arg(long)]
    pub kb: PathBuf,
    /// The task to use it on (default: the one it was shared for).
    #[arg(long)]
    pub task: Option<String>,
    /// With --task naming another task: recompile the unit's snippet for it.
    #[arg(long, requires = "task")]
    pub transfer: bool,
    /// Where the component and its manifest go (default: units/ beside the knowledge base).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub trust: TrustArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sdkre kb push-all`.
#[derive(Args)]
pub struct PushAllArgs {
    /// The knowledge base.
    #[arg(long)]
    pub kb: PathBuf,
    /// REGISTRY/REPO: each unit goes to the tag TASK.NAME.HASH.
    #[arg(long)]
    pub repo: String,
    /// Only records of this tier or better (core, auxiliary, invalid).
    #[arg(long, default_value = "core", value_parser = ["core", "auxiliary", "invalid"])]
    pub min_tier: String,
    /// Only this task's records.
    #[arg(long)]
    pub task: Option<String>,
    #[command(flatten)]
    pub sign: SignArgs,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `sdkre kb search`.
#[derive(Args)]
pub struct SearchArgs {
    /// REGISTRY/REPO.
    pub repo: String,
    /// Only units for this task.
    #[arg(long)]
    pub task: Option<String>,
    /// Only units whose name contains this.
    #[arg(long)]
    pub name: Option<String>,
    /// Only units with at least this mean score.
    #[arg(long)]
    pub min_score: Option<f64>,
    #[command(flatten)]
    pub remote: RemoteArgs,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn share_err(e: ShareError) -> Failure {
    Failure::work(e.category(), e)
}

/// Runs `sdkre key`.
pub fn key(k: KeyCmd) -> Outcome {
    match k {
        KeyCmd::New { name, out } => {
            let name = name.unwrap_or_else(default_signer);
            let path = out.unwrap_or_else(default_key_path);
            let key = Key::generate(&name);
            let pubp = key.save(&path).map_err(share_err)?;
            println!(
                "signing key `{name}` written to {} (owner-only)",
                path.display()
            );
            println!(
                "public key {} in {}: others trust it with `sdkre key trust {}`",
                key.public().public,
                pubp.display(),
                pubp.display()
            );
            Ok(())
        }
        KeyCmd::Trust { public, trust } => {
            let path = trust.unwrap_or_else(default_trust_path);
            for k in Trust::read_public(&public).map_err(share_err)? {
                let new = Trust::add_to_file(&path, &k).map_err(share_err)?;
                println!(
                    "{} `{}` ({}) in {}",
                    if new { "trusted" } else { "already trusted:" },
                    k.name,
                    k.public,
                    path.display()
                );
            }
            Ok(())
        }
    }
}

fn default_signer() -> String {
    let user = std::env::var("USER").unwrap_or_else(|_| "sdkre".into());
    let host = std::fs::read_to_string("/etc/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default();
    if host.is_empty() {
        user
    } else {
        format!("{user}@{host}")
    }
}

/// Runs `sdkre kb push`.
pub fn push(a: PushArgs) -> Outcome {
    let (file, reference) = match a.targets.as_slice() {
        [r] => (None, r.clone()),
        [f, r] => (Some(PathBuf::from(f)), r.clone()),
        _ => unreachable!("clap takes one or two"),
    };
    let key = a.sign.key()?;
    let tmp = tempfile::tempdir().map_err(|e| Failure::work("io", e))?;
    let wasm = match (&file, &a.kb, &a.unit) {
        (Some(f), None, None) => f.clone(),
        (None, Some(kb), Some(id)) => export_record(kb, id, tmp.path())?,
        (Some(_), Some(_), _) => {
            return Err(Failure::usage(
                "push either a component file or --kb with --unit, not both",
            ));
        }
        _ => {
            return Err(Failure::usage(
                "name the unit: `kb push U.wasm REF`, or `kb push REF --kb FILE --unit NAME`",
            ));
        }
    };
    let pushed = push_file(&wasm, &reference, key.as_ref(), &a.remote.remote())?;
    if a.json {
        print_json(&pushed);
    } else {
        print_pushed(&pushed);
    }
    Ok(())
}

fn print_pushed(p: &serde_json::Value) {
    println!(
        "pushed unit `{}` ({}) to {} as {}; {}",
        p["name"].as_str().unwrap_or(""),
        p["task"].as_str().unwrap_or(""),
        p["reference"].as_str().unwrap_or(""),
        p["digest"].as_str().unwrap_or(""),
        match p["signature_tag"].as_str() {
            Some(t) => format!(
                "signed by `{}` (tag {t})",
                p["signer"].as_str().unwrap_or("")
            ),
            None => "UNSIGNED (pullers need --allow-unsigned)".into(),
        }
    );
}

/// A record exported to a component in `dir`.
fn export_record(kb: &Path, id: &str, dir: &Path) -> Result<PathBuf, Failure> {
    let base = KnowledgeBase::load(kb).map_err(|e| Failure::work("kb", e))?;
    let r = super::kb::find_record(&base, id, kb)?;
    let c = compiler().map_err(|e| Failure::work(e.category(), e))?;
    let out = dir.join(format!("{}.wasm", r.name));
    sdkre::share::export(r, &c, &out).map_err(|e| Failure::work(e.category(), e))?;
    Ok(out)
}

/// Checks a unit component as a puller will (manifest, hashes, the sandbox's load checks, its
/// task's layout) and pushes it.
fn push_file(
    wasm: &Path,
    reference: &str,
    key: Option<&Key>,
    remote: &Remote,
) -> Result<serde_json::Value, Failure> {
    let (m, bytes) =
        sdkre::share::read_manifest(wasm).map_err(|e| Failure::work(e.category(), e))?;
    let sandbox = sdkre::sandbox::Sandbox::new().map_err(|e| Failure::work("setup", e))?;
    sdkre::share::open_unit(wasm, &m.task, &sandbox, Default::default())
        .map_err(|e| Failure::work(e.category(), e))?;
    let p = registry::push(reference, &m, &bytes, key, remote).map_err(share_err)?;
    Ok(json!({
        "name": m.name,
        "task": m.task,
        "reference": p.reference,
        "digest": p.digest,
        "signature_tag": p.signature_tag,
        "signer": key.map(|k| k.name.clone()),
    }))
}

/// Runs `sdkre kb pull`.
pub fn pull(a: PullArgs) -> Outcome {
    let opts = PullOptions {
        trust: a.trust.trust()?,
        allow_unsigned: a.trust.allow_unsigned,
        task: a.task.clone(),
        transfer: a.transfer,
        out_dir: a.out.clone().unwrap_or_else(|| units_dir(&a.kb)),
        remote: a.remote.remote(),
    };
    let got = pull_one(&a.reference, &a.kb, &opts)?;
    if a.json {
        print_json(&got);
    } else {
        print_pulled(&got, &a.kb);
    }
    Ok(())
}

/// `units/` beside a knowledge base file.
pub fn units_dir(kb: &Path) -> PathBuf {
    kb.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .join("units")
}

/// Pulls one unit into a knowledge base; what happened, as JSON.
pub fn pull_one(
    reference: &str,
    kb: &Path,
    opts: &PullOptions,
) -> Result<serde_json::Value, Failure> {
    let sandbox = sdkre::sandbox::Sandbox::new().map_err(|e| Failure::work("setup", e))?;
    let c = if opts.transfer {
        Some(compiler().map_err(|e| Failure::work(e.category(), e))?)
    } else {
        None
    };
    let i = registry::pull_into_kb(reference, kb, &sandbox, c.as_ref(), opts).map_err(share_err)?;
    Ok(json!({
        "reference": i.shared.reference,
        "digest": i.shared.digest,
        "signer": i.shared.signer,
        "unsigned": i.shared.unsigned,
        "name": i.record.name,
        "task": i.record.task,
        "transferred_from": i.shared.transferred_from,
        "hash": i.record.hash,
        "score": i.record.mean.score,
        "component": i.path,
        "outcome": i.outcome,
    }))
}

pub fn print_pulled(v: &serde_json::Value, kb: &Path) {
    let from = match v["signer"].as_str() {
        Some(s) => format!("signed by `{s}` (trusted)"),
        None => "UNSIGNED (taken with --allow-unsigned; marked so in the knowledge base)".into(),
    };
    let transfer = v["transferred_from"]
        .as_str()
        .map_or(String::new(), |t| format!(", transferred from {t}"));
    println!(
        "pulled unit `{}` for {}{transfer} (S {:.3}) from {}, {from}: {} in {}; component {}",
        v["name"].as_str().unwrap_or(""),
        v["task"].as_str().unwrap_or(""),
        v["score"].as_f64().unwrap_or(f64::NAN),
        v["reference"].as_str().unwrap_or(""),
        v["outcome"].as_str().unwrap_or(""),
        kb.display(),
        v["component"].as_str().unwrap_or(""),
    );
}

/// Runs `sdkre kb push-all`.
pub fn push_all(a: PushAllArgs) -> Outcome {
    let key = a.sign.key()?;
    let rank = |t: Tier| match t {
        Tier::Core => 2,
        Tier::Auxiliary => 1,
        Tier::Invalid => 0,
    };
    let min = match a.min_tier.as_str() {
        "core" => 2,
        "auxiliary" => 1,
        _ => 0,
    };
    let base = KnowledgeBase::load(&a.kb).map_err(|e| Failure::work("kb", e))?;
    let records: Vec<_> = base
        .top_k(a.task.as_deref(), usize::MAX)
        .into_iter()
        .filter(|r| rank(r.tier()) >= min)
        .collect();
    if records.is_empty() {
        return Err(Failure::work(
            "kb",
            format!(
                "no record of tier {} or better in {}",
                a.min_tier,
                a.kb.display()
            ),
        ));
    }
    let repo = registry::parse_repository(&a.repo).map_err(share_err)?;
    let c = compiler().map_err(|e| Failure::work(e.category(), e))?;
    let tmp = tempfile::tempdir().map_err(|e| Failure::work("io", e))?;
    let remote = a.remote.remote();
    let mut out = Vec::new();
    for r in records {
        let wasm = tmp
            .path()
            .join(format!("{}-{}.wasm", r.name, &r.hash[..12]));
        sdkre::share::export(r, &c, &wasm).map_err(|e| Failure::work(e.category(), e))?;
        let reference = format!(
            "{}/{}:{}",
            repo.registry(),
            repo.repository(),
            registry::unit_tag(&r.task, &r.name, &r.hash)
        );
        let p = push_file(&wasm, &reference, key.as_ref(), &remote)?;
        if !a.json {
            print_pushed(&p);
        }
        out.push(p);
    }
    if a.json {
        print_json(&serde_json::Value::Array(out));
    } else {
        println!("{} unit(s) pushed to {}", out.len(), a.repo);
    }
    Ok(())
}

/// Runs `sdkre kb search` (and `kb list REPO`, with no filter).
pub fn search(a: SearchArgs) -> Outcome {
    let tags = registry::tags(&a.repo, &a.remote.remote()).map_err(share_err)?;
    let task = match &a.task {
        Some(t) => Some(
            sdkre_tasks::resolve(t)
                .map(|d| d.spec.name)
                .map_err(|e| Failure::work("input", e))?,
        ),
        None => None,
    };
    let hits: Vec<_> = tags
        .into_iter()
        .filter(|t| {
            task.as_ref()
                .is_none_or(|k| t.task.as_deref() == Some(k.as_ref()))
        })
        .filter(|t| {
            a.name
                .as_ref()
                .is_none_or(|n| t.name.as_ref().is_some_and(|m| m.contains(n.as_str())))
        })
        .filter(|t| a.min_score.is_none_or(|s| t.score.is_some_and(|x| x >= s)))
        .collect();
    if a.json {
        print_json(&serde_json::to_value(&hits).expect("json"));
        return Ok(());
    }
    println!("{} unit(s) in {}", hits.len(), a.repo);
    println!(
        "{:<40} {:<24} {:<14} {:>6}  {:<8} digest",
        "tag", "unit", "task", "S", "signed"
    );
    for t in hits {
        println!(
            "{:<40} {:<24} {:<14} {:>6}  {:<8} {}",
            t.tag,
            t.name.as_deref().unwrap_or("?"),
            t.task.as_deref().unwrap_or("?"),
            t.score.map_or("?".into(), |s| format!("{s:.3}")),
            if t.signed { "yes" } else { "no" },
            &t.digest[..t.digest.len().min(19)]
        );
    }
    Ok(())
}
