//! The last stages of loading: the model's fixed tendons applied (one joint: its range narrowed;
//! two: a coupling), then the spec, the layout and the physics template built, and every name
//! the task uses bound to its index.

use std::collections::HashSet;
use std::sync::Arc;

use super::fields::Fields;
use super::goal::Goals;
use super::objects::Objects;
use super::resolve::SuccessAt;
use crate::file::{Header, TaskFileError};
use crate::rapier::robot::Template;
use crate::rapier::robot::build::Options;
use crate::robot::RobotDef;
use crate::robot::drive::{ActionDef, Coupling};
use crate::robot::file::{DEFAULT_ENGINE, Engine, TaskFile};
use crate::robot::layout::Layout;
use crate::robot::manip::{Point, SuccessDef};
use crate::robot::mjcf::Model;
use crate::spec::TaskSpec;

/// A two-joint tendon: (name, (leader, coefficient), (follower, coefficient), range).
pub type Coupled = (String, (String, f32), (String, f32), [f32; 2]);

/// Applies the model's fixed tendons: a tendon of one joint narrows that joint's range (in the
/// model); a tendon of two joints is returned as a coupling, its follower the joint no actuator
/// drives (the second when both or neither are).
pub fn tendons(model: &mut Model) -> Result<Vec<Coupled>, TaskFileError> {
    let actuated: HashSet<String> = model.motors.iter().map(|m| m.joint.clone()).collect();
    let mut coupled = Vec::new();
    for t in model.tendons.clone() {
        let Some(range) = t.range else { continue };
        if t.joints.len() == 1 {
            let (j, c) = &t.joints[0];
            let (b, k) = model.joint(j).expect("checked by the model");
            let joint = &mut model.bodies[b].joints[k];
            let (a, z) = (range[0] / c, range[1] / c);
            let (lo, hi) = (a.min(z), a.max(z));
            let [jl, jh] = joint.range.unwrap_or([f32::NEG_INFINITY, f32::INFINITY]);
            let (nl, nh) = (jl.max(lo), jh.min(hi));
            if nl > nh {
                return Err(TaskFileError {
                    file: model.file.display().to_string(),
                    line: t.line,
                    message: format!(
                        "tendon `{}` leaves joint `{j}` no range ({lo}..{hi} against {jl}..{jh})",
                        t.name
                    ),
                });
            }
            joint.range = Some([nl, nh]);
        } else {
            let (a, b) = (&t.joints[0], &t.joints[1]);
            let (leader, follower) = if actuated.contains(&b.0) && !actuated.contains(&a.0) {
                (b.clone(), a.clone())
            } else {
                (a.clone(), b.clone())
            };
            coupled.push((t.name.clone(), leader, follower, range));
        }
    }
    Ok(coupled)
}

/// What the earlier stages resolved.
pub struct Parts<'a> {
    pub header: &'a Header,
    pub file: TaskFile,
    pub model: Model,
    pub root: usize,
    pub objects: Objects,
    pub coupled: Vec<Coupled>,
    pub actions: Vec<ActionDef>,
    pub goals: Goals,
    pub fields: Fields,
}

/// The spec the language model, the `Obs` view and the trainer see.
fn spec(header: &Header, file: &TaskFile, actions: &[ActionDef], fields: &Fields) -> TaskSpec {
    let act_doc = actions
        .iter()
        .enumerate()
        .map(|(k, a)| a.doc(k))
        .collect::<Vec<_>>()
        .join("\n");
    TaskSpec {
        name: header.name.clone().into(),
        description: header.description.clone().into(),
        obs: fields.obs.clone(),
        extra: fields.extra.clone(),
        act_dim: actions.len(),
        act_doc: act_doc.into(),
        max_episode_steps: header.max_episode_steps,
        control_dt: file.control_dt,
        tps_doc: file.tps.doc.clone().into(),
    }
}

