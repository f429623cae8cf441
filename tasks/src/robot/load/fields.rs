//! The task file's `[[obs]]` and `[[extra]]` fields resolved against the model and the task's
//! objects and goal, stage by stage: the body, the joints, the contact bodies, the object, the
//! goal, the points, the scale, the width. An error names the value it is about.

use crate::file::fields::FieldNames;
use crate::file::{Lines, TaskFileError};
use crate::robot::file::{ObsField, Source, TaskFile};
use crate::robot::mjcf::{JointKind, Model};
use crate::robot::observe::{At, Reading};
use crate::spec::{Field, FieldKind};

/// A resolution error: (the value to point at, the message).
type Bad = (String, String);

/// Names the fields may refer to besides the model's.
struct Names<'a> {
    /// The objects, in order.
    objects: &'a [String],
    /// Whether the task has a goal.
    goal: bool,
}

/// The fields: their readings in row order, and the spec's observation and reward-only fields.
pub struct Fields {
    /// Every field's reading, observation fields first.
    pub readings: Vec<Reading>,
    /// The observation fields.
    pub obs: Vec<Field>,
    /// The reward-only fields.
    pub extra: Vec<Field>,
}

/// Resolves every field of the file.
pub fn resolve(
    file: &TaskFile,
    model: &Model,
    root: usize,
    action_joints: &[String],
    objects: &[String],
    goal: bool,
    l: &Lines<'_>,
) -> Result<Fields, TaskFileError> {
    let names = Names { objects, goal };
    let mut taken = FieldNames::default();
    let mut out = Fields {
        readings: Vec::new(),
        obs: Vec::new(),
        extra: Vec::new(),
    };
    for (list, extra) in [(&file.obs, false), (&file.extra, true)] {
        for f in list {
            taken.take(l, &f.name)?;
            let r = reading(f, model, root, action_joints, &names)
                .map_err(|(value, message)| l.at(l.of(&value), message))?;
            let field = field_of(f, r.width);
            if extra {
                out.extra.push(field);
            } else {
                out.obs.push(field);
            }
            out.readings.push(r);
        }
    }
    if out.obs.is_empty() {
        return Err(l.at(
            l.key("[[obs]]"),
            "the task observes nothing: add [[obs]] fields".into(),
        ));
    }
    Ok(out)
}

fn no_body(f: &ObsField, b: &str) -> Bad {
    (
        b.to_string(),
        format!("field `{}`: the model has no body `{b}`", f.name),
    )
}

/// Resolves one field.
fn reading(
    f: &ObsField,
    model: &Model,
    root: usize,
    action_joints: &[String],
    names: &Names<'_>,
) -> Result<Reading, Bad> {
    let body = match &f.body {
        Some(b) => model.body(b).ok_or_else(|| no_body(f, b))?,
        None => root,
    };
    let joints = joints(f, model, action_joints)?;
    let bodies = contact_bodies(f, model)?;
    let object = object(f, names)?;
    let needs_goal = matches!(
        f.source,
        Source::GoalPosition
            | Source::GoalRotation
            | Source::ToGoal
            | Source::RotationDifference
            | Source::RotationDistance
    );
    if needs_goal && !names.goal {
        return Err((
            f.name.clone(),
            format!("field `{}`: the task has no [goal] to read", f.name),
        ));
    }
    let (at, to) = points(f, model, names, body)?;
    if !(f.scale.is_finite() && f.scale != 0.0) {
        return Err((
            f.name.clone(),
            format!(
                "field `{}`: scale {} must be a non-zero number",
                f.name, f.scale
            ),
        ));
    }
    let width = width(f.source, joints.len(), action_joints.len(), bodies.len());
    Ok(Reading {
        source: f.source,
        body,
        hinges: Vec::new(),
        joints,
        bodies,
        at,
        to,
        object,
        scale: f.scale,
        wrap: f.wrap,
        width,
    })
}

/// The joints a joint source reads (default: the actions'), each a hinge, with a range where
/// it is mapped onto one.
fn joints(f: &ObsField, model: &Model, action_joints: &[String]) -> Result<Vec<String>, Bad> {
    let joints: Vec<String> = if f.joints.is_empty() {
        action_joints.to_vec()
    } else {
        f.joints.clone()
    };
    let uses_joints = matches!(
        f.source,
        Source::JointPos | Source::JointPosUnit | Source::JointVel
    );
    if !uses_joints {
        return Ok(joints);
    }
    for j in &joints {
        let bad = |m: String| (j.clone(), format!("field `{}`: {m}", f.name));
        let Some((b, k)) = model.joint(j) else {
            return Err(bad(format!("the model has no joint `{j}`")));
        };
        let joint = &model.bodies[b].joints[k];
        if joint.kind != JointKind::Hinge {
            return Err(bad(format!("`{j}` is not a hinge")));
        }
        if f.source == Source::JointPosUnit && joint.range.is_none() {
            return Err(bad(format!("joint `{j}` has no range to map onto [-1, 1]")));
        }
    }
    Ok(joints)
}

/// The bodies `contact_wrench` reads.
fn contact_bodies(f: &ObsField, model: &Model) -> Result<Vec<usize>, Bad> {
    if f.source != Source::ContactWrench {
        return Ok(Vec::new());
    }
    if f.bodies.is_empty() {
        return Err((
            f.name.clone(),
            format!("field `{}`: contact_wrench needs `bodies`", f.name),
        ));
    }
    f.bodies
        .iter()
        .map(|b| model.body(b).ok_or_else(|| no_body(f, b)))
        .collect()
}

