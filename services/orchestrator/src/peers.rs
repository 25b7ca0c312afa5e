//! The orchestrator's peers: the agent and encoder services (each one shared
//! long-lived stream, see [`crate::mux`]) and the surrogate optimum (the
//! Stage I policy, evaluated in process: it labels the human's error in the
//! encoder's history and is the suggestion recorded in manual trials).

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tandem_env::{Action, GridConfig, GridWorld, HUMAN_ONEHOT_LEN, Z1_LEN, write_features};
use tandem_models::fused::Tape;
use tandem_models::{MAX_HISTORY, PAPER_HISTORY, Policy};
use tandem_proto::v1::agent_client::AgentClient;
use tandem_proto::v1::encoder_client::EncoderClient;
use tandem_proto::v1::{
    DecideRequest, DecideResponse, EncodeRequest, EncodeResponse, HistoryStep, InfoRequest,
    ModelInfo, PrepareRequest,
};
use tandem_registry::ModelSlot;
use tandem_serving::answer_status;
use tandem_serving::auth::AuthChannel;
use tandem_wire::grid_to_wire;
use tonic::Code;

use crate::mux::Mux;

mod error;

pub use error::PeerError;

/// The longest a peer may take to answer one call when a trial starts (a
/// step's calls have [`PEER_STEP_BUDGET`]). A stopped peer (SIGSTOP,
/// a hung host) then fails the call with DEADLINE_EXCEEDED instead of
/// holding `StartTrial` or the trial for ever.
pub const PEER_DEADLINE: Duration = Duration::from_secs(5);

/// `call` within [`PEER_DEADLINE`].
async fn within<T>(
    peer: &'static str,
    call: impl Future<Output = Result<T, tonic::Status>>,
) -> Result<T, PeerError> {
    let answer = tokio::time::timeout(PEER_DEADLINE, call)
        .await
        .map_err(|_| PeerError::Timeout {
            peer,
            within: PEER_DEADLINE,
        })?;
    Ok(answer?)
}

/// The longest one step may spend on a peer, tries on fresh connections
/// included, before the trial goes on degraded (`TrialSpec.fallback`): a
/// peer that is down costs each step this long until it is back.
pub const PEER_STEP_BUDGET: Duration = Duration::from_secs(1);

/// The first pause between two tries of a step's call; it doubles up to
/// [`MAX_RETRY_PAUSE`].
const FIRST_RETRY_PAUSE: Duration = Duration::from_millis(10);

/// The longest pause between two tries.
const MAX_RETRY_PAUSE: Duration = Duration::from_millis(200);

/// Records one call to a peer in `tandem_step_hop_seconds` (and a failed
/// one in `tandem_peer_failures_total`).
fn hop(peer: &'static str, started: Instant, ok: bool) {
    metrics::histogram!("tandem_step_hop_seconds", "hop" => peer)
        .record(started.elapsed().as_secs_f64());
    if !ok {
        metrics::counter!("tandem_peer_failures_total", "peer" => peer).increment(1);
    }
}

/// `call` tried until it answers or [`PEER_STEP_BUDGET`] is spent: each try
/// after a failure goes over a fresh stream (see [`Mux`]), after a pause.
///
/// # Errors
/// The last failure, once the budget is spent; at once, a failure that is
/// not [`PeerError::unreachable`].
async fn retried<T, F: Future<Output = Result<T, PeerError>>>(
    peer: &'static str,
    mut call: impl FnMut() -> F,
) -> Result<T, PeerError> {
    let deadline = Instant::now() + PEER_STEP_BUDGET;
    let mut pause = FIRST_RETRY_PAUSE;
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let failure = match tokio::time::timeout(left, call()).await {
            Ok(Err(e)) if e.unreachable() => e,
            Ok(answer) => return answer,
            Err(_) => PeerError::Timeout {
                peer,
                within: PEER_STEP_BUDGET,
            },
        };
        if Instant::now() + pause >= deadline {
            return Err(failure);
        }
        tokio::time::sleep(pause).await;
        pause = (pause * 2).min(MAX_RETRY_PAUSE);
    }
}

/// The agent service: a client for setup calls and the shared stream.
#[derive(Debug, Clone)]
pub struct AgentPeer {
    client: AgentClient<AuthChannel>,
    stream: Mux<DecideRequest, DecideResponse>,
}

