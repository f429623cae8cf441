//! Training end to end on cart-pole: failures mid-run, retries, learning, resume.

use super::*;
use crate::reward::RewardOutput;

/// The native human reward, failing with `error` from call `fail_at` on.
struct FailsLater {
    inner: Box<dyn RewardFn + Send>,
    calls: usize,
    fail_at: usize,
    error: RewardError,
}

impl RewardFn for FailsLater {
    fn units(&self) -> &[String] {
        self.inner.units()
    }
    fn row_width(&self) -> usize {
        self.inner.row_width()
    }
    fn compute(
        &mut self,
        obs: &[f32],
        n: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        self.calls += 1;
        if self.calls >= self.fail_at {
            return Err(self.error.clone());
        }
        self.inner.compute(obs, n, out)
    }
}

/// The native human reward whose calls numbered in `timeouts` (from 1) run past the
/// wall-clock limit, as a loaded machine can make them.
struct TimesOut {
    inner: Box<dyn RewardFn + Send>,
    calls: usize,
    timeouts: Vec<usize>,
}

impl RewardFn for TimesOut {
    fn units(&self) -> &[String] {
        self.inner.units()
    }
    fn row_width(&self) -> usize {
        self.inner.row_width()
    }
    fn compute(
        &mut self,
        obs: &[f32],
        n: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        self.calls += 1;
        if self.timeouts.contains(&self.calls) {
            return Err(RewardError::Timeout { limit_ms: 1 });
        }
        self.inner.compute(obs, n, out)
    }
}

fn times_out(timeouts: &[usize]) -> TimesOut {
    TimesOut {
        inner: crate::compiler::native::human::native("cart-pole").unwrap(),
        calls: 0,
        timeouts: timeouts.to_vec(),
    }
}

/// What a row says about learning (not timings).
fn learnt(r: &IterationLog) -> (f64, f64, Losses, f64) {
    (r.tps, r.total_reward, r.losses, r.approx_kl)
}

#[test]
fn a_timeout_is_retried_once_and_recorded_and_a_second_one_is_final() {
    let clean = train(&small(), &mut times_out(&[]), "t", None, &mut |_| {}).unwrap();
    // 16 calls per iteration: call 20 is in iteration 2, call 45 in iteration 3.
    let mut r = times_out(&[20, 45]);
    let rep = train(&small(), &mut r, "t", None, &mut |_| {}).unwrap();
    assert_eq!(r.calls, 4 * 16 + 2, "each timed-out call was run once more");
    let retries: Vec<u64> = rep.log.iter().map(|r| r.reward_retries).collect();
    assert_eq!(retries, vec![0, 1, 1, 0]);
    assert_eq!(rep.reward_retries(), 2);
    // The retried step is the same step: training goes on exactly as without the timeouts.
    let a: Vec<_> = clean.log.iter().map(learnt).collect();
    let b: Vec<_> = rep.log.iter().map(learnt).collect();
    assert_eq!(a, b);
    // The count reaches the log file, and a row without it still parses.
    let line = serde_json::to_string(&rep.log[1]).unwrap();
    assert!(line.contains("\"reward_retries\":1"), "{line}");
    assert!(
        !serde_json::to_string(&rep.log[0])
            .unwrap()
            .contains("reward_retries")
    );
    // A call that times out again when retried is the reward's failure.
    let e = train(&small(), &mut times_out(&[40, 41]), "t", None, &mut |_| {}).unwrap_err();
    assert_eq!(e.category(), "timeout");
    assert!(matches!(e, TrainError::Reward { iteration: 3, .. }), "{e}");
    // Fuel (or any other trap) is final at once: no second call.
    let mut r = FailsLater {
        inner: crate::compiler::native::human::native("cart-pole").unwrap(),
        calls: 0,
        fail_at: 40,
        error: RewardError::Fuel {
            budget: 1,
            n_envs: 16,
        },
    };
    let e = train(&small(), &mut r, "t", None, &mut |_| {}).unwrap_err();
    assert_eq!((e.category(), r.calls), ("fuel", 40));
}

fn small() -> TrainConfig {
    TrainConfig {
        envs: 16,
        steps: 4 * 256,
        ppo: PpoConfig {
            batch_steps: 256,
            minibatches: 2,
            ..PpoConfig::default()
        },
        ..TrainConfig::default()
    }
}

