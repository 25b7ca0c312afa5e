//! A human that follows a trained policy's greedy action.

use rand::Rng;

use crate::action::{Action, HumanAction};
use crate::grid::GridWorld;
use crate::human::Human;
use crate::observation::write_features;

/// Anything that maps grid features to a greedy action. The models crate
/// implements it for trained networks; closures implement it too.
pub trait GreedyPolicy: Send {
    /// The action for a feature vector (DESIGN §2 layout).
    fn greedy(&mut self, features: &[f32]) -> Action;

    /// How much the policy prefers each action (higher is preferred), for a
    /// [`LoopGuard`](crate::LoopGuard) to choose from; by default only the
    /// greedy action is preferred.
    fn preference(&mut self, features: &[f32]) -> [f32; 4] {
        let mut p = [0.0; 4];
        p[self.greedy(features).index()] = 1.0;
        p
    }
}

impl<F: FnMut(&[f32]) -> Action + Send> GreedyPolicy for F {
    fn greedy(&mut self, features: &[f32]) -> Action {
        self(features)
    }
}

/// Proposes a policy's greedy action on the world's features.
pub struct PolicyHuman<P> {
    policy: P,
    features: Vec<f32>,
}

impl<P: GreedyPolicy> PolicyHuman<P> {
    /// Wraps a policy.
    pub fn new(policy: P) -> Self {
        Self {
            policy,
            features: Vec::new(),
        }
    }
}

impl<P: GreedyPolicy> Human for PolicyHuman<P> {
    fn act(&mut self, world: &GridWorld, _rng: &mut dyn Rng) -> HumanAction {
        self.features.resize(world.config().feature_len(), 0.0);
        write_features(world, &mut self.features);
        Some(self.policy.greedy(&self.features))
    }
}
