//! The humans Stage III trains with: the presets, a replay of recorded
//! trials (the paper's Scenario 1), the noisy wrapper over that replay
//! (Scenario 2), or a mix of them drawn afresh for every episode.
//!
//! A policy trained with one kind of human learns what that human's actions
//! are worth in general: with the expert alone, following is always right;
//! with a mix, the policy has to tell a good proposal from a bad one, which is
//! what the human's action in the state (and `z1`) is for.

use std::fmt;
use std::str::FromStr;

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use tandem_env::human::{Human, Noisy, Preset, Replay};
use tandem_env::{GridWorld, HumanAction};

/// One kind of simulated training human.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum HumanSource {
    /// No human: never a proposal. Training with it makes a shared policy's
    /// human-blind twin (`a_H` always "no action"; DESIGN §3, "Teachers").
    None,
    /// A preset of DESIGN §4.
    Preset(Preset),
    /// The replay table of the recorded trials.
    Replay,
    /// `noisy(p, replay)`: the paper's Appendix B perturbation over the replay.
    NoisyReplay(f64),
}

impl HumanSource {
    /// Who this human is, for the oracle `z1` arm ([`crate::shared::Z1Mode::Oracle`]):
    /// a preset's place in [`Preset::ALL`], and one more slot shared by
    /// every human that is no preset.
    pub fn identity(self) -> usize {
        match self {
            HumanSource::Preset(p) => p.index(),
            HumanSource::None | HumanSource::Replay | HumanSource::NoisyReplay(_) => {
                Preset::ALL.len()
            }
        }
    }

    /// Whether this source needs recorded trials.
    pub fn needs_replay(self) -> bool {
        matches!(self, HumanSource::Replay | HumanSource::NoisyReplay(_))
    }
}

impl fmt::Display for HumanSource {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HumanSource::None => f.write_str("none"),
            HumanSource::Preset(p) => f.write_str(p.name()),
            HumanSource::Replay => f.write_str("replay"),
            HumanSource::NoisyReplay(p) => write!(f, "noisy-replay:{p}"),
        }
    }
}

/// A human source that could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown human {0:?}: expected none, expert, least-noisy, medium, random, replay or noisy-replay:P (0 <= P <= 1)"
)]
pub struct UnknownHuman(pub String);

impl FromStr for HumanSource {
    type Err = UnknownHuman;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "none" => return Ok(HumanSource::None),
            "replay" => return Ok(HumanSource::Replay),
            _ => {}
        }
        if let Some(p) = s.strip_prefix("noisy-replay:") {
            return match p.parse::<f64>() {
                Ok(p) if (0.0..=1.0).contains(&p) => Ok(HumanSource::NoisyReplay(p)),
                _ => Err(UnknownHuman(s.to_owned())),
            };
        }
        s.parse::<Preset>()
            .map(HumanSource::Preset)
            .map_err(|_| UnknownHuman(s.to_owned()))
    }
}

impl TryFrom<String> for HumanSource {
    type Error = UnknownHuman;

    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<HumanSource> for String {
    fn from(h: HumanSource) -> String {
        h.to_string()
    }
}

/// Parses a comma-separated list of human sources (`expert,medium,replay`).
///
/// # Errors
/// [`UnknownHuman`] for the first entry that is not a source.
pub fn parse_humans(list: &str) -> Result<Vec<HumanSource>, UnknownHuman> {
    list.split(',').map(|s| s.trim().parse()).collect()
}

/// The training humans, and the replay table the replay sources play from.
#[derive(Debug, Clone)]
pub struct HumanPool {
    sources: Vec<HumanSource>,
    replay: Option<Replay>,
}

/// A pool that cannot be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PoolError {
    /// No source at all.
    #[error("at least one training human is needed")]
    Empty,
    /// A replay source without recorded trials.
    #[error("human {0} needs recorded trials to replay")]
    NoReplay(String),
}

impl HumanPool {
    /// A pool drawing uniformly from `sources` each episode.
    ///
    /// # Errors
    /// [`PoolError`] when `sources` is empty or a replay source has no table.
    pub fn new(sources: Vec<HumanSource>, replay: Option<Replay>) -> Result<Self, PoolError> {
        if sources.is_empty() {
            return Err(PoolError::Empty);
        }
        if replay.is_none()
            && let Some(s) = sources.iter().find(|s| s.needs_replay())
        {
            return Err(PoolError::NoReplay(s.to_string()));
        }
        Ok(Self { sources, replay })
    }

    /// A pool of one preset.
    pub fn preset(preset: Preset) -> Self {
        Self {
            sources: vec![HumanSource::Preset(preset)],
            replay: None,
        }
    }

    /// The sources.
    pub fn sources(&self) -> &[HumanSource] {
        &self.sources
    }

    /// Builds one human of `source`.
    pub fn build(&self, source: HumanSource) -> Box<dyn Human> {
        let table = || {
            self.replay
                .clone()
                .unwrap_or_else(|| unreachable!("checked when the pool was built"))
        };
        match source {
            HumanSource::None => Box::new(NoHuman),
            HumanSource::Preset(p) => p.build(),
            HumanSource::Replay => Box::new(table()),
            HumanSource::NoisyReplay(p) => Box::new(Noisy::new(p, table())),
        }
    }

    /// Draws the human of the next episode, and says which source it is.
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> (HumanSource, Box<dyn Human>) {
        let i = if self.sources.len() == 1 {
            0
        } else {
            rng.random_range(0..self.sources.len())
        };
        (self.sources[i], self.build(self.sources[i]))
    }
}

/// The human of [`HumanSource::None`]: never proposes.
struct NoHuman;

impl Human for NoHuman {
    fn act(&mut self, _: &GridWorld, _: &mut dyn Rng) -> HumanAction {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_parse_and_print_back() {
        let list = parse_humans("none,expert, medium,replay,noisy-replay:0.5").unwrap();
        assert_eq!(
            list,
            [
                HumanSource::None,
                HumanSource::Preset(Preset::Expert),
                HumanSource::Preset(Preset::Medium),
                HumanSource::Replay,
                HumanSource::NoisyReplay(0.5),
            ]
        );
        let names: Vec<String> = list.iter().map(ToString::to_string).collect();
        assert_eq!(
            names,
            ["none", "expert", "medium", "replay", "noisy-replay:0.5"]
        );
        let pool = HumanPool::new(vec![HumanSource::None], None).unwrap();
        let grid = tandem_env::GridConfig::default();
        let mut rng = rand::rng();
        let world = GridWorld::new(grid, &tandem_env::Layout::sample(&grid, &mut rng));
        assert_eq!(pool.draw(&mut rng).1.act(&world, &mut rng), None);
        assert!(parse_humans("expert,genius").is_err());
        assert!("noisy-replay:2".parse::<HumanSource>().is_err());
        let json = serde_json::to_string(&list).unwrap();
        assert_eq!(
            serde_json::from_str::<Vec<HumanSource>>(&json).unwrap(),
            list
        );
    }

    #[test]
    fn a_replay_source_needs_a_table() {
        assert_eq!(
            HumanPool::new(vec![HumanSource::Replay], None).unwrap_err(),
            PoolError::NoReplay("replay".into())
        );
        assert_eq!(HumanPool::new(vec![], None).unwrap_err(), PoolError::Empty);
        assert!(HumanPool::new(vec![HumanSource::Replay], Some(Replay::default())).is_ok());
    }
}
