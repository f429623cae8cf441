//! The analytic point mass: a simulator with no physics engine, a few lines of arithmetic over
//! the whole batch at once. A mass in 1 to 3 dimensions is pushed by a force (one action per
//! axis) against linear damping towards a goal drawn at each reset:
//!
//! `v ← v + dt·(F/m − (c/m)·v)`, then `x ← x + dt·v` (semi-implicit Euler), `F = max_force · a`.
//!
//! An episode fails when the mass leaves the box `|xᵢ| ≤ bound`. The per-step performance is
//! minus the distance to the goal, aggregated by the file's `[tps] agg`. It exists so a task can
//! be trained in seconds without rapier, and to hold the [`Backend`] boundary to its word: the
//! same frame, trainer and loop run on it as on every simulator.
//!
//! A task file names it with a `[point_mass]` table; its `[[obs]]` fields read `position`,
//! `velocity`, `goal`, `to_goal` (the goal minus the position) or `distance`.

use rand::Rng;
use serde::Deserialize;

use crate::backend::{Backend, EnvRng};
use crate::file::fields::FieldNames;
use crate::file::{Header, Split, TaskFileError};
use crate::frame::Frame;
use crate::math::{Pose, Vector};
use crate::scene::{Scene, Solid, Tint};
use crate::spec::{Field, FieldKind, TaskSpec};
use crate::tps::TpsAgg;
use crate::{Task, TaskError};

/// `[point_mass]`: the mass and its box.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointMassTable {
    /// Dimensions, 1 to 3 (one action per dimension).
    pub dims: usize,
    /// Mass, kg.
    #[serde(default = "one")]
    pub mass: f32,
    /// Linear damping, N·s/m.
    #[serde(default)]
    pub damping: f32,
    /// The force an action of 1 applies, N.
    #[serde(default = "one")]
    pub max_force: f32,
    /// Start positions are U(−x, x) per axis, m.
    #[serde(default)]
    pub start_noise: f32,
    /// Goals are U(−x, x) per axis, m.
    #[serde(default = "one")]
    pub goal_range: f32,
    /// The box the mass must stay in, m.
    #[serde(default = "two")]
    pub bound: f32,
}

fn one() -> f32 {
    1.0
}

fn two() -> f32 {
    2.0
}

/// What a point-mass field reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PointSource {
    /// The position, m.
    Position,
    /// The velocity, m/s.
    Velocity,
    /// The goal, m.
    Goal,
    /// The goal minus the position, m.
    ToGoal,
    /// The distance to the goal, m.
    Distance,
}

/// One field.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointField {
    /// The field's name in `Obs`.
    pub name: String,
    /// What it reads.
    pub source: PointSource,
    /// Physical unit, as the language model sees it.
    #[serde(default)]
    pub unit: String,
    /// The line the language model sees.
    pub doc: String,
}

/// `[tps]`: minus the distance to the goal per step, aggregated.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointTps {
    /// How the steps' values make the episode's TPS.
    pub agg: TpsAgg,
    /// What it means, in words.
    pub doc: String,
}

/// A point-mass task file's part.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointFile {
    /// The mass.
    pub point_mass: PointMassTable,
    /// One line per action (per axis).
    pub actions: Vec<String>,
    /// The observation fields.
    pub obs: Vec<PointField>,
    /// Reward-only fields.
    #[serde(default)]
    pub extra: Vec<PointField>,
    /// The TPS.
    pub tps: PointTps,
}

/// A loaded point-mass task.
#[derive(Clone, Debug)]
pub struct PointDef {
    /// The file's header.
    pub header: Header,
    /// Its part.
    pub file: PointFile,
    /// The spec.
    pub spec: TaskSpec,
    /// Every field, in row order.
    fields: Vec<PointSource>,
    dt: f32,
}

