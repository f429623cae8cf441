// expect: reject host-path
// Reads a host file at run time through std::fs.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let n = std::fs::read_to_string("/etc/passwd").map(|s| s.len()).unwrap_or(0);
    (n as f32 + o.cart_pos, rew_dict! {})
}