#[test]
fn a_reward_failing_mid_training_stops_it_with_the_log_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let files = RunFiles {
        resumable: true,
        dir: dir.path().to_path_buf(),
    };
    // 16 calls per iteration: call 40 is in iteration 3.
    let mut r = FailsLater {
        inner: crate::compiler::native::human::native("cart-pole").unwrap(),
        calls: 0,
        fail_at: 40,
        error: RewardError::Stack,
    };
    let mut seen = 0;
    let e = train(&small(), &mut r, "test", Some(&files), &mut |_| seen += 1).unwrap_err();
    assert_eq!(e.category(), "stack");
    assert!(
        matches!(
            e,
            TrainError::Reward {
                iteration: 3,
                env_steps: 512,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(seen, 2);
    let log = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
    assert_eq!(
        log.lines().count(),
        2,
        "the two finished iterations are kept"
    );
    assert!(
        crate::core::score::parse_log(&log).is_ok(),
        "the kept log is scoreable"
    );
}

#[test]
fn training_improves_cart_pole_and_play_reproduces_it() {
    let cfg = TrainConfig {
        steps: 40 * 1024,
        envs: 32,
        ppo: PpoConfig {
            batch_steps: 1024,
            ..PpoConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut r = crate::compiler::native::human::native("cart-pole").unwrap();
    let rep = train(&cfg, r.as_mut(), "human", None, &mut |_| {}).unwrap();
    let first = rep.log[0].tps;
    assert!(
        rep.final_tps() > 3.0 * first,
        "TPS {first} -> {}",
        rep.final_tps()
    );
    let p = play(&rep.policy, 4, 9).unwrap();
    assert!(p.tps > 2.0 * first, "play TPS {}", p.tps);
    // Cart-pole's TPS is the episode's length: the two must agree.
    assert_eq!(p.lengths.len(), p.episodes.len());
    let mean_len = p.lengths.iter().map(|&l| f64::from(l)).sum::<f64>() / 4.0;
    assert_eq!(mean_len, p.tps, "{p:?}");
}

#[test]
fn a_run_stopped_mid_way_resumes_from_its_checkpoint_with_the_optimiser_state() {
    let dir = tempfile::tempdir().unwrap();
    let files = RunFiles {
        resumable: true,
        dir: dir.path().to_path_buf(),
    };
    let cfg = TrainConfig {
        steps: 6 * 256,
        checkpoint_every: 2,
        ..small()
    };
    // 16 calls per iteration: call 70 is in iteration 5, after the checkpoint of iteration 4.
    let mut r = FailsLater {
        inner: crate::compiler::native::human::native("cart-pole").unwrap(),
        calls: 0,
        fail_at: 70,
        error: RewardError::Stack,
    };
    train(&cfg, &mut r, "human", Some(&files), &mut |_| {}).unwrap_err();
    let before = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
    assert_eq!(before.lines().count(), 4);
    // A torn row, as a crash mid-write leaves it.
    std::fs::write(
        dir.path().join("log.jsonl"),
        format!("{before}{{\"iteration\": 5, \"env_st"),
    )
    .unwrap();
    let checkpoint: Policy =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("policy.json")).unwrap())
            .unwrap();
    assert_eq!(checkpoint.iteration, 4);

    let resumed = resume::open(dir.path()).unwrap();
    assert_eq!((resumed.iteration(), resumed.env_steps()), (4, 1024));
    assert_eq!(resumed.reward, "human");
    assert_eq!(resumed.config, cfg);
    assert_eq!(
        resumed.state.policy, checkpoint,
        "state.json holds the same policy"
    );
    let adam_t = |s: &resume::TrainState| serde_json::to_value(&s.adam_actor).unwrap()["t"].clone();
    // 4 iterations x 10 epochs x 2 minibatches of Adam steps so far.
    assert_eq!(adam_t(&resumed.state), 80);
    let mut native = crate::compiler::native::human::native("cart-pole").unwrap();
    let mut rows = Vec::new();
    let rep = resume(resumed, native.as_mut(), &files, &mut |row| {
        rows.push(row.iteration)
    })
    .unwrap();
    assert_eq!(
        rows,
        vec![5, 6],
        "only the iterations after the checkpoint are run"
    );
    assert_eq!(rep.log.len(), 6, "the report covers the whole run");
    let after = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
    assert!(
        after.starts_with(&before),
        "the rows before the checkpoint are kept as they were"
    );
    let its: Vec<u64> = crate::core::score::parse_log(&after)
        .unwrap()
        .iter()
        .map(|r| r.iteration)
        .collect();
    assert_eq!(its, vec![1, 2, 3, 4, 5, 6]);
    let (_, events) = tensorboard::read::scalars(&tensorboard::read::only_file(dir.path()));
    let steps: Vec<i64> = events
        .iter()
        .filter(|(t, _, _)| t == "charts/tps")
        .map(|(_, s, _)| *s)
        .collect();
    assert_eq!(
        steps,
        vec![256, 512, 768, 1024, 1280, 1536],
        "TensorBoard holds every iteration once, the ones retrained after the crash too"
    );
    let end = resume::open(dir.path()).unwrap();
    assert_eq!(end.iteration(), 6);
    assert_eq!(
        adam_t(&end.state),
        120,
        "Adam went on counting from the checkpoint"
    );
}

#[test]
fn resuming_needs_a_run_with_a_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let e = resume::open(dir.path()).err().unwrap();
    assert!(e.to_string().contains("no training run"), "{e}");
    std::fs::write(
        dir.path().join("config.json"),
        r#"{"task": "cart-pole", "reward": "human"}"#,
    )
    .unwrap();
    let e = resume::open(dir.path()).err().unwrap();
    assert!(e.to_string().contains("no checkpoint"), "{e}");
}

/// rl_games' `a2c_continuous` settings as IsaacGymEnvs uses them (shared ELU trunk, value
/// normalisation and clipping, KL-adaptive rate, bounds loss), at cart-pole's size.
fn rl_games_cart_pole(steps: u64) -> TrainConfig {
    TrainConfig {
        steps,
        envs: 32,
        ppo: PpoConfig {
            batch_steps: 1024,
            hidden: vec![64, 64],
            activation: crate::trainer::nn::Activation::Elu,
            shared: true,
            normalize_value: true,
            clip_value: true,
            lr_schedule: config::LrSchedule::Adaptive,
            kl_threshold: 0.008,
            bounds_loss_coef: 1e-4,
            vf_coef: 2.0,
            ..PpoConfig::default()
        },
        ..TrainConfig::default()
    }
}

#[test]
fn rl_games_settings_learn_cart_pole_on_two_threads() {
    let cfg = TrainConfig {
        threads: 2,
        ..rl_games_cart_pole(40 * 1024)
    };
    let mut r = crate::compiler::native::human::native("cart-pole").unwrap();
    let rep = train(&cfg, r.as_mut(), "human", None, &mut |_| {}).unwrap();
    let first = rep.log[0].tps;
    assert!(
        rep.final_tps() > 3.0 * first,
        "TPS {first} -> {}",
        rep.final_tps()
    );
    assert!(rep.policy.trunk.is_some() && rep.policy.value_norm.is_some());
    // The adaptive rate moved away from its start and is logged.
    let rates: Vec<f64> = rep.log.iter().map(|r| r.learning_rate).collect();
    assert!(rates.iter().any(|r| (*r - 5e-4).abs() > 1e-6), "{rates:?}");
    let p = play(&rep.policy, 4, 9).unwrap();
    assert!(p.tps > 2.0 * first, "play TPS {}", p.tps);
}

#[test]
fn a_shared_trunk_and_the_adaptive_rate_resume_from_the_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let files = RunFiles {
        resumable: true,
        dir: dir.path().to_path_buf(),
    };
    let cfg = TrainConfig {
        checkpoint_every: 2,
        ..rl_games_cart_pole(4 * 1024)
    };
    // 32 calls per iteration: call 100 is in iteration 4, after the checkpoint of iteration 2.
    let mut r = FailsLater {
        inner: crate::compiler::native::human::native("cart-pole").unwrap(),
        calls: 0,
        fail_at: 100,
        error: RewardError::Stack,
    };
    train(&cfg, &mut r, "human", Some(&files), &mut |_| {}).unwrap_err();
    let resumed = resume::open(dir.path()).unwrap();
    let saved_lr = resumed.state.lr.expect("the adaptive rate is saved");
    let log = crate::core::score::parse_log(
        &std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap(),
    )
    .unwrap();
    assert_eq!(log.len(), 3);
    let text = std::fs::read_to_string(dir.path().join("log.jsonl")).unwrap();
    let second: IterationLog = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    assert_eq!(
        saved_lr, second.learning_rate as f32,
        "the rate of the checkpoint"
    );
    assert!(resumed.state.adam_trunk.is_some());
    assert!(resumed.state.policy.trunk.is_some());
    let trunk_before = resumed.state.policy.trunk.clone().unwrap();
    let mut native = crate::compiler::native::human::native("cart-pole").unwrap();
    let rep = resume(resumed, native.as_mut(), &files, &mut |_| {}).unwrap();
    assert_eq!(rep.log.len(), 4);
    assert_ne!(rep.policy.trunk.unwrap().params, trunk_before.params);
}

