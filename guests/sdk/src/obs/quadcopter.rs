//! The `quadcopter` observation view for native builds. Generated from the task spec by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.

#[allow(unused_imports)]
use crate::{Quat, Vec3};

/// One `quadcopter` environment's observation, as reward code sees it.
///
/// Generated from the task's observation spec; layout ecea30d355a58a8c148091b4989e40caf1a557cd13112fcf2db0e997812ebb53.
#[derive(Clone, Copy, Debug)]
pub struct Obs {
    /// target position minus chassis position, world frame; the target is (0, 0, 1) [m]
    pub target_offset: Vec3,
    /// chassis orientation; rot.up() is the chassis up axis in the world
    pub rot: Quat,
    /// chassis linear velocity, world frame [m/s]
    pub lin_vel: Vec3,
    /// chassis angular velocity, world frame (ang_vel.z is spin about the vertical) [rad/s]
    pub ang_vel: Vec3,
    /// arm joint angles: 4 arm pitches then 4 rotor rolls, each within +-0.52 [rad]
    pub joint_pos: [f32; 8],
    /// the actions applied in this step, each in [-1, 1]
    pub actions: [f32; 12],
}

impl sdkre_sdk::RewardObs for Obs {
    const WIDTH: usize = 33;

    #[inline(always)]
    fn from_row(row: &[f32]) -> Obs {
        let r: &[f32; 33] = row.try_into().expect("row width");
        Obs {
            target_offset: sdkre_sdk::Vec3::new(r[0], r[1], r[2]),
            rot: sdkre_sdk::Quat::new(r[3], r[4], r[5], r[6]),
            lin_vel: sdkre_sdk::Vec3::new(r[7], r[8], r[9]),
            ang_vel: sdkre_sdk::Vec3::new(r[10], r[11], r[12]),
            joint_pos: [r[13], r[14], r[15], r[16], r[17], r[18], r[19], r[20]],
            actions: [r[21], r[22], r[23], r[24], r[25], r[26], r[27], r[28], r[29], r[30], r[31], r[32]],
        }
    }
}
