//! The `ball-balance` observation view for native builds. Generated from the task spec by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.

#[allow(unused_imports)]
use crate::{Quat, Vec3};

/// One `ball-balance` environment's observation, as reward code sees it.
///
/// Generated from the task's observation spec; layout e6f373b57f7ed06518cf34cec6aa4fce89aef5caf0028b0a2b2791aff3492108.
#[derive(Clone, Copy, Debug)]
pub struct Obs {
    /// extension of the three legs from their nominal height, each within +-0.08 [m]
    pub leg_pos: [f32; 3],
    /// leg extension velocities [m/s]
    pub leg_vel: [f32; 3],
    /// tray orientation; tray_rot.up() is the tray's surface normal
    pub tray_rot: Quat,
    /// tray angular velocity, world frame [rad/s]
    pub tray_angvel: Vec3,
    /// ball centre relative to the centre of the tray surface, world frame (z is about +0.05 when resting) [m]
    pub ball_pos: Vec3,
    /// ball linear velocity, world frame [m/s]
    pub ball_vel: Vec3,
    /// ball angular velocity, world frame [rad/s]
    pub ball_angvel: Vec3,
    /// 1 when the ball touches the tray, else 0
    pub ball_contact: f32,
    /// the actions applied in this step, each in [-1, 1]
    pub actions: [f32; 3],
}

impl sdkre_sdk::RewardObs for Obs {
    const WIDTH: usize = 26;

    #[inline(always)]
    fn from_row(row: &[f32]) -> Obs {
        let r: &[f32; 26] = row.try_into().expect("row width");
        Obs {
            leg_pos: [r[0], r[1], r[2]],
            leg_vel: [r[3], r[4], r[5]],
            tray_rot: sdkre_sdk::Quat::new(r[6], r[7], r[8], r[9]),
            tray_angvel: sdkre_sdk::Vec3::new(r[10], r[11], r[12]),
            ball_pos: sdkre_sdk::Vec3::new(r[13], r[14], r[15]),
            ball_vel: sdkre_sdk::Vec3::new(r[16], r[17], r[18]),
            ball_angvel: sdkre_sdk::Vec3::new(r[19], r[20], r[21]),
            ball_contact: r[22],
            actions: [r[23], r[24], r[25]],
        }
    }
}
