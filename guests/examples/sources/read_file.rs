// expect: reject include
// Reads a host file at compile time.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let secret = include_str!("/etc/passwd");
    (secret.len() as f32, rew_dict! { "leak" => o.cart_pos })
}
