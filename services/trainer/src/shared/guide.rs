//! The planner's advice for guided Stage III: on each step, the actions an
//! agent that knows the exact plan would take with this human's proposal.
//!
//! At the literal R1 scale the assist MDP's optimum follows an optimal
//! proposal (it costs no R1 and earns `c2`) and overrules a non-optimal one
//! (its detour costs more R1 than `c2·R2` pays); PPO alone finds that
//! policy slowly because the `c2·R2` signal is a few percent of the returns'
//! noise. Guidance adds a cross-entropy term towards this advice to the PPO
//! loss (`PpoConfig::guide_coef`); the reward and the MDP are unchanged.

use tandem_env::{Action, HumanAction, cosine};

/// The guidance term's weight in the shipped recipe (docs/learning.md, "Policy
/// shaping": 1 and 4 gave the same figures).
pub const GUIDE_COEF: f32 = 1.0;

/// Adam's learning rate with guidance (the paper's PPO uses 1e-4).
pub const GUIDED_LEARNING_RATE: f32 = 3e-4;

/// The advised actions as a bitmask (bit `k` = action `k`): the proposal
/// when it is optimal; else the optimal actions closest to it (all of them
/// without a proposal). `0` when nothing is optimal (no advice).
pub fn advice(optimal: [bool; 4], human: HumanAction) -> u8 {
    let mask = |keep: &dyn Fn(Action) -> bool| {
        Action::ALL
            .iter()
            .filter(|&&a| optimal[a.index()] && keep(a))
            .fold(0u8, |m, a| m | 1 << a.index())
    };
    match human {
        Some(h) if optimal[h.index()] => 1 << h.index(),
        Some(h) => {
            let best = Action::ALL
                .iter()
                .filter(|a| optimal[a.index()])
                .map(|&a| cosine(a, h))
                .fold(f64::NEG_INFINITY, f64::max);
            mask(&|a| cosine(a, h) >= best)
        }
        None => mask(&|_| true),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const L: usize = 0;
    const F: usize = 2;
    const B: usize = 3;

    #[test]
    fn advice_follows_optimal_proposals_and_overrules_the_others() {
        let optimal = [true, false, true, false]; // left or front
        assert_eq!(advice(optimal, Some(Action::Left)), 1 << L);
        assert_eq!(advice(optimal, Some(Action::Front)), 1 << F);
        // Right is not optimal: left is opposite it, front perpendicular.
        assert_eq!(advice(optimal, Some(Action::Right)), 1 << F);
        // Back: front is opposite, left perpendicular.
        assert_eq!(advice(optimal, Some(Action::Back)), 1 << L);
        assert_eq!(advice(optimal, None), 1 << L | 1 << F);
        assert_eq!(advice([false; 4], Some(Action::Left)), 0);
        let only_back = [false, false, false, true];
        assert_eq!(advice(only_back, Some(Action::Right)), 1 << B);
    }
}
