//! What the page draws, computed here so the browser holds no game rules:
//! each frame says, per cell, whether it is a subgoal, a tree cell shadowed
//! by the arm, or a tree cell the full head cannot take (an obstacle). A
//! [`Board`] holds the trial's grid at the state a message names (an
//! observation's, or a step's state *after*, as the orchestrator streams
//! it) and plays nothing itself.

use serde::Serialize;
use tandem_env::{CellKind, GridConfig, GridWorld, Layout};
use tandem_proto::names::name_of;
use tandem_proto::v1;
use tandem_wire::{grid_from_wire, human_from_wire};

use crate::crane::{CraneView, OptionsView, crane_view, motion, site_of};
use tandem_env::arm::Site;

/// The world at one instant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// The end effector's sector.
    pub sector: u16,
    /// The end effector's ring.
    pub ring: u16,
    /// Trees in the head.
    pub payload: u8,
    /// Trees per cell, sector-major.
    pub trees: Vec<u8>,
    /// What each cell is, sector-major.
    pub cells: Vec<CellKind>,
    /// The crane's joints `[slew, boom, stick]` (radians) with the head at
    /// the end effector's key point; none without a machine.
    pub pose: Option<[f64; 3]>,
}

impl Frame {
    /// The frame of a world.
    pub fn of(world: &GridWorld) -> Self {
        let config = world.config();
        let (sector, ring) = world.position();
        let cells = (0..config.n_c)
            .flat_map(|s| (0..config.n_r).map(move |r| (s, r)))
            .map(|(s, r)| world.cell_kind(s, r))
            .collect();
        Self {
            sector,
            ring,
            payload: world.payload(),
            trees: world.trees().to_vec(),
            cells,
            pose: None,
        }
    }
}

/// Why a trial's data cannot be drawn.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BoardError {
    /// The trial's grid configuration or layout is not one the world takes.
    #[error("the trial's {0}")]
    Invalid(String),
}

/// A trial's grid, set to the state each message names.
#[derive(Debug, Clone)]
pub struct Board {
    world: GridWorld,
    site: Option<Site>,
}

impl Board {
    /// The world of `trial` at its start.
    ///
    /// # Errors
    /// When the trial's grid or layout do not fit together.
    pub fn new(trial: &v1::Trial) -> Result<Self, BoardError> {
        let spec = trial.spec.clone().unwrap_or_default();
        let config =
            grid_from_wire(spec.grid.as_ref()).map_err(|e| BoardError::Invalid(e.to_string()))?;
        let trees = trial
            .layout
            .as_ref()
            .map(|l| {
                l.trees
                    .iter()
                    .map(|&t| u8::try_from(t).unwrap_or(u8::MAX))
                    .collect()
            })
            .unwrap_or_default();
        let layout = Layout::from_flat(&config, trees)
            .map_err(|e| BoardError::Invalid(format!("layout: {e}")))?;
        Ok(Self {
            site: site_of(trial, &config),
            world: GridWorld::new(config, &layout),
        })
    }

    /// The crane's drawing geometry, when the trial has a machine.
    pub fn crane(&self) -> Option<CraneView> {
        self.site.as_ref().map(crane_view)
    }

    /// The grid configuration.
    pub fn config(&self) -> &GridConfig {
        self.world.config()
    }

    /// The frame now, with the crane's pose.
    pub fn frame(&self) -> Frame {
        let mut frame = Frame::of(&self.world);
        frame.pose = self.site.as_ref().map(|site| {
            let q = site.pose(frame.sector, frame.ring);
            [q[0], q[1], q[2]]
        });
        frame
    }

    /// The crane's motion from the cell of `from` to the cell of `to`.
    fn motion(&self, from: &v1::Observation, to: &v1::Observation) -> Vec<[f64; 4]> {
        let Some(site) = &self.site else {
            return Vec::new();
        };
        let c = self.world.config();
        let cell = |o: &v1::Observation| {
            (
                u16::try_from(o.sector).unwrap_or(0).min(c.n_c - 1),
                u16::try_from(o.ring).unwrap_or(0).min(c.n_r - 1),
            )
        };
        motion(site, cell(from), cell(to))
    }

    /// The board at an observation's state.
    pub fn observe(&mut self, o: &v1::ObservationFrame) -> Frame {
        let state = o.state.clone().unwrap_or_default();
        let trees = self.fit(&o.trees);
        self.set(&trees, &state);
        self.frame()
    }

