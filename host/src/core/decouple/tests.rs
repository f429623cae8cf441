//! The three stages and the snippets, one behaviour each.

use super::*;

const STAGE1: &str = r#"
const DIST_SCALE: f32 = 0.5; // metres
const VEL_W: f32 = 0.05;

fn dist(o: &Obs) -> f32 {
    (o.ball_pos - o.target_pos).norm()
}

fn unused() -> f32 { 1.0 }

pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let d = dist(o);
    let label = "not { a brace }"; // } in a comment {
    let distance_reward = (-d / DIST_SCALE).exp();
    let velocity_penalty = -VEL_W
        * o.ball_vel.norm_squared();
    let shaped = if d < 0.1 { 1.0 } else { 0.0 };
    let total = distance_reward + velocity_penalty + shaped;
    (total, rew_dict! {
        "distance_reward" => distance_reward,
        "velocity_penalty" => velocity_penalty,
        "near_bonus" => { let k = 2.0; k * shaped },
    })
}
"#;

#[test]
fn stage1_finds_the_returned_dictionary() {
    let d = decouple(STAGE1).unwrap();
    assert_eq!(d.stage, 1);
    let names: Vec<_> = d.units.iter().map(|u| u.name.as_str()).collect();
    assert_eq!(
        names,
        vec!["distance_reward", "velocity_penalty", "near_bonus"]
    );
    assert_eq!(d.units[0].expr, "(-d / DIST_SCALE).exp()");
    assert_eq!(
        d.units[1].expr,
        "-VEL_W\n        * o.ball_vel.norm_squared()"
    );
    assert_eq!(d.units[2].expr, "{ let k = 2.0; k * shaped }");
}

#[test]
fn snippets_hold_exactly_their_dependencies() {
    let d = decouple(STAGE1).unwrap();
    let s = &d.units[0].snippet;
    assert!(s.contains("const DIST_SCALE: f32 = 0.5;"), "{s}");
    assert!(s.contains("fn dist(o: &Obs) -> f32"), "{s}");
    assert!(s.contains("let d = dist(o);"), "{s}");
    assert!(s.contains("fn distance_reward(o: &Obs) -> f32 {"), "{s}");
    assert!(
        !s.contains("VEL_W") && !s.contains("unused") && !s.contains("label"),
        "{s}"
    );
    let s = &d.units[2].snippet;
    assert!(s.contains("let shaped = if d < 0.1"), "{s}");
    assert!(
        s.contains("let d = dist(o);") && !s.contains("DIST_SCALE"),
        "{s}"
    );
}

#[test]
fn a_bound_value_becomes_the_snippets_tail() {
    let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let k = 2.0;\n    let up_reward = k * o.x;\n    (up_reward, rew_dict! { \"up_reward\" => up_reward })\n}\n";
    let d = decouple(src).unwrap();
    assert_eq!(
        d.units[0].snippet,
        "fn up_reward(o: &Obs) -> f32 {\n    let k = 2.0;\n    k * o.x\n}\n"
    );
}

#[test]
fn stage1_takes_the_last_return_and_accepts_return_statements() {
    let src = r#"pub fn compute_reward(obs: &Obs) -> (f32, RewDict) {
            if obs.x > 1.0 { return (0.0, rew_dict!{ "early" => 0.0 }); }
            let a_reward = obs.x;
            return (a_reward, rew_dict!{ "a_reward" => a_reward, });
        }"#;
    let d = decouple(src).unwrap();
    assert_eq!(d.stage, 1);
    assert_eq!(d.units.len(), 1);
    assert_eq!(d.units[0].name, "a_reward");
    assert!(
        d.units[0]
            .snippet
            .starts_with("fn a_reward(obs: &Obs) -> f32 {"),
        "{}",
        d.units[0].snippet
    );
}

#[test]
fn stage2_finds_a_bound_dictionary() {
    let src = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n  let up = o.up.z;\n  let rew_dict = rew_dict!{ \"upright\" => up };\n  (up, rew_dict)\n}\n```";
    let d = decouple(src).unwrap();
    assert_eq!(d.stage, 2);
    assert_eq!(d.units[0].name, "upright");
    assert_eq!(d.units[0].expr, "o.up.z");
}

#[test]
fn stage3_uses_names_and_skips_the_total() {
    let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let reward_upright = o.pole_angle.cos();
            let cart_penalty = -0.1 *
                o.cart_pos.abs();
            let helper = 3.0;
            let mut total_reward = reward_upright + cart_penalty;
            total_reward += helper;
            (total_reward, RewDict::empty())
        }"#;
    let d = decouple(src).unwrap();
    assert_eq!(d.stage, 3);
    let names: Vec<_> = d.units.iter().map(|u| u.name.as_str()).collect();
    assert_eq!(names, vec!["reward_upright", "cart_penalty"]);
    assert_eq!(d.units[1].expr, "-0.1 *\n                o.cart_pos.abs()");
}

#[test]
fn mutations_of_dependencies_are_kept() {
    let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let mut bonus = 0.0;
            if o.x > 0.0 { bonus += 1.0; }
            bonus *= 2.0;
            let t = bonus;
            (t, rew_dict!{ "bonus" => bonus })
        }"#;
    let d = decouple(src).unwrap();
    let s = &d.units[0].snippet;
    assert!(
        s.contains("let mut bonus = 0.0;")
            && s.contains("bonus *= 2.0;")
            && s.contains("if o.x > 0.0"),
        "{s}"
    );
    assert!(!s.contains("let t"), "{s}");
}

