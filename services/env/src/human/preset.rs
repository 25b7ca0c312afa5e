//! The paper's four simulated humans, by name.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::action::{Action, HumanAction};
use crate::human::{Expert, Human, Idle, Noisy, RandomHuman};

/// A named simulated human (DESIGN §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Preset {
    /// `idle(0.2, expert)`.
    Expert,
    /// `idle(0.2, noisy(0.1, expert))`.
    LeastNoisy,
    /// `idle(0.2, noisy(0.5, expert))`.
    Medium,
    /// `idle(0.3, random)`.
    Random,
}

impl Preset {
    /// Every preset, from best to worst.
    pub const ALL: [Preset; 4] = [
        Preset::Expert,
        Preset::LeastNoisy,
        Preset::Medium,
        Preset::Random,
    ];

    /// The probability of proposing nothing, `p` of `idle(p, …)`.
    pub fn idle(self) -> f64 {
        match self {
            Preset::Random => 0.3,
            _ => 0.2,
        }
    }

    /// The probability `p` of `noisy(p, expert)`; `None` for the random
    /// human, which follows no expert.
    pub fn noise(self) -> Option<f64> {
        match self {
            Preset::Expert => Some(0.0),
            Preset::LeastNoisy => Some(0.1),
            Preset::Medium => Some(0.5),
            Preset::Random => None,
        }
    }

    /// Builds the human.
    pub fn build(self) -> Box<dyn Human> {
        let idle = self.idle();
        match self.noise() {
            Some(0.0) => Box::new(Idle::new(idle, Expert::new())),
            Some(p) => Box::new(Idle::new(idle, Noisy::new(p, Expert::new()))),
            None => Box::new(Idle::new(idle, RandomHuman)),
        }
    }

    /// The probability that this human proposes `proposal` where the exact
    /// planner would take `planner` (`None`: the planner has no move, and
    /// a human following it proposes nothing): the definition [`build`]
    /// follows, for classifiers that know it.
    ///
    /// [`build`]: Preset::build
    pub fn proposal_probability(self, proposal: HumanAction, planner: Option<Action>) -> f64 {
        let idle = self.idle();
        let acting = match (self.noise(), planner) {
            (None, _) => 0.25,
            (Some(_), None) => return if proposal.is_none() { 1.0 } else { 0.0 },
            // The perturbation adds U{0..3}: each action gets p / 4.
            (Some(p), Some(best)) => p / 4.0 + if proposal == Some(best) { 1.0 - p } else { 0.0 },
        };
        match proposal {
            None => idle,
            Some(_) => (1.0 - idle) * acting,
        }
    }

    /// Its place in [`Preset::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The preset's name, as accepted by [`FromStr`].
    pub fn name(self) -> &'static str {
        match self {
            Preset::Expert => "expert",
            Preset::LeastNoisy => "least-noisy",
            Preset::Medium => "medium",
            Preset::Random => "random",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown preset name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown human preset {0:?}: expected expert, least-noisy, medium or random")]
pub struct UnknownPreset(pub String);

impl FromStr for Preset {
    type Err = UnknownPreset;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPreset(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::{GridConfig, GridWorld, Layout};

    /// What each built human proposes, counted against the exact planner,
    /// agrees with the definition classifiers are given.
    #[test]
    fn a_presets_index_is_its_place_in_all_and_names_round_trip() {
        for (i, p) in Preset::ALL.into_iter().enumerate() {
            assert_eq!(p.index(), i);
            assert_eq!(p.name().parse::<Preset>(), Ok(p));
        }
    }

    #[test]
    fn every_preset_proposes_as_its_definition_says() {
        let grid = GridConfig::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let world = GridWorld::new(grid, &Layout::sample(&grid, &mut rng));
        let planner = Expert::new().act(&world, &mut rng);
        assert!(planner.is_some());
        let draws = 40_000;
        for preset in Preset::ALL {
            let mut human = preset.build();
            let mut counts = [0usize; 5];
            for _ in 0..draws {
                counts[human.act(&world, &mut rng).map_or(0, |a| a.index() + 1)] += 1;
            }
            let proposals = std::iter::once(None).chain(Action::ALL.map(Some));
            let mut total = 0.0;
            for (proposal, &n) in proposals.zip(&counts) {
                let p = preset.proposal_probability(proposal, planner);
                total += p;
                let seen = n as f64 / draws as f64;
                // Five standard errors of a binomial share.
                let tolerance = 5.0 * (p * (1.0 - p) / draws as f64).sqrt() + 1e-9;
                assert!(
                    (seen - p).abs() <= tolerance,
                    "{preset} {proposal:?}: seen {seen}, defined {p}"
                );
            }
            assert!((total - 1.0).abs() < 1e-12, "{preset}: {total}");
            // Where the planner has no move, a human following it has none.
            let stuck = if preset == Preset::Random {
                preset.idle()
            } else {
                1.0
            };
            assert_eq!(preset.proposal_probability(None, None), stuck);
        }
    }
}
