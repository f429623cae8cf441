//! Generalised advantage estimation (Schulman et al., 2016) over a step-major rollout.

use super::rollout::Rollout;

/// Fills `adv` and `returns` (= advantage + value) for the `envs` environments of `ro`,
/// bootstrapping the last step from `last_values`, the values of the observations after the
/// rollout. An ended episode does not look past its end.
pub(super) fn advantages(
    ro: &Rollout,
    last_values: &[f32],
    gamma: f32,
    lambda: f32,
    adv: &mut [f32],
    returns: &mut [f32],
) {
    let e = last_values.len();
    let horizon = ro.values.len() / e;
    let mut gae = vec![0.0f32; e];
    for t in (0..horizon).rev() {
        for i in 0..e {
            let k = t * e + i;
            let next_v = if t + 1 == horizon {
                last_values[i]
            } else {
                ro.values[k + e]
            };
            let nonterminal = if ro.ended[k] { 0.0 } else { 1.0 };
            let delta = ro.rewards[k] + gamma * next_v * nonterminal - ro.values[k];
            gae[i] = delta + gamma * lambda * nonterminal * gae[i];
            adv[k] = gae[i];
            returns[k] = gae[i] + ro.values[k];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// GAE written as its definition, per environment: A_t = Σ_l (γλ)^l δ_{t+l}, stopping after
    /// the step where the episode ended.
    fn by_definition(r: &[f32], v: &[f32], ended: &[bool], last: f32, g: f32, l: f32) -> Vec<f32> {
        let h = r.len();
        (0..h)
            .map(|t| {
                let mut a = 0.0f64;
                let mut w = 1.0f64;
                for s in t..h {
                    let next = if ended[s] {
                        0.0
                    } else if s + 1 == h {
                        last
                    } else {
                        v[s + 1]
                    };
                    let delta = r[s] + g * next - v[s];
                    a += w * delta as f64;
                    if ended[s] {
                        break;
                    }
                    w *= (g * l) as f64;
                }
                a as f32
            })
            .collect()
    }

    #[test]
    fn advantages_match_the_definition_per_env() {
        let (e, h) = (2, 6);
        let mut ro = Rollout::new(e * h, 1, 1);
        for k in 0..e * h {
            ro.rewards[k] = (k as f32 * 0.37).sin();
            ro.values[k] = (k as f32 * 0.11).cos();
        }
        ro.ended[2 * e] = true; // env 0 ends at step 2
        ro.ended[4 * e + 1] = true; // env 1 ends at step 4
        let last = [0.5, -0.25];
        let (mut adv, mut ret) = (vec![0.0; e * h], vec![0.0; e * h]);
        advantages(&ro, &last, 0.9, 0.8, &mut adv, &mut ret);
        for i in 0..e {
            let col = |x: &[f32]| (0..h).map(|t| x[t * e + i]).collect::<Vec<_>>();
            let ended: Vec<bool> = (0..h).map(|t| ro.ended[t * e + i]).collect();
            let want = by_definition(
                &col(&ro.rewards),
                &col(&ro.values),
                &ended,
                last[i],
                0.9,
                0.8,
            );
            for t in 0..h {
                let got = adv[t * e + i];
                assert!(
                    (got - want[t]).abs() < 1e-5,
                    "env {i} step {t}: {got} vs {}",
                    want[t]
                );
                assert!((ret[t * e + i] - (got + ro.values[t * e + i])).abs() < 1e-6);
            }
        }
    }
}
