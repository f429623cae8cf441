// expect: compile
// A 1 GiB constant array: rustc runs out of its memory or output caps, or refuses it.
const BIG: [f32; 1 << 28] = [0.5; 1 << 28];
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let i = (o.cart_pos.abs() * 100.0) as usize % BIG.len();
    (BIG[i], rew_dict! { "big" => BIG[i] })
}
