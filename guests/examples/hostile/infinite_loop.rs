// expect: fuel
// An endless loop: the fuel budget stops it (or, with fuel off, the wall-clock deadline).
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let mut x = o.cart_pos.abs() + 1.0;
    loop {
        x = x * 1.000001 + 1.0;
        if x < 0.0 {
            break;
        }
    }
    (x, rew_dict! { "spin" => x })
}
