//! Per-episode metrics of the paper's Stage IV tables (DESIGN §3).

use serde::{Deserialize, Serialize};

use crate::assist::AssistStep;

/// What one shared-autonomy episode did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Steps taken.
    pub steps: u32,
    /// Steps where the human proposed an action (`a_H != -1`).
    pub ha_interactions: u32,
    /// Steps where the agent's action equalled the human's.
    pub aa_followed: u32,
    /// Sum of the shared reward `R`.
    #[serde(rename = "return")]
    pub return_: f64,
    /// Whether the episode reached the goal.
    pub success: bool,
    /// Seconds of crane motion and operations (the options' durations;
    /// 0 in metrics recorded before options existed).
    #[serde(default)]
    pub machine_time_s: f64,
    /// Sum of the grid reward `R1`: the game's score, what `return` is
    /// `c1` times plus `c2 ΣR2` (0 in metrics recorded before it was kept).
    #[serde(default)]
    pub score: i64,
}

impl EpisodeMetrics {
    /// Adds one step.
    pub fn record(&mut self, step: &AssistStep) {
        self.steps += 1;
        if let Some(h) = step.human {
            self.ha_interactions += 1;
            if h == step.agent {
                self.aa_followed += 1;
            }
        }
        self.return_ += step.reward;
        self.score += i64::from(step.grid.reward);
        self.success |= step.grid.success();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Action, AssistConfig, GridConfig, GridWorld, Layout, assist_step};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn metrics_count_interactions_agreement_and_success() {
        let config = GridConfig::default();
        let layout = Layout::from_json(
            &config,
            r#"{"trees": [[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        )
        .unwrap();
        let mut w = GridWorld::new(config, &layout);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let assist = AssistConfig::default();
        let mut m = EpisodeMetrics::default();
        // (human, agent): follow, no action, disagree-then-goal.
        let script = [
            (Some(Action::Left), Action::Left),
            (None, Action::Front),
            (Some(Action::Front), Action::Back),
            (Some(Action::Left), Action::Right),
        ];
        let mut expected_return = 0.0;
        for (h, a) in script {
            let s = assist_step(&mut w, &assist, h, a, &mut rng).unwrap();
            expected_return += s.reward;
            m.record(&s);
        }
        assert_eq!(m.steps, 4);
        assert_eq!(m.ha_interactions, 3);
        assert_eq!(m.aa_followed, 1);
        assert!(m.success);
        assert_eq!(m.return_, expected_return);
        // cut 1 (+20), move (-2-5), move (-2-5), store 1 + goal (20-5+400);
        // R2: +1, 0, -1, -1.
        assert_eq!(
            m.return_,
            10.0 * (20.0 - 7.0 - 7.0 + 415.0) + 10.0 * (1.0 - 1.0 - 1.0)
        );
    }
}
