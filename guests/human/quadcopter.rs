// Human-designed quadcopter reward, after IsaacGymEnvs' Quadcopter: p + p * (up + spin) with the
// closeness p = 1/(1+d^2), uprightness up = 1/(1+tilt^2) and low spin 1/(1+spin^2).

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let dist = o.target_offset.norm();
    let pos_reward = 1.0 / (1.0 + dist * dist);
    let tilt = (1.0 - o.rot.up().z).abs();
    let up_reward = 1.0 / (1.0 + tilt * tilt);
    let spin = o.ang_vel.z.abs();
    let spin_reward = 1.0 / (1.0 + spin * spin);
    let total = pos_reward + pos_reward * (up_reward + spin_reward);
    (
        total,
        rew_dict! {
            "pos_reward" => pos_reward,
            "up_reward" => pos_reward * up_reward,
            "spin_reward" => pos_reward * spin_reward,
        },
    )
}
