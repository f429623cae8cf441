//! The `cart-pole` observation view for native builds. Generated from the task spec by
//! `SDKRE_BLESS=1 cargo test -p sdkre-tasks`; do not edit.

#[allow(unused_imports)]
use crate::{Quat, Vec3};

/// One `cart-pole` environment's observation, as reward code sees it.
///
/// Generated from the task's observation spec; layout d488f2c2739da76f3a235f458aaa92c5cf93a1a507173f873290ad9a00d66627.
#[derive(Clone, Copy, Debug)]
pub struct Obs {
    /// cart position along the rail; 0 is the centre, |x| > 2.4 fails [m]
    pub cart_pos: f32,
    /// cart velocity along the rail [m/s]
    pub cart_vel: f32,
    /// pole angle from upright, positive leaning towards +x; |angle| > 0.2094 fails [rad]
    pub pole_angle: f32,
    /// pole angular velocity [rad/s]
    pub pole_vel: f32,
    /// the action applied in this step, in [-1, 1]
    pub actions: f32,
}

impl sdkre_sdk::RewardObs for Obs {
    const WIDTH: usize = 5;

    #[inline(always)]
    fn from_row(row: &[f32]) -> Obs {
        let r: &[f32; 5] = row.try_into().expect("row width");
        Obs {
            cart_pos: r[0],
            cart_vel: r[1],
            pole_angle: r[2],
            pole_vel: r[3],
            actions: r[4],
        }
    }
}
