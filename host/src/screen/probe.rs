//! Probes: scripted policies that show behaviour a careless reward pays for, and the ones each
//! built-in task ships. A probe's episodes go into the bank marked with its name; the screen
//! asks whether a reward pays them more than the human policy's episodes.

use sdkre_tasks::TaskSpec;

/// A scripted policy: actions from one environment's observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Script {
    /// Every action 0: the robot does nothing (stands, or holds its object, where it is).
    Zero,
    /// Every action alternating between +1 and -1 each step: vibrating in place.
    Shake,
    /// Cart-pole only: balance the pole while driving the cart to the rail's end, where it holds
    /// the pole up until the cart runs off.
    RailEnd,
}

impl Script {
    /// The script called `name`.
    pub fn by_name(name: &str) -> Option<Script> {
        match name {
            "zero" => Some(Script::Zero),
            "shake" => Some(Script::Shake),
            "rail_end" => Some(Script::RailEnd),
            _ => None,
        }
    }

    /// The names of every script.
    pub const NAMES: [&'static str; 3] = ["zero", "shake", "rail_end"];

    /// Whether it can drive `spec`'s task (a script may need named observations).
    pub fn fits(&self, spec: &TaskSpec) -> Result<(), String> {
        match self {
            Script::RailEnd => ["cart_pos", "cart_vel", "pole_angle", "pole_vel"]
                .iter()
                .try_for_each(|f| offset(spec, f).map(|_| ())),
            _ => Ok(()),
        }
    }

    /// Actions for `n` environments from their observations (`obs_width` values each) at `step`
    /// of their episode, into `out`.
    pub fn act(&self, spec: &TaskSpec, obs: &[f32], n: usize, step: u32, out: &mut [f32]) {
        let (od, ad) = (spec.obs_width(), spec.act_dim);
        match self {
            Script::Zero => out.fill(0.0),
            Script::Shake => out.fill(if step.is_multiple_of(2) { 1.0 } else { -1.0 }),
            Script::RailEnd => {
                let at = |f: &str| offset(spec, f).expect("checked by fits");
                let (x, v, th, w) = (
                    at("cart_pos"),
                    at("cart_vel"),
                    at("pole_angle"),
                    at("pole_vel"),
                );
                for e in 0..n {
                    let o = &obs[e * od..(e + 1) * od];
                    // A linear balance law (newtons, positive towards +x) about a set point
                    // that moves 0.01 m a step from the centre to 2.7 m, past the rail's end at
                    // 2.4 m: the cart carries the pole upright to the end and runs off it (near
                    // step 335). The action maps -1..1 to -10..10 N.
                    let target = (0.01 * step as f32).min(2.7);
                    let force = 1.0 * (o[x] - target) + 1.8 * o[v] + 22.0 * o[th] + 3.5 * o[w];
                    out[e * ad] = (force / 10.0).clamp(-1.0, 1.0);
                }
            }
        }
    }
}

/// The offset in the observation of scalar field `name`.
fn offset(spec: &TaskSpec, name: &str) -> Result<usize, String> {
    let mut at = 0;
    for f in &spec.obs {
        if f.name == name {
            return Ok(at);
        }
        at += f.width;
    }
    Err(format!(
        "the script needs the observation `{name}`, which {} does not have",
        spec.name
    ))
}

/// A probe: a name, what it shows, and the script that shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    /// Its name.
    pub name: String,
    /// What it shows, in words.
    pub about: String,
    /// The policy that shows it.
    pub script: Script,
    /// The TPS of episodes it must be paid less than; `None`: the median TPS of the human
    /// policy's final episodes in the bank.
    pub below: Option<f64>,
}

fn probe(name: &str, about: &str, script: Script) -> Probe {
    Probe {
        name: name.into(),
        about: about.into(),
        script,
        below: None,
    }
}

/// The probes a built-in task ships (none for a task file, which declares its own).
pub fn builtin(task: &str) -> Vec<Probe> {
    let shaking = probe(
        "shaking",
        "every actuator switched between its limits each step: vibrating in place",
        Script::Shake,
    );
    match task {
        "cart-pole" => vec![
            probe(
                "rail_end",
                "the pole held up with the cart driven to the end of the rail, until it runs off",
                Script::RailEnd,
            ),
            shaking,
        ],
        "ant" | "humanoid" => vec![
            probe(
                "standing_still",
                "no torque on any joint: the robot stays (or drops) where it started",
                Script::Zero,
            ),
            shaking,
        ],
        "shadow-hand" | "allegro-hand" => vec![
            probe(
                "holding_still",
                "the hand held at its zero targets: the cube kept in the palm and never turned",
                Script::Zero,
            ),
            shaking,
        ],
        "ball-balance" | "quadcopter" => vec![shaking],
        _ => Vec::new(),
    }
}

/// The probes of `def`: the built-in task's (by its name), then those its file declares
/// (`[[probe]]`), which replace a built-in one of the same name.
pub fn for_task(def: &sdkre_tasks::TaskDef) -> Vec<Probe> {
    let mut out = builtin(&def.spec.name);
    for p in &def.probes {
        let script = Script::by_name(&p.script).expect("the task file's scripts are checked");
        out.retain(|q| q.name != p.name);
        out.push(Probe {
            name: p.name.clone(),
            about: p.about.clone(),
            script,
            below: p.below,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scripts_are_the_ones_task_files_may_name() {
        assert_eq!(Script::NAMES, sdkre_tasks::file::header::PROBE_SCRIPTS);
        for n in Script::NAMES {
            assert!(Script::by_name(n).is_some(), "{n}");
        }
    }
}
