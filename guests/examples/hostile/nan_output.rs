// expect: non-finite
// Returns NaN for one unit: the host names the unit and the env.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let fine_reward = 1.0 - o.pole_angle.abs();
    let broken_unit = (o.cart_pos - o.cart_pos) / 0.0;
    (fine_reward, rew_dict! { "fine_reward" => fine_reward, "broken_unit" => broken_unit })
}