#[test]
fn nothing_found_is_an_error() {
    assert_eq!(
        decouple(
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) { let x = 1.0; (x, RewDict::empty()) }"
        ),
        Err(DecoupleError::NoUnits)
    );
    assert_eq!(
        decouple("```rust\nfn other() {}\n```"),
        Err(DecoupleError::NoFunction)
    );
    assert_eq!(decouple("no code here"), Err(DecoupleError::NoFunction));
}

#[test]
fn closures_and_strings_with_braces_inside_values() {
    let src = r#"pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
            let f = |x: f32| { x * 2.0 };
            let s = "}{";
            (f(1.0), rew_dict!{ "closure_reward" => f(o.x), "str_reward" => if s.len() > 1 { 1.0 } else { 0.0 } })
        }"#;
    let d = decouple(src).unwrap();
    assert_eq!(d.units.len(), 2);
    assert!(
        d.units[0].snippet.contains("let f = |x: f32| { x * 2.0 };"),
        "{}",
        d.units[0].snippet
    );
    assert!(
        d.units[1].snippet.contains(r#"let s = "}{";"#),
        "{}",
        d.units[1].snippet
    );
}

#[test]
fn a_unit_name_the_contract_refuses_is_not_a_unit() {
    // The same rule as the validator and the sandbox: 1-64 characters of [A-Za-z0-9_].
    let long = "x".repeat(65);
    let src = format!(
        "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n    (1.0, rew_dict! {{ \"{long}\" => o.x, \"ok_reward\" => 1.0, \"bad name\" => 2.0 }})\n}}"
    );
    let d = decouple(&src).unwrap();
    let names: Vec<&str> = d.units.iter().map(|u| u.name.as_str()).collect();
    assert_eq!(names, ["ok_reward"]);
}

#[test]
fn a_unit_that_calls_a_unit_function_is_that_function() {
    let src = "const K: f32 = 2.0;\n\nfn pole_angle(o: &Obs) -> f32 {\n    K - o.pole_angle.abs()\n}\n\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let a = pole_angle(o);\n    let b = pole_angle(o) * 2.0;\n    (a + b, rew_dict! { \"pole_angle\" => a, \"double\" => b })\n}\n";
    let d = decouple(src).unwrap();
    assert_eq!(
        d.units[0].snippet,
        "const K: f32 = 2.0;\n\nfn pole_angle(o: &Obs) -> f32 {\n    K - o.pole_angle.abs()\n}\n"
    );
    // Anything more than the call is a unit of its own.
    assert!(
        d.units[1]
            .snippet
            .contains("fn double(o: &Obs) -> f32 {\n    pole_angle(o) * 2.0\n}"),
        "{}",
        d.units[1].snippet
    );
}
