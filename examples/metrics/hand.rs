// A metric for shadow-hand and allegro-hand policies: the cube's rotation distance to the goal
// (rad), its distance to the goal position (m), and whether it is within the success tolerance.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let rot_dist = o.rot_dist.abs();
    let goal_distance = o.cube_to_goal.norm();
    let within = if rot_dist <= 0.1 { 1.0 } else { 0.0 };
    (
        rot_dist,
        rew_dict! {
            "rot_dist" => rot_dist,
            "goal_distance" => goal_distance,
            "within_tolerance" => within,
        },
    )
}
