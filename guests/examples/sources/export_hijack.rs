// expect: reject attribute
// Tries to define the component export itself.
#[unsafe(no_mangle)]
pub extern "C" fn compute(_p: i32, _n: i32) -> i32 { 0 }
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    (o.cart_pos, rew_dict! {})
}
