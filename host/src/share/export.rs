//! Exporting a knowledge-base record as a `unit` component with its manifest.

use std::path::Path;

use super::{MANIFEST_FORMAT, Manifest, UnitError, manifest_path, spec_of};
use crate::compiler::{CompileError, Compiler, Target};
use crate::core::kb::Record;

/// Compiles a KB record into `out` (a `unit` component) and writes its manifest beside it.
pub fn export(record: &Record, compiler: &Compiler, out: &Path) -> Result<Manifest, UnitError> {
    let spec = spec_of(&record.task)?;
    let source = crate::core::snippet::unit_source(&record.name, &record.snippet).map_err(|e| {
        UnitError::Compile(CompileError::Unit(format!("unit `{}`: {e}", record.name)))
    })?;
    let compiled = compiler.compile_unit(&record.name, &source, &Target::of(&spec))?;
    let m = Manifest {
        format: MANIFEST_FORMAT.into(),
        name: record.name.clone(),
        task: record.task.clone(),
        layout_hash: spec.layout().hash,
        content_hash: record.hash.clone(),
        wasm_sha256: crate::util::hash::sha256_hex(&[&compiled.wasm]),
        snippet: record.snippet.clone(),
        expr: record.expr.clone(),
        scores: record.mean,
        reuse_count: record.reuse_count,
        first_found: record.first_found.clone(),
        last_found: record.last_found.clone(),
        sdkre_version: env!("CARGO_PKG_VERSION").into(),
    };
    let io = |e: std::io::Error| UnitError::Io(format!("{}: {e}", out.display()));
    crate::util::atomic::write(out, &compiled.wasm).map_err(io)?;
    crate::util::atomic::write(
        &manifest_path(out),
        serde_json::to_string_pretty(&m).expect("json").as_bytes(),
    )
    .map_err(io)?;
    Ok(m)
}
