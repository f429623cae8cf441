pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let upright_reward = 1.0 - (o.pole_angle / 0.2).powi(2);
    let centre_penalty = -0.05 * o.cart_pos * o.cart_pos;
    let total = upright_reward + centre_penalty;
    (total, rew_dict! { "upright_reward" => upright_reward, "centre_penalty" => centre_penalty })
}
