//! The manifest that travels beside a unit component, and opening a shared unit with every
//! hash, name, task and layout checked.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{UnitError, refuse, spec_of};
use crate::core::kb::{Origin, Record, Scores};
use crate::sandbox::{Sandbox, SandboxLimits, UnitPlugin};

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

/// The manifest path of a unit component.
pub fn manifest_path(wasm: &Path) -> PathBuf {
    wasm.with_extension("json")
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
    check_manifest(&m, &bytes, path)?;
    Ok((m, bytes))
}

/// Checks a manifest's format and hashes against the component bytes and the snippet; `path`
/// names the unit in messages.
pub fn check_manifest(m: &Manifest, bytes: &[u8], path: &Path) -> Result<(), UnitError> {
    if m.format != MANIFEST_FORMAT {
        return Err(refuse(
            path,
            format!(
                "format `{}`, this sdkre reads `{MANIFEST_FORMAT}`",
                m.format
            ),
        ));
    }
    if crate::util::hash::sha256_hex(&[bytes]) != m.wasm_sha256 {
        return Err(refuse(
            path,
            "the component does not match its manifest's hash (tampered or replaced)",
        ));
    }
    if crate::core::kb::content_hash(&m.task, &m.name, &m.snippet) != m.content_hash {
        return Err(refuse(
            path,
            "the snippet does not match the manifest's content hash (tampered)",
        ));
    }
    Ok(())
}

/// Opens a shared unit for a task: manifest, hashes, and component info all checked.
///
/// `task` is a task name or the path of a task file; the unit must be for that task's layout.
pub fn open_unit(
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
    let spec = spec_of(task)?;
    let layout = spec.layout();
    plugin.check_layout(&spec.name, &layout.hash, layout.row_width)?;
    Ok((plugin, m))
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
        shared: None,
    }
}
