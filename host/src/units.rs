//! Knowledge-base units shared as `unit` components, and rewards composed from them.
//!
//! `export` compiles a record's standalone snippet into a component of the `unit` world and
//! writes a manifest beside it (`NAME.wasm` → `NAME.json`): name, task, layout hash, the
//! record's content hash, the component's SHA-256, the snippet, scores, origins and the sdkre
//! version. `open` refuses a unit whose manifest is missing or malformed, whose component bytes
//! or snippet do not match their hashes, or whose name, task or layout disagree with the
//! component or the task. A composition (`.toml`: the task and `[[unit]] path, weight`) is a
//! reward like any other: each unit runs in its own sandbox instance with its own limits, the
//! total is the weighted sum, and the dictionary holds every unit's weighted value.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::compile::{CompileError, Compiler, Target};
use crate::kb::{Origin, Record, Scores};
use crate::reward::{RewardError, RewardFn, RewardOutput, check_output};
use crate::sandbox::{Sandbox, SandboxLimits, UnitInstance, UnitPlugin};

/// The manifest format tag.
pub const MANIFEST_FORMAT: &str = "sdkre-unit-v1";

/// What travels beside a unit component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Format tag.
    pub format: String,
    /// Unit name.
    pub name: String,
    /// Task identifier.
    pub task: String,
    /// Layout hash of the task's rows.
    pub layout_hash: String,
    /// The knowledge-base content hash of (task, name, snippet).
    pub content_hash: String,
    /// SHA-256 of the component bytes.
    pub wasm_sha256: String,
    /// The standalone snippet.
    pub snippet: String,
    /// The unit's expression.
    pub expr: String,
    /// Mean scores in the knowledge base it came from.
    pub scores: Scores,
    /// Times it was found again there.
    pub reuse_count: u32,
    /// Where it was first found.
    pub first_found: Origin,
    /// Where it was last found.
    pub last_found: Origin,
    /// The sdkre version that exported it.
    pub sdkre_version: String,
}

/// Why a unit could not be exported, opened or composed.
#[derive(Debug, thiserror::Error)]
pub enum UnitError {
    /// The snippet did not compile.
    #[error(transparent)]
    Compile(#[from] CompileError),
    /// The component or its manifest was refused.
    #[error(transparent)]
    Reward(#[from] RewardError),
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
}

impl UnitError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            UnitError::Compile(e) => e.category(),
            UnitError::Reward(e) => e.category(),
            UnitError::Io(_) => "io",
        }
    }
}

fn refuse(path: &Path, why: impl std::fmt::Display) -> UnitError {
    UnitError::Reward(RewardError::Load {
        message: format!("{}: {why}", path.display()),
    })
}

/// The manifest path of a unit component.
pub fn manifest_path(wasm: &Path) -> PathBuf {
    wasm.with_extension("json")
}

fn spec_of(task: &str) -> Result<sdkre_tasks::TaskSpec, UnitError> {
    sdkre_tasks::entry(task)
        .map(|e| (e.spec)())
        .map_err(|e| UnitError::Io(e.to_string()))
}

/// Compiles a KB record into `out` (a `unit` component) and writes its manifest beside it.
pub fn export(record: &Record, compiler: &Compiler, out: &Path) -> Result<Manifest, UnitError> {
    let spec = spec_of(&record.task)?;
    let compiled = compiler.compile_unit(&record.name, &record.snippet, &Target::of(&spec))?;
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        name: record.name.clone(),
        task: record.task.clone(),
        layout_hash: spec.layout().hash,
        content_hash: record.hash.clone(),
        wasm_sha256: crate::hash::sha256_hex(&[&compiled.wasm]),
        snippet: record.snippet.clone(),
        expr: record.expr.clone(),
        scores: record.mean,
        reuse_count: record.reuse_count,
        first_found: record.first_found.clone(),
        last_found: record.last_found.clone(),
        sdkre_version: env!("CARGO_PKG_VERSION").into(),
    };
    let io = |e: std::io::Error| UnitError::Io(format!("{}: {e}", out.display()));
    crate::atomic::write(out, &compiled.wasm).map_err(io)?;
    crate::atomic::write(
        &manifest_path(out),
        serde_json::to_string_pretty(&m).expect("json").as_bytes(),
    )
    .map_err(io)?;
    Ok(m)
}

/// Reads and checks a unit's manifest against its component bytes.
pub fn read_manifest(path: &Path) -> Result<(Manifest, Vec<u8>), UnitError> {
    let bytes = std::fs::read(path)
        .map_err(|e| UnitError::Io(format!("cannot read {}: {e}", path.display())))?;
    let mp = manifest_path(path);
    let text = std::fs::read_to_string(&mp).map_err(|e| {
        refuse(
            path,
            format!(
                "no manifest {} ({e}); a shared unit needs its manifest",
                mp.display()
            ),
        )
    })?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| refuse(&mp, format!("not a unit manifest: {e}")))?;
    if m.format != MANIFEST_FORMAT {
        return Err(refuse(
            &mp,
            format!(
                "format `{}`, this sdkre reads `{MANIFEST_FORMAT}`",
                m.format
            ),
        ));
    }
    if crate::hash::sha256_hex(&[&bytes]) != m.wasm_sha256 {
        return Err(refuse(
            path,
            "the component does not match its manifest's hash (tampered or replaced)",
        ));
    }
    if crate::kb::content_hash(&m.task, &m.name, &m.snippet) != m.content_hash {
        return Err(refuse(
            &mp,
            "the snippet does not match the manifest's content hash (tampered)",
        ));
    }
    Ok((m, bytes))
}

