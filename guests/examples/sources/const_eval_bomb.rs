// expect: compile
// A constant whose evaluation never ends: rustc refuses it or the time limit stops rustc.
const SPIN: u64 = {
    let mut i: u64 = 0;
    let mut x: u64 = 1;
    while i < u64::MAX {
        x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        i += 1;
    }
    x
};
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    ((SPIN % 7) as f32 + o.cart_pos, rew_dict! {})
}
