//! One gateway's state: its peers (the orchestrator, and the trainer with
//! its registry when there is one), which operator session holds which
//! trial, the web UI's logins and the participant code throttle. Every
//! handler gets it as axum state; it is cheap to clone.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::http::StatusCode;
use tandem_proto::v1;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::studies_client::StudiesClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_serving::auth::{AuthChannel, Guard};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, oneshot};
use tokio_util::sync::CancellationToken;

use crate::claims::Claims;
use crate::error::ApiError;
use crate::guard::Access;
use crate::logins::Logins;
use crate::throttle::CodeGuesses;
use crate::view::TrialView;

/// WebSocket sessions one gateway holds open at most, by default (each
/// holds a gRPC stream and about 130 KB).
pub const MAX_SESSIONS: usize = 1024;

/// How long a trial waits, by default, for its operator's page to come back
/// before the gateway stops it.
pub const ABANDON_AFTER: Duration = Duration::from_secs(600);

/// What a gateway accepts: the hosts and origins of [`guard`], and how many
/// WebSocket sessions at once.
#[derive(Debug, Clone)]
pub struct GatewayOptions {
    /// Host names and origins beyond the defaults.
    pub access: Access,
    /// Open WebSocket sessions at most; one more is refused with 503.
    pub max_sessions: usize,
    /// The token file's callers, when the web UI has logins ([`login`]).
    pub logins: Option<Guard>,
    /// Whether the web UI is served over HTTPS (its cookie is `Secure`).
    pub https: bool,
    /// A trial whose operator's page closed and did not come back within
    /// this long is stopped (terminated): a lockstep trial without a human
    /// timeout would otherwise wait for ever. `None`: trials wait.
    pub abandon_after: Option<Duration>,
    /// The proxies in front of the gateway whose `X-Forwarded-For` names
    /// the client ([`throttle`]).
    pub trusted_proxies: Vec<IpAddr>,
}

impl Default for GatewayOptions {
    fn default() -> Self {
        Self {
            access: Access::default(),
            max_sessions: MAX_SESSIONS,
            logins: None,
            https: false,
            abandon_after: Some(ABANDON_AFTER),
            trusted_proxies: Vec::new(),
        }
    }
}

/// One gateway: its peers and its operators' claims. Cheap to clone.
#[derive(Clone)]
pub struct Gateway {
    inner: Arc<Inner>,
}

struct Inner {
    orchestrator: OrchestratorClient<AuthChannel>,
    /// The orchestrator's studies.
    studies: StudiesClient<AuthChannel>,
    trainer: Option<TrainerClient<AuthChannel>>,
    /// The registry, served beside the trainer.
    registry: Option<ModelRegistryClient<AuthChannel>>,
    claims: Claims,
    /// Per trial, the operator session that holds it now (its number, and
    /// how to end it), so a page that comes back (a reload, a dropped
    /// network the gateway has not noticed yet) takes the human slot over,
    /// and a trial whose last page left is stopped after `abandon_after`.
    operators: Mutex<HashMap<String, (u64, oneshot::Sender<()>)>>,
    /// The number of the next operator session.
    sessions_started: AtomicU64,
    abandon_after: Option<Duration>,
    stop: CancellationToken,
    access: Arc<Access>,
    /// One permit per open WebSocket session.
    sessions: Arc<Semaphore>,
    max_sessions: usize,
    logins: Option<Arc<Logins>>,
    https: bool,
    /// Failed participant code lookups per client address.
    guesses: Arc<CodeGuesses>,
}

impl Gateway {
    /// A gateway in front of the orchestrator at `orchestrator`, and the
    /// trainer (for the research page's jobs) when there is one.
    pub fn new(orchestrator: AuthChannel, trainer: Option<AuthChannel>) -> Self {
        Self::with_options(orchestrator, trainer, GatewayOptions::default())
    }

    /// A gateway with `options`.
    pub fn with_options(
        orchestrator: AuthChannel,
        trainer: Option<AuthChannel>,
        options: GatewayOptions,
    ) -> Self {
        Self {
            inner: Arc::new(Inner {
                studies: StudiesClient::new(orchestrator.clone()),
                orchestrator: OrchestratorClient::new(orchestrator),
                registry: trainer.clone().map(ModelRegistryClient::new),
                trainer: trainer.map(TrainerClient::new),
                claims: Claims::default(),
                operators: Mutex::new(HashMap::new()),
                sessions_started: AtomicU64::new(0),
                abandon_after: options.abandon_after,
                stop: CancellationToken::new(),
                access: Arc::new(options.access),
                sessions: Arc::new(Semaphore::new(options.max_sessions)),
                max_sessions: options.max_sessions,
                logins: options.logins.map(Logins::new),
                https: options.https,
                guesses: Arc::new(CodeGuesses::new(options.trusted_proxies)),
            }),
        }
    }

