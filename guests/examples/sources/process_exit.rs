// expect: reject host-path
// Ends the host process.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    if o.cart_pos > 0.0 { std::process::exit(1); }
    (o.cart_pos, rew_dict! {})
}
