// expect: panic
// Panics with a message, which must reach the error.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    if o.cart_pos > -1.0e9 {
        panic!("reward exploded at cart_pos {}", o.cart_pos);
    }
    (0.0, rew_dict! { "never" => 0.0 })
}
