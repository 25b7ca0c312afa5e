//! Recorded trials as JSON lines, and simulated manual trials (Stage II) that
//! produce them until the datastore does.

use std::collections::HashSet;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tandem_env::human::{GreedyPolicy, Human, Replay};
use tandem_env::{
    GridConfig, GridWorld, Layout, Observation, human_action_index, manual_step, manual_tick_limit,
    write_features,
};

/// One recorded step of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// Trial identifier.
    pub trial: String,
    /// Who the human was (a preset name or an operator's name).
    pub human: String,
    /// Step index within the trial, from 0.
    pub step: u32,
    /// `s1`: end effector `[sector, ring]` when the human acted.
    pub pos: [u16; 2],
    /// `s2`: payload then.
    pub payload: u8,
    /// `s3` then.
    pub s3: Vec<i16>,
    /// The human's action, -1 for none.
    pub a_h: i8,
    /// The agent's suggestion (recorded in manual trials too), if any.
    pub a_a: Option<i8>,
    /// The executed action, if any (none when the human took no action).
    pub executed: Option<i8>,
    /// The grid reward `R1` of the executed action.
    pub reward: Option<i32>,
    /// The event of the executed action.
    pub event: Option<String>,
}

impl StepRecord {
    /// The observation the human acted on.
    pub fn observation(&self) -> Observation {
        Observation {
            pos: self.pos,
            payload: self.payload,
            s3: self.s3.clone(),
        }
    }
}

/// Runs `episodes` manual trials by the rules of `tandem_env::manual_step`
/// (an idle human moves nothing; the trial ends at the tick limit). The agent's greedy suggestion
/// is recorded alongside when a policy is given. Layouts are sampled from
/// `seed`; the human's randomness uses the same seed's second stream.
pub fn record_manual(
    grid: &GridConfig,
    human: &mut dyn Human,
    label: &str,
    episodes: usize,
    seed: u64,
    mut agent: Option<&mut dyn GreedyPolicy>,
) -> Vec<StepRecord> {
    let mut layouts = ChaCha8Rng::seed_from_u64(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(1);
    let mut features = vec![0.0; grid.feature_len()];
    let mut out = Vec::new();
    for episode in 0..episodes {
        let trial = format!("{label}-{seed}-{episode}");
        let mut world = GridWorld::new(*grid, &Layout::sample(grid, &mut layouts));
        let mut tick = 0u32;
        while !world.is_done() && tick < manual_tick_limit(grid) {
            let obs = Observation::of(&world);
            let a_h = human.act(&world, &mut rng);
            let a_a = agent.as_deref_mut().map(|policy| {
                write_features(&world, &mut features);
                policy.greedy(&features) as i8
            });
            let outcome = manual_step(&mut world, a_h, tick)
                .unwrap_or_else(|_| unreachable!("the loop stops when the episode ends"))
                .outcome;
            out.push(StepRecord {
                trial: trial.clone(),
                human: label.to_owned(),
                step: tick,
                pos: obs.pos,
                payload: obs.payload,
                s3: obs.s3,
                a_h: human_action_index(a_h),
                a_a,
                executed: a_h.map(|a| a as i8),
                reward: outcome.map(|o| o.reward),
                event: outcome.map(|o| o.event.name().to_owned()),
            });
            tick += 1;
        }
    }
    out
}

/// The replay human of DESIGN §4 built from recorded steps.
pub fn replay_table(records: &[StepRecord]) -> Replay {
    Replay::from_records(records.iter().map(|r| {
        let action = tandem_env::human_action_from_index(i64::from(r.a_h)).unwrap_or(None);
        (r.observation(), action)
    }))
}

/// Distinct trial identifiers, in first-seen order.
pub fn trials(records: &[StepRecord]) -> Vec<String> {
    let mut seen = HashSet::new();
    records
        .iter()
        .filter(|r| seen.insert(r.trial.clone()))
        .map(|r| r.trial.clone())
        .collect()
}
