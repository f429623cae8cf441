//! Observation fields of a robot task, read every step from the physics' neutral state view
//! (each was resolved once against the model by the loader: its body, site, joints, contact
//! bodies, object or the goal).

use super::file::{Source, Wrap};
use super::layout::Layout;
use super::manip::{rotation_difference, rotation_distance};
use super::physics::Physics;
use crate::math::{Rotation, Vector, euler_zyx};

/// A point a field reads: a body's origin or a site.
#[derive(Clone, Debug)]
pub(super) enum At {
    Body(usize),
    Site(String),
    Object(usize),
}

/// A field resolved against the model.
#[derive(Clone, Debug)]
pub struct Reading {
    pub(super) source: Source,
    /// Body index (body sources).
    pub(super) body: usize,
    /// Joint names (joint sources).
    pub(super) joints: Vec<String>,
    /// Their hinge indices, and each one's range.
    pub(super) hinges: Vec<(usize, Option<[f32; 2]>)>,
    /// Body indices (contact sources).
    pub(super) bodies: Vec<usize>,
    /// The point it reads (point sources), and the one subtracted (`relative_position`).
    pub(super) at: Option<At>,
    pub(super) to: Option<At>,
    /// The object it reads (object sources), by index.
    pub(super) object: usize,
    pub(super) scale: f32,
    pub(super) wrap: Wrap,
    /// Values per step.
    pub(super) width: usize,
}

/// What a reading reads from.
pub struct Context<'a, P> {
    pub phys: &'a P,
    pub env: usize,
    pub layout: &'a Layout,
    pub target: Vector,
    pub last_action: &'a [f32],
    pub torques: &'a [f32],
    /// The drives' targets, one per action.
    pub targets: &'a [f32],
    /// The goal's position and orientation (a task without a goal: the origin, identity).
    pub goal: (Vector, Rotation),
    /// Speed towards the target over the last step, m/s.
    pub progress: f32,
}

fn wrap(a: f32, w: Wrap) -> f32 {
    use std::f32::consts::{PI, TAU};
    match w {
        Wrap::Pi => {
            let x = a.rem_euclid(TAU);
            if x > PI { x - TAU } else { x }
        }
        Wrap::TwoPi => a.rem_euclid(TAU),
    }
}

fn euler(q: Rotation) -> (f32, f32, f32) {
    euler_zyx(q)
}

/// Where a point is now.
fn position_of<P: Physics>(c: &Context<'_, P>, at: &At) -> Vector {
    match at {
        At::Body(i) => c
            .phys
            .body_pose(c.env, *i)
            .transform_point(c.layout.body_frame[*i].translation),
        At::Site(name) => {
            let (b, local) = c.layout.sites[name];
            c.phys.body_pose(c.env, b).transform_point(local)
        }
        At::Object(k) => c.phys.object_pose(c.env, *k).translation,
    }
}

fn quat(q: Rotation) -> [f32; 4] {
    [q.x, q.y, q.z, q.w]
}

impl Reading {
    /// Values this field writes.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Its joints' hinge indices, once the layout is known.
    pub fn bind(&mut self, layout: &Layout) {
        self.hinges = self
            .joints
            .iter()
            .map(|n| {
                let j = layout.hinge(n).expect("checked at load");
                (j, layout.hinges[j].range)
            })
            .collect();
    }

    /// Writes the field's values into `out` (`width` of them).
    pub fn read<P: Physics>(&self, c: &Context<'_, P>, out: &mut [f32]) {
        match self.source {
            Source::Height
            | Source::Position
            | Source::Rotation
            | Source::LinVel
            | Source::LinVelLocal
            | Source::AngVel
            | Source::AngVelLocal
            | Source::Yaw
            | Source::Pitch
            | Source::Roll
            | Source::UpProj
            | Source::HeadingProj
            | Source::AngleToTarget
            | Source::ToTarget => self.read_body(c, out),
            Source::Progress
            | Source::JointPos
            | Source::JointPosUnit
            | Source::JointVel
            | Source::JointTorque
            | Source::LastAction
            | Source::JointTarget => self.read_control(c, out),
            _ => self.read_world(c, out),
        }
    }

