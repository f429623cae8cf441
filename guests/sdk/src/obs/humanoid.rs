//! The `humanoid` observation view for native builds. Generated from the task spec by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.

#[allow(unused_imports)]
use crate::{Quat, Vec3};

/// One `humanoid` environment's observation, as reward code sees it.
///
/// Generated from the task's observation spec; layout 0cfdb38f5e04718f308ea3b55730107e4659a111f224ccdf9b266b1fac70d904.
#[derive(Clone, Copy, Debug)]
pub struct Obs {
    /// height of the torso centre above the floor; the episode ends below 0.8 [m]
    pub torso_height: f32,
    /// torso linear velocity in the torso's own frame (x is the torso's forward axis) [m/s]
    pub lin_vel: Vec3,
    /// torso angular velocity in the torso's own frame, times 0.25 [0.25 rad/s]
    pub ang_vel: Vec3,
    /// torso heading about the vertical, in (-pi, pi]; 0 faces the target [rad]
    pub yaw: f32,
    /// torso roll about its forward axis, in (-pi, pi] [rad]
    pub roll: f32,
    /// angle from the torso's heading to the direction of the target, in (-pi, pi] [rad]
    pub angle_to_target: f32,
    /// vertical component of the torso's up axis: 1 upright, 0 lying down
    pub up_proj: f32,
    /// cosine between the torso's forward axis and the direction to the target (1 facing it)
    pub heading_proj: f32,
    /// the 21 joint angles, in action order, mapped to [-1, 1] over their limits
    pub dof_pos: [f32; 21],
    /// the 21 joint angular velocities, times 0.1 [0.1 rad/s]
    pub dof_vel: [f32; 21],
    /// the torques the 21 motors applied in the last step, times 0.01 [0.01 N m]
    pub dof_force: [f32; 21],
    /// contact force (3) then torque (3) on each foot in the foot's frame, times 0.01: right, left [0.01 N, 0.01 N m]
    pub foot_forces: [f32; 12],
    /// the 21 actions applied in the last step, in [-1, 1]
    pub prev_actions: [f32; 21],
    /// torso position, world frame (reward only; the target is at x = 1000) [m]
    pub torso_pos: Vec3,
    /// speed towards the target over the last step (reward only): the change of the distance to the target per second [m/s]
    pub progress: f32,
    /// the actions applied in this step, each in [-1, 1]
    pub actions: [f32; 21],
}

impl sdkre_sdk::RewardObs for Obs {
    const WIDTH: usize = 133;

    #[inline(always)]
    fn from_row(row: &[f32]) -> Obs {
        let r: &[f32; 133] = row.try_into().expect("row width");
        Obs {
            torso_height: r[0],
            lin_vel: sdkre_sdk::Vec3::new(r[1], r[2], r[3]),
            ang_vel: sdkre_sdk::Vec3::new(r[4], r[5], r[6]),
            yaw: r[7],
            roll: r[8],
            angle_to_target: r[9],
            up_proj: r[10],
            heading_proj: r[11],
            dof_pos: [r[12], r[13], r[14], r[15], r[16], r[17], r[18], r[19], r[20], r[21], r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29], r[30], r[31], r[32]],
            dof_vel: [r[33], r[34], r[35], r[36], r[37], r[38], r[39], r[40], r[41], r[42], r[43], r[44], r[45], r[46], r[47], r[48], r[49], r[50], r[51], r[52], r[53]],
            dof_force: [r[54], r[55], r[56], r[57], r[58], r[59], r[60], r[61], r[62], r[63], r[64], r[65], r[66], r[67], r[68], r[69], r[70], r[71], r[72], r[73], r[74]],
            foot_forces: [r[75], r[76], r[77], r[78], r[79], r[80], r[81], r[82], r[83], r[84], r[85], r[86]],
            prev_actions: [r[87], r[88], r[89], r[90], r[91], r[92], r[93], r[94], r[95], r[96], r[97], r[98], r[99], r[100], r[101], r[102], r[103], r[104], r[105], r[106], r[107]],
            torso_pos: sdkre_sdk::Vec3::new(r[108], r[109], r[110]),
            progress: r[111],
            actions: [r[112], r[113], r[114], r[115], r[116], r[117], r[118], r[119], r[120], r[121], r[122], r[123], r[124], r[125], r[126], r[127], r[128], r[129], r[130], r[131], r[132]],
        }
    }
}
