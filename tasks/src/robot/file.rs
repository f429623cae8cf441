//! A robot task file's own part (beside the shared header of [`crate::file`]): a TOML document
//! beside an MJCF model that makes a robot a task. It names the model, the observation fields (each read from a named body, site, joint,
//! contact, object or the goal, with its unit, scale and the line the language model sees), the
//! actions and how they drive their joints, the reset noise, the objects the robot acts on, the
//! goal and what counts as reaching it, the termination, the episode length and the TPS. Unknown
//! keys are refused with the file, line and key; every name is checked against the model before
//! anything is built.

use serde::Deserialize;

/// A robot task file's part, as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// The MJCF model, relative to this file.
    pub model: String,
    /// The physics engine that steps the robot: `articulated` (sdkre's own joint-space
    /// dynamics) or `rapier` (rapier3d's multibodies). `SDKRE_PHYSICS` overrides it.
    pub physics: Option<Engine>,
    /// The body whose pose is the robot's (default: the first body with a free joint, else the
    /// first body under `<worldbody>` with joints below it: a fixed base).
    pub root: Option<String>,
    /// Physics steps per control step.
    #[serde(default = "one")]
    pub substeps: u32,
    /// Solver iterations per physics step: rapier's `num_solver_iterations`, which are substeps
    /// of the solver; each recomputes the robot's mass matrix (the main cost of a step).
    #[serde(default = "four")]
    pub solver_iterations: usize,
    /// Whether the robot's parts collide with each other (parents and children never do).
    #[serde(default)]
    pub self_collisions: bool,
    /// Friction of the floor (the model's floor plane is replaced by this ground).
    #[serde(default = "friction")]
    pub floor_friction: f32,
    /// Where the robot walks to.
    #[serde(default)]
    pub target: Target,
    /// How episodes start.
    #[serde(default)]
    pub reset: Reset,
    /// When an episode fails.
    #[serde(default)]
    pub termination: Termination,
    /// The actions, in order (default: every actuator of the model, in file order).
    #[serde(default)]
    pub actions: Vec<Action>,
    /// How actions drive position actuators unless an action says otherwise.
    #[serde(default)]
    pub action_mode: ActionMode,
    /// Targets move this fraction of the way to the new one each step (1: no smoothing;
    /// IsaacGymEnvs' `actionsMovingAverage`).
    #[serde(default = "unit_scale")]
    pub moving_average: f32,
    /// How position and velocity drives are solved: `implicit` (rapier's joint motors, a
    /// spring-damper solved with the constraints: stable at any gain) or `explicit` (the drive's
    /// torque from the state at the start of each physics step, applied as a joint torque, as
    /// MuJoCo applies `kp`; cheaper, since the drives add no constraint rows).
    #[serde(default)]
    pub drives: DriveSolve,
    /// Rad/s per unit of action in `relative` mode (IsaacGymEnvs' `dofSpeedScale`).
    #[serde(default = "speed_scale")]
    pub relative_speed: f32,
    /// Every observation value is clipped to ±this (IsaacGymEnvs' `clipObservations`); none by
    /// default.
    pub obs_clip: Option<f32>,
    /// Free bodies the robot acts on.
    #[serde(default)]
    pub object: Vec<Object>,
    /// The goal: a point and an orientation, sampled at each reset.
    pub goal: Option<Goal>,
    /// What reaching the goal is, and what follows.
    pub success: Option<Success>,
    /// The observation fields the policy sees, in order.
    pub obs: Vec<ObsField>,
    /// Fields only the reward sees, after the observation in the row.
    #[serde(default)]
    pub extra: Vec<ObsField>,
    /// How the Task Performance Score is computed.
    pub tps: Tps,
    /// Seconds per control step: the header's `control_dt` (filled by the loader).
    #[serde(skip)]
    pub control_dt: f32,
}

fn one() -> u32 {
    1
}

fn four() -> usize {
    4
}

fn friction() -> f32 {
    1.0
}

fn speed_scale() -> f32 {
    20.0
}

/// The target the robot walks to.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// World position, m.
    pub position: [f32; 3],
}