impl AgentPeer {
    /// Talks to the agent over `channel`.
    pub fn new(channel: AuthChannel) -> Self {
        let client = AgentClient::new(channel);
        let opener = client.clone();
        let stream = Mux::new(
            "agent",
            Box::new(move |requests| {
                let mut client = opener.clone();
                Box::pin(async move { Ok(client.decide_stream(requests).await?.into_inner()) })
            }),
        );
        Self { client, stream }
    }
}

/// The encoder service, like [`AgentPeer`].
#[derive(Debug, Clone)]
pub struct EncoderPeer {
    client: EncoderClient<AuthChannel>,
    stream: Mux<EncodeRequest, EncodeResponse>,
}

impl EncoderPeer {
    /// Talks to the encoder over `channel`.
    pub fn new(channel: AuthChannel) -> Self {
        let client = EncoderClient::new(channel);
        let opener = client.clone();
        let stream = Mux::new(
            "encoder",
            Box::new(move |requests| {
                let mut client = opener.clone();
                Box::pin(async move { Ok(client.encode_stream(requests).await?.into_inner()) })
            }),
        );
        Self { client, stream }
    }
}

/// The policy a trial's agent runs, resolved at its start.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ResolvedModel {
    /// `name:version` served when the trial started.
    pub version: String,
    /// What each request names: empty to follow the agent's current
    /// version, else the pinned version.
    pub pin: String,
    /// Whether the policy reads `z1` and `a_H` (a shared policy) or only
    /// the grid (a Stage I policy).
    pub shared: bool,
    /// The steps of history each encoding carries: the encoder's `n_h` when
    /// the trial started (0 for a Stage I policy).
    pub history: usize,
}

/// Everything a trial asks outside itself.
#[derive(Debug, Clone)]
pub struct Peers {
    /// The agent service, if configured.
    pub agent: Option<AgentPeer>,
    /// The encoder service, if configured.
    pub encoder: Option<EncoderPeer>,
    /// The surrogate optimum.
    pub surrogate: Arc<ModelSlot<Policy>>,
}

fn check_grid(info: &ModelInfo, grid: &GridConfig, what: &str) -> Result<(), PeerError> {
    if info.grid.as_ref() != Some(&grid_to_wire(grid)) {
        return Err(PeerError::Misfit(format!(
            "the {what} {} was trained on grid {:?}, the trial's is {grid:?}",
            info.version, info.grid
        )));
    }
    Ok(())
}

impl Peers {
    /// Resolves a trial's model version with the agent (NOT_FOUND if the
    /// registry lacks it) and checks it fits the trial's grid and, for a
    /// shared policy, that the encoder serves a cVAE for it.
    ///
    /// # Errors
    /// [`PeerError::Absent`] without an agent (or encoder); the agent's
    /// NOT_FOUND; [`PeerError::Misfit`] for a model of another grid.
    pub async fn resolve(
        &self,
        version: &str,
        grid: &GridConfig,
    ) -> Result<ResolvedModel, PeerError> {
        let agent = self
            .agent
            .as_ref()
            .ok_or(PeerError::Absent("this orchestrator has no agent service"))?;
        let mut client = agent.client.clone();
        let (info, pin) = if version == tandem_wire::trial::LATEST {
            let info = within("agent", client.info(InfoRequest {}))
                .await?
                .into_inner();
            (info, String::new())
        } else {
            let info = within(
                "agent",
                client.prepare(PrepareRequest {
                    model_version: version.to_owned(),
                }),
            )
            .await?
            .into_inner();
            let pin = info.version.clone();
            (info, pin)
        };
        check_grid(&info, grid, "model")?;
        let plain = grid.feature_len();
        let shared = match info.input_len as usize {
            n if n == plain => false,
            n if n == plain + Z1_LEN + HUMAN_ONEHOT_LEN => true,
            n => {
                return Err(PeerError::Misfit(format!(
                    "the model {} reads {n} inputs: neither a Stage I nor a shared policy for this grid",
                    info.version
                )));
            }
        };
        let mut history = 0;
        if shared {
            let encoder = self.encoder.as_ref().ok_or(PeerError::Absent(
                "a shared policy needs z1, and there is no encoder service",
            ))?;
            let mut client = encoder.client.clone();
            let cvae = within("encoder", client.info(InfoRequest {}))
                .await?
                .into_inner();
            check_grid(&cvae, grid, "cVAE")?;
            // An encoder from before the field existed reads the paper's 2.
            history = match cvae.history_len as usize {
                0 => PAPER_HISTORY,
                n => n.min(MAX_HISTORY),
            };
        }
        Ok(ResolvedModel {
            version: info.version,
            pin,
            shared,
            history,
        })
    }

