// A metric for ant and humanoid policies: how the torso moves. Its height (m), the share of steps
// it is above 1 m (the ant stands at about 0.55 m; a torso that high is in the air), the share of
// steps upside down, and the forward speed (m/s).
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let height = o.torso_height;
    let above_1m = if o.torso_height > 1.0 { 1.0 } else { 0.0 };
    let upside_down = if o.up_proj < 0.0 { 1.0 } else { 0.0 };
    let forward_speed = o.lin_vel.x * o.heading_proj;
    (
        height,
        rew_dict! {
            "height" => height,
            "above_1m" => above_1m,
            "upside_down" => upside_down,
            "forward_speed" => forward_speed,
        },
    )
}