impl Default for Target {
    fn default() -> Target {
        Target {
            position: [1000.0, 0.0, 0.0],
        }
    }
}

/// How an episode starts: the model's pose, the root at `root_height`, joints at 0 (clamped into
/// their limits) or a fraction of their range, plus uniform noise.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reset {
    /// Height of the root body at the start, m (default: the model's).
    pub root_height: Option<f32>,
    /// Joint positions get U(−x, x) added, rad.
    #[serde(default)]
    pub joint_noise: f32,
    /// Joint velocities are U(−x, x), rad/s.
    #[serde(default)]
    pub joint_velocity_noise: f32,
    /// Joint positions start at this fraction of a uniform draw over their range (IsaacGymEnvs'
    /// `resetDofPosRandomInterval`: 0.2 · U[lower, upper]), clamped into it; `joint_noise` adds
    /// to it.
    #[serde(default)]
    pub joint_range_noise: f32,
}

/// When an episode fails.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Termination {
    /// The root body's height below which the robot has fallen, m.
    pub min_height: Option<f32>,
    /// A speed no part of the robot reaches in earnest, m/s: a body faster than this is a
    /// physics blow-up (the environment is reset, counted, and the episode does not score).
    pub max_body_speed: Option<f32>,
    /// The object was dropped: its distance from the goal position is above this, m.
    pub object_max_distance: Option<f32>,
    /// The object was dropped: its height is below this, m.
    pub object_min_height: Option<f32>,
}

/// One action: an actuator of the model, its control in [-1, 1] scaled to its control range
/// (torque of a `<motor>`, velocity of a `<velocity>`), or the target of a `<position>` drive.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Action {
    /// The actuator (by name, or by its joint's name).
    pub motor: String,
    /// Torque per unit of control, N·m (default: the motor's gear; `<motor>` only).
    pub gear: Option<f32>,
    /// How the action drives a `<position>` actuator (default: the file's `action_mode`).
    pub mode: Option<ActionMode>,
}

/// The engine a robot task steps on when neither its file nor `SDKRE_PHYSICS` names one.
/// sdkre's own articulated-body engine: validated against MuJoCo, 2-6x its speed on one core
/// (BENCHMARKS.md); `physics = "rapier"` (or `sdkre --physics rapier`) keeps rapier's
/// multibodies.
pub const DEFAULT_ENGINE: Engine = Engine::Articulated;

/// A physics engine for robots.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// sdkre's articulated-body dynamics in joint space.
    Articulated,
    /// rapier3d's multibodies.
    Rapier,
}

impl Engine {
    /// Its name in task files.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Articulated => "articulated",
            Engine::Rapier => "rapier",
        }
    }
}

/// How drives are solved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DriveSolve {
    /// Rapier joint motors.
    #[default]
    Implicit,
    /// Joint torques from the state at each physics step.
    Explicit,
}

/// How an action in [-1, 1] sets a position drive's target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionMode {
    /// The action is the torque (or velocity) over the actuator's control range; for a position
    /// drive, the same as `position`.
    #[default]
    Torque,
    /// The target is the action mapped onto the joint's range (IsaacGymEnvs'
    /// `lower + (a + 1)/2 · (upper − lower)`).
    Position,
    /// The target moves by `relative_speed · dt · a` from the last one, clamped to the range.
    Relative,
}

/// A free body the robot acts on: a body of the model with a free joint, or declared here.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Object {
    /// Its name (what observations and the goal refer to).
    pub name: String,
    /// The model's body it is (a body with a free joint); else the shape below is built.
    pub body: Option<String>,
    /// `box`, `sphere`, `capsule` or `mesh`.
    pub shape: Option<ObjectShape>,
    /// Box: half-extents; sphere: radius; capsule: radius and half-length (as MJCF sizes).
    #[serde(default)]
    pub size: Vec<f32>,
    /// An STL file relative to the task file (`shape = "mesh"`), collided as its convex hull.
    pub mesh: Option<String>,
    /// Mass, kg (else from `density`).
    pub mass: Option<f32>,
    /// Density, kg/m³.
    #[serde(default = "water")]
    pub density: f32,
    /// Sliding friction.
    #[serde(default = "unit_scale")]
    pub friction: f32,
    /// Start position, m: in the frame of `relative_to` (default: the world).
    #[serde(default)]
    pub pos: [f32; 3],
    /// Start orientation (w, x, y, z) in that frame.
    #[serde(default = "identity")]
    pub quat: [f32; 4],
    /// A body of the model the start pose is relative to.
    pub relative_to: Option<String>,
    /// Each start position coordinate gets U(−x, x), m.
    #[serde(default)]
    pub position_noise: f32,
    /// The start orientation at each reset.
    #[serde(default)]
    pub orientation: Orientation,
}

