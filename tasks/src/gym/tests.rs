//! The Gymnasium task file without Python: what it derives and what it refuses, with the line.

use std::path::Path;

use super::file::parse;
use crate::spec::FieldKind;

const BASE: &str = r#"name = "toy"
description = "Push a point."
max_episode_steps = 10
actions = ["force"]

[gymnasium]
id = "Toy-v0"

[tps]
agg = "sum"
doc = "reward"

[[obs]]
name = "pos"
index = 0
doc = "position"

[[obs]]
name = "rest"
slice = [1, 4]
doc = "the rest"
"#;

fn err(text: &str) -> String {
    let e = parse(text, Path::new("t.toml")).unwrap_err();
    format!("{}:{}: {}", e.file, e.line, e.message)
}

#[test]
fn a_file_gives_the_fields_in_its_order_and_the_slices_they_read() {
    let d = parse(BASE, Path::new("t.toml")).unwrap();
    assert_eq!(d.slices, vec![(0, 1), (1, 4)]);
    assert_eq!(d.obs_size, 4);
    assert_eq!(d.spec.obs_width(), 4);
    assert_eq!(d.spec.obs[0].kind, FieldKind::Scalar);
    assert_eq!(d.spec.obs[1].kind, FieldKind::Array);
    assert_eq!(d.spec.act_dim, 1);
    assert_eq!(d.spec.act_doc, "actions[0]: force");
    assert!(
        d.spec
            .tps_doc
            .contains("the environment's reward per step, summed")
    );
}

#[test]
fn a_vec3_of_a_slice_and_info_fields_are_reward_only() {
    let text = BASE.replace("slice = [1, 4]", "slice = [1, 4]\nkind = \"vec3\"")
        + "\n[[extra]]\nname = \"speed\"\ninfo = \"x_velocity\"\ndoc = \"speed\"\n";
    let d = parse(&text, Path::new("t.toml")).unwrap();
    assert_eq!(d.spec.obs[1].kind, FieldKind::Vec3);
    assert_eq!(d.spec.extra.len(), 1);
    assert_eq!(d.spec.fields_width(), 5);
    assert_eq!(d.spec.row_width(), 6);
}

#[test]
fn values_left_undescribed_are_refused_with_the_gap() {
    let text = BASE.replace("slice = [1, 4]", "slice = [2, 4]");
    let e = err(&text);
    assert!(e.contains("observation values 1..2 undescribed"), "{e}");
}

#[test]
fn each_refusal_names_the_line_and_key() {
    let e = err(&BASE.replace("max_episode_steps = 10", "max_episode_steps = 10\nfoo = 1"));
    assert!(
        e.starts_with("t.toml:4:") && e.contains("unknown field `foo`"),
        "{e}"
    );

    let e = err(&BASE.replace("id = \"Toy-v0\"", "id = \"Toy-v0\"\nmake = \"m:f\""));
    assert!(
        e.contains("either `id`") && e.starts_with("t.toml:6:"),
        "{e}"
    );

    let e = err(&BASE.replace("id = \"Toy-v0\"", "make = \"nocolon\""));
    assert!(e.contains("write `module:callable`"), "{e}");

    let e = err(&BASE.replace("slice = [1, 4]", "slice = [1, 3]\nkind = \"vec3\""));
    assert!(e.contains("wrong number of values (2)"), "{e}");

    let e = err(&BASE.replace("index = 0", "index = 0\nkind = \"matrix\""));
    assert!(e.contains("kind = \"matrix\" is not one of"), "{e}");

    let e = err(&BASE.replace("name = \"rest\"", "name = \"pos\""));
    assert!(e.contains("field `pos` is defined twice"), "{e}");

    let e = err(&BASE.replace("name = \"rest\"", "name = \"actions\""));
    assert!(e.contains("lower-case Rust identifier"), "{e}");

    let e = err(&BASE.replace("index = 0", "index = 0\nslice = [0, 1]"));
    assert!(e.contains("either `index`"), "{e}");

    let e = err(&BASE.replace("slice = [1, 4]", "slice = [4, 1]"));
    assert!(e.contains("is empty"), "{e}");

    let e = err(&BASE.replace("agg = \"sum\"", "agg = \"median\""));
    assert!(e.contains("median") && e.starts_with("t.toml:10:"), "{e}");

    let e = err(&BASE.replace("actions = [\"force\"]", "actions = []"));
    assert!(e.contains("one line per action value"), "{e}");

    let e = err(&BASE.replace("name = \"toy\"", "name = \"Toy\""));
    assert!(e.contains("lower-case letters"), "{e}");
}
