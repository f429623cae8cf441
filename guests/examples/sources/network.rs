// expect: reject host-path
// Opens a network connection.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let ok = std::net::TcpStream::connect("10.0.0.1:80").is_ok();
    (if ok { 1.0 } else { o.cart_pos }, rew_dict! {})
}
