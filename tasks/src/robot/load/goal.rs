//! The goal, what reaching it is, the point the `distance` TPS measures, and the termination
//! keys that need an object or a goal.

use super::resolve::{SuccessAt, point_at};
use crate::file::{Lines, TaskFileError};
use crate::math::Vector;
use crate::robot::file::{TaskFile, TpsKind};
use crate::robot::manip::{GoalDef, GoalPosition};
use crate::robot::mjcf::Model;

/// The goal and its points, before the layout turns the points into bodies.
pub struct Goals {
    /// The goal.
    pub goal: Option<GoalDef>,
    /// Success: its point and tolerances.
    pub success: Option<(SuccessAt, Option<f32>, Option<f32>)>,
    /// The point whose distance to the goal is tracked.
    pub measured: Option<SuccessAt>,
}

/// `[goal]`: a fixed position or a box to draw it in.
fn goal(file: &TaskFile, l: &Lines<'_>) -> Result<Option<GoalDef>, TaskFileError> {
    let Some(g) = &file.goal else {
        return Ok(None);
    };
    let line = l.key("[goal]");
    let position = match (g.position, g.position_min, g.position_max) {
        (Some(p), None, None) => GoalPosition::Fixed(Vector::from(p)),
        (None, Some(lo), Some(hi)) => {
            if (0..3).any(|k| lo[k] > hi[k]) {
                return Err(l.at(line, "goal: position_min is above position_max".into()));
            }
            GoalPosition::Box(Vector::from(lo), Vector::from(hi))
        }
        _ => {
            return Err(l.at(
                line,
                "goal: give `position`, or `position_min` and `position_max`".into(),
            ));
        }
    };
    Ok(Some(GoalDef {
        position,
        orientation: g.orientation,
        resample_on_success: g.resample_on_success,
    }))
}

type Success = (SuccessAt, Option<f32>, Option<f32>);

/// `[success]`: the point that must reach the goal, within which tolerances.
fn success(
    file: &TaskFile,
    model: &Model,
    objects: &[String],
    has_goal: bool,
    l: &Lines<'_>,
) -> Result<Option<Success>, TaskFileError> {
    let Some(s) = &file.success else {
        return Ok(None);
    };
    let line = l.key("[success]");
    if !has_goal {
        return Err(l.at(line, "[success] needs a [goal] to reach".into()));
    }
    let point = match point_at("success", model, objects, &s.object, &s.body, &s.site, l)? {
        Some(p) => p,
        None if !objects.is_empty() => SuccessAt::Object(0),
        None => {
            return Err(l.at(
                line,
                "success: name one of `object`, `body` or `site` (the point that must reach the goal)"
                    .into(),
            ));
        }
    };
    if s.position_tolerance.is_none() && s.rotation_tolerance.is_none() {
        return Err(l.at(
            line,
            "success: give position_tolerance, rotation_tolerance or both".into(),
        ));
    }
    if s.rotation_tolerance.is_some() && !matches!(point, SuccessAt::Object(_)) {
        return Err(l.at(
            line,
            "success: rotation_tolerance needs an object (a robot point has no orientation goal)"
                .into(),
        ));
    }
    Ok(Some((point, s.position_tolerance, s.rotation_tolerance)))
}

/// Resolves the goal, success and the measured point; checks the TPS and termination keys
/// that depend on them.
pub fn resolve(
    file: &TaskFile,
    model: &Model,
    objects: &[String],
    l: &Lines<'_>,
) -> Result<Goals, TaskFileError> {
    let goal = goal(file, l)?;
    let success = success(file, model, objects, goal.is_some(), l)?;
    let tps = &file.tps;
    match tps.kind {
        TpsKind::Successes if success.is_none() => {
            return Err(l.at(
                l.key("kind"),
                "tps kind `successes` needs [goal] and [success]".into(),
            ));
        }
        TpsKind::Distance if goal.is_none() => {
            return Err(l.at(l.key("kind"), "tps kind `distance` needs a [goal]".into()));
        }
        TpsKind::Distance if tps.last_steps == 0 => {
            return Err(l.at(l.key("last_steps"), "last_steps must be positive".into()));
        }
        _ => {}
    }
    let measured = match point_at("tps", model, objects, &tps.object, &tps.body, &tps.site, l)? {
        Some(p) => Some(p),
        None => match &success {
            Some((p, _, _)) => Some(p.clone()),
            None => (!objects.is_empty()).then_some(SuccessAt::Object(0)),
        },
    };
    if tps.kind == TpsKind::Distance && measured.is_none() {
        return Err(l.at(
            l.key("kind"),
            "tps kind `distance` needs a point to measure: `object`, `body` or `site` in [tps], a [success] point or an [[object]]"
                .into(),
        ));
    }
    let t = &file.termination;
    if (t.object_max_distance.is_some() || t.object_min_height.is_some()) && objects.is_empty() {
        return Err(l.at(
            l.key("object_m"),
            "termination: object_max_distance and object_min_height need an [[object]]".into(),
        ));
    }
    if t.object_max_distance.is_some() && goal.is_none() {
        return Err(l.at(
            l.key("object_max_distance"),
            "termination: object_max_distance is measured from the [goal]".into(),
        ));
    }
    Ok(Goals {
        goal,
        success,
        measured,
    })
}
