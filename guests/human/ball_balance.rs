// Human-designed ball-balance reward, after IsaacGymEnvs' BallBalance: the product of a
// closeness term 1/(1+d) and a slowness term 1/(1+|v|).

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let dist = o.ball_pos.xy().norm();
    let speed = o.ball_vel.norm();
    let pos_reward = 1.0 / (1.0 + dist);
    let speed_reward = 1.0 / (1.0 + speed);
    let total = pos_reward * speed_reward;
    (total, rew_dict! { "pos_reward" => pos_reward, "speed_reward" => speed_reward })
}
