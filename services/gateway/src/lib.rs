//! The human-actor gateway (DESIGN §6): the operator web UI and the bridge
//! between browsers and the orchestrator.
//!
//! - `GET /` serves the page (`web/`, embedded at build time, so `tandem up`
//!   needs no files at run time).
//! - `/api/v1/…` is a small JSON API for the lobby and the research page:
//!   list, start, claim and stop trials; list, start and follow training
//!   jobs (server-sent events from the trainer's `WatchJob`); list the
//!   registry's models, live and candidates, with their jobs' gates; log in
//!   and out ([`login`]: with a token file, operators reach only their own
//!   trials).
//! - `/api/v1/ws` is the WebSocket of a play or watch session
//!   ([`protocol`], documented in `web/PROTOCOL.md`): an operator's session
//!   is one `JoinTrial` stream to the orchestrator, a watcher's one
//!   `WatchTrial` stream.
//!
//! The gateway holds no trial state beyond which operator may act in which
//! trial ([`claims`]); the orchestrator keeps the human slot and its timeout,
//! so a page that reloads within the human timeout rejoins the same step.

pub mod api;
mod assets;
pub mod claims;
pub mod crane;
mod error;
pub mod guard;
mod https;
pub mod jobs;
pub mod login;
pub mod models;
pub mod protocol;
mod session;
pub mod study;
pub mod throttle;
pub mod view;

use std::collections::HashMap;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use axum::http::StatusCode;
use axum::middleware;
use axum::routing::{get, post};
use axum::serve::ListenerExt;
use tandem_proto::v1;
use tandem_proto::v1::model_registry_client::ModelRegistryClient;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tandem_proto::v1::studies_client::StudiesClient;
use tandem_proto::v1::trainer_client::TrainerClient;
use tandem_serving::auth::{AuthChannel, Guard};
use tandem_serving::tls::ServerTls;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, oneshot, watch};

