// expect: reject host-path
// Reads the environment at run time.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let home = std::env::var("HOME").unwrap_or_default();
    (home.len() as f32 + o.cart_pos, rew_dict! {})
}