/// The object an object source reads (default: the first).
fn object(f: &ObsField, names: &Names<'_>) -> Result<usize, Bad> {
    let needs_object = matches!(
        f.source,
        Source::ObjectPosition
            | Source::ObjectRotation
            | Source::ObjectLinVel
            | Source::ObjectAngVel
            | Source::RotationDifference
            | Source::RotationDistance
    );
    if !needs_object {
        return Ok(0);
    }
    if names.objects.is_empty() {
        return Err((
            f.name.clone(),
            format!("field `{}`: the task has no [[object]] to read", f.name),
        ));
    }
    match &f.object {
        None => Ok(0),
        Some(o) => names.objects.iter().position(|n| n == o).ok_or_else(|| {
            (
                o.clone(),
                format!("field `{}`: the task has no object `{o}`", f.name),
            )
        }),
    }
}

/// A site, body or object named by a field, as a point.
fn point(
    f: &ObsField,
    model: &Model,
    names: &Names<'_>,
    body: Option<&String>,
    site: Option<&String>,
    object: Option<&String>,
) -> Result<Option<At>, Bad> {
    if let Some(s) = site {
        return match model.site(s) {
            Some(_) => Ok(Some(At::Site(s.clone()))),
            None => Err((
                s.clone(),
                format!("field `{}`: the model has no site `{s}`", f.name),
            )),
        };
    }
    if let Some(o) = object {
        return match names.objects.iter().position(|n| n == o) {
            Some(k) => Ok(Some(At::Object(k))),
            None => Err((
                o.clone(),
                format!("field `{}`: the task has no object `{o}`", f.name),
            )),
        };
    }
    match body {
        Some(b) => model
            .body(b)
            .map(|i| Some(At::Body(i)))
            .ok_or_else(|| no_body(f, b)),
        None => Ok(None),
    }
}

/// The points a point source reads: where it is, and what `relative_position` subtracts.
fn points(
    f: &ObsField,
    model: &Model,
    names: &Names<'_>,
    body: usize,
) -> Result<(Option<At>, Option<At>), Bad> {
    let need = |what: &str| (f.name.clone(), format!("field `{}`: {what}", f.name));
    match f.source {
        Source::SitePosition => match point(f, model, names, None, f.site.as_ref(), None)? {
            Some(at) => Ok((Some(at), None)),
            None => Err(need("site_position needs a `site`")),
        },
        Source::RelativePosition => {
            let at = point(f, model, names, f.body.as_ref(), f.site.as_ref(), None)?
                .or(Some(At::Body(body)));
            match point(f, model, names, f.to.as_ref(), f.to_site.as_ref(), None)? {
                Some(to) => Ok((at, Some(to))),
                None => Err(need("relative_position needs `to` (a body) or `to_site`")),
            }
        }
        Source::ToGoal => {
            let at = point(
                f,
                model,
                names,
                f.body.as_ref(),
                f.site.as_ref(),
                f.object.as_ref(),
            )?
            .or(Some(if names.objects.is_empty() {
                At::Body(body)
            } else {
                At::Object(0)
            }));
            Ok((at, None))
        }
        _ => Ok((None, None)),
    }
}

/// Values a source writes per step.
fn width(source: Source, joints: usize, actions: usize, bodies: usize) -> usize {
    match source {
        Source::Height
        | Source::Yaw
        | Source::Roll
        | Source::Pitch
        | Source::UpProj
        | Source::HeadingProj
        | Source::AngleToTarget
        | Source::Progress
        | Source::RotationDistance => 1,
        Source::Position
        | Source::LinVel
        | Source::LinVelLocal
        | Source::AngVel
        | Source::AngVelLocal
        | Source::ToTarget
        | Source::SitePosition
        | Source::RelativePosition
        | Source::ObjectPosition
        | Source::ObjectLinVel
        | Source::ObjectAngVel
        | Source::GoalPosition
        | Source::ToGoal => 3,
        Source::Rotation
        | Source::ObjectRotation
        | Source::GoalRotation
        | Source::RotationDifference => 4,
        Source::JointPos | Source::JointPosUnit | Source::JointVel => joints,
        Source::JointTorque | Source::LastAction | Source::JointTarget => actions,
        Source::ContactWrench => 6 * bodies,
    }
}

/// The spec's field for a resolved field of `width` values.
fn field_of(f: &ObsField, width: usize) -> Field {
    let kind = match (f.source, width) {
        (
            Source::Position
            | Source::LinVel
            | Source::LinVelLocal
            | Source::AngVel
            | Source::AngVelLocal
            | Source::ToTarget
            | Source::SitePosition
            | Source::RelativePosition
            | Source::ObjectPosition
            | Source::ObjectLinVel
            | Source::ObjectAngVel
            | Source::GoalPosition
            | Source::ToGoal,
            3,
        ) => FieldKind::Vec3,
        (
            Source::Rotation
            | Source::ObjectRotation
            | Source::GoalRotation
            | Source::RotationDifference,
            4,
        ) => FieldKind::Quat,
        (_, 1) => FieldKind::Scalar,
        _ => FieldKind::Array,
    };
    Field {
        name: f.name.clone().into(),
        width,
        kind,
        unit: f.unit.clone().into(),
        doc: f.doc.clone().into(),
    }
}
