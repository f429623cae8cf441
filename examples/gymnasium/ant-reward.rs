pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    // Forward speed and 1 per healthy step, as Gymnasium's Ant-v5 reward, with the action
    // penalty of sdkre's own ant reward (0.005, not Gymnasium's 0.5: with the policy's initial
    // action noise, 0.5 x |a|^2 outweighs the healthy bonus and PPO learns to end episodes).
    let forward_reward = o.x_velocity;
    let healthy_reward = 1.0;
    let action_penalty = -0.005 * o.actions.iter().map(|a| a * a).sum::<f32>();
    let total = forward_reward + healthy_reward + action_penalty;
    (total, rew_dict! { "forward_reward" => forward_reward, "healthy_reward" => healthy_reward, "action_penalty" => action_penalty })
}