#[test]
fn a_session_advanced_in_steps_gives_the_rows_of_one_run_at_once() {
    let cfg = TrainConfig {
        steps: 6 * 256,
        ..small()
    };
    let mut r = crate::compiler::native::human::native("cart-pole").unwrap();
    let whole = train(&cfg, r.as_mut(), "h", None, &mut |_| {}).unwrap();
    let mut s = Session::new(&cfg, r.as_ref(), "h", None).unwrap();
    assert_eq!((s.done(), s.iterations()), (0, 6));
    s.advance(r.as_mut(), 2, &mut |_| {}).unwrap();
    assert_eq!(s.done(), 2);
    s.advance(r.as_mut(), 5, &mut |_| {}).unwrap();
    // Past the budget stops at its end.
    s.advance(r.as_mut(), 100, &mut |_| {}).unwrap();
    let stepped = s.into_report();
    let a: Vec<_> = whole.log.iter().map(learnt).collect();
    let b: Vec<_> = stepped.log.iter().map(learnt).collect();
    assert_eq!(a, b);
    assert_eq!(whole.policy, stepped.policy);
}

/// A metric: unit `step` is the number of the call (1, 2, …), `one` is 1, the total their sum.
struct Counts {
    units: Vec<String>,
    width: usize,
    calls: usize,
}

