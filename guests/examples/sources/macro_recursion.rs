// expect: reject macro
// A macro that expands forever.
macro_rules! bomb { () => { bomb!(); bomb!(); } }
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    bomb!();
    (o.cart_pos, rew_dict! {})
}