use crate::api::ApiError;
use crate::claims::Claims;
use crate::guard::Access;
use crate::login::Logins;
use crate::throttle::CodeGuesses;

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
    stop: watch::Sender<bool>,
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
                stop: watch::channel(false).0,
                access: Arc::new(options.access),
                sessions: Arc::new(Semaphore::new(options.max_sessions)),
                max_sessions: options.max_sessions,
                logins: options.logins.map(Logins::new),
                https: options.https,
                guesses: Arc::new(CodeGuesses::new(options.trusted_proxies)),
            }),
        }
    }

    /// The HTTP routes: the page, the JSON API and the WebSocket.
    pub fn router(&self) -> Router {
        Router::new()
            .route("/", get(assets::index))
            .route("/p/{code}", get(assets::index))
            .route("/assets/{file}", get(assets::file))
            .route("/healthz", get(|| async { "ok" }))
            .route(
                "/api/v1/trials",
                get(api::list_trials).post(api::start_trial),
            )
            .route("/api/v1/trials/{id}", get(api::get_trial))
            .route("/api/v1/trials/{id}/claim", post(api::claim_trial))
            .route("/api/v1/trials/{id}/stop", post(api::stop_trial))
            .route("/api/v1/jobs", get(jobs::list_jobs).post(jobs::start_job))
            .route("/api/v1/jobs/{id}/progress", get(jobs::job_progress))
            .route("/api/v1/jobs/{id}/cancel", post(jobs::cancel_job))
            .route("/api/v1/models", get(models::list_models))
            .route("/api/v1/models/{name}/promote", post(models::promote))
            .route("/api/v1/models/{name}/rollback", post(models::rollback))
            .route("/api/v1/login", post(login::login))
            .route("/api/v1/logout", post(login::logout))
            .route("/api/v1/me", get(login::me))
            .route(
                "/api/v1/studies",
                get(study::research::list).post(study::research::create),
            )
            .route(
                "/api/v1/studies/{name}/participants",
                get(study::research::participants).post(study::research::add),
            )
            .route(
                "/api/v1/studies/{name}/export",
                get(study::research::export),
            )
            .route(
                "/api/v1/studies/{name}/delete",
                post(study::research::delete),
            )
            .route(
                "/api/v1/studies/{name}/preview",
                post(study::research::preview),
            )
            .merge(self.participant_routes())
            .route("/api/v1/ws", get(session::upgrade))
            .fallback(api::not_found)
            .layer(middleware::from_fn_with_state(self.clone(), login::check))
            .layer(middleware::from_fn_with_state(
                Arc::clone(&self.inner.access),
                guard::check,
            ))
            .with_state(self.clone())
    }

    /// A participant's routes, their code lookups throttled per address.
    fn participant_routes(&self) -> Router<Gateway> {
        Router::new()
            .route("/api/v1/participants/{code}", get(study::participant::get))
            .route(
                "/api/v1/participants/{code}/consent",
                post(study::participant::consent),
            )
            .route(
                "/api/v1/participants/{code}/episode",
                post(study::participant::episode),
            )
            .route(
                "/api/v1/participants/{code}/answers",
                post(study::participant::answers),
            )
            .route(
                "/api/v1/participants/{code}/withdraw",
                post(study::participant::withdraw),
            )
            .route(
                "/api/v1/participants/{code}/trials",
                get(study::participant::trials),
            )
            .route_layer(middleware::from_fn_with_state(
                Arc::clone(&self.inner.guesses),
                throttle::limit,
            ))
    }

    fn guesses(&self) -> &CodeGuesses {
        &self.inner.guesses
    }

    fn orchestrator(&self) -> OrchestratorClient<AuthChannel> {
        self.inner.orchestrator.clone()
    }

    fn studies(&self) -> StudiesClient<AuthChannel> {
        self.inner.studies.clone()
    }

    /// The trainer, or 503 for a gateway started without one.
    fn trainer(&self) -> Result<TrainerClient<AuthChannel>, ApiError> {
        self.inner
            .trainer
            .clone()
            .ok_or_else(|| unavailable("trainer"))
    }

    /// The model registry (the trainer's), or 503 as [`Gateway::trainer`].
    fn registry(&self) -> Result<ModelRegistryClient<AuthChannel>, ApiError> {
        self.inner
            .registry
            .clone()
            .ok_or_else(|| unavailable("registry"))
    }

    fn logins(&self) -> Option<&Logins> {
        self.inner.logins.as_deref()
    }

    fn secure(&self) -> bool {
        self.inner.https
    }

    fn claims(&self) -> &Claims {
        &self.inner.claims
    }

    /// A trial as the pages see it. Its operator is the joined client, else
    /// the `operator` label, else the operator who claimed it here: a
    /// researcher's trial stays its claimer's while their page is away.
    fn view(&self, trial: &v1::Trial) -> view::TrialView {
        let mut v = view::TrialView::new(trial);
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
    fn take_over(&self, trial: &str) -> (u64, oneshot::Receiver<()>) {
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
    fn abandoned(&self, trial: &str, session: u64) {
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
    fn forget_operator(&self, trial: &str) {
        self.inner
            .operators
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(trial);
    }

    /// Changes to `true` when the gateway shuts down.
    fn stopping(&self) -> watch::Receiver<bool> {
        self.inner.stop.subscribe()
    }
}

/// Serves the gateway on `listener` (HTTPS with `tls`) until `shutdown`
/// resolves; open WebSocket sessions then close (their trials keep their
/// human timeout).
///
/// # Errors
/// When the listener fails, or the certificate and key are no usable pair.
pub async fn serve(
    listener: TcpListener,
    gateway: Gateway,
    tls: Option<&ServerTls>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    if let Some(tls) = tls {
        return https::serve(listener, gateway, tls, shutdown).await;
    }
    let stop = gateway.inner.stop.clone();
    // Each step is a few small WebSocket frames: send them at once.
    let listener = listener.tap_io(|tcp| {
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!(error = %e, "cannot set TCP_NODELAY");
        }
    });
    // Each request knows its peer (the participant code throttle's key).
    let app = gateway
        .router()
        .into_make_service_with_connect_info::<SocketAddr>();
    axum::serve(listener, app)
        .with_graceful_shutdown(async move {
            shutdown.await;
            stop.send_replace(true);
        })
        .await
}

/// What the research page's jobs and models answer where this gateway was
/// started with no trainer to ask.
fn unavailable(what: &str) -> ApiError {
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        format!("this gateway has no {what} to ask (start it with a trainer)"),
    )
}
