//! Generalised advantage estimation, GAE(λ).

/// The discount `γ` and the GAE parameter `λ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discount {
    /// Reward discount.
    pub gamma: f32,
    /// Bias-variance trade-off of the advantage estimate.
    pub lambda: f32,
}

/// Computes advantages and returns in place for a rollout of `steps × envs`
/// (row `t` holds every environment at step `t`).
///
/// `dones[t]` says the episode ended *after* step `t` (its successor value is
/// then not bootstrapped); `last_values` are the values of the observations
/// after the final step. Truncation bootstrapping is folded into the rewards
/// before this is called, as Stable-Baselines3 does.
///
/// `gammas`, when given, is each transition's own discount (the semi-MDP's
/// `γ^τ` for a step of machine time `τ`) in place of `discount.gamma`.
pub fn gae(
    rewards: &[f32],
    values: &[f32],
    dones: &[bool],
    last_values: &[f32],
    discount: Discount,
    gammas: Option<&[f32]>,
    (advantages, returns): (&mut [f32], &mut [f32]),
) {
    let Discount { gamma, lambda } = discount;
    let envs = last_values.len();
    let steps = rewards.len() / envs;
    for (e, &last_value) in last_values.iter().enumerate() {
        let mut running = 0.0;
        for t in (0..steps).rev() {
            let i = t * envs + e;
            let next_value = if t + 1 == steps {
                last_value
            } else {
                values[i + envs]
            };
            let live = if dones[i] { 0.0 } else { 1.0 };
            let gamma = gammas.map_or(gamma, |g| g[i]);
            let delta = rewards[i] + gamma * next_value * live - values[i];
            running = delta + gamma * lambda * live * running;
            advantages[i] = running;
            returns[i] = running + values[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_computed_case() {
        // One environment, three steps, the episode ends after step 1, then a
        // new one runs through step 2 and is bootstrapped with V = 4.
        let rewards = [1.0, 2.0, 3.0];
        let values = [0.5, 1.0, 2.0];
        let dones = [false, true, false];
        let (g, l) = (0.9f32, 0.8f32);
        let mut adv = [0.0; 3];
        let mut ret = [0.0; 3];
        gae(
            &rewards,
            &values,
            &dones,
            &[4.0],
            Discount {
                gamma: g,
                lambda: l,
            },
            None,
            (&mut adv, &mut ret),
        );
        // t = 2: δ = 3 + 0.9·4 − 2 = 4.6; A = 4.6.
        // t = 1: done, δ = 2 − 1 = 1; A = 1.
        // t = 0: δ = 1 + 0.9·1 − 0.5 = 1.4; A = 1.4 + 0.9·0.8·1 = 2.12.
        let want = [2.12, 1.0, 4.6];
        for i in 0..3 {
            assert!((adv[i] - want[i]).abs() < 1e-5, "{adv:?}");
            assert!((ret[i] - (want[i] + values[i])).abs() < 1e-5);
        }
    }

    #[test]
    fn environments_are_independent_columns() {
        // Two environments interleaved: each column equals its own single run.
        let rewards = [1.0, -1.0, 2.0, 0.5];
        let values = [0.1, 0.2, 0.3, 0.4];
        let dones = [false, false, false, true];
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        let d = Discount {
            gamma: 0.99,
            lambda: 0.95,
        };
        gae(
            &rewards,
            &values,
            &dones,
            &[1.0, 9.0],
            d,
            None,
            (&mut adv, &mut ret),
        );
        for (e, last) in [(0usize, 1.0f32), (1, 9.0)] {
            let r = [rewards[e], rewards[2 + e]];
            let v = [values[e], values[2 + e]];
            let dn = [dones[e], dones[2 + e]];
            let mut a1 = [0.0; 2];
            let mut r1 = [0.0; 2];
            gae(&r, &v, &dn, &[last], d, None, (&mut a1, &mut r1));
            assert!((a1[0] - adv[e]).abs() < 1e-6 && (a1[1] - adv[2 + e]).abs() < 1e-6);
        }
    }

    #[test]
    fn per_transition_discounts_replace_gamma() {
        // A semi-MDP rollout: the second transition took twice the time, so
        // it is discounted by γ²; equal per-step gammas give plain GAE.
        let rewards = [1.0, 2.0];
        let values = [0.5, 1.0];
        let dones = [false, false];
        let d = Discount {
            gamma: 0.9,
            lambda: 1.0,
        };
        let advantages = |gammas: Option<&[f32]>| {
            let (mut adv, mut ret) = ([0.0; 2], [0.0; 2]);
            gae(
                &rewards,
                &values,
                &dones,
                &[4.0],
                d,
                gammas,
                (&mut adv, &mut ret),
            );
            adv
        };
        let adv = advantages(Some(&[0.9, 0.81]));
        // t = 1: δ = 2 + 0.81·4 − 1 = 4.24; t = 0: δ = 1 + 0.9·1 − 0.5 = 1.4,
        // A = 1.4 + 0.9·4.24 = 5.216.
        assert!(
            (adv[1] - 4.24).abs() < 1e-5 && (adv[0] - 5.216).abs() < 1e-5,
            "{adv:?}"
        );
        assert_eq!(advantages(None), advantages(Some(&[0.9, 0.9])));
    }
}
