//! π_E's options over the grid (paper §5, DESIGN §2a): every primitive action
//! is O1, the motion along the envelope to the neighbouring key point,
//! followed where the cell calls for it by O2, the operation inside the cell
//! (cut and grab, or deposit at storage). Each gets its duration from π_MA
//! and the machine's operation times. A plan's clusters are the trees cut
//! between two visits to storage.
//!
//! Options are a view of steps the grid world has already taken: they never
//! change a rule, a reward or an observation.

use serde::{Deserialize, Serialize};

use crate::arm::Site;
use crate::{Action, GridWorld, Plan, StepError, StepOutcome};

/// O2: what the head does inside the cell it arrived at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Operation {
    /// Nothing (a plain move, or a blocked one).
    None,
    /// Cut and grab `trees` trees.
    Cut {
        /// How many.
        trees: u8,
    },
    /// Lay the head's bunch of `trees` down at storage.
    Deposit {
        /// How many.
        trees: u8,
    },
}

/// One step seen as options: O1 (if the crane moved) and O2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OptionStep {
    /// The primitive action.
    pub action: Action,
    /// The cell the head left.
    pub from: (u16, u16),
    /// The cell it is in after the step (`from` when blocked).
    pub to: (u16, u16),
    /// Seconds of O1, the crane's motion (0 when blocked: the machine
    /// refuses the move).
    pub motion_s: f64,
    /// O2.
    pub operation: Operation,
    /// Seconds of O2.
    pub operation_s: f64,
    /// The grid reward of the step.
    pub reward: i32,
}

impl OptionStep {
    /// Machine time of the step: motion and operation.
    pub fn duration(&self) -> f64 {
        self.motion_s + self.operation_s
    }
}

/// Takes `action` in `world` and describes the step as options on `site`.
///
/// # Errors
/// The grid world's [`StepError`] (the episode is over).
pub fn step_options(
    world: &mut GridWorld,
    site: &Site,
    action: Action,
) -> Result<(StepOutcome, OptionStep), StepError> {
    let from = world.position();
    let payload = world.payload();
    let outcome = world.step(action)?;
    Ok((
        outcome,
        describe(site, action, from, payload, world, &outcome),
    ))
}

/// The options of a step already taken: `from` and `payload_before` are
/// the head's cell and payload before it, `after` the world after it.
pub fn describe(
    site: &Site,
    action: Action,
    from: (u16, u16),
    payload_before: u8,
    after: &GridWorld,
    outcome: &StepOutcome,
) -> OptionStep {
    let to = after.position();
    let payload = after.payload();
    // Read from the payload, not the event: a trapping step that cut or
    // stored is named `trapped` but did its operation.
    let operation = if payload > payload_before {
        Operation::Cut {
            trees: payload - payload_before,
        }
    } else if payload < payload_before {
        Operation::Deposit {
            trees: payload_before - payload,
        }
    } else {
        Operation::None
    };
    let times = site.machine().operations;
    let operation_s = match operation {
        Operation::None => 0.0,
        Operation::Cut { trees } => f64::from(trees) * times.cut_per_tree,
        Operation::Deposit { .. } => times.deposit,
    };
    let motion_s = if to == from {
        0.0
    } else {
        site.trajectory(from, to).duration()
    };
    OptionStep {
        action,
        from,
        to,
        motion_s,
        operation,
        operation_s,
        reward: outcome.reward,
    }
}

/// Trees cut between two visits to storage, and what they earned.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cluster {
    /// Index of its first step in the plan.
    pub first_step: usize,
    /// Index of its last step (the deposit, or the plan's last step).
    pub last_step: usize,
    /// The cells cut in, in order, with the trees cut there.
    pub cells: Vec<ClusterCell>,
    /// Trees cut (and deposited, for a cluster that ends at storage).
    pub trees: u32,
    /// Machine time of its steps, seconds.
    pub time_s: f64,
    /// Grid reward of its steps (the goal's bonus in the last).
    pub reward: i64,
}

/// One cell of a cluster.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ClusterCell {
    /// Sector.
    pub sector: u16,
    /// Ring.
    pub ring: u16,
    /// Trees cut there in this cluster.
    pub trees: u8,
}

/// An episode (a plan, or any actions played) as π_E sees it: its
/// options and its clusters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptionPlan {
    /// The grid return (the sum of the steps' rewards).
    #[serde(rename = "return")]
    pub return_: i64,
    /// Every step as options.
    pub steps: Vec<OptionStep>,
    /// The clusters, in order; every step belongs to exactly one.
    pub clusters: Vec<Cluster>,
    /// Machine time of the whole plan, seconds.
    pub time_s: f64,
}

/// Replays `plan` from `world`'s state on `site` and groups its steps into
/// clusters, each ending with a deposit at storage.
///
/// # Errors
/// [`StepError`] if the plan does not fit the world (it was made for
/// another state).
pub fn option_plan(world: &GridWorld, site: &Site, plan: &Plan) -> Result<OptionPlan, StepError> {
    option_episode(world, site, &plan.actions)
}

/// Plays `actions` from `world`'s state on `site` and groups the steps
/// into clusters, each ending with a deposit at storage (the last one
/// ends where the actions do).
///
/// # Errors
/// [`StepError`] if an action comes after the episode ended.
pub fn option_episode(
    world: &GridWorld,
    site: &Site,
    actions: &[Action],
) -> Result<OptionPlan, StepError> {
    let mut world = world.clone();
    let mut steps = Vec::with_capacity(actions.len());
    let mut clusters = Vec::new();
    let mut open: Option<Cluster> = None;
    for (i, &action) in actions.iter().enumerate() {
        let (_, step) = step_options(&mut world, site, action)?;
        let cluster = open.get_or_insert_with(|| Cluster {
            first_step: i,
            last_step: i,
            cells: Vec::new(),
            trees: 0,
            time_s: 0.0,
            reward: 0,
        });
        cluster.last_step = i;
        cluster.time_s += step.duration();
        cluster.reward += i64::from(step.reward);
        if let Operation::Cut { trees } = step.operation {
            cluster.trees += u32::from(trees);
            cluster.cells.push(ClusterCell {
                sector: step.to.0,
                ring: step.to.1,
                trees,
            });
        }
        let deposited = matches!(step.operation, Operation::Deposit { .. });
        steps.push(step);
        if deposited {
            clusters.extend(open.take());
        }
    }
    clusters.extend(open);
    let time_s = steps.iter().map(OptionStep::duration).sum();
    Ok(OptionPlan {
        return_: steps.iter().map(|s| i64::from(s.reward)).sum(),
        steps,
        clusters,
        time_s,
    })
}
