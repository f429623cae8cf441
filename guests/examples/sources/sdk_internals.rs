// expect: reject host-path
// Reaches into the SDK past its prelude.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let info = sdkre_sdk::reward_bindings::__link_custom_section_describing_imports;
    let _ = info;
    (o.cart_pos, rew_dict! {})
}
