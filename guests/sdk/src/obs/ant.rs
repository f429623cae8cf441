//! The `ant` observation view for native builds. Generated from the task spec by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.

#[allow(unused_imports)]
use crate::{Quat, Vec3};

/// One `ant` environment's observation, as reward code sees it.
///
/// Generated from the task's observation spec; layout 4cd293db78017424af685204c4684041487eba01f656c02aef88d1b79146653c.
#[derive(Clone, Copy, Debug)]
pub struct Obs {
    /// height of the torso centre above the floor; the episode ends below 0.31 [m]
    pub torso_height: f32,
    /// torso linear velocity in the torso's own frame (x is the torso's forward axis) [m/s]
    pub lin_vel: Vec3,
    /// torso angular velocity in the torso's own frame [rad/s]
    pub ang_vel: Vec3,
    /// torso heading about the vertical, in [0, 2pi); 0 faces the target [rad]
    pub yaw: f32,
    /// torso roll about its forward axis, in [0, 2pi) [rad]
    pub roll: f32,
    /// angle from the torso's heading to the direction of the target, in (-pi, pi] [rad]
    pub angle_to_target: f32,
    /// vertical component of the torso's up axis: 1 upright, 0 on its side, -1 upside down
    pub up_proj: f32,
    /// cosine between the torso's forward axis and the direction to the target (1 facing it)
    pub heading_proj: f32,
    /// the 8 joint angles (hip_1, ankle_1, .., hip_4, ankle_4) mapped to [-1, 1] over their limits
    pub dof_pos: [f32; 8],
    /// the 8 joint angular velocities, times 0.2 [0.2 rad/s]
    pub dof_vel: [f32; 8],
    /// contact force (3) then torque (3) on each foot in the foot's frame, times 0.1: front left, front right, back left, back right [0.1 N, 0.1 N m]
    pub foot_forces: [f32; 24],
    /// the 8 actions applied in the last step, in [-1, 1]
    pub prev_actions: [f32; 8],
    /// torso position, world frame (reward only; the target is at x = 1000) [m]
    pub torso_pos: Vec3,
    /// speed towards the target over the last step (reward only): the change of the distance to the target per second [m/s]
    pub progress: f32,
    /// the actions applied in this step, each in [-1, 1]
    pub actions: [f32; 8],
}

impl sdkre_sdk::RewardObs for Obs {
    const WIDTH: usize = 72;

    #[inline(always)]
    fn from_row(row: &[f32]) -> Obs {
        let r: &[f32; 72] = row.try_into().expect("row width");
        Obs {
            torso_height: r[0],
            lin_vel: sdkre_sdk::Vec3::new(r[1], r[2], r[3]),
            ang_vel: sdkre_sdk::Vec3::new(r[4], r[5], r[6]),
            yaw: r[7],
            roll: r[8],
            angle_to_target: r[9],
            up_proj: r[10],
            heading_proj: r[11],
            dof_pos: [r[12], r[13], r[14], r[15], r[16], r[17], r[18], r[19]],
            dof_vel: [r[20], r[21], r[22], r[23], r[24], r[25], r[26], r[27]],
            foot_forces: [r[28], r[29], r[30], r[31], r[32], r[33], r[34], r[35], r[36], r[37], r[38], r[39], r[40], r[41], r[42], r[43], r[44], r[45], r[46], r[47], r[48], r[49], r[50], r[51]],
            prev_actions: [r[52], r[53], r[54], r[55], r[56], r[57], r[58], r[59]],
            torso_pos: sdkre_sdk::Vec3::new(r[60], r[61], r[62]),
            progress: r[63],
            actions: [r[64], r[65], r[66], r[67], r[68], r[69], r[70], r[71]],
        }
    }
}
