//! The task file: a TOML document beside an MJCF model that makes a robot a task. It names the
//! model, the control period, the observation fields (each read from a named body, joint or
//! contact, with its unit, scale and the line the language model sees), the actions, the reset
//! noise, the termination, the episode length and the TPS. Unknown keys are refused with the
//! file, line and key; every name is checked against the model before anything is built.

use serde::Deserialize;

/// A task file as written.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// Task identifier (letters, digits and `-`).
    pub name: String,
    /// One or two sentences for the language model: what the robot must do.
    pub description: String,
    /// The MJCF model, relative to this file.
    pub model: String,
    /// The body whose pose is the robot's (default: the first body with a free joint).
    pub root: Option<String>,
    /// Seconds per control step.
    pub control_dt: f32,
    /// Physics steps per control step.
    #[serde(default = "one")]
    pub substeps: u32,
    /// Solver iterations per physics step: rapier's `num_solver_iterations`, which are substeps
    /// of the solver; each recomputes the robot's mass matrix (the main cost of a step).
    #[serde(default = "four")]
    pub solver_iterations: usize,
    /// Steps after which an episode is truncated.
    pub max_episode_steps: u32,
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
    /// The actions, in order (default: every `<motor>` of the model, in file order).
    #[serde(default)]
    pub actions: Vec<Action>,
    /// The observation fields the policy sees, in order.
    pub obs: Vec<ObsField>,
    /// Fields only the reward sees, after the observation in the row.
    #[serde(default)]
    pub extra: Vec<ObsField>,
    /// How the Task Performance Score is computed.
    pub tps: Tps,
    /// Training settings for this task: a partial `sdkre train` config (`envs`, `steps`,
    /// `[train.ppo]`, ...) applied before the user's own.
    #[serde(default)]
    pub train: Option<toml::Table>,
    /// The offline proposer's unit library for this task: names and Rust expressions over
    /// `o: &Obs`.
    #[serde(default)]
    pub offline: Vec<OfflineUnit>,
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
/// their limits) plus uniform noise.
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
}

/// One action: a motor of the model, its control in [-1, 1] scaled to its control range.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Action {
    /// The `<motor>` (by name, or by its joint's name).
    pub motor: String,
    /// Torque per unit of control, N·m (default: the motor's gear).
    pub gear: Option<f32>,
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
    /// length in steps.
    pub kind: TpsKind,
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
}

/// One unit of the offline proposer's library.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OfflineUnit {
    /// Unit name.
    pub name: String,
    /// A Rust expression over `o: &Obs`.
    pub body: String,
}
