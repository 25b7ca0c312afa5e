//! The shared-autonomy MDP `assist` (DESIGN §3): policy shaping in series with
//! an optional human override, and the two-part reward `R = c1 R1 + c2 R2`.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::action::{Action, HumanAction, cosine};
use crate::error::{ConfigError, StepError};
use crate::event::StepOutcome;
use crate::grid::GridWorld;
use crate::observation::write_features;

/// Length of the human's latent code `z1`.
pub const Z1_LEN: usize = 5;
/// Length of `onehot(a_H + 1, 5)`.
pub const HUMAN_ONEHOT_LEN: usize = 5;
/// The override probability used when a trial enables override without one.
pub const DEFAULT_OVERRIDE_P: f64 = 0.8;

/// The unit in which `R1` enters the shared reward (DESIGN §3: an explicit,
/// recorded setting of every trial and every training run).
///
/// At the literal scale `c1·R1` per step is −20 for a move, −220 for a
/// blocked action, +200 a tree and +4000 for the goal, while `c2·R2` is in
/// {−10, 0, +10}: R2 only breaks ties between equally good actions. The
/// normalised scale counts R1 in trees (`R1 / 20`): a move is −1, a blocked
/// action −11, a tree +10 and the goal +200 under `c1 = 10`, the same order as
/// one step's `c2·R2`. Which one the platform defaults to is decided by the
/// reproduction's evidence (docs/learning.md, "Policy shaping").
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum R1Scale {
    /// `R1` as the grid world pays it (DESIGN §2).
    #[default]
    Literal,
    /// `R1 / 20`: one tree cut or stored is worth 1.
    Normalised,
}

impl R1Scale {
    /// Both scales.
    pub const ALL: [R1Scale; 2] = [R1Scale::Literal, R1Scale::Normalised];

    /// The factor `R1` is multiplied by.
    pub fn factor(self) -> f64 {
        match self {
            R1Scale::Literal => 1.0,
            R1Scale::Normalised => 1.0 / f64::from(crate::grid::TREE_REWARD),
        }
    }

    /// The scale's name, as accepted by [`std::str::FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            R1Scale::Literal => "literal",
            R1Scale::Normalised => "normalised",
        }
    }
}

impl std::fmt::Display for R1Scale {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for R1Scale {
    type Err = ConfigError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        R1Scale::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| {
                ConfigError::Json(format!(
                    "unknown R1 scale {s:?}: expected literal or normalised"
                ))
            })
    }
}

/// The sliding level of autonomy and the override switch of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssistConfig {
    /// Weight of the grid reward `R1`.
    pub c1: f64,
    /// Weight of the agreement reward `R2`.
    pub c2: f64,
    /// Probability that a human action overrides the agent's; `None` disables
    /// override (pure policy shaping).
    pub override_p: Option<f64>,
    /// The unit of `R1` in `R = c1·R1 + c2·R2`.
    pub r1_scale: R1Scale,
}

impl Default for AssistConfig {
    fn default() -> Self {
        Self {
            c1: 10.0,
            c2: 10.0,
            override_p: None,
            r1_scale: R1Scale::default(),
        }
    }
}

impl AssistConfig {
    /// Checks the weights are finite and the override probability is in `[0, 1]`.
    ///
    /// # Errors
    /// [`ConfigError::Json`] with a message naming the field (the same error
    /// kind a malformed configuration file produces).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !self.c1.is_finite() || !self.c2.is_finite() {
            return Err(ConfigError::Json(format!(
                "c1 and c2 must be finite, got [{}, {}]",
                self.c1, self.c2
            )));
        }
        if let Some(p) = self.override_p
            && !(0.0..=1.0).contains(&p)
        {
            return Err(ConfigError::Json(format!(
                "override_p must be between 0 and 1, got {p}"
            )));
        }
        Ok(())
    }
}

/// One step of the shared-autonomy MDP.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssistStep {
    /// The human's proposal `a_H`.
    pub human: HumanAction,
    /// The agent's action `a_A`.
    pub agent: Action,
    /// The action the machine executed.
    pub executed: Action,
    /// Whether the human's action overrode a different agent action (the
    /// override drawn and `a_H ≠ a_A`).
    pub overridden: bool,
    /// The grid step of the executed action (`R1` is its reward).
    pub grid: StepOutcome,
    /// `R2 = cos ∠(v(a_A), v(a_H))`, 0 without a human action.
    pub r2: f64,
    /// `R = c1 R1 + c2 R2`, with `R1` in the trial's [`R1Scale`].
    pub reward: f64,
}

