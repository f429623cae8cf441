//! The sparse baseline of a comparison (`--modes ...,sparse`): the policy trained on the task's
//! own performance signal as its reward, as Eureka's figures use it. Each reward is the per-step
//! quantity the task's TPS is made of (or one proportional to it), with nothing added: one step
//! survived, the distance to the target, the speed towards it, a goal reached.

/// The sparse reward's source for a built-in task (or a task file with a built-in task's
/// layout), in the candidate format.
pub fn source(task: &str) -> Option<&'static str> {
    let name = match sdkre_tasks::resolve(task) {
        Ok(def) => {
            let built_in = sdkre_tasks::resolve(&def.spec.name).ok()?;
            (built_in.spec.layout().hash == def.spec.layout().hash).then_some(def.spec.name)?
        }
        Err(_) => return None,
    };
    Some(match name.as_ref() {
        "cart-pole" | "ball-balance" => STEP,
        "quadcopter" => DISTANCE,
        "ant" | "humanoid" => PROGRESS,
        "shadow-hand" | "allegro-hand" => GOAL,
        _ => return None,
    })
}

/// TPS = steps survived: one per step.
const STEP: &str = r#"// Sparse: the TPS's own signal, one per step the episode lasts.
pub fn compute_reward(_o: &Obs) -> (f32, RewDict) {
    let step = 1.0;
    (step, rew_dict! { "step" => step })
}
"#;

/// TPS = minus the mean distance to the target.
const DISTANCE: &str = r#"// Sparse: the TPS's own signal, minus the distance to the target.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let distance = -o.target_offset.norm();
    (distance, rew_dict! { "distance" => distance })
}
"#;

/// TPS = metres travelled towards the target: the speed towards it (metres per step times the
/// control rate).
const PROGRESS: &str = r#"// Sparse: the TPS's own signal, the speed towards the target (its sum over an episode is
// the metres travelled, divided by the control period).
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let progress = o.progress;
    (progress, rew_dict! { "progress" => progress })
}
"#;

/// TPS = goals reached: one on the step the cube's orientation is within the goal's 0.1 rad.
const GOAL: &str = r#"// Sparse: the TPS's own signal, one when the cube's orientation reaches the goal's.
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let success = if o.rot_dist < 0.1 { 1.0 } else { 0.0 };
    (success, rew_dict! { "success" => success })
}
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_built_in_task_has_a_sparse_reward_and_others_none() {
        for t in sdkre_tasks::names() {
            assert!(source(t).is_some(), "{t}");
        }
        assert_eq!(source("no-such-task"), None);
    }
}