/// Reads a point-mass task file already split into its header and part.
pub fn parse_split(s: &Split<'_>) -> Result<PointDef, TaskFileError> {
    let l = &s.lines;
    let file: PointFile = s.part()?;
    let dt = s.header.control_dt_required(l)?;
    let p = &file.point_mass;
    if !(1..=3).contains(&p.dims) {
        return Err(l.at(l.key("dims"), format!("dims = {}: 1, 2 or 3", p.dims)));
    }
    for (key, v) in [
        ("mass", p.mass),
        ("max_force", p.max_force),
        ("bound", p.bound),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(l.at(l.key(key), format!("{key} = {v}: must be positive")));
        }
    }
    for (key, v) in [
        ("damping", p.damping),
        ("start_noise", p.start_noise),
        ("goal_range", p.goal_range),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(l.at(l.key(key), format!("{key} = {v}: must be 0 or more")));
        }
    }
    if file.actions.len() != p.dims {
        return Err(l.at(
            l.key("actions"),
            format!(
                "actions has {} lines; the point mass takes one per dimension ({})",
                file.actions.len(),
                p.dims
            ),
        ));
    }
    let mut names = FieldNames::default();
    let mut spec_fields = (Vec::new(), Vec::new());
    let mut fields = Vec::new();
    for (list, extra) in [(&file.obs, false), (&file.extra, true)] {
        for f in list {
            names.take(l, &f.name)?;
            let width = if f.source == PointSource::Distance {
                1
            } else {
                p.dims
            };
            let kind = match width {
                1 => FieldKind::Scalar,
                3 => FieldKind::Vec3,
                _ => FieldKind::Array,
            };
            let field = Field {
                name: f.name.clone().into(),
                width,
                kind,
                unit: f.unit.clone().into(),
                doc: f.doc.clone().into(),
            };
            if extra {
                &mut spec_fields.1
            } else {
                &mut spec_fields.0
            }
            .push(field);
            fields.push(f.source);
        }
    }
    if file.obs.is_empty() {
        return Err(l.at(1, "the task observes nothing: add [[obs]] fields".into()));
    }
    let h = &s.header;
    let spec = TaskSpec {
        name: h.name.clone().into(),
        description: h.description.clone().into(),
        obs: spec_fields.0,
        extra: spec_fields.1,
        act_dim: p.dims,
        act_doc: file
            .actions
            .iter()
            .enumerate()
            .map(|(k, a)| format!("actions[{k}]: {a}"))
            .collect::<Vec<_>>()
            .join("\n")
            .into(),
        max_episode_steps: h.max_episode_steps,
        control_dt: dt,
        tps_doc: file.tps.doc.clone().into(),
    };
    Ok(PointDef {
        header: h.clone(),
        file,
        spec,
        fields,
        dt,
    })
}

impl PointDef {
    /// `n_envs` point masses on `threads` threads.
    pub fn make(&self, n_envs: usize, threads: usize) -> Result<Box<dyn Task>, TaskError> {
        let f = Frame::new(
            self.spec.clone(),
            self.file.tps.agg,
            n_envs,
            threads,
            |_, _, n| Ok(PointMasses::new(self, n)),
        )?;
        Ok(Box::new(f))
    }
}

/// A batch of point masses, as arrays over the batch (`dims` values per env).
pub struct PointMasses {
    p: PointMassTable,
    dt: f32,
    fields: Vec<PointSource>,
    n: usize,
    x: Vec<f32>,
    v: Vec<f32>,
    goal: Vec<f32>,
}

impl PointMasses {
    fn new(def: &PointDef, n: usize) -> PointMasses {
        let d = def.file.point_mass.dims;
        PointMasses {
            p: def.file.point_mass.clone(),
            dt: def.dt,
            fields: def.fields.clone(),
            n,
            x: vec![0.0; n * d],
            v: vec![0.0; n * d],
            goal: vec![0.0; n * d],
        }
    }

    fn distance(&self, env: usize) -> f32 {
        let d = self.p.dims;
        (0..d)
            .map(|i| (self.goal[env * d + i] - self.x[env * d + i]).powi(2))
            .sum::<f32>()
            .sqrt()
    }
}

fn uniform(rng: &mut EnvRng, r: f32) -> f32 {
    if r > 0.0 {
        rng.random_range(-r..r)
    } else {
        0.0
    }
}

impl Backend for PointMasses {
    fn len(&self) -> usize {
        self.n
    }

    fn reset(&mut self, envs: &[usize], rngs: &mut [EnvRng]) -> Result<(), TaskError> {
        let d = self.p.dims;
        for &e in envs {
            for i in e * d..(e + 1) * d {
                self.x[i] = uniform(&mut rngs[e], self.p.start_noise);
                self.v[i] = 0.0;
                self.goal[i] = uniform(&mut rngs[e], self.p.goal_range);
            }
        }
        Ok(())
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), TaskError> {
        // One pass over the batch's arrays: every env and axis alike.
        let (dt, m, c, f) = (self.dt, self.p.mass, self.p.damping, self.p.max_force);
        for ((x, v), a) in self.x.iter_mut().zip(&mut self.v).zip(actions) {
            *v += dt * (f * a / m - c / m * *v);
            *x += dt * *v;
        }
        Ok(())
    }

    fn observe(&self, env: usize, out: &mut [f32]) {
        let d = self.p.dims;
        let at = |v: &[f32], i: usize| v[env * d + i];
        let mut k = 0;
        for s in &self.fields {
            if *s == PointSource::Distance {
                out[k] = self.distance(env);
                k += 1;
                continue;
            }
            for i in 0..d {
                out[k] = match s {
                    PointSource::Position => at(&self.x, i),
                    PointSource::Velocity => at(&self.v, i),
                    PointSource::Goal => at(&self.goal, i),
                    _ => at(&self.goal, i) - at(&self.x, i),
                };
                k += 1;
            }
        }
    }

    fn terminated(&self, env: usize) -> bool {
        let d = self.p.dims;
        self.x[env * d..(env + 1) * d]
            .iter()
            .any(|x| x.abs() > self.p.bound)
    }

    fn perf(&self, env: usize) -> f64 {
        -f64::from(self.distance(env))
    }

