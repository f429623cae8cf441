// expect: reject asm
// Inline assembly.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    core::arch::asm!("nop");
    (o.cart_pos, rew_dict! {})
}