fn water() -> f32 {
    1000.0
}

fn identity() -> [f32; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// Shapes of declared objects.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ObjectShape {
    /// A box of half-extents `size`.
    Box,
    /// A sphere of radius `size[0]`.
    Sphere,
    /// A capsule along z of radius `size[0]` and half-length `size[1]`.
    Capsule,
    /// The convex hull of `mesh`.
    Mesh,
}

/// A random orientation drawn at each reset (or goal).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Orientation {
    /// The start (or identity) orientation, always.
    #[default]
    None,
    /// Uniform over all rotations.
    Uniform,
    /// IsaacGymEnvs' `Rx(U[−π, π]) · Ry(U[−π, π])`.
    Xy,
}

/// The goal: where the object (or a body or site of the robot) should be, and how it should
/// be turned.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Goal {
    /// A fixed goal position, m (world frame).
    pub position: Option<[f32; 3]>,
    /// A box the goal position is sampled in at each reset: lower corner.
    pub position_min: Option<[f32; 3]>,
    /// Upper corner of that box.
    pub position_max: Option<[f32; 3]>,
    /// The goal orientation at each reset.
    #[serde(default)]
    pub orientation: Orientation,
    /// After a success, a new goal is drawn and the episode goes on (else it ends).
    #[serde(default)]
    pub resample_on_success: bool,
    /// Where `sdkre play --gif` draws the goal (a ghost of the object at the goal orientation),
    /// relative to the goal position (IsaacGymEnvs' goal displacement), m.
    #[serde(default)]
    pub marker_offset: [f32; 3],
}

/// When the goal is reached.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Success {
    /// What must reach the goal: an object's name (default: the first object), or with `body`
    /// or `site` a point of the robot.
    pub object: Option<String>,
    /// A body of the robot whose origin must reach the goal position.
    pub body: Option<String>,
    /// A site of the robot that must reach the goal position.
    pub site: Option<String>,
    /// Within this distance of the goal position, m.
    pub position_tolerance: Option<f32>,
    /// Within this rotation distance of the goal orientation (2·asin |vec(q · conj(goal))|), rad.
    pub rotation_tolerance: Option<f32>,
}

