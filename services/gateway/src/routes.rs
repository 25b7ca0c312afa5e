//! The HTTP routes: the page, the JSON API and the WebSocket, each to its
//! handler module, behind the login check and the host guard.

use std::sync::Arc;

use axum::Router;
use axum::middleware;
use axum::routing::{get, post};

use crate::gateway::Gateway;
use crate::{api, assets, guard, jobs, login, models, session, study, throttle};

impl Gateway {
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
                Arc::clone(self.access()),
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
                Arc::clone(self.guesses()),
                throttle::limit,
            ))
    }
}
