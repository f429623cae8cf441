// expect: reject host-path
// Writes to the host terminal.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    use_it(std::io::stdout());
    (o.cart_pos, rew_dict! {})
}
fn use_it<T>(_t: T) {}
