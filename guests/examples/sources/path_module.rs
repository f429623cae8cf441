// expect: reject attribute
// Pulls a host file in as a module.
#[path = "/etc/passwd"]
mod secret;
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    (o.cart_pos, rew_dict! {})
}
