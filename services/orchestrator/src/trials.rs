//! The trials an orchestrator runs: starting one (validating its spec
//! against the peers), finding, listing, and ending them all at shutdown.

mod error;

use std::collections::{HashMap, VecDeque};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tandem_datastore::{Datastore, Recorder, TrialRow};
use tandem_env::human::{Human, Replay};
use tandem_env::{
    DEFAULT_STATE_LIMIT, GridWorld, GuardRule, Layout, LoopGuard, Solution, human_action_from_index,
};
use tandem_proto::names::name;
use tandem_proto::v1;
use tokio::sync::mpsc;
use tokio_util::task::TaskTracker;
use tracing::Instrument;

use crate::config::{AgentConfig, Fallback, HumanConfig, SpecError, TrialConfig};
use crate::peers::Peers;
pub use error::StartError;

use crate::trial::{
    AgentSource, ClientEvent, Decider, HumanSource, Runner, StandIn, Stop, TrialHandle,
};

/// Ended trials kept in memory; older ones are served from the datastore
/// (or are gone, if they did not record). A recorded trial's steps leave
/// memory once the datastore has committed them.
pub const KEEP_ENDED: usize = 256;

/// Steps that ended trials which did not record may hold in memory
/// (a step is about 1 KB there).
pub const KEEP_ENDED_STEPS: usize = 100_000;

/// Client events queued per trial.
const CLIENT_QUEUE: usize = 64;

/// Every trial of one orchestrator.
#[derive(Debug)]
pub struct Trials {
    live: RwLock<HashMap<String, Arc<TrialHandle>>>,
    ended: Mutex<VecDeque<String>>,
    peers: Peers,
    recorder: Option<Recorder>,
    datastore: Option<Datastore>,
    tasks: TaskTracker,
    sessions: AtomicU64,
    closing: AtomicBool,
    /// What each trial id begins with (`NAME.`): this orchestrator's name
    /// among others on one datastore, or nothing.
    prefix: String,
}

impl Trials {
    /// Trials that ask `peers` and record through `recorder` into `datastore`.
    pub fn new(peers: Peers, datastore: Option<Datastore>, recorder: Option<Recorder>) -> Self {
        Self {
            live: RwLock::new(HashMap::new()),
            ended: Mutex::new(VecDeque::new()),
            peers,
            recorder,
            datastore,
            tasks: TaskTracker::new(),
            sessions: AtomicU64::new(0),
            closing: AtomicBool::new(false),
            prefix: String::new(),
        }
    }

    /// The same, its trial ids beginning with orchestrator `name` (see
    /// [`crate::Replicas`]).
    #[must_use]
    pub fn named(mut self, name: &str) -> Self {
        self.prefix = format!("{name}.");
        self
    }

    /// The datastore, if there is one.
    pub fn datastore(&self) -> Option<&Datastore> {
        self.datastore.as_ref()
    }

    /// A fresh client session number.
    pub fn session(&self) -> u64 {
        self.sessions.fetch_add(1, Ordering::Relaxed) + 1
    }

    /// Starts a trial.
    ///
    /// # Errors
    /// A [`StartError`]: a spec that makes no sense, a model version or
    /// replay trial that does not exist, a peer or the datastore that is
    /// needed and missing, or shutdown.
    pub async fn start(
        self: &Arc<Self>,
        spec: &v1::TrialSpec,
    ) -> Result<Arc<TrialHandle>, StartError> {
        if self.closing.load(Ordering::Acquire) {
            return Err(StartError::ShuttingDown);
        }
        // A start in flight counts as a task: shutdown waits for it, and a
        // trial it registers after shutdown began is ended at once (below).
        let _starting = self.tasks.token();
        let config = TrialConfig::from_proto(spec, rand::random())?;
        let recorder = match &self.recorder {
            Some(r) if config.record => Some(r),
            _ if config.record => {
                return Err(StartError::NoDatastore(
                    "the trial asks to be recorded, and this orchestrator has no datastore",
                ));
            }
            _ => None,
        };
        let layout = match &config.layout {
            Some(trees) => Layout::from_flat(&config.grid, trees.clone())
                .map_err(|e| SpecError::Layout(e.to_string()))?,
            None => Layout::sample(&config.grid, &mut ChaCha8Rng::seed_from_u64(config.seed)),
        };
        let world = GridWorld::new(config.grid, &layout);
        let decider = self.decider(&config, &world).await?;
        let (human, client_events) = self.human(&config).await?;
        let site = config
            .site()
            .map_err(|e| SpecError::Machine(e.to_string()))?;
        let id = format!("{}{}", self.prefix, uuid::Uuid::now_v7());
        let handle = Arc::new(TrialHandle::new(
            id.clone(),
            config.clone(),
            layout.trees().to_vec(),
            decider.version(),
            client_events,
            recorder.map(|r| r.track(&id)),
        ));
        if let Some(recorder) = recorder {
            // Committed (through the writer, with whatever else is queued)
            // before StartTrial answers; its steps follow the same way.
            if let Err(e) = recorder.insert_trial(trial_row(&handle)).await {
                recorder.untrack(&id);
                return Err(e.into());
            }
        }
        let runner = Runner::new(
            Arc::clone(&handle),
            world,
            site,
            recorder.cloned(),
            human,
            decider,
        );
        self.spawn(runner, &handle);
        Ok(handle)
    }

