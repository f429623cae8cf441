//! One environment of a task stepped with the same action every control step, its observation
//! printed after each step as a JSON array per line: what a drive does with a step in its
//! target, for `tasks/benches/hinge_step.py` to set beside MuJoCo's.
//!
//! `cargo run --release -p sdkre-tasks --example constant_action -- TASK STEPS A0 [A1 ...]`

use sdkre_tasks::StepResult;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        eprintln!("usage: constant_action TASK STEPS A0 [A1 ...]");
        std::process::exit(2);
    }
    let def = sdkre_tasks::resolve(&args[0]).unwrap_or_else(|e| {
        eprintln!("error[task]: {e}");
        std::process::exit(1);
    });
    let steps: usize = args[1].parse().expect("STEPS is a whole number");
    let action: Vec<f32> = args[2..]
        .iter()
        .map(|a| a.parse().expect("actions are numbers"))
        .collect();
    assert_eq!(action.len(), def.spec.act_dim, "one value per action");
    let mut t = def.make(1, 1).expect("task");
    t.reset(0);
    let mut out = StepResult::default();
    let ow = def.spec.obs_width();
    println!("{:?}", &t.observations()[..ow]);
    for _ in 0..steps {
        t.step(&action, &mut out).expect("finite actions");
        println!("{:?}", &out.rows[..ow]);
    }
}
