// expect: reject item
// A large static placed in memory.
static BIG: [u8; 1 << 30] = [7; 1 << 30];
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    (BIG[(o.cart_pos.abs() * 10.0) as usize] as f32, rew_dict! {})
}