    /// A body's pose and motion, and the walker's heading and target.
    fn read_body<P: Physics>(&self, c: &Context<'_, P>, out: &mut [f32]) {
        let pose = c.phys.body_pose(c.env, self.body);
        let (linvel, angvel) = c.phys.body_velocity(c.env, self.body);
        let p = pose.translation;
        let q = pose.rotation;
        let to_target = {
            let mut d = c.target - p;
            d.z = 0.0;
            d
        };
        let mut put = |i: usize, v: f32| out[i] = v * self.scale;
        match self.source {
            Source::Height => put(0, p.z),
            Source::Position => {
                for k in 0..3 {
                    put(k, p[k]);
                }
            }
            Source::Rotation => {
                let v = [q.x, q.y, q.z, q.w];
                for (k, x) in v.iter().enumerate() {
                    out[k] = *x;
                }
            }
            Source::LinVel => {
                let v = linvel;
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::LinVelLocal => {
                let v = q.inverse() * linvel;
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::AngVel => {
                let v = angvel;
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::AngVelLocal => {
                let v = q.inverse() * angvel;
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::Yaw => put(0, wrap(euler(q).0, self.wrap)),
            Source::Pitch => put(0, wrap(euler(q).1, self.wrap)),
            Source::Roll => put(0, wrap(euler(q).2, self.wrap)),
            Source::UpProj => put(0, (q * Vector::Z).z),
            Source::HeadingProj => {
                let heading = q * Vector::X;
                let d = to_target.normalize_or_zero();
                put(0, heading.dot(d));
            }
            Source::AngleToTarget => {
                let toward = to_target.y.atan2(to_target.x);
                put(0, wrap(toward - euler(q).0, self.wrap));
            }
            Source::ToTarget => {
                let d = c.target - p;
                for k in 0..3 {
                    put(k, d[k]);
                }
            }
            _ => unreachable!("a body field"),
        }
    }

    /// Joints, torques, actions, drive targets and the walker's progress.
    fn read_control<P: Physics>(&self, c: &Context<'_, P>, out: &mut [f32]) {
        let mut put = |i: usize, v: f32| out[i] = v * self.scale;
        match self.source {
            Source::Progress => put(0, c.progress),
            Source::JointPos | Source::JointPosUnit | Source::JointVel => {
                for (k, &(j, range)) in self.hinges.iter().enumerate() {
                    let (angle, vel) = c.phys.joint(c.env, j);
                    let v = match self.source {
                        Source::JointPos => angle,
                        Source::JointVel => vel,
                        _ => {
                            let [lo, hi] = range.expect("checked at load");
                            (2.0 * angle - hi - lo) / (hi - lo)
                        }
                    };
                    put(k, v);
                }
            }
            Source::JointTorque => {
                for (k, t) in c.torques.iter().enumerate() {
                    put(k, *t);
                }
            }
            Source::LastAction => {
                for (k, a) in c.last_action.iter().enumerate() {
                    put(k, *a);
                }
            }
            Source::JointTarget => {
                for (k, t) in c.targets.iter().enumerate() {
                    put(k, *t);
                }
            }
            _ => unreachable!("a control field"),
        }
    }

    /// Sites, objects, the goal and contact wrenches.
    fn read_world<P: Physics>(&self, c: &Context<'_, P>, out: &mut [f32]) {
        let mut put = |i: usize, v: f32| out[i] = v * self.scale;
        match self.source {
            Source::SitePosition | Source::RelativePosition | Source::ToGoal => {
                let p = position_of(c, self.at.as_ref().expect("resolved"));
                let v = match (self.source, &self.to) {
                    (Source::RelativePosition, Some(to)) => p - position_of(c, to),
                    (Source::ToGoal, _) => c.goal.0 - p,
                    _ => p,
                };
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::ObjectPosition
            | Source::ObjectLinVel
            | Source::ObjectAngVel
            | Source::ObjectRotation
            | Source::RotationDifference
            | Source::RotationDistance => {
                let o = c.phys.object_pose(c.env, self.object);
                let (o_lin, o_ang) = c.phys.object_velocity(c.env, self.object);
                let v = match self.source {
                    Source::ObjectPosition => o.translation,
                    Source::ObjectLinVel => o_lin,
                    Source::ObjectAngVel => o_ang,
                    Source::ObjectRotation => {
                        out[..4].copy_from_slice(&quat(o.rotation));
                        return;
                    }
                    Source::RotationDifference => {
                        out[..4].copy_from_slice(&quat(rotation_difference(o.rotation, c.goal.1)));
                        return;
                    }
                    _ => {
                        out[0] = rotation_distance(o.rotation, c.goal.1) * self.scale;
                        return;
                    }
                };
                for k in 0..3 {
                    put(k, v[k]);
                }
            }
            Source::GoalPosition => {
                for k in 0..3 {
                    put(k, c.goal.0[k]);
                }
            }
            Source::GoalRotation => out[..4].copy_from_slice(&quat(c.goal.1)),
            Source::ContactWrench => {
                for (n, &body) in self.bodies.iter().enumerate() {
                    let (f, t) = contact_wrench(c, body);
                    for k in 0..3 {
                        put(6 * n + k, f[k]);
                        put(6 * n + 3 + k, t[k]);
                    }
                }
            }
            _ => unreachable!("a world field"),
        }
    }
}

/// The contact force and torque (about the body's origin) on a model body, in its frame.
fn contact_wrench<P: Physics>(c: &Context<'_, P>, body: usize) -> (Vector, Vector) {
    let rot = c.phys.body_pose(c.env, body).rotation;
    let (force, torque) = c.phys.contact_wrench(c.env, body);
    (rot.inverse() * force, rot.inverse() * torque)
}
