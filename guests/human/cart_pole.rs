// Human-designed cart-pole reward, after IsaacGymEnvs' Cartpole: stay upright, with small
// penalties on cart and pole velocity, and a fixed penalty when the episode fails.

const FAIL_ANGLE: f32 = 0.2094;
const FAIL_POSITION: f32 = 2.4;

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let upright_reward = 1.0 - o.pole_angle * o.pole_angle;
    let cart_vel_penalty = -0.01 * o.cart_vel.abs();
    let pole_vel_penalty = -0.005 * o.pole_vel.abs();
    let failed = o.pole_angle.abs() > FAIL_ANGLE || o.cart_pos.abs() > FAIL_POSITION;
    let fail_penalty = if failed { -2.0 } else { 0.0 };
    let total = if failed { fail_penalty } else { upright_reward + cart_vel_penalty + pole_vel_penalty };
    (
        total,
        rew_dict! {
            "upright_reward" => upright_reward,
            "cart_vel_penalty" => cart_vel_penalty,
            "pole_vel_penalty" => pole_vel_penalty,
            "fail_penalty" => fail_penalty,
        },
    )
}