/// Builds the robot: spec, layout, the rapier template, and the task's names bound.
pub fn build(p: Parts<'_>) -> Result<RobotDef, TaskFileError> {
    let spec = spec(p.header, &p.file, &p.actions, &p.fields);
    let mut readings = p.fields.readings;
    let file = p.file;
    let model = p.model;
    let layout = Layout::new(
        &model,
        p.root,
        file.reset.root_height,
        p.objects.specs.clone(),
    );
    let opts = Options {
        self_collisions: file.self_collisions,
        floor_friction: file.floor_friction,
    };
    let dt = file.control_dt / file.substeps as f32;
    let rapier =
        Template::new(&model, &layout, &opts, dt, file.solver_iterations).map_err(|e| {
            TaskFileError {
                file: model.file.display().to_string(),
                line: e.line,
                message: e.message,
            }
        })?;
    let hinge = |name: &str| layout.hinge(name).expect("actions and tendons name hinges");
    let mut actions = p.actions;
    for a in &mut actions {
        a.hinge = hinge(&a.joint);
    }
    let mut couplings: Vec<Coupling> = p
        .coupled
        .into_iter()
        .map(|(name, (lj, lc), (fj, fc), range)| Coupling {
            name,
            leader: hinge(&lj),
            c_leader: lc,
            follower: hinge(&fj),
            follower_range: layout.hinges[hinge(&fj)].range,
            follower_name: fj,
            c_follower: fc,
            range,
        })
        .collect();
    couplings.sort_by(|a, b| a.follower_name.cmp(&b.follower_name));
    for r in &mut readings {
        r.bind(&layout);
    }
    let point = |at: SuccessAt| match at {
        SuccessAt::Object(k) => Point::Object(k),
        SuccessAt::Body(i) => Point::OnBody(i, layout.body_frame[i].translation),
        SuccessAt::Site(site) => {
            let (b, local) = layout.sites[&site];
            Point::OnBody(b, local)
        }
    };
    let success = p
        .goals
        .success
        .map(|(at, position_tolerance, rotation_tolerance)| SuccessDef {
            point: point(at),
            position_tolerance,
            rotation_tolerance,
        });
    let measured = p.goals.measured.map(point);
    let articulated = crate::articulated::Compiled::from_parts(
        &model,
        &layout,
        file.self_collisions,
        file.floor_friction,
    )
    .map(Arc::new)
    .map_err(|e| TaskFileError {
        file: model.file.display().to_string(),
        line: e.line,
        message: e.message,
    });
    let engine = engine_of(&file, &articulated)?;
    let mut reset_order: Vec<usize> = (0..layout.hinges.len()).collect();
    reset_order.sort_by(|a, b| layout.hinges[*a].name.cmp(&layout.hinges[*b].name));
    Ok(RobotDef {
        header: p.header.clone(),
        file,
        model,
        spec,
        actions,
        couplings,
        fields: readings,
        objects: p.objects.defs,
        goal: p.goals.goal,
        success,
        measured,
        reset_order,
        rapier: Arc::new(rapier),
        articulated,
        engine,
        layout,
    })
}

/// The engine a robot steps on: `SDKRE_PHYSICS` (`sdkre --physics`), else the file's
/// `physics`, else [`DEFAULT_ENGINE`]. A model the articulated engine cannot express is refused,
/// with its element's line, when that engine is asked for; when it is only the default, the
/// robot steps on rapier and a warning says why.
fn engine_of(
    file: &TaskFile,
    articulated: &Result<Arc<crate::articulated::Compiled>, TaskFileError>,
) -> Result<Engine, TaskFileError> {
    let asked = match std::env::var("SDKRE_PHYSICS").ok().as_deref() {
        None | Some("") => file.physics,
        Some("rapier") => Some(Engine::Rapier),
        Some("articulated") => Some(Engine::Articulated),
        Some(other) => {
            return Err(TaskFileError {
                file: "SDKRE_PHYSICS".into(),
                line: 0,
                message: format!("SDKRE_PHYSICS = {other:?}: `articulated` or `rapier`"),
            });
        }
    };
    match (asked, articulated) {
        (Some(Engine::Articulated), Err(e)) => Err(TaskFileError {
            message: format!(
                "the articulated engine cannot step this model: {}",
                e.message
            ),
            ..e.clone()
        }),
        (Some(e), _) => Ok(e),
        (None, Err(e)) if DEFAULT_ENGINE == Engine::Articulated => {
            eprintln!(
                "warning: {e}; the articulated engine cannot step this model, so it steps on \
                 rapier's multibodies (physics = \"rapier\" in the task file says so and \
                 silences this)"
            );
            Ok(Engine::Rapier)
        }
        (None, _) => Ok(DEFAULT_ENGINE),
    }
}
