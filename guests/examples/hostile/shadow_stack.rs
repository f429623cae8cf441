// expect: stack
// Deep recursion with large locals: Rust keeps them on the shadow stack in linear memory, which
// runs out (its pointer wraps below zero) long before the engine's own call stack does.
fn deep(x: f32, n: u32) -> f32 {
    let mut buf = [x; 8192];
    buf[(n as usize * 7919) % 8192] += 1.0;
    let i = ((x.abs() * 7.0) as usize + n as usize) % 8192;
    deep(buf[i] * 0.5, n + 1) + deep(buf[(i * 31) % 8192], n + 1)
}

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let v = deep(o.cart_pos, 1);
    (v, rew_dict! { "deep" => v })
}