impl AssistConfig {
    /// `R = c1·R1 + c2·R2` for a grid reward and an agreement reward.
    pub fn reward(&self, r1: i32, r2: f64) -> f64 {
        self.c1 * self.r1_scale.factor() * f64::from(r1) + self.c2 * r2
    }
}

/// `R2` of DESIGN §3.
pub fn agreement_reward(agent: Action, human: HumanAction) -> f64 {
    human.map_or(0.0, |h| cosine(agent, h))
}

/// Steps `world` with the shared policy's action `agent` given the human's
/// proposal `human`.
///
/// # Errors
/// [`StepError::EpisodeOver`] once the episode has ended.
pub fn assist_step<R: Rng + ?Sized>(
    world: &mut GridWorld,
    config: &AssistConfig,
    human: HumanAction,
    agent: Action,
    rng: &mut R,
) -> Result<AssistStep, StepError> {
    let drawn = match (human, config.override_p) {
        (Some(_), Some(p)) => rng.random_bool(p),
        _ => false,
    };
    let executed = match human {
        Some(h) if drawn => h,
        _ => agent,
    };
    // Overridden only when the human's action replaced a different one.
    let overridden = drawn && executed != agent;
    let grid = world.step(executed)?;
    let r2 = agreement_reward(agent, human);
    Ok(AssistStep {
        human,
        agent,
        executed,
        overridden,
        grid,
        r2,
        reward: config.reward(grid.reward, r2),
    })
}

/// Length of the shared policy's input: grid features ++ z1 ++ onehot(a_H + 1).
pub fn assist_feature_len(world: &GridWorld) -> usize {
    world.config().feature_len() + Z1_LEN + HUMAN_ONEHOT_LEN
}

