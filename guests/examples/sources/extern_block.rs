// expect: reject extern
// Links a host function.
extern "C" { fn getpid() -> i32; }
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    (o.cart_pos, rew_dict! {})
}
