// expect: memory
// Allocates 1 GiB: the store's memory limit refuses the growth.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let v = vec![1.0f32; 1 << 28];
    let i = (o.cart_pos.abs() * 1000.0) as usize % v.len();
    (v[i], rew_dict! { "big" => v[i] })
}