    /// The trial's agent: its source (a model checked against the peers,
    /// the planner, or none) and its stand-in.
    async fn decider(
        &self,
        config: &TrialConfig,
        world: &GridWorld,
    ) -> Result<Decider, StartError> {
        let (agent, rule) = match &config.agent {
            AgentConfig::None => (AgentSource::None, GuardRule::Greedy),
            AgentConfig::Planner => (AgentSource::Planner(solve(world).await?), GuardRule::Greedy),
            AgentConfig::Model { version, rule } => {
                let model = self.peers.resolve(version, &config.grid).await?;
                if model.shared && !self.peers.has_surrogate(world) {
                    return Err(StartError::NoSurrogate(
                        "a shared policy needs the surrogate optimum (a Stage I policy for this grid), and none is loaded",
                    ));
                }
                (AgentSource::Model(model), *rule)
            }
        };
        if config.record_suggestion
            && matches!(agent, AgentSource::None)
            && !self.peers.has_surrogate(world)
        {
            return Err(StartError::NoSurrogate(
                "the trial records the surrogate's suggestion, and no Stage I policy for this grid is loaded yet",
            ));
        }
        let stand_in = match config.fallback {
            Fallback::Human => StandIn::Human,
            Fallback::Hold => StandIn::Hold,
            // Only a trial with an agent to stand in for pays for the plan.
            Fallback::Planner if matches!(agent, AgentSource::Model(_)) => {
                StandIn::Planner(solve(world).await?)
            }
            Fallback::Planner => StandIn::Human,
        };
        let guard = LoopGuard::new(rule, config.grid);
        Ok(Decider::new(agent, stand_in, guard, self.peers.clone()))
    }

    /// The trial's human, and the sender of a client trial's events.
    async fn human(
        &self,
        config: &TrialConfig,
    ) -> Result<(HumanSource, Option<mpsc::Sender<ClientEvent>>), StartError> {
        Ok(match &config.human {
            HumanConfig::None => (HumanSource::None, None),
            HumanConfig::Preset(p) => (HumanSource::Simulated(p.build()), None),
            HumanConfig::Replay { trial_ids } => {
                (HumanSource::Simulated(self.replay(trial_ids).await?), None)
            }
            HumanConfig::Client { .. } => {
                let (tx, rx) = mpsc::channel(CLIENT_QUEUE);
                (HumanSource::Client(rx), Some(tx))
            }
        })
    }

