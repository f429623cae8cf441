//! Native builds of reward sources: the same source as the sandboxed component, compiled into
//! this binary against the SDK's native `Obs` views. They are the reference the sandbox is
//! checked against and the baseline of the benchmarks; only trusted sources (the human rewards
//! in `guests/human/`) are built this way.

use sdkre_sdk::{RewDict, RewardObs, compute_batch};

use crate::reward::{RewardError, RewardFn, RewardOutput, check_output};

/// A reward function compiled natively. `F` is the function's own type, so the per-env call is
/// inlined into the batch loop just as it is inside a component.
pub struct NativeReward<O: RewardObs, F = fn(&O) -> (f32, RewDict)> {
    f: F,
    _obs: std::marker::PhantomData<fn(&O)>,
    units: Vec<String>,
    names: Vec<&'static str>,
    total: Vec<f32>,
    values: Vec<f32>,
}

impl<O: RewardObs, F: Fn(&O) -> (f32, RewDict)> NativeReward<O, F> {
    /// A native reward with its declared unit names (as the validator finds them in its source).
    pub fn new(f: F, units: &[String]) -> NativeReward<O, F> {
        let names = units
            .iter()
            .map(|u| &*Box::leak(u.clone().into_boxed_str()))
            .collect();
        NativeReward {
            f,
            _obs: std::marker::PhantomData,
            units: units.to_vec(),
            names,
            total: Vec::new(),
            values: Vec::new(),
        }
    }
}

impl<O: RewardObs, F: Fn(&O) -> (f32, RewDict)> RewardFn for NativeReward<O, F> {
    fn units(&self) -> &[String] {
        &self.units
    }

    fn row_width(&self) -> usize {
        O::WIDTH
    }

    fn compute(
        &mut self,
        obs: &[f32],
        n_envs: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        compute_batch::<O, _>(
            &self.f,
            &self.names,
            obs,
            n_envs,
            &mut self.total,
            &mut self.values,
        )
        .map_err(|message| RewardError::Shape { message })?;
        check_output(&self.units, n_envs, &self.total, &self.values)?;
        out.n_envs = n_envs;
        std::mem::swap(&mut out.total, &mut self.total);
        std::mem::swap(&mut out.units, &mut self.values);
        Ok(())
    }
}

macro_rules! human {
    ($module:ident, $task:literal, $file:literal) => {
        /// The human-designed reward of the task, built natively.
        #[allow(missing_docs)]
        pub mod $module {
            #[allow(unused_imports)]
            use sdkre_sdk::obs::$module::Obs;
            #[allow(unused_imports)]
            use sdkre_sdk::prelude::*;
            /// The task.
            pub const TASK: &str = $task;
            /// The source, as compiled into components.
            pub const SOURCE: &str = include_str!($file);
            include!($file);
        }
    };
}

/// Why a native human reward could not be built.
#[derive(Debug, thiserror::Error)]
pub enum NativeError {
    /// No native build exists for the task.
    #[error(
        "no native human reward for `{0}` (native builds exist for the built-in tasks' human rewards)"
    )]
    NoHumanReward(String),
    /// The human reward's source did not pass validation.
    #[error("the human reward of `{task}` was refused by the validator:\n{rejection}")]
    Rejected {
        /// The task.
        task: String,
        /// Why.
        rejection: crate::compiler::validate::Rejection,
    },
}

impl NativeError {
    /// `input` for a task without a native build, `validate` for a refused source.
    pub fn category(&self) -> &'static str {
        match self {
            NativeError::NoHumanReward(_) => "input",
            NativeError::Rejected { .. } => "validate",
        }
    }
}

/// The human-designed rewards of `guests/human/`, built natively.
pub mod human {
    use super::{NativeError, NativeReward};
    use crate::reward::RewardFn;

    // One `human!` per file of `guests/human/`, `SOURCES` and `native_of`, listed by the
    // build script.
    include!(concat!(env!("OUT_DIR"), "/human.rs"));

    /// The source of a task's human reward.
    pub fn source(task: &str) -> Option<&'static str> {
        SOURCES.iter().find(|(t, _)| *t == task).map(|(_, s)| *s)
    }

    /// The built-in task whose human reward fits `task` (a task name or a task file), with that
    /// reward's source: the task itself, or for a task file, the built-in task of the same name
    /// when its rows have the same layout (a copy of `humanoid.toml` elsewhere, say).
    pub fn for_task(task: &str) -> Option<(&'static str, &'static str)> {
        let by_name = |name: &str| SOURCES.iter().find(|(t, _)| *t == name).copied();
        if let Some(found) = by_name(task) {
            return Some(found);
        }
        let spec = sdkre_tasks::resolve(task).ok()?.spec;
        let built_in = sdkre_tasks::resolve(&spec.name).ok()?.spec;
        (built_in.layout().hash == spec.layout().hash)
            .then(|| by_name(&spec.name))
            .flatten()
    }

    /// The native build of a task's human reward.
    pub fn native(task: &str) -> Result<Box<dyn RewardFn + Send>, NativeError> {
        let source = source(task).ok_or_else(|| NativeError::NoHumanReward(task.to_string()))?;
        build(task, source)
    }

    /// The native build of `task`'s compiled-in reward function, with the unit names the
    /// validator finds in `source` (the same names a component of that source reports).
    fn build(task: &str, source: &str) -> Result<Box<dyn RewardFn + Send>, NativeError> {
        let units = crate::compiler::validate::validate(source)
            .map_err(|rejection| NativeError::Rejected {
                task: task.to_string(),
                rejection,
            })?
            .units;
        native_of(task, &units).ok_or_else(|| NativeError::NoHumanReward(task.to_string()))
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn a_task_without_a_human_reward_and_a_refused_source_are_told_apart() {
            let e = native("no-such-task").err().unwrap();
            assert_eq!(e.category(), "input");
            assert!(e.to_string().contains("no native human reward"), "{e}");
            let bad = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { unsafe { (0.0, rew_dict! {}) } }";
            let e = build("cart-pole", bad).err().unwrap();
            assert_eq!(e.category(), "validate");
            assert!(e.to_string().contains("[unsafe]"), "{e}");
            assert!(native("cart-pole").is_ok());
        }
    }
}
