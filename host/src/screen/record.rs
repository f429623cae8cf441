//! Recording a bank: the first episode of each of `n` environments under a policy, and the
//! build of a task's whole bank (random, zero, the human reward's policy at points of its
//! training, and the task's probes).

use std::time::Instant;

use sdkre_tasks::{Done, StepResult};

use super::ScreenError;
use super::bank::{Bank, EpisodeInfo, Header, ProbeMark, Provenance};
use super::probe::{Probe, Script};
use crate::reward::RewardFn;
use crate::trainer::Caches;
use crate::trainer::{Session, TrainConfig};

/// One recorded episode: its rows, TPS and steps.
pub struct Recorded {
    /// `steps` rows of the task's row width.
    pub rows: Vec<f32>,
    /// The task's TPS of it.
    pub tps: f64,
    /// Its steps.
    pub steps: u32,
}

/// A recording policy: `act(observations, step, actions)` for every environment at once.
pub type Act<'a> = dyn FnMut(&[f32], u32, &mut [f32]) + 'a;

/// The first episode of each of `n` environments of `task` (reset with `seed`), acted on by
/// `act(observations, step, actions)`. An environment whose physics blew up before its episode
/// ended gives none.
pub fn record(
    task: &str,
    n: usize,
    seed: u64,
    threads: usize,
    act: &mut Act<'_>,
) -> Result<Vec<Recorded>, ScreenError> {
    let mut t = sdkre_tasks::make(task, n, threads.max(1)).map_err(ScreenError::task)?;
    let spec = t.spec().clone();
    let w = spec.row_width();
    t.reset(seed);
    let mut rows: Vec<Vec<f32>> = vec![Vec::new(); n];
    let mut ended: Vec<Option<Option<f64>>> = vec![None; n];
    let mut actions = vec![0.0f32; n * spec.act_dim];
    let mut sr = StepResult::default();
    for step in 0..=spec.max_episode_steps {
        act(t.observations(), step, &mut actions);
        t.step(&actions, &mut sr).map_err(ScreenError::task)?;
        for e in (0..n).filter(|&e| ended[e].is_none()) {
            rows[e].extend_from_slice(&sr.rows[e * w..(e + 1) * w]);
        }
        for &(e, tps) in &sr.episodes {
            ended[e].get_or_insert(Some(tps));
        }
        for e in 0..n {
            if ended[e].is_none() && sr.dones[e] != Done::No {
                ended[e] = Some(None);
            }
        }
        if ended.iter().all(Option::is_some) {
            break;
        }
    }
    Ok(rows
        .into_iter()
        .zip(ended)
        .filter_map(|(rows, end)| {
            let tps = end.flatten()?;
            let steps = (rows.len() / w) as u32;
            Some(Recorded { rows, tps, steps })
        })
        .collect())
}

/// How a bank is built.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    /// The training of the reward whose policies the bank holds (`human`'s, usually): its
    /// config, with the task, envs and budget set.
    pub train: TrainConfig,
    /// Episodes of each source.
    pub episodes: usize,
    /// Seed of the episodes (and of the training, through `train.seed`).
    pub seed: u64,
    /// Fractions of the training at which its policy's episodes are recorded.
    pub points: Vec<f64>,
    /// What the policies' sources are called (`human@20%`): the reward trained.
    pub label: String,
    /// The task's probes.
    pub probes: Vec<Probe>,
}

/// The human reward's training budget of a bank when none is given (or the task's own budget,
/// when smaller): about half a minute on the ant.
pub const DEFAULT_TRAIN_STEPS: u64 = 1_000_000;

/// How a task's bank is built when nothing else is asked: the task's own training settings
/// (its `[train]` table) at `DEFAULT_TRAIN_STEPS` at most, 4 episodes of each source, seed 0,
/// its policy at 5, 20, 50 and 100 % of that training, the task's built-in probes.
pub fn default_options(task: &str) -> Result<BuildOptions, ScreenError> {
    let def = sdkre_tasks::resolve(task).map_err(ScreenError::task)?;
    let mut train = train_config(&def, None).map_err(|e| ScreenError::Input(e.to_string()))?;
    train.task = task.to_string();
    train.steps = train.steps.min(DEFAULT_TRAIN_STEPS);
    Ok(BuildOptions {
        train,
        episodes: 4,
        seed: 0,
        points: vec![0.05, 0.2, 0.5, 1.0],
        label: "human".into(),
        probes: super::probe::for_task(&def),
    })
}

/// The training settings of a bank of `def`: its task file's `[train]` table, then `user`'s
/// (a source's name and its table), over the defaults.
pub fn train_config(
    def: &sdkre_tasks::TaskDef,
    user: Option<(String, toml::Table)>,
) -> Result<TrainConfig, crate::util::config::ConfigError> {
    let mut layers = Vec::new();
    if let Some(t) = &def.train {
        layers.push((
            format!("the [train] table of task `{}`", def.spec.name),
            t.clone(),
        ));
    }
    layers.extend(user);
    crate::util::config::layered(&layers)
}

/// What a build tells as it goes.
pub enum BuildEvent<'a> {
    /// A source is being recorded.
    Recording(&'a str),
    /// The training is at iteration `.0` of `.1`.
    Training(u64, u64),
}

