//! What every stage of one iteration's candidates needs, passed as one value: the iteration,
//! its prompt, the task's target and own trainer, and the tools (compiler, sandbox, events).

use super::{Event, PromptFile};
use crate::compiler::{Compiler, Target};
use crate::sandbox::Sandbox;

/// The tools a candidate is built and trained with.
#[derive(Clone, Copy)]
pub struct Tools<'a> {
    /// The compiler (and its cache).
    pub compiler: &'a Compiler,
    /// The sandbox components load into.
    pub sandbox: &'a Sandbox,
    /// Where progress is told.
    pub events: &'a (dyn Fn(Event<'_>) + Sync),
}

/// One iteration's candidates' shared inputs.
#[derive(Clone, Copy)]
pub(super) struct Ctx<'a> {
    /// The iteration.
    pub(super) i: u32,
    /// Its prompt (the units it showed are what a reply's code may name).
    pub(super) prompt: &'a PromptFile,
    /// The task's target.
    pub(super) target: &'a Target,
    /// The task file's own trainer, read once with the task: it trains every candidate
    /// instead of sdkre's PPO.
    pub(super) trainer: Option<&'a sdkre_tasks::Trainer>,
    /// The tools.
    pub(super) tools: Tools<'a>,
    /// The trajectory bank candidates are screened on, when the run screens.
    pub(super) bank: Option<&'a crate::screen::Bank>,
}

impl Ctx<'_> {
    /// Tells an event.
    pub(super) fn event(&self, e: Event<'_>) {
        (self.tools.events)(e)
    }
}
