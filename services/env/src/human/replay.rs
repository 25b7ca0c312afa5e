//! The replay human: what recorded humans did most often in each state.

use std::collections::HashMap;

use rand::Rng;

use crate::action::{Action, HumanAction};
use crate::grid::GridWorld;
use crate::human::Human;
use crate::observation::Observation;

/// A table from observed state `s_RP` to the action most often taken there in
/// recorded trials. Unseen states give no action (-1). Ties go to the lower
/// action index, so the table is deterministic.
#[derive(Debug, Clone, Default)]
pub struct Replay {
    counts: HashMap<Observation, [u32; 4]>,
}

impl Replay {
    /// Builds a table from recorded `(state, human action)` pairs; steps where
    /// the human took no action are skipped.
    pub fn from_records<I>(records: I) -> Self
    where
        I: IntoIterator<Item = (Observation, HumanAction)>,
    {
        let mut table = Self::default();
        for (obs, action) in records {
            table.record(obs, action);
        }
        table
    }

    /// Adds one recorded step.
    pub fn record(&mut self, obs: Observation, action: HumanAction) {
        if let Some(a) = action {
            self.counts.entry(obs).or_default()[a.index()] += 1;
        }
    }

    /// Number of distinct states seen.
    pub fn len(&self) -> usize {
        self.counts.len()
    }

    /// Whether no state was seen.
    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    /// The most frequent action in a state, if seen.
    pub fn lookup(&self, obs: &Observation) -> HumanAction {
        let counts = self.counts.get(obs)?;
        let (best, _) = counts
            .iter()
            .enumerate()
            .max_by_key(|&(i, &c)| (c, std::cmp::Reverse(i)))?;
        Some(Action::ALL[best])
    }
}

impl Human for Replay {
    fn act(&mut self, world: &GridWorld, _rng: &mut dyn Rng) -> HumanAction {
        self.lookup(&Observation::of(world))
    }
}