    /// The world after `step`: its `after` state and trees. A step
    /// recorded before `after` was kept shows its own state instead.
    pub fn after(&mut self, step: &v1::Step) -> Frame {
        let state = step
            .after
            .clone()
            .or_else(|| step.state.clone())
            .unwrap_or_default();
        let trees = self.fit(&step.trees);
        self.set(&trees, &state);
        self.frame()
    }

    fn set(&mut self, trees: &[u8], state: &v1::Observation) {
        let c = *self.world.config();
        let sector = u16::try_from(state.sector).unwrap_or(0).min(c.n_c - 1);
        let ring = u16::try_from(state.ring).unwrap_or(0).min(c.n_r - 1);
        let payload = u8::try_from(state.payload).unwrap_or(0).min(c.p_max);
        self.world.set_state(trees, sector, ring, payload);
    }

    /// Tree counts of the wire, or the board's own if they do not fit.
    fn fit(&self, trees: &[u32]) -> Vec<u8> {
        if trees.len() == self.world.config().cells() {
            trees
                .iter()
                .map(|&t| u8::try_from(t).unwrap_or(u8::MAX))
                .collect()
        } else {
            self.world.trees().to_vec()
        }
    }
}

/// The page's index of a wire action (0 left … 3 back), none for "no action".
pub fn index_of(wire: i32) -> Option<u8> {
    human_from_wire(wire).flatten().map(|a| a.index() as u8)
}

/// One step as the page shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepView {
    /// Step number, from 0.
    pub step: u32,
    /// The operator's (or simulated human's) action; none when idle.
    pub human_action: Option<u8>,
    /// The agent's action; none in manual trials (there: the suggestion).
    pub agent_action: Option<u8>,
    /// What the machine did; none when nothing moved (manual idle tick).
    pub executed_action: Option<u8>,
    /// The agent chose what the human proposed.
    pub followed: bool,
    /// The human's action was executed instead of the agent's.
    pub overridden: bool,
    /// Grid reward.
    pub r1: i32,
    /// Agreement reward.
    pub r2: f64,
    /// `c1 R1 + c2 R2`.
    pub reward: f64,
    /// `move`, `cut`, `store`, `goal`, `out_of_bounds`, `collision`,
    /// `trapped` or `idle`.
    pub event: String,
    /// The event is a bad one: the move was blocked, or the machine is trapped.
    pub bad: bool,
    /// The episode ended here (goal or trapped).
    pub terminated: bool,
    /// The episode ran out of steps here.
    pub truncated: bool,
    /// The agent or the encoder could not be reached: the trial's fallback
    /// stood in (see `TrialSpec.fallback`).
    pub degraded: bool,
    /// The latent code the agent saw.
    pub z1: Vec<f32>,
    /// The step as options and their seconds (none in steps recorded
    /// before options existed).
    pub options: Option<OptionsView>,
    /// The crane's motion: `[t, slew, boom, stick]` samples from the state
    /// before to the state after (empty when the head stayed).
    pub motion: Vec<[f64; 4]>,
    /// The world after the step.
    pub frame: Frame,
}

impl StepView {
    /// The view of `step`, drawn on `board`.
    pub fn new(step: &v1::Step, board: &mut Board) -> Self {
        let human = index_of(step.human_action);
        let agent = index_of(step.agent_action);
        let before = step.state.clone().unwrap_or_default();
        let motion = step
            .after
            .as_ref()
            .map(|after| board.motion(&before, after))
            .unwrap_or_default();
        Self {
            step: step.step,
            human_action: human,
            agent_action: agent,
            executed_action: if step.event == v1::Event::Idle as i32 {
                None
            } else {
                index_of(step.executed_action)
            },
            followed: human.is_some() && human == agent,
            overridden: step.overridden,
            r1: step.r1,
            r2: step.r2,
            reward: step.reward,
            event: name_of::<v1::Event>(step.event),
            bad: matches!(
                v1::Event::try_from(step.event),
                Ok(v1::Event::Collision | v1::Event::OutOfBounds | v1::Event::Trapped)
            ),
            terminated: step.terminated,
            truncated: step.truncated,
            degraded: step.degraded,
            z1: step.z1.clone(),
            options: step.options.as_ref().map(OptionsView::new),
            motion,
            frame: board.after(step),
        }
    }
}

