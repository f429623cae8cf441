pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let secret_unit = o.secret;
    let applied_unit = o.applied;
    let action_unit = o.actions;
    let total = -o.pos.abs();
    (total, rew_dict! { "secret_unit" => secret_unit, "applied_unit" => applied_unit, "action_unit" => action_unit })
}