    /// `z1` for a window of history, tried for up to [`PEER_STEP_BUDGET`].
    ///
    /// # Errors
    /// [`PeerError::Absent`] without an encoder, an
    /// [unreachable](PeerError::unreachable) one, or the encoder's error.
    pub async fn encode(&self, history: Vec<HistoryStep>) -> Result<[f32; Z1_LEN], PeerError> {
        let encoder = self
            .encoder
            .as_ref()
            .ok_or(PeerError::Absent("no encoder service"))?;
        let request = &EncodeRequest { id: 0, history };
        let started = Instant::now();
        let answer = retried("encoder", || async move {
            let answer = encoder.stream.call(request.clone()).await?;
            match answer.error.as_str() {
                "" => Ok(answer),
                error => Err(answer_status(answer.code, &format!("encoder: {error}")).into()),
            }
        })
        .await;
        hop("encoder", started, answer.is_ok());
        let answer = answer?;
        answer.z1.as_slice().try_into().map_err(|_| {
            PeerError::Malformed(format!("encoder: z1 has {} values", answer.z1.len()))
        })
    }

    /// The agent's log-probabilities of the four actions for `features`,
    /// tried for up to [`PEER_STEP_BUDGET`]; the trial's
    /// [`LoopGuard`](tandem_env::LoopGuard) chooses from them.
    ///
    /// # Errors
    /// [`PeerError::Absent`] without an agent, an
    /// [unreachable](PeerError::unreachable) one, or the agent's error.
    pub async fn decide(&self, features: Vec<f32>, pin: &str) -> Result<[f32; 4], PeerError> {
        let agent = self
            .agent
            .as_ref()
            .ok_or(PeerError::Absent("no agent service"))?;
        let request = DecideRequest {
            id: 0,
            features,
            model_version: pin.to_owned(),
        };
        let request = &request;
        let started = Instant::now();
        let answer = retried("agent", || async move {
            let answer = agent.stream.call(request.clone()).await?;
            let status = match answer.error.as_str() {
                "" => return Ok(answer),
                error => answer_status(answer.code, &format!("agent: {error}")),
            };
            if status.code() == Code::FailedPrecondition && !pin.is_empty() {
                // A restarted agent no longer holds the trial's pinned
                // version: pin it again, and ask again.
                within(
                    "agent",
                    agent.client.clone().prepare(PrepareRequest {
                        model_version: pin.to_owned(),
                    }),
                )
                .await?;
                return Err(PeerError::Repinned(pin.to_owned()));
            }
            Err(status.into())
        })
        .await;
        hop("agent", started, answer.is_ok());
        let answer = answer?;
        if let Ok(log_probs) = <[f32; 4]>::try_from(answer.log_probs.as_slice()) {
            return Ok(log_probs);
        }
        // An agent that sends no log-probabilities: only its action is
        // preferred.
        let index = tandem_proto::action_index(answer.action());
        let action = Action::from_index(i64::from(index))
            .map_err(|_| PeerError::Malformed("agent: the answer has no action".into()))?;
        let mut preference = [f32::NEG_INFINITY; 4];
        preference[action.index()] = 0.0;
        Ok(preference)
    }

    /// Whether a surrogate (a Stage I policy) for `world`'s grid is loaded.
    pub fn has_surrogate(&self, world: &GridWorld) -> bool {
        self.surrogate(world, &mut Tape::default()).is_some()
    }

    /// The surrogate optimum's action in `world`, if a Stage I policy for
    /// its grid is loaded.
    pub fn surrogate(&self, world: &GridWorld, tape: &mut Tape) -> Option<Action> {
        let model = self.surrogate.get().ok()?;
        let mut features = vec![0.0; world.config().feature_len()];
        if model.model.input_len() != features.len() {
            return None;
        }
        write_features(world, &mut features);
        let (index, _) = model.model.decide(&features, 1, tape)[0];
        Action::from_index(index as i64).ok()
    }
}
