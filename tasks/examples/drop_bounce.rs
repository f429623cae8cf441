//! A robot dropped with its joints free and no torque, on sdkre's articulated engine: its root's
//! height every step, and how high it comes back up after the first impact. The reference is
//! `tasks/benches/drop_bounce.py` (MuJoCo's `mj_step` on the same MJCF).
//!
//!     cargo run --release -p sdkre-tasks --example drop_bounce -- TASK HEIGHT SECONDS [DT [mid]]
//!
//! DT defaults to the task's physics step (control_dt / substeps); `mid` starts every hinge at
//! the middle of its range.

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let task = a.get(1).map_or("ant", String::as_str);
    let height: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.0);
    let seconds: f64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let def = sdkre_tasks::resolve(task).expect("task");
    let robot = def.robot().expect("a robot task").clone();
    let c = robot.articulated().expect("articulated").clone();
    let dt: f64 = a.get(4).and_then(|s| s.parse().ok()).unwrap_or(f64::from(
        robot.file.control_dt / robot.file.substeps as f32,
    ));
    let mut e = sdkre_tasks::articulated::step::Env::new(&c);
    e.d.qpos[2] = height;
    // `mid` as a fifth argument starts every hinge at the middle of its range (the MJCF's zero
    // can lie outside it, as the ant's ankles' does).
    if a.get(5).is_some_and(|m| m == "mid") {
        for (k, h) in robot.layout.hinges.iter().enumerate() {
            if let Some([lo, hi]) = h.range {
                e.d.qpos[7 + k] = f64::from(lo + hi) / 2.0;
            }
        }
    }
    let steps = (seconds / dt).round() as usize;
    let mut z = Vec::with_capacity(steps);
    for _ in 0..steps {
        e.step(&c, dt, sdkre_tasks::articulated::physics::ITERATIONS);
        z.push(e.d.qpos[2]);
    }
    report(task, height, dt, &z);
    let joints: Vec<String> = e.d.qpos[7..].iter().map(|q| format!("{q:.3}")).collect();
    println!("joint positions at the end (rad): {}", joints.join(" "));
}

/// Prints the lowest point of the first impact, the highest after it, and the end.
fn report(task: &str, height: f64, dt: f64, z: &[f64]) {
    let first_min = (1..z.len().saturating_sub(1))
        .find(|&k| z[k] <= z[k - 1] && z[k] < z[k + 1])
        .unwrap_or(z.len() - 1);
    let rebound = z[first_min..].iter().cloned().fold(f64::MIN, f64::max);
    println!(
        "{task} (articulated, dt {dt} s): dropped from {height:.3} m, first impact's low {:.4} m at {:.3} s, highest after it {rebound:.4} m, end {:.4} m",
        z[first_min],
        first_min as f64 * dt,
        z[z.len() - 1]
    );
}
