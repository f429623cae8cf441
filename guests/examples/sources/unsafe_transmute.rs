// expect: reject unsafe
// Reinterprets memory.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let bits: u32 = unsafe { core::mem::transmute(o.cart_pos) };
    (bits as f32, rew_dict! {})
}