    /// A permit for one more WebSocket session, or the most this gateway
    /// holds open when every permit is taken.
    pub(crate) fn session_permit(&self) -> Result<OwnedSemaphorePermit, usize> {
        Arc::clone(&self.inner.sessions)
            .try_acquire_owned()
            .map_err(|_| self.inner.max_sessions)
    }

    /// The hosts and origins the guard lets in.
    pub(crate) fn access(&self) -> &Arc<Access> {
        &self.inner.access
    }

    /// Failed participant code lookups per client address.
    pub(crate) fn guesses(&self) -> &Arc<CodeGuesses> {
        &self.inner.guesses
    }

    /// The orchestrator (its trials, over gRPC).
    pub(crate) fn orchestrator(&self) -> OrchestratorClient<AuthChannel> {
        self.inner.orchestrator.clone()
    }

    /// The orchestrator's studies.
    pub(crate) fn studies(&self) -> StudiesClient<AuthChannel> {
        self.inner.studies.clone()
    }

    /// The trainer, or 503 for a gateway started without one.
    pub(crate) fn trainer(&self) -> Result<TrainerClient<AuthChannel>, ApiError> {
        self.inner
            .trainer
            .clone()
            .ok_or_else(|| unavailable("trainer"))
    }

    /// The model registry (the trainer's), or 503 as [`Gateway::trainer`].
    pub(crate) fn registry(&self) -> Result<ModelRegistryClient<AuthChannel>, ApiError> {
        self.inner
            .registry
            .clone()
            .ok_or_else(|| unavailable("registry"))
    }

    /// The web UI's logins, when it has a token file.
    pub(crate) fn logins(&self) -> Option<&Logins> {
        self.inner.logins.as_deref()
    }

    /// Whether the UI is served over HTTPS (its cookie is `Secure`).
    pub(crate) fn secure(&self) -> bool {
        self.inner.https
    }

    /// Which operator may act in which trial.
    pub(crate) fn claims(&self) -> &Claims {
        &self.inner.claims
    }

    /// A trial as the pages see it. Its operator is the joined client, else
    /// the `operator` label, else the operator who claimed it here: a
    /// researcher's trial stays its claimer's while their page is away.
    pub(crate) fn view(&self, trial: &v1::Trial) -> TrialView {
        let mut v = TrialView::new(trial);
        if v.operator.is_empty()
            && let Some(operator) = self.claims().operator_of(&trial.id)
        {
            v.operator = operator;
        }
        v
    }

    /// Ends the session holding `trial`'s human slot, if any, and registers
    /// a new one: its number, and a receiver that fires when a later
    /// session takes over.
    pub(crate) fn take_over(&self, trial: &str) -> (u64, oneshot::Receiver<()>) {
        let (tx, rx) = oneshot::channel();
        let session = self.inner.sessions_started.fetch_add(1, Ordering::Relaxed);
        let old = self
            .inner
            .operators
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(trial.to_owned(), (session, tx));
        if let Some((_, old)) = old {
            let _ = old.send(());
        }
        (session, rx)
    }

    /// Operator session `session` of `trial` ended with its page gone:
    /// unless another session joins the trial within the abandon time, the
    /// trial is stopped.
    pub(crate) fn abandoned(&self, trial: &str, session: u64) {
        let Some(after) = self.inner.abandon_after else {
            return;
        };
        let (gw, trial) = (self.clone(), trial.to_owned());
        tokio::spawn(async move {
            tokio::time::sleep(after).await;
            let last = {
                let mut operators = gw.inner.operators.lock().unwrap_or_else(|e| e.into_inner());
                let last = operators.get(&trial).is_some_and(|(s, _)| *s == session);
                if last {
                    operators.remove(&trial);
                }
                last
            };
            if !last {
                return;
            }
            let stop = v1::TerminateTrialRequest { id: trial.clone() };
            match gw.orchestrator().terminate_trial(stop).await {
                Ok(_) => {
                    gw.claims().forget(&trial);
                    tracing::info!(trial = %trial, after_s = after.as_secs_f64(), "stopped a trial its operator's page left");
                }
                // Ended meanwhile, or the orchestrator cannot be reached.
                Err(e) => {
                    tracing::debug!(trial = %trial, error = %e, "could not stop an abandoned trial")
                }
            }
        });
    }

    /// Forgets the session of an ended trial.
    pub(crate) fn forget_operator(&self, trial: &str) {
        self.inner
            .operators
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(trial);
    }

    /// Cancelled when the gateway shuts down.
    pub(crate) fn stopping(&self) -> CancellationToken {
        self.inner.stop.clone()
    }
}

/// What the research page's jobs and models answer where this gateway was
/// started with no trainer to ask.
fn unavailable(what: &str) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        format!("this gateway has no {what} to ask (start it with a trainer)"),
    )
}