/// What an observation field reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// A body's height above the floor (scalar, m).
    Height,
    /// A body's position, world frame (vec3, m).
    Position,
    /// A body's orientation (quat).
    Rotation,
    /// A body's linear velocity, world frame (vec3, m/s).
    LinVel,
    /// A body's linear velocity in its own frame (vec3, m/s).
    LinVelLocal,
    /// A body's angular velocity, world frame (vec3, rad/s).
    AngVel,
    /// A body's angular velocity in its own frame (vec3, rad/s).
    AngVelLocal,
    /// Yaw of a body (about world z), rad.
    Yaw,
    /// Roll of a body (about its x), rad.
    Roll,
    /// Pitch of a body, rad.
    Pitch,
    /// The z component of a body's up axis (1 upright).
    UpProj,
    /// Cosine between a body's forward (x) axis and the direction to the target, in the plane.
    HeadingProj,
    /// Angle from a body's heading to the target, rad.
    AngleToTarget,
    /// The target minus a body's position, world frame (vec3, m).
    ToTarget,
    /// Speed towards the target over the last step, m/s (the change of the planar distance).
    Progress,
    /// Joint angles (rad), one per joint listed.
    JointPos,
    /// Joint angles mapped to [-1, 1] over their limits.
    JointPosUnit,
    /// Joint angular velocities, rad/s.
    JointVel,
    /// The torques the actions applied in the last step, N·m, one per action.
    JointTorque,
    /// Contact force and torque on each listed body, in that body's frame (6 per body: force
    /// then torque about the body's origin), N and N·m.
    ContactWrench,
    /// The actions of the last step (one per action).
    LastAction,
    /// A site's position, world frame (vec3, m).
    SitePosition,
    /// A body's or site's position minus another's (`to` / `to_site`), world frame (vec3, m).
    RelativePosition,
    /// An object's position (vec3, m).
    ObjectPosition,
    /// An object's orientation (quat).
    ObjectRotation,
    /// An object's linear velocity (vec3, m/s).
    ObjectLinVel,
    /// An object's angular velocity (vec3, rad/s).
    ObjectAngVel,
    /// The goal position (vec3, m).
    GoalPosition,
    /// The goal orientation (quat).
    GoalRotation,
    /// The goal position minus a body's, site's or object's position (vec3, m).
    ToGoal,
    /// The object's orientation times the conjugate of the goal's (quat).
    RotationDifference,
    /// The rotation distance of the object to the goal, 2·asin |vec(object · conj(goal))| (rad).
    RotationDistance,
    /// The drives' targets (one per action), rad.
    JointTarget,
}

/// How angles are wrapped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wrap {
    /// Into (−π, π].
    #[default]
    Pi,
    /// Into [0, 2π).
    TwoPi,
}

/// One observation (or reward-only) field.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObsField {
    /// The field's name in `Obs`: a Rust identifier.
    pub name: String,
    /// What it reads.
    pub source: Source,
    /// The body it reads (body sources; default: the root).
    pub body: Option<String>,
    /// The bodies it reads (`contact_wrench`).
    #[serde(default)]
    pub bodies: Vec<String>,
    /// The site it reads (`site_position`, `relative_position`, `to_goal`).
    pub site: Option<String>,
    /// The object it reads (object sources, `to_goal`, rotations; default: the first object).
    pub object: Option<String>,
    /// `relative_position`: the body subtracted.
    pub to: Option<String>,
    /// `relative_position`: the site subtracted.
    pub to_site: Option<String>,
    /// The joints it reads (joint sources; default: the actions' joints, in action order).
    #[serde(default)]
    pub joints: Vec<String>,
    /// Every value is multiplied by this.
    #[serde(default = "unit_scale")]
    pub scale: f32,
    /// How angles are wrapped (`yaw`, `roll`, `pitch`, `angle_to_target`).
    #[serde(default)]
    pub wrap: Wrap,
    /// Physical unit, as the language model sees it.
    #[serde(default)]
    pub unit: String,
    /// The line the language model sees.
    pub doc: String,
}

fn unit_scale() -> f32 {
    1.0
}

/// The Task Performance Score.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tps {
    /// `progress`: metres travelled towards the target in an episode; `steps`: the episode's
    /// length in steps; `successes`: goals reached in an episode; `distance`: minus the mean
    /// distance of the success point to the goal over the episode's last `last_steps` steps.
    pub kind: TpsKind,
    /// `distance`: the steps at the end of an episode the distance is averaged over.
    #[serde(default = "ten")]
    pub last_steps: u32,
    /// `distance`: the object whose distance to the goal counts (default: [success]'s point,
    /// else the first object).
    pub object: Option<String>,
    /// `distance`: a body of the robot whose origin's distance counts.
    pub body: Option<String>,
    /// `distance`: a site of the robot whose distance counts.
    pub site: Option<String>,
    /// What it means, in words (shown to the language model).
    pub doc: String,
}

/// Kinds of TPS.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TpsKind {
    /// Metres towards the target over the episode.
    Progress,
    /// Steps before the episode ended.
    Steps,
    /// Goals reached in the episode.
    Successes,
    /// Minus the mean distance to the goal over the episode's last steps, m.
    Distance,
}

fn ten() -> u32 {
    10
}