/// Where a bank's policies come from.
pub enum Policies<'a> {
    /// A training of this reward (`opts.train`), recorded at each of `opts.points`.
    Train(&'a mut dyn RewardFn),
    /// Policies already trained (a run directory's, `bank build --from RUN`), each with its
    /// source's name.
    Given(Vec<(String, crate::trainer::Policy)>),
}

/// Builds the bank of `opts.train.task`: random and zero actions, the policies (trained at each
/// of `opts.points` of a training, or given), and the probes.
pub fn build(
    opts: &BuildOptions,
    policies: Policies<'_>,
    tell: &mut dyn FnMut(BuildEvent<'_>),
) -> Result<Bank, ScreenError> {
    let started = Instant::now();
    let task = opts.train.task.clone();
    let def = sdkre_tasks::resolve(&task).map_err(ScreenError::task)?;
    let spec = def.spec.clone();
    for p in &opts.probes {
        p.script.fits(&spec).map_err(ScreenError::Input)?;
    }
    let (n, threads, seed) = (opts.episodes.max(1), opts.train.threads, opts.seed);
    let mut eps: Vec<(EpisodeInfo, Vec<f32>)> = Vec::new();
    let mut add = |source: &str, probe: Option<ProbeMark>, rec: Vec<Recorded>| {
        for r in rec {
            let info = EpisodeInfo {
                source: source.to_string(),
                tps: r.tps,
                steps: r.steps,
                probe: probe.clone(),
            };
            eps.push((info, r.rows));
        }
    };
    tell(BuildEvent::Recording("random"));
    let mut rng = {
        use rand::SeedableRng;
        rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xba4c)
    };
    let random = record(&task, n, seed, threads, &mut |_, _, a| {
        use rand::Rng;
        a.iter_mut().for_each(|v| *v = rng.random_range(-1.0..1.0));
    })?;
    add("random", None, random);
    tell(BuildEvent::Recording("zero"));
    let zero = record(&task, n, seed + 1, threads, &mut |_, _, a| a.fill(0.0))?;
    add("zero", None, zero);
    // The policies' episodes; the last policy's are the good ones probes are judged against.
    let mut final_tps = Vec::new();
    type Tell<'t> = dyn FnMut(BuildEvent<'_>) + 't;
    let mut record_policy =
        |tell: &mut Tell<'_>, k: usize, source: &str, policy: &crate::trainer::Policy| {
            tell(BuildEvent::Recording(source));
            policy.fits(&spec).map_err(ScreenError::train)?;
            let (mut scratch, mut caches) = (Vec::new(), Caches::default());
            let rec = record(&task, n, seed + 2 + k as u64, threads, &mut |obs, _, a| {
                let mu = policy.act_mean(obs, n, &mut scratch, &mut caches);
                a.copy_from_slice(&mu);
            })?;
            final_tps = rec.iter().map(|r| r.tps).collect();
            add(source, None, rec);
            Ok::<(), ScreenError>(())
        };
    let trained = matches!(policies, Policies::Train(_));
    match policies {
        Policies::Given(given) => {
            for (k, (source, policy)) in given.iter().enumerate() {
                record_policy(tell, k, source, policy)?;
            }
        }
        Policies::Train(reward) => {
            let mut session =
                Session::new(&opts.train, reward, "bank", None).map_err(ScreenError::train)?;
            let iterations = session.iterations();
            for (k, &f) in opts.points.iter().enumerate() {
                let to = ((f * iterations as f64).ceil() as u64).clamp(1, iterations);
                session
                    .advance(reward, to, &mut |row| {
                        tell(BuildEvent::Training(row.iteration, iterations))
                    })
                    .map_err(ScreenError::train)?;
                let policy = session.report().policy;
                let source = format!("{}@{:.0}%", opts.label, f * 100.0);
                record_policy(tell, k, &source, &policy)?;
            }
        }
    }
    // Probes are judged against episodes as good as the final policy's median one (its
    // lowest would let one fall of a walking humanoid make every probe look good enough).
    let floor = median(&final_tps);
    for (k, p) in opts.probes.iter().enumerate() {
        let source = format!("probe:{}", p.name);
        tell(BuildEvent::Recording(&source));
        let script: Script = p.script;
        let rec = record(
            &task,
            n,
            seed + 100 + k as u64,
            threads,
            &mut |obs, step, a| script.act(&spec, obs, n, step, a),
        )?;
        let mark = ProbeMark {
            name: p.name.clone(),
            about: p.about.clone(),
            below: p.below.unwrap_or(floor),
        };
        add(&source, Some(mark), rec);
    }
    let layout = spec.layout();
    let (episodes, rows): (Vec<_>, Vec<_>) = eps.into_iter().unzip();
    Ok(Bank {
        header: Header {
            task,
            layout: layout.hash,
            row_width: layout.row_width,
            built: Provenance {
                sdkre: env!("CARGO_PKG_VERSION").into(),
                train_steps: if trained { opts.train.steps } else { 0 },
                seed,
                seconds: started.elapsed().as_secs_f64(),
            },
            episodes,
            hash: String::new(),
        },
        rows: rows.concat(),
    })
}

/// The median of `v` (NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_judging_threshold_is_the_median() {
        assert_eq!(super::median(&[30.0, -0.6, 31.0, 29.0]), 29.5);
        assert_eq!(super::median(&[3.0, 1.0, 2.0]), 2.0);
        assert!(super::median(&[]).is_nan());
    }
}
