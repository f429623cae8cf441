//! A pulled unit into a knowledge base: the files written beside it, the sandbox's load checks
//! and the task's layout checked, its origin recorded; optionally transferred to another task.

use std::path::{Path, PathBuf};

use super::sign::Trust;
use super::{Pulled, Remote, ShareError, pull};
use crate::compiler::Compiler;
use crate::core::kb::{self, Record, Shared};
use crate::sandbox::{Sandbox, SandboxLimits};
use crate::share::{Manifest, manifest_path, open_unit, record_of};

/// How `kb pull` takes a unit.
#[derive(Clone, Debug)]
pub struct PullOptions {
    /// Public keys whose signatures are accepted.
    pub trust: Trust,
    /// Take an unsigned unit (marked unsigned in the KB).
    pub allow_unsigned: bool,
    /// The task the unit is for (default: the one its manifest names).
    pub task: Option<String>,
    /// When `task` is another task: recompile the unit's snippet for it.
    pub transfer: bool,
    /// Where the component and its manifest are written.
    pub out_dir: PathBuf,
    /// How to reach the registry.
    pub remote: Remote,
}

/// What a pull left in the knowledge base.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The unit's sdkre manifest as pulled.
    pub manifest: Manifest,
    /// The reference and digest pulled, and the signer.
    pub shared: Shared,
    /// The KB record (for the target task).
    pub record: Record,
    /// The component written (for the target task).
    pub path: PathBuf,
    /// `"added"`, `"merged"` or `"already present"`.
    pub outcome: &'static str,
}

/// Pulls `reference` and adds it to the knowledge base file `kb_path` (created when missing).
///
/// `compiler` is needed only to transfer a unit to another task.
pub fn pull_into_kb(
    reference: &str,
    kb_path: &Path,
    sandbox: &Sandbox,
    compiler: Option<&Compiler>,
    o: &PullOptions,
) -> Result<Imported, ShareError> {
    let p = pull(reference, &o.trust, o.allow_unsigned, &o.remote)?;
    let m = &p.manifest;
    let target = o.task.clone().unwrap_or_else(|| m.task.clone());
    let spec = crate::share::spec_of(&target)?;
    let other_task = spec.name != m.task;
    let layout = spec.layout().hash;
    if !other_task && layout != m.layout_hash {
        return Err(ShareError::Layout(format!(
            "{reference}: unit `{}` was built for {}'s layout {}, this task's layout is {} (its rows changed since)",
            m.name,
            m.task,
            &m.layout_hash[..12.min(m.layout_hash.len())],
            &layout[..12]
        )));
    }
    if other_task && !o.transfer {
        return Err(ShareError::Layout(format!(
            "{reference}: unit `{}` is for task {}, not {}: its component reads {}'s rows. \
             Pass --transfer to recompile its snippet for {} (it must use only fields {} has)",
            m.name, m.task, spec.name, m.task, spec.name, spec.name
        )));
    }
    // The component as shared must pass the sandbox's load checks for its own task; one that
    // does not leaves no file behind.
    let src_path = o
        .out_dir
        .join(format!("{}-{}.wasm", m.name, &m.content_hash[..12]));
    write_unit(&src_path, m, &p.wasm)?;
    let limits = SandboxLimits::default();
    if let Err(e) = open_unit(&src_path, &m.task, sandbox, limits.clone()) {
        let _ = std::fs::remove_file(&src_path);
        let _ = std::fs::remove_file(manifest_path(&src_path));
        return Err(e.into());
    }
    let shared = Shared {
        reference: p.reference.clone(),
        digest: p.digest.clone(),
        signer: p.signer.clone(),
        unsigned: p.signer.is_none(),
        transferred_from: other_task.then(|| m.task.clone()),
        at: kb::now(),
    };
    let (record, path) = if other_task {
        transfer(&p, &spec.name, &o.out_dir, sandbox, compiler, limits)?
    } else {
        (record_of(m), src_path)
    };
    let record = Record {
        shared: Some(shared.clone()),
        ..record
    };
    let outcome = kb::update(kb_path, |b| {
        if let Some(r) = b.get(&record.hash)
            && r.hash == record.hash
            && r.shared.as_ref().is_some_and(|s| s.digest == shared.digest)
        {
            return "already present";
        }
        match b.merge(&kb::KnowledgeBase::from_records(vec![record.clone()])) {
            (1, _) => "added",
            _ => "merged",
        }
    })
    .map_err(|e| ShareError::Io(e.to_string()))?;
    Ok(Imported {
        manifest: p.manifest.clone(),
        shared,
        record,
        path,
        outcome,
    })
}

fn write_unit(path: &Path, m: &Manifest, wasm: &[u8]) -> Result<(), ShareError> {
    let io = |e: std::io::Error| ShareError::Io(format!("{}: {e}", path.display()));
    crate::util::atomic::write(path, wasm).map_err(io)?;
    crate::util::atomic::write(
        &manifest_path(path),
        serde_json::to_string_pretty(m).expect("json").as_bytes(),
    )
    .map_err(io)
}

/// The unit's snippet compiled for `task` and checked there: its record and component.
fn transfer(
    p: &Pulled,
    task: &str,
    out_dir: &Path,
    sandbox: &Sandbox,
    compiler: Option<&Compiler>,
    limits: SandboxLimits,
) -> Result<(Record, PathBuf), ShareError> {
    let m = &p.manifest;
    let compiler = compiler.ok_or_else(|| {
        ShareError::Input("transferring a unit to another task needs the compiler".into())
    })?;
    let mut record = record_of(m);
    record.task = task.to_string();
    record.hash = kb::content_hash(task, &m.name, &m.snippet);
    let path = out_dir.join(format!("{}-{}.wasm", m.name, &record.hash[..12]));
    crate::share::export(&record, compiler, &path).map_err(|e| match e {
        crate::share::UnitError::Compile(c) => ShareError::Layout(format!(
            "unit `{}` from {} does not compile for {task}: {c}",
            m.name, m.task
        )),
        other => ShareError::Unit(other),
    })?;
    open_unit(&path, task, sandbox, limits)?;
    Ok((record, path))
}