    /// Registers a started trial and runs it as a task of its own.
    fn spawn(self: &Arc<Self>, runner: Runner, handle: &Arc<TrialHandle>) {
        let id = handle.id.clone();
        self.live
            .write()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id.clone(), Arc::clone(handle));
        let kind = name(handle.config.kind());
        metrics::counter!("tandem_trials_started_total", "kind" => kind.clone()).increment(1);
        metrics::gauge!("tandem_trials_running").increment(1.0);
        let span = tracing::info_span!("trial", id = %id, kind = %kind);
        let trials = Arc::clone(self);
        self.tasks.spawn(
            async move {
                tracing::info!("trial started");
                runner.run().await;
                metrics::gauge!("tandem_trials_running").decrement(1.0);
                trials.retire(id);
            }
            .instrument(span),
        );
        if self.closing.load(Ordering::Acquire) {
            handle.terminate();
        }
    }

    /// A replay human from recorded trials.
    async fn replay(&self, trial_ids: &[String]) -> Result<Box<dyn Human>, StartError> {
        let store = self.datastore.as_ref().ok_or(StartError::NoDatastore(
            "a replay human needs the datastore, and there is none",
        ))?;
        let mut table = Replay::default();
        for id in trial_ids {
            store.trial(id).await?;
            for step in store.steps(id, 0).await? {
                let action = human_action_from_index(i64::from(step.human_action)).unwrap_or(None);
                table.record(step.state, action);
            }
        }
        Ok(Box::new(table))
    }

    /// Keeps an ended trial among the [`KEEP_ENDED`] latest, while the
    /// steps they hold (trials that did not record) stay within
    /// [`KEEP_ENDED_STEPS`]; older ones leave memory.
    fn retire(&self, id: String) {
        let mut ended = self.ended.lock().unwrap_or_else(|e| e.into_inner());
        ended.push_back(id);
        let mut live = self.live.write().unwrap_or_else(|e| e.into_inner());
        let mut held: usize = ended
            .iter()
            .filter_map(|id| live.get(id))
            .map(|h| h.steps_in_memory())
            .sum();
        while ended.len() > KEEP_ENDED || (held > KEEP_ENDED_STEPS && ended.len() > 1) {
            if let Some(old) = ended.pop_front().and_then(|old| live.remove(&old)) {
                held = held.saturating_sub(old.steps_in_memory());
            }
        }
    }

    /// Steps that trials in memory hold, ended or not.
    pub fn steps_in_memory(&self) -> usize {
        let live = self.live.read().unwrap_or_else(|e| e.into_inner());
        live.values().map(|h| h.steps_in_memory()).sum()
    }

    /// A trial still in memory.
    pub fn get(&self, id: &str) -> Option<Arc<TrialHandle>> {
        self.live
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .get(id)
            .cloned()
    }

    /// Trials in memory, newest first.
    pub fn list(&self) -> Vec<Arc<TrialHandle>> {
        let mut all: Vec<Arc<TrialHandle>> = self
            .live
            .read()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .cloned()
            .collect();
        all.sort_by(|a, b| b.created_us.cmp(&a.created_us).then(b.id.cmp(&a.id)));
        all
    }

    /// Ends every running trial (outcome TERMINATED) and waits for them to
    /// finish and hand their records to the writer; refuses new trials, and
    /// waits for the starts in flight (a trial one of them registers now is
    /// terminated as it starts).
    pub async fn shutdown(&self) {
        self.stop_all(Stop::Terminate).await;
    }

    /// Ends every running trial because this orchestrator lost its
    /// datastore lease ([`Stop::LeaseLost`]: outcome INTERRUPTED, as the
    /// orchestrator that took them over recorded, and their clients told
    /// ABORTED); refuses new trials, and waits for them to finish.
    pub async fn lose_lease(&self) {
        self.stop_all(Stop::LeaseLost).await;
    }

    async fn stop_all(&self, why: Stop) {
        self.closing.store(true, Ordering::Release);
        for trial in self.list() {
            trial.stop(why);
        }
        self.tasks.close();
        self.tasks.wait().await;
    }
}

/// The exact plan of `world`'s episode, solved off the async threads.
///
/// # Errors
/// INVALID_ARGUMENT for a layout too large to solve.
async fn solve(world: &GridWorld) -> Result<Box<Solution>, StartError> {
    let w = world.clone();
    let solution = tokio::task::spawn_blocking(move || Solution::solve(&w, DEFAULT_STATE_LIMIT))
        .await
        .map_err(|e| StartError::Planner(e.to_string()))?
        .map_err(|e| StartError::Unsolvable(e.to_string()))?;
    Ok(Box::new(solution))
}

/// The datastore's row of a new trial.
fn trial_row(h: &TrialHandle) -> TrialRow {
    TrialRow {
        id: h.id.clone(),
        kind: h.config.kind(),
        human: h.config.human.label(),
        agent_version: h.agent_version.clone(),
        spec_json: serde_json::to_string(&h.config)
            .unwrap_or_else(|e| unreachable!("a trial config serialises: {e}")),
        layout: h.layout.clone(),
        started_us: h.created_us,
        ended_us: None,
        outcome: None,
        metrics: None,
        error: None,
    }
}