/// Writes the shared policy's input `features ++ z1 ++ onehot(a_H + 1, 5)`.
pub fn write_assist_features(
    world: &GridWorld,
    z1: &[f32; Z1_LEN],
    human: HumanAction,
    out: &mut [f32],
) {
    let grid_len = world.config().feature_len();
    let (grid, rest) = out.split_at_mut(grid_len);
    write_features(world, grid);
    let (z, onehot) = rest.split_at_mut(Z1_LEN);
    z.copy_from_slice(z1);
    onehot.fill(0.0);
    onehot[human.map_or(0, |a| a.index() + 1)] = 1.0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{GridConfig, Layout};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn world() -> GridWorld {
        let config = GridConfig::default();
        let layout = Layout::from_json(
            &config,
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        )
        .unwrap();
        GridWorld::new(config, &layout)
    }

    /// One step without an override (the generator is then never drawn).
    fn step(
        w: &mut GridWorld,
        config: &AssistConfig,
        human: HumanAction,
        agent: Action,
    ) -> AssistStep {
        assert!(config.override_p.is_none());
        assist_step(w, config, human, agent, &mut ChaCha8Rng::seed_from_u64(0)).unwrap()
    }

    #[test]
    fn without_override_the_agent_acts_and_r2_scores_agreement() {
        let config = AssistConfig::default();
        let mut w = world();
        let s = step(&mut w, &config, Some(Action::Right), Action::Left);
        assert_eq!(s.executed, Action::Left);
        assert!(!s.overridden);
        assert_eq!(s.grid.reward, 40); // cut 2
        assert_eq!(s.r2, -1.0);
        assert_eq!(s.reward, 10.0 * 40.0 - 10.0);

        let s = step(&mut w, &config, Some(Action::Front), Action::Front);
        assert_eq!(s.r2, 1.0);
        let s = step(&mut w, &config, None, Action::Back);
        assert_eq!(s.r2, 0.0);
        assert_eq!(s.reward, 10.0 * f64::from(s.grid.reward));
        let s = step(&mut w, &config, Some(Action::Left), Action::Front);
        assert_eq!(s.r2, 0.0, "orthogonal directions");
    }

    #[test]
    fn c_weights_the_two_parts() {
        let config = AssistConfig {
            c1: 10.0,
            c2: 5.0,
            ..AssistConfig::default()
        };
        let mut w = world();
        let s = step(&mut w, &config, Some(Action::Left), Action::Left);
        assert_eq!(s.reward, 10.0 * 40.0 + 5.0);
    }

    #[test]
    fn the_normalised_scale_counts_r1_in_trees() {
        let config = AssistConfig {
            r1_scale: R1Scale::Normalised,
            ..AssistConfig::default()
        };
        let mut w = world();
        // Cut 2 trees (R1 = 40 = two trees) while disagreeing with the human.
        let s = step(&mut w, &config, Some(Action::Right), Action::Left);
        assert_eq!(s.grid.reward, 40);
        assert_eq!(s.reward, 10.0 * 2.0 - 10.0);
        // A move with 2 trees on board: R1 = -2 - 10 = -12, i.e. -0.6 trees.
        let s = step(&mut w, &config, Some(Action::Front), Action::Front);
        assert_eq!(s.grid.reward, -12);
        assert!((s.reward - (10.0 * -0.6 + 10.0)).abs() < 1e-12);
        assert_eq!(
            "normalised".parse::<R1Scale>().unwrap(),
            R1Scale::Normalised
        );
        assert!("huge".parse::<R1Scale>().is_err());
    }

    #[test]
    fn override_executes_the_human_action_with_its_probability() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let config = AssistConfig {
            override_p: Some(0.8),
            ..AssistConfig::default()
        };
        let n = 20_000;
        let mut overridden = 0;
        for _ in 0..n {
            let mut w = world();
            let s =
                assist_step(&mut w, &config, Some(Action::Front), Action::Left, &mut rng).unwrap();
            if s.overridden {
                overridden += 1;
                assert_eq!(s.executed, Action::Front);
                assert_eq!(s.grid.reward, -2);
            } else {
                assert_eq!(s.executed, Action::Left);
            }
            // R2 compares the agent's action with the human's, not the executed one.
            assert_eq!(s.r2, 0.0);
        }
        let p = f64::from(overridden) / f64::from(n);
        // 5 standard deviations of a binomial proportion.
        let bound = 5.0 * (0.8f64 * 0.2 / f64::from(n)).sqrt();
        assert!((p - 0.8).abs() < bound, "override rate {p}");

        // The override drawn for the agent's own action changes nothing.
        let always = AssistConfig {
            override_p: Some(1.0),
            ..AssistConfig::default()
        };
        let mut w = world();
        let s = assist_step(&mut w, &always, Some(Action::Left), Action::Left, &mut rng).unwrap();
        assert!(!s.overridden);
        assert_eq!(s.executed, Action::Left);

        // No human action: nothing to override with.
        let mut w = world();
        let s = assist_step(&mut w, &config, None, Action::Back, &mut rng).unwrap();
        assert!(!s.overridden);
        assert_eq!(s.executed, Action::Back);
    }

    #[test]
    fn assist_features_append_z1_and_the_human_onehot() {
        let w = world();
        let z1 = [0.1, -0.2, 0.3, -0.4, 0.5];
        let len = assist_feature_len(&w);
        assert_eq!(len, 50);
        let mut f = vec![0.0; len];
        write_assist_features(&w, &z1, None, &mut f);
        assert_eq!(&f[40..45], &z1);
        assert_eq!(&f[45..], &[1.0, 0.0, 0.0, 0.0, 0.0]);
        write_assist_features(&w, &z1, Some(Action::Back), &mut f);
        assert_eq!(&f[45..], &[0.0, 0.0, 0.0, 0.0, 1.0]);
        let mut grid = vec![0.0; 40];
        write_features(&w, &mut grid);
        assert_eq!(&f[..40], &grid[..]);
    }

    #[test]
    fn invalid_assist_settings_are_refused() {
        let bad = AssistConfig {
            override_p: Some(1.5),
            ..AssistConfig::default()
        };
        assert!(bad.validate().is_err());
        let bad = AssistConfig {
            c1: f64::NAN,
            ..AssistConfig::default()
        };
        assert!(bad.validate().is_err());
        assert!(AssistConfig::default().validate().is_ok());
    }
}
