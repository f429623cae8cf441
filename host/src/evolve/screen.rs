//! The screen stage (`[search] screen`): after a candidate is compiled and loaded and before it
//! trains, its reward runs sandboxed over the task's trajectory bank ([`crate::screen`]). The
//! verdict goes into its `result.json` and the next prompt's feedback; with `order` the best
//! screened train first, with `drop` those below `screen_min` do not train at all.

use std::path::PathBuf;

use super::candidate::{Ready, error};
use super::context::{Ctx, Tools};
use super::records::ScreenResult;
use super::{CandidateResult, Event, EvolveError, Run, ScreenMode, Stage};
use crate::screen::{Bank, bank, record};

impl Run {
    /// Where the run's bank is: `[search] bank`, or the task's cached one.
    fn bank_path(&self, layout: &str) -> PathBuf {
        let s = &self.config.search;
        s.bank
            .clone()
            .unwrap_or_else(|| bank::cache_path(&self.config.task, layout))
    }

    /// The bank the run screens on, when it screens: read, or (the task's cached one, not there
    /// yet) built with the human reward and written to the cache first.
    pub(super) fn screen_bank(&self, tools: Tools<'_>) -> Result<Option<Bank>, EvolveError> {
        let Some(bank) = self.read_or_build_bank(tools)? else {
            return Ok(None);
        };
        // A bank whose episodes all have one TPS ranks nothing: every screen is undefined.
        let first = bank.header.episodes.first().map_or(f64::NAN, |e| e.tps);
        if bank.header.episodes.iter().all(|e| e.tps == first) {
            let why = format!(
                "the bank of {} cannot rank rewards: every one of its episodes has TPS {first} \
                 (its policies never reach what the TPS counts); build one from policies that \
                 do (`sdkre bank build --from RUN` or a longer --train-steps) and give it with \
                 search.bank",
                bank.header.task
            );
            if self.config.search.screen == ScreenMode::Report {
                (tools.events)(Event::Note(format!("screen: {why}")));
            } else {
                return Err(EvolveError::Config(format!("search.screen: {why}")));
            }
        }
        Ok(Some(bank))
    }

    fn read_or_build_bank(&self, tools: Tools<'_>) -> Result<Option<Bank>, EvolveError> {
        if self.config.search.screen == ScreenMode::Off {
            return Ok(None);
        }
        let task = &self.config.task;
        let def = sdkre_tasks::resolve(task).map_err(|e| EvolveError::Config(e.to_string()))?;
        let layout = def.spec.layout().hash;
        let path = self.bank_path(&layout);
        let bad = |e: crate::screen::ScreenError| EvolveError::Config(e.to_string());
        // A bank the user named must be there; the task's cached one is built on first use.
        if path.exists() || path != bank::cache_path(task, &layout) {
            return Bank::read(&path, task, &layout).map(Some).map_err(bad);
        }
        (tools.events)(Event::Note(format!(
            "screen: no bank of {} yet; building one with the human reward (cached as {})",
            def.spec.name,
            path.display()
        )));
        let opts = record::default_options(task).map_err(bad)?;
        let opened = crate::share::open_reward(
            "human",
            task,
            false,
            tools.sandbox,
            || Ok(tools.compiler.clone()),
            self.config.limits.clone(),
        )
        .map_err(|e| EvolveError::Config(format!("screen: {e}")))?;
        let mut reward = opened.into_fn();
        let mut b = record::build(&opts, record::Policies::Train(reward.as_mut()), &mut |_| {})
            .map_err(bad)?;
        b.write(&path).map_err(bad)?;
        (tools.events)(Event::Note(format!(
            "screen: bank of {} built in {:.1} s ({} episodes)",
            def.spec.name,
            b.header.built.seconds,
            b.header.episodes.len()
        )));
        Ok(Some(b))
    }

    /// Screens a ready candidate on the run's bank: the verdict in `res.screen` (a reward that
    /// fails on the bank's rows is a warning; its training will tell the rest).
    pub(super) fn screen_candidate(
        &self,
        ctx: &Ctx<'_>,
        ready: &mut Ready,
        res: &mut CandidateResult,
    ) {
        let Some(bank) = ctx.bank else { return };
        let t = std::time::Instant::now();
        match crate::screen::screen(bank, ready.reward.as_mut()) {
            Ok(v) => {
                res.screen = Some(ScreenResult {
                    spearman: v.spearman,
                    kendall: v.kendall,
                    paid: v.paid().map(|p| p.name.clone()).collect(),
                    notes: v.paid().filter_map(|p| p.sentence()).collect(),
                    bank: v.bank.clone(),
                    dropped: false,
                });
            }
            Err(e) => res.warnings.push(error(
                Stage::Screen,
                e.category(),
                format!("the reward failed on the bank's rows: {e}"),
            )),
        }
        res.times.screen += t.elapsed().as_secs_f64();
    }
}

/// A candidate's place in the screen's order: its Spearman correlation, one without any last.
pub(super) fn screen_key(res: &CandidateResult) -> f64 {
    res.screen
        .as_ref()
        .and_then(|s| s.spearman)
        .unwrap_or(f64::NEG_INFINITY)
}

/// Whether `drop` keeps a candidate from training, and why.
pub(super) fn dropped(min: f64, res: &CandidateResult) -> Option<String> {
    let s = res.screen.as_ref()?;
    match s.spearman {
        Some(r) if r >= min => None,
        Some(r) => Some(format!(
            "not trained: its returns on the bank rank the episodes' TPS with Spearman {r:.3}, \
             below search.screen_min = {min}"
        )),
        None => Some(format!(
            "not trained: its returns on the bank do not vary with the episodes' TPS (no \
             Spearman correlation), and search.screen_min = {min}"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(spearman: Option<f64>) -> CandidateResult {
        let mut r: CandidateResult = serde_json::from_str(
            r#"{"index": 0, "fitness": null, "best_tps": null, "error": null, "units": [],
                "decouple_stage": 0, "env_steps": 0, "times": {"prompt": 0, "propose": 0,
                "decouple": 0, "compile": 0, "train": 0, "score": 0, "kb": 0}}"#,
        )
        .unwrap();
        r.screen = Some(ScreenResult {
            spearman,
            kendall: None,
            paid: Vec::new(),
            notes: Vec::new(),
            bank: String::new(),
            dropped: false,
        });
        r
    }

    #[test]
    fn drop_keeps_those_at_or_above_the_threshold_and_says_why_for_the_rest() {
        assert_eq!(dropped(0.5, &with(Some(0.5))), None);
        let why = dropped(0.5, &with(Some(0.13))).unwrap();
        assert!(
            why.contains("Spearman 0.130") && why.contains("screen_min = 0.5"),
            "{why}"
        );
        assert!(dropped(-1.0, &with(None)).unwrap().contains("no Spearman"));
        // A candidate that was not screened (it failed on the bank's rows) is not dropped.
        let mut unscreened = with(None);
        unscreened.screen = None;
        assert_eq!(dropped(0.5, &unscreened), None);
        assert!(screen_key(&with(Some(0.2))) > screen_key(&with(None)));
    }
}