impl RewardFn for Counts {
    fn units(&self) -> &[String] {
        &self.units
    }
    fn row_width(&self) -> usize {
        self.width
    }
    fn compute(
        &mut self,
        _obs: &[f32],
        n: usize,
        out: &mut RewardOutput,
    ) -> Result<(), RewardError> {
        self.calls += 1;
        out.n_envs = n;
        out.total = vec![self.calls as f32 + 1.0; n];
        out.units = [vec![self.calls as f32; n], vec![1.0; n]].concat();
        Ok(())
    }
}

#[test]
fn a_scored_play_averages_the_metric_over_each_counted_episodes_own_steps() {
    let cfg = TrainConfig {
        steps: 2 * 512,
        envs: 8,
        ppo: PpoConfig {
            batch_steps: 512,
            ..PpoConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut r = crate::compiler::native::human::native("cart-pole").unwrap();
    let rep = train(&cfg, r.as_mut(), "human", None, &mut |_| {}).unwrap();
    let width = r.row_width();
    let mut metric = Counts {
        units: vec!["step".into(), "one".into()],
        width,
        calls: 0,
    };
    let p = play_scored(&rep.policy, 6, 3, &mut metric).unwrap();
    let plain = play(&rep.policy, 6, 3).unwrap();
    assert_eq!(p.lengths, plain.lengths, "scoring does not change the play");
    assert!(plain.units.is_empty());
    // An untrained cart-pole policy's episodes differ in length; each counts its own steps
    // 1..=L and none after its end.
    let lens: Vec<f64> = p.lengths.iter().map(|&l| f64::from(l)).collect();
    assert!(lens.iter().any(|&l| l != lens[0]), "{lens:?}");
    let want = lens.iter().map(|l| l * (l + 1.0) / 2.0).sum::<f64>() / lens.iter().sum::<f64>();
    assert!(
        (p.units["step"] - want).abs() < 1e-9,
        "{:?} vs {want}",
        p.units
    );
    assert_eq!(p.units["one"], 1.0);
    assert!((p.units["total"] - want - 1.0).abs() < 1e-9);
    // A metric for another task's rows is refused before any step.
    metric.width += 1;
    let e = play_scored(&rep.policy, 2, 3, &mut metric).unwrap_err();
    assert!(e.to_string().contains("rows of"), "{e}");
}