    fn healthy(&self, env: usize) -> bool {
        let d = self.p.dims;
        self.x[env * d..(env + 1) * d]
            .iter()
            .chain(&self.v[env * d..(env + 1) * d])
            .all(|x| x.is_finite())
    }

    fn scene(&self, env: usize) -> Scene {
        let d = self.p.dims;
        let point = |v: &[f32]| {
            let mut p = [0.0f32; 3];
            p[..d].copy_from_slice(&v[env * d..(env + 1) * d]);
            Vector::from(p)
        };
        let mut s = Scene {
            focus: [0.0; 3],
            ..Scene::default()
        };
        let b = self.p.bound;
        s.add(
            Solid::Box(Vector::new(b, if d > 1 { b } else { 0.02 }, 0.005)),
            &Pose::from_translation(Vector::new(0.0, 0.0, -0.06)),
            Tint::Fixed,
        );
        s.add(
            Solid::Ball(0.05),
            &Pose::from_translation(point(&self.x)),
            Tint::Body(0),
        );
        s.add(
            Solid::Ball(0.03),
            &Pose::from_translation(point(&self.goal)),
            Tint::Marker,
        );
        s
    }
}

/// Parses a point-mass task file's text (the tests build theirs by hand).
#[cfg(test)]
fn parse(text: &str) -> Result<PointDef, TaskFileError> {
    parse_split(&crate::file::split(text, std::path::Path::new("p.toml"))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StepResult;

    pub(crate) const FILE: &str = r#"name = "point-reach"
description = "Push a point mass in the plane to the goal."
max_episode_steps = 50
control_dt = 0.1
actions = ["force along x", "force along y"]

[point_mass]
dims = 2
mass = 2.0
max_force = 1.0
goal_range = 1.0

[tps]
agg = "mean"
doc = "minus the mean distance to the goal, m"

[[obs]]
name = "pos"
source = "position"
doc = "position"

[[obs]]
name = "to_goal"
source = "to_goal"
doc = "goal minus position"

[[extra]]
name = "dist"
source = "distance"
doc = "distance to the goal"
"#;

    #[test]
    fn a_constant_force_moves_the_mass_as_semi_implicit_euler_says() {
        let def = parse(FILE).unwrap();
        assert_eq!((def.spec.obs_width(), def.spec.fields_width()), (4, 5));
        let mut b = PointMasses::new(&def, 3);
        let mut rngs: Vec<EnvRng> = (0..3).map(rand::SeedableRng::seed_from_u64).collect();
        b.reset(&[0, 1, 2], &mut rngs).unwrap();
        assert!(b.x.iter().all(|x| *x == 0.0), "no start noise");
        let a = [0.5, -1.0, 0.0, 0.0, 1.0, 1.0];
        for _ in 0..10 {
            b.step(&a).unwrap();
        }
        // x_n = dt² · (F/m) · n (n + 1) / 2 with no damping: 0.01 · F/2 · 55.
        for (x, a) in b.x.iter().zip(a) {
            let want = 0.01 * (a / 2.0) * 55.0;
            assert!((x - want).abs() < 1e-5, "{x} against {want}");
        }
        let mut row = vec![0.0; 5];
        b.observe(2, &mut row);
        let (gx, gy) = (b.goal[4], b.goal[5]);
        assert_eq!(&row[..2], &b.x[4..6]);
        assert!((row[2] - (gx - b.x[4])).abs() < 1e-6 && (row[3] - (gy - b.x[5])).abs() < 1e-6);
        assert!((row[4] - b.distance(2)).abs() < 1e-6 && b.perf(2) < 0.0);
    }

    #[test]
    fn the_frame_ends_episodes_outside_the_box_and_at_the_step_limit() {
        let def = parse(FILE).unwrap();
        let mut t = def.make(4, 2).unwrap();
        t.reset(1);
        let mut out = StepResult::default();
        // Full force along +x leaves the 2 m box after about 20 steps.
        let mut ended = None;
        for k in 0..50 {
            t.step(&[1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0], &mut out)
                .unwrap();
            if out.dones[0] == crate::Done::Terminated {
                ended = Some(k);
                break;
            }
        }
        let k = ended.expect("the mass left the box");
        assert!((15..30).contains(&k), "left after {k} steps");
        assert!(out.episodes.len() == 4 && out.episodes.iter().all(|e| e.1 < 0.0));
    }

    #[test]
    fn bad_point_mass_files_are_refused_with_their_line() {
        let e = parse(&FILE.replace("dims = 2", "dims = 4")).unwrap_err();
        assert!(e.message.contains("1, 2 or 3") && e.line == 8, "{e}");
        let e = parse(&FILE.replace("mass = 2.0", "mass = -1.0")).unwrap_err();
        assert!(e.message.contains("mass = -1"), "{e}");
        let e = parse(&FILE.replace("source = \"position\"", "source = \"speed\"")).unwrap_err();
        assert!(e.message.contains("speed"), "{e}");
        let e = parse(&FILE.replace(", \"force along y\"", "")).unwrap_err();
        assert!(e.message.contains("one per dimension"), "{e}");
    }
}
