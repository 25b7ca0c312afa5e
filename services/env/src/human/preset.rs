//! The paper's four simulated humans, by name.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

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

    /// Builds the human.
    pub fn build(self) -> Box<dyn Human> {
        match self {
            Preset::Expert => Box::new(Idle::new(0.2, Expert::new())),
            Preset::LeastNoisy => Box::new(Idle::new(0.2, Noisy::new(0.1, Expert::new()))),
            Preset::Medium => Box::new(Idle::new(0.2, Noisy::new(0.5, Expert::new()))),
            Preset::Random => Box::new(Idle::new(0.3, RandomHuman)),
        }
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