/// Opens a shared unit for a task: manifest, hashes, and component info all checked.
pub fn open(
    path: &Path,
    task: &str,
    sandbox: &Sandbox,
    limits: SandboxLimits,
) -> Result<(UnitPlugin, Manifest), UnitError> {
    let (m, bytes) = read_manifest(path)?;
    let plugin = sandbox.load_unit(&bytes, limits)?;
    let i = plugin.info();
    if i.name != m.name || i.task != m.task || i.layout_hash != m.layout_hash {
        return Err(refuse(
            path,
            format!(
                "the component reports unit `{}` for `{}`, its manifest `{}` for `{}`",
                i.name, i.task, m.name, m.task
            ),
        ));
    }
    let layout = spec_of(task)?.layout();
    plugin.check_layout(task, &layout.hash, layout.row_width)?;
    Ok((plugin, m))
}

/// A composition file: a task and weighted unit components.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Composition {
    /// Task identifier.
    pub task: String,
    /// The units.
    pub unit: Vec<ComposedUnit>,
}

/// One unit of a composition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComposedUnit {
    /// The unit component (its manifest beside it); relative paths are relative to the file.
    pub path: PathBuf,
    /// Its weight in the total.
    pub weight: f32,
}

/// A reward made of unit plugins.
pub struct Composed {
    task: String,
    names: Vec<String>,
    parts: Vec<(UnitInstance, f32)>,
    row_width: usize,
    scratch: Vec<f32>,
}

impl Composed {
    /// Opens every unit of a composition (`base` resolves relative paths).
    pub fn open(
        c: &Composition,
        base: &Path,
        sandbox: &Sandbox,
        limits: SandboxLimits,
    ) -> Result<Composed, UnitError> {
        if c.unit.is_empty() {
            return Err(UnitError::Io(
                "a composition needs at least one unit".into(),
            ));
        }
        let mut names: Vec<String> = Vec::new();
        let mut parts = Vec::new();
        for u in &c.unit {
            if !u.weight.is_finite() {
                return Err(UnitError::Io(format!(
                    "the weight of {} is not finite",
                    u.path.display()
                )));
            }
            let path = if u.path.is_absolute() {
                u.path.clone()
            } else {
                base.join(&u.path)
            };
            let (plugin, _) = open(&path, &c.task, sandbox, limits.clone())?;
            let mut name = plugin.info().name.clone();
            let mut k = 2;
            while names.contains(&name) {
                name = format!("{}_{k}", plugin.info().name);
                k += 1;
            }
            names.push(name);
            parts.push((plugin.instance(), u.weight));
        }
        let row_width = parts[0].0.plugin().info().row_width;
        Ok(Composed {
            task: c.task.clone(),
            names,
            parts,
            row_width,
            scratch: Vec::new(),
        })
    }

    /// Reads a composition file and opens it.
    pub fn open_file(
        path: &Path,
        sandbox: &Sandbox,
        limits: SandboxLimits,
    ) -> Result<Composed, UnitError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| UnitError::Io(format!("cannot read {}: {e}", path.display())))?;
        let c: Composition = toml::from_str(&text)
            .map_err(|e| UnitError::Io(format!("{} is not a composition: {e}", path.display())))?;
        Composed::open(&c, path.parent().unwrap_or(Path::new(".")), sandbox, limits)
    }
}

impl Composed {
    /// The task the units are for.
    pub fn task(&self) -> &str {
        &self.task
    }
}

impl RewardFn for Composed {
    fn units(&self) -> &[String] {
        &self.names
    }

    fn row_width(&self) -> usize {
        self.row_width
    }

    fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        out.n_envs = n_envs;
        out.total.clear();
        out.total.resize(n_envs, 0.0);
        out.units.clear();
        out.units.reserve(self.parts.len() * n_envs);
        for (inst, w) in &mut self.parts {
            inst.compute(obs, n_envs, &mut self.scratch)?;
            for (t, v) in out.total.iter_mut().zip(&self.scratch) {
                *t += *w * v;
            }
            out.units.extend(self.scratch.iter().map(|v| *w * v));
        }
        check_output(&self.names, n_envs, &out.total, &out.units)
    }
}

/// The KB record a shared unit carries (its origins and scores as exported).
pub fn record_of(m: &Manifest) -> Record {
    Record {
        hash: m.content_hash.clone(),
        name: m.name.clone(),
        task: m.task.clone(),
        snippet: m.snippet.clone(),
        expr: m.expr.clone(),
        mean: m.scores,
        last: m.scores,
        reuse_count: m.reuse_count,
        prompt_uses: 0,
        first_found: m.first_found.clone(),
        last_found: m.last_found.clone(),
    }
}
