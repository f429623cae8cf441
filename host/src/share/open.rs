//! Opening a reward for a task from what a user names: a reward source (`.rs`, or an LLM reply
//! with a fenced block), a compiled component (`.wasm`), or `human` (the task's human-designed
//! reward, sandboxed like any other, or natively built).

use std::path::Path;

use crate::compiler::{CompileError, Compiler, Target};
use crate::reward::{RewardError, RewardFn};
use crate::sandbox::{Provenance, RewardPlugin, Sandbox, SandboxLimits};

/// Why a reward could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The source did not compile (or was refused).
    #[error(transparent)]
    Compile(#[from] CompileError),
    /// The component could not be loaded or does not fit the task.
    #[error(transparent)]
    Reward(#[from] RewardError),
    /// The file could not be read, or the name means nothing.
    #[error("{0}")]
    Input(String),
}

impl OpenError {
    /// The `error[CATEGORY]` name.
    pub fn category(&self) -> &'static str {
        match self {
            OpenError::Compile(e) => e.category(),
            OpenError::Reward(e) => e.category(),
            OpenError::Input(_) => "input",
        }
    }
}

/// An opened reward: a sandboxed plugin, or a native build of a human reward.
pub enum Opened {
    /// A sandboxed component.
    Plugin(RewardPlugin),
    /// A native build (trusted code only).
    Native(Box<dyn RewardFn + Send>),
    /// A composition of unit plugins.
    Composed(super::Composed),
}

impl Opened {
    /// Unit names.
    pub fn units(&self) -> Vec<String> {
        match self {
            Opened::Plugin(p) => p.info().units.clone(),
            Opened::Native(n) => n.units().to_vec(),
            Opened::Composed(c) => c.units().to_vec(),
        }
    }

    /// A reward function to call (a fresh sandbox instance for plugins).
    pub fn into_fn(self) -> Box<dyn RewardFn + Send> {
        match self {
            Opened::Plugin(p) => Box::new(p.instance()),
            Opened::Native(n) => n,
            Opened::Composed(c) => Box::new(c),
        }
    }
}

/// Opens `what` for `task`: `human`, a `.wasm` component, a `.toml` composition of unit plugins,
/// or anything else as reward source text.
/// `native` runs `human` without the sandbox.
pub fn open_reward(
    what: &str,
    task: &str,
    native: bool,
    sandbox: &Sandbox,
    compiler: impl FnOnce() -> Result<Compiler, CompileError>,
    limits: SandboxLimits,
) -> Result<Opened, OpenError> {
    let spec = sdkre_tasks::resolve(task)
        .map_err(|e| OpenError::Input(e.to_string()))?
        .spec;
    if native {
        if what != "human" {
            return Err(OpenError::Input("--native runs only the built-in human rewards (`--reward human`); candidates always run sandboxed".into()));
        }
        let name = crate::compiler::native::human::for_task(task).map_or(task, |(n, _)| n);
        return match crate::compiler::native::human::native(name) {
            Ok(n) => Ok(Opened::Native(n)),
            Err(crate::compiler::native::NativeError::Rejected { rejection, .. }) => {
                Err(OpenError::Compile(CompileError::Rejected(rejection)))
            }
            Err(e) => Err(OpenError::Input(e.to_string())),
        };
    }
    let target = Target::of(&spec);
    if what.ends_with(".toml") {
        let c =
            super::Composed::open_file(Path::new(what), sandbox, limits).map_err(|e| match e {
                super::UnitError::Compile(c) => OpenError::Compile(c),
                super::UnitError::Reward(r) => OpenError::Reward(r),
                super::UnitError::Io(m) => OpenError::Input(m),
            })?;
        let composed_for = sdkre_tasks::resolve(c.task()).map(|d| d.spec.name);
        if composed_for.as_ref().ok() != Some(&spec.name) {
            return Err(OpenError::Reward(RewardError::Load {
                message: format!(
                    "{what} composes units for task `{}`, not `{task}`",
                    c.task()
                ),
            }));
        }
        return Ok(Opened::Composed(c));
    }
    let (wasm, provenance) = if what == "human" {
        let (_, src) = crate::compiler::native::human::for_task(task)
            .ok_or_else(|| OpenError::Input(format!("no human reward for `{task}`")))?;
        (compiler()?.compile(src, &target)?.wasm, Provenance::Sdkre)
    } else {
        let path = Path::new(what);
        let bytes = std::fs::read(path)
            .map_err(|e| OpenError::Input(format!("cannot read {what}: {e}")))?;
        if bytes.starts_with(b"\0asm") {
            let p = crate::compiler::provenance_of(&bytes);
            (bytes, p)
        } else {
            let text = String::from_utf8(bytes).map_err(|_| {
                OpenError::Input(format!(
                    "{what} is neither a wasm component nor UTF-8 reward source"
                ))
            })?;
            (
                compiler()?.compile_text(&text, &target)?.wasm,
                Provenance::Sdkre,
            )
        }
    };
    // Any component, sdkre's or another toolchain's, is compiled to machine code once per engine
    // and reused from the cache (an 18 MB Python component takes seconds to compile).
    let cwasm = crate::compiler::sdk::default_cache_dir().join("cwasm");
    let plugin = match std::fs::create_dir_all(&cwasm) {
        Ok(()) => sandbox.load_cached(&wasm, limits, provenance, &cwasm)?,
        Err(_) => sandbox.load_as(&wasm, limits, provenance)?,
    };
    let layout = spec.layout();
    plugin.check_layout(&spec.name, &layout.hash, layout.row_width)?;
    Ok(Opened::Plugin(plugin))
}
