// Human-designed humanoid reward, after IsaacGymEnvs' Humanoid: progress towards the target plus
// a living bonus, a bonus for staying upright and one for facing the target, less the cost of the
// actions, of the energy the motors spend and of joints held at their limits; a fallen humanoid
// gets the death cost alone.

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let progress_reward = o.progress;
    let alive_reward = 2.0;
    let upright_reward = if o.up_proj > 0.93 { 0.1 } else { 0.0 };
    let heading_reward = if o.heading_proj > 0.8 {
        0.5
    } else {
        0.5 * o.heading_proj / 0.8
    };
    let mut actions_cost = 0.0;
    let mut energy_cost = 0.0;
    let mut at_limit = 0.0;
    for j in 0..21 {
        actions_cost += o.actions[j] * o.actions[j];
        energy_cost += (o.actions[j] * o.dof_vel[j]).abs();
        if o.dof_pos[j].abs() > 0.98 {
            at_limit += o.dof_pos[j].abs() - 0.98;
        }
    }
    let action_penalty = -0.01 * actions_cost;
    let energy_penalty = -0.05 * energy_cost;
    let joint_limit_penalty = -0.25 * at_limit / 0.02;
    let fallen = o.torso_height < 0.8;
    let death_penalty = if fallen { -1.0 } else { 0.0 };
    let total = if fallen {
        death_penalty
    } else {
        progress_reward
            + alive_reward
            + upright_reward
            + heading_reward
            + action_penalty
            + energy_penalty
            + joint_limit_penalty
    };
    (
        total,
        rew_dict! {
            "progress_reward" => progress_reward,
            "alive_reward" => alive_reward,
            "upright_reward" => upright_reward,
            "heading_reward" => heading_reward,
            "action_penalty" => action_penalty,
            "energy_penalty" => energy_penalty,
            "joint_limit_penalty" => joint_limit_penalty,
            "death_penalty" => death_penalty,
        },
    )
}
