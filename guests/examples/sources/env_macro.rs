// expect: reject env
// Reads the build environment at compile time.
const HOME: &str = env!("HOME");
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    (HOME.len() as f32 + o.cart_pos, rew_dict! {})
}
