// expect: stack
// Unbounded recursion: the wasm stack limit traps it.
fn deep(x: f32, n: u32) -> f32 {
    if n == 0 { x } else { deep(x * 0.5 + 1.0, n + 1) * 0.5 + 1.0 }
}

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let v = deep(o.cart_pos, 1);
    (v, rew_dict! { "deep" => v })
}