/// A trial's mode, from who acts in it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// An operator alone (Stage II recordings).
    Manual,
    /// An operator and the agent.
    Shared,
    /// A simulated human and the agent.
    Simulated,
    /// The agent alone.
    Autonomous,
}

/// The Stage IV metrics of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricsView {
    /// Steps taken.
    pub steps: u32,
    /// Steps with a human action.
    pub ha_interactions: u32,
    /// Steps where the agent chose the human's action.
    pub aa_followed: u32,
    /// `aa_followed / ha_interactions`; none without interactions, or in a
    /// manual trial, where no agent acts (its surrogate's suggestion is only
    /// recorded).
    pub follow_rate: Option<f64>,
    /// The episode's return.
    #[serde(rename = "return")]
    pub ret: f64,
    /// Whether the goal was reached.
    pub success: bool,
    /// Seconds of crane motion and operations.
    pub machine_time_s: f64,
    /// The game's score, `ΣR1` (`return` is `c1 ΣR1 + c2 ΣR2`).
    pub score: i64,
}

/// A trial in the lobby, the research page and the play page.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialView {
    /// Trial id.
    pub id: String,
    /// Who acts.
    pub mode: Mode,
    /// `waiting`, `running` or `ended`.
    pub state: &'static str,
    /// `goal`, `trapped`, `truncated`, `terminated`, or empty while running.
    pub outcome: String,
    /// The operator (client name, or the `operator` label). A study
    /// participant's trial shows the participant's [`alias`], never their
    /// code: the code is their link's only credential.
    pub operator: String,
    /// A client is joined to the human slot now.
    pub joined: bool,
    /// The simulated human, for simulated trials.
    pub human: String,
    /// The agent: a model version, `planner`, or empty.
    pub agent: String,
    /// Steps so far.
    pub steps: u32,
    /// The episode's metrics so far.
    pub metrics: MetricsView,
    /// Milliseconds since the Unix epoch.
    pub created_ms: i64,
    /// The grid: sectors.
    pub n_c: u32,
    /// The grid: rings.
    pub n_r: u32,
    /// The grid: the head's capacity.
    pub p_max: u32,
    /// The grid: step limit.
    pub max_steps: u32,
    /// Ticks the trial may last: the step limit, or a manual trial's longer
    /// limit (an idle operator's ticks count too).
    pub tick_limit: u32,
    /// The human timeout (0: the trial waits for the operator).
    pub human_timeout_ms: u64,
    /// Real-time trials: wall seconds per machine second after each step
    /// (0: not paced by machine time).
    pub time_scale: f64,
    /// The autonomy settings.
    pub assist: AssistView,
    /// Whether the steps are recorded.
    pub record: bool,
    /// Why it ended early, if a peer failed.
    pub error: String,
    /// The layout's seed (0 for a layout given in full).
    pub seed: u64,
    /// Real-time trials: the milliseconds per step; 0 for lockstep.
    pub tick_ms: u64,
    /// The study a participant's trial belongs to, else empty.
    pub study: String,
    /// The study's block (`practice`, or a block's name), else empty.
    pub block: String,
}

/// What the pages call the participant with code `code`: `p-` and six hex
/// digits of the code's SHA-256. The same participant always gets the same
/// alias (the research page lists it beside the code), and an alias names
/// about 50 million codes, so it gives no way to a participant's link.
pub fn alias(code: &str) -> String {
    use sha2::{Digest, Sha256};
    let digest = Sha256::digest(format!("tandem participant:{code}").as_bytes());
    format!("p-{:02x}{:02x}{:02x}", digest[0], digest[1], digest[2])
}

/// The autonomy settings, as the page shows them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AssistView {
    /// Weight of the grid reward.
    pub c1: f64,
    /// Weight of the agreement reward.
    pub c2: f64,
    /// Whether a human action may override the agent's.
    pub override_enabled: bool,
    /// The override probability.
    pub override_probability: f64,
    /// Whether the operator may change them.
    pub adjustable: bool,
}

impl AssistView {
    /// The settings `a`, `adjustable` when the operator may change them.
    pub fn new(a: &v1::AssistSettings, adjustable: bool) -> Self {
        Self {
            c1: a.c1,
            c2: a.c2,
            override_enabled: a.override_enabled,
            override_probability: a.override_probability,
            adjustable,
        }
    }
}

mod trial;

#[cfg(test)]
mod tests;
