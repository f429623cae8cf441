pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    // Positive while the mass is in the box, so leaving it early never pays.
    let closeness = (-2.0 * o.dist).exp();
    let speed_penalty = -0.05 * (o.vel[0] * o.vel[0] + o.vel[1] * o.vel[1]);
    let total = closeness + speed_penalty;
    (total, rew_dict! { "closeness" => closeness, "speed_penalty" => speed_penalty })
}
