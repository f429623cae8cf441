//! How actions move the robot, and the fixed tendons that couple its joints.
//!
//! - A `<motor>` action is a torque: `[-1, 1]` onto the control range, times the gear, applied
//!   as equal and opposite torques on the joint's two links every physics step.
//! - A `<position>` action sets the target of the joint's drive with the actuator's `kp` and
//!   `kv`, limited to its `forcerange`: with `drives = "implicit"` the physics engine solves it
//!   with its constraints, `kp·(target − q) − kv·q̇` (rapier: a force-based joint motor at the
//!   end of each solver step, where MuJoCo integrates `kp` explicitly; at the step sizes robots
//!   use the two agree closely: BENCHMARKS.md, "A position-driven hinge beside MuJoCo's"); with
//!   `explicit`, the drive's torque from the state at the start of each physics step. In `position` mode the target is
//!   the action mapped onto the joint's range (IsaacGymEnvs' `lower + (a + 1)/2·(upper −
//!   lower)`); in `relative` mode it moves by `relative_speed · control_dt · a`; either way it
//!   is smoothed by `moving_average` and clamped to the range.
//! - A `<velocity>` action sets a velocity drive's target speed over its control range.
//! - A fixed tendon of one joint narrows that joint's range. A fixed tendon of two joints keeps
//!   `c₁·q₁ + c₂·q₂` within its range by moving the follower's limits with the leader before
//!   each physics step: the follower is the joint no actuator drives (the second one when both
//!   or neither are). The coupling is one-sided: the leader feels no tendon force, and within a
//!   physics step the follower lags the leader's motion by that step (the error is measured in
//!   the tests).

use super::file::ActionMode;
use super::physics::Physics;

/// What one action drives.
#[derive(Clone, Debug)]
pub enum ActionKind {
    /// A torque of `gear` times the control, the action mapped onto `ctrl`.
    Torque {
        /// N·m per unit of control.
        gear: f32,
        /// The control range.
        ctrl: [f32; 2],
    },
    /// A PD drive towards a target in `range`.
    Position {
        /// Stiffness, N·m/rad.
        kp: f32,
        /// Damping, N·m·s/rad.
        kv: f32,
        /// The joint's (or the actuator's control) range, rad.
        range: [f32; 2],
        /// The drive's torque limit, N·m.
        max_force: f32,
        /// How the action sets the target.
        mode: ActionMode,
    },
    /// A velocity drive towards the action over `ctrl`.
    Velocity {
        /// Gain, N·m·s/rad.
        kv: f32,
        /// The control range, rad/s.
        ctrl: [f32; 2],
        /// The drive's torque limit, N·m.
        max_force: f32,
    },
}

/// One action: its joint and what it drives.
#[derive(Clone, Debug)]
pub struct ActionDef {
    /// The joint's name.
    pub joint: String,
    /// Its hinge index (set when the layout is known).
    pub hinge: usize,
    /// What it drives.
    pub kind: ActionKind,
}

impl ActionDef {
    /// The line the language model sees about it.
    pub fn doc(&self, k: usize) -> String {
        let j = &self.joint;
        match &self.kind {
            ActionKind::Torque { gear, ctrl } => format!(
                "actions[{k}]: torque on `{j}`, -1..1 maps to {}..{} N m",
                ctrl[0] * gear,
                ctrl[1] * gear
            ),
            ActionKind::Position {
                range,
                mode: ActionMode::Relative,
                ..
            } => format!(
                "actions[{k}]: moves the target angle of `{j}` (range {:.3}..{:.3} rad) at up to the relative speed",
                range[0], range[1]
            ),
            ActionKind::Position { range, .. } => format!(
                "actions[{k}]: target angle of `{j}`, -1..1 maps to {:.3}..{:.3} rad",
                range[0], range[1]
            ),
            ActionKind::Velocity { ctrl, .. } => format!(
                "actions[{k}]: target speed of `{j}`, -1..1 maps to {}..{} rad/s",
                ctrl[0], ctrl[1]
            ),
        }
    }

    /// The target a position action starts an episode with: the joint's angle, in range.
    pub fn start_target(&self, angle: f32) -> f32 {
        match self.kind {
            ActionKind::Position { range, .. } => angle.clamp(range[0], range[1]),
            _ => 0.0,
        }
    }
}

/// A two-joint fixed tendon: `c_leader·q_leader + c_follower·q_follower` within `range`.
#[derive(Clone, Debug)]
pub struct Coupling {
    /// The tendon's name.
    #[cfg_attr(not(test), allow(dead_code))]
    pub name: String,
    /// The hinge that moves freely.
    pub leader: usize,
    /// Its coefficient.
    pub c_leader: f32,
    /// The hinge whose limits follow.
    pub follower: usize,
    /// Its name.
    pub follower_name: String,
    /// Its own range.
    pub follower_range: Option<[f32; 2]>,
    /// Its coefficient.
    pub c_follower: f32,
    /// The tendon's range.
    pub range: [f32; 2],
}

impl Coupling {
    /// The follower's interval for the leader at `q_leader`, before the follower's own range.
    pub fn interval(&self, q_leader: f32) -> [f32; 2] {
        let a = (self.range[0] - self.c_leader * q_leader) / self.c_follower;
        let b = (self.range[1] - self.c_leader * q_leader) / self.c_follower;
        [a.min(b), a.max(b)]
    }

    /// The tendon's length at joint angles `q_leader`, `q_follower`.
    #[cfg_attr(not(test), allow(dead_code))]
    pub fn length(&self, q_leader: f32, q_follower: f32) -> f32 {
        self.c_leader * q_leader + self.c_follower * q_follower
    }
}

/// Moves every follower's limits in environment `env` to where its tendons allow, given where
/// its leaders will be at the end of the physics step of length `dt` (their angles now plus
/// their velocities times `dt`). Several tendons on one follower intersect; the joint's own
/// range bounds them all.
pub fn apply_couplings<P: Physics>(phys: &mut P, env: usize, couplings: &[Coupling], dt: f32) {
    let mut i = 0;
    while i < couplings.len() {
        let f = &couplings[i];
        let [mut lo, mut hi] = f
            .follower_range
            .unwrap_or([f32::NEG_INFINITY, f32::INFINITY]);
        let mut j = i;
        while j < couplings.len() && couplings[j].follower == f.follower {
            let c = &couplings[j];
            let (q, v) = phys.joint(env, c.leader);
            let [a, b] = c.interval(q + v * dt);
            lo = lo.max(a);
            hi = hi.min(b);
            j += 1;
        }
        if lo > hi {
            // The tendons and the range disagree: hold the nearest point of the range.
            let m = 0.5 * (lo + hi);
            lo = m;
            hi = m;
        }
        phys.set_limits(env, f.follower, lo, hi);
        i = j;
    }
}

/// `a` in [-1, 1] onto `[lo, hi]`.
pub fn map(a: f32, [lo, hi]: [f32; 2]) -> f32 {
    lo + (a + 1.0) * 0.5 * (hi - lo)
}
