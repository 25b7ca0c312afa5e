//! The lobby's JSON API: list, start, claim and stop trials.
//!
//! Errors are `{"error": {"status": 400, "message": "…"}}` with the HTTP
//! status the orchestrator's gRPC code maps to.

use std::collections::HashMap;

use axum::extract::rejection::JsonRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use axum::{Extension, Json};
use serde::{Deserialize, Serialize};
use tandem_proto::names::from_name;
use tandem_proto::v1;
use tandem_serving::auth::Caller;
use tandem_wire::trial::{AgentSource, HumanSource, TrialRequest};

use crate::Gateway;
pub use crate::error::ApiError;
use crate::login::may_act;
use crate::protocol::Timing;
use crate::view::{Mode, TrialView};

/// Longest operator name.
pub const MAX_NAME: usize = 64;
pub use tandem_wire::study::TICK_MS;

/// Any unknown path.
pub async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "no such page or API")
}

/// A trial with whether an operator of this gateway holds it.
#[derive(Debug, Serialize)]
pub struct ListedTrial {
    /// The trial.
    #[serde(flatten)]
    pub trial: TrialView,
    /// An operator holds its human slot through this gateway.
    pub claimed: bool,
}

/// `GET /api/v1/trials`: open, running and recent trials, newest first.
pub async fn list_trials(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
) -> Result<Json<HashMap<&'static str, Vec<ListedTrial>>>, ApiError> {
    let mut trials = Vec::new();
    let mut page_token = String::new();
    let mut orchestrator = gw.orchestrator();
    loop {
        let page = orchestrator
            .list_trials(v1::ListTrialsRequest {
                page_size: 500,
                page_token,
                ..v1::ListTrialsRequest::default()
            })
            .await?
            .into_inner();
        trials.extend(page.trials);
        if page.next_page_token.is_empty() || trials.len() >= 1000 {
            break;
        }
        page_token = page.next_page_token;
    }
    // Claims of trials that ended while no page was there to see it.
    for t in trials
        .iter()
        .filter(|t| t.state == v1::TrialState::Ended as i32)
    {
        gw.claims().forget(&t.id);
    }
    let caller = caller.map(|Extension(c)| c);
    let mut listed: Vec<ListedTrial> = trials
        .iter()
        .map(|t| ListedTrial {
            claimed: gw.claims().is_claimed(&t.id),
            trial: gw.view(t),
        })
        // An operator sees its own trials only.
        .filter(|t| may_act(caller.as_ref(), &t.trial.operator, "see").is_ok())
        .collect();
    listed.sort_by_key(|t| std::cmp::Reverse(t.trial.created_ms));
    Ok(Json(HashMap::from([("trials", listed)])))
}

/// `GET /api/v1/trials/{id}`.
pub async fn get_trial(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    Path(id): Path<String>,
) -> Result<Json<ListedTrial>, ApiError> {
    let trial = gw
        .orchestrator()
        .get_trial(v1::GetTrialRequest { id: id.clone() })
        .await?
        .into_inner();
    let trial = gw.view(&trial);
    may_act(caller.as_ref().map(|c| &c.0), &trial.operator, "see")?;
    Ok(Json(ListedTrial {
        claimed: gw.claims().is_claimed(&id),
        trial,
    }))
}

/// What the lobby asks for.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartTrial {
    /// `manual`, `shared`, `simulated` or `autonomous`.
    pub mode: Mode,
    /// The operator (required for manual and shared trials).
    #[serde(default)]
    pub operator: String,
    /// Lockstep (default) or real time.
    #[serde(default)]
    pub timing: Option<Timing>,
    /// Lockstep: after this long without an action, no action is the
    /// action (0 waits; default 0).
    #[serde(default)]
    pub human_timeout_ms: Option<u64>,
    /// Real time: after each step the next observation waits for the
    /// crane, its machine time times this (1 real time, 0.25 four times
    /// faster; default 0, not paced).
    #[serde(default)]
    pub time_scale: Option<f64>,
    /// The layout's seed (default: a fresh one).
    #[serde(default)]
    pub seed: Option<u64>,
    /// A model version, or `planner` (default: `latest`, the agent
    /// service's shared policy; for autonomous trials `pretrain`, the newest
    /// Stage I policy: the paper's autonomous agent).
    #[serde(default)]
    pub agent: Option<String>,
    /// The simulated human of a simulated trial (default `medium`).
    #[serde(default)]
    pub human: Option<String>,
    /// Autonomy settings (default c1 = c2 = 10, no override).
    #[serde(default)]
    pub c1: Option<f64>,
    /// See `c1`.
    #[serde(default)]
    pub c2: Option<f64>,
    /// Whether a human action may override the agent's.
    #[serde(default)]
    pub override_enabled: Option<bool>,
    /// The override probability (default 0.8).
    #[serde(default)]
    pub override_probability: Option<f64>,
    /// Whether the operator may change the autonomy settings while playing
    /// (default: yes in shared trials).
    #[serde(default)]
    pub adjustable: Option<bool>,
    /// Record the steps (default yes).
    #[serde(default)]
    pub record: Option<bool>,
    /// What stands in for the agent while it cannot be reached: `human`
    /// (default), `hold` or `planner`.
    #[serde(default)]
    pub fallback: Option<String>,
}

/// A started trial, with the operator's token when it has an operator.
#[derive(Debug, Serialize)]
pub struct Started {
    /// The trial.
    pub trial: TrialView,
    /// Opens the trial's human slot (`join`); keep it to rejoin.
    pub token: Option<String>,
}

fn operator_name(name: &str) -> Result<String, ApiError> {
    let name = name.trim();
    if name.is_empty() {
        return Err(ApiError::bad_request(
            "an operator name is needed: it labels the recordings",
        ));
    }
    if name.chars().count() > MAX_NAME || name.chars().any(char::is_control) {
        return Err(ApiError::bad_request(format!(
            "the operator name must be at most {MAX_NAME} printable characters"
        )));
    }
    Ok(name.to_owned())
}

fn timing_of(t: Option<Timing>) -> Result<Timing, ApiError> {
    let timing = t.unwrap_or(Timing::Lockstep);
    if let Timing::Realtime { tick_ms } = timing
        && !TICK_MS.contains(&tick_ms)
    {
        return Err(ApiError::bad_request(format!(
            "tick_ms {tick_ms} is outside {}..={}",
            TICK_MS.start(),
            TICK_MS.end()
        )));
    }
    Ok(timing)
}

/// The wire fallback of its name (unspecified when absent).
fn fallback_of(name: Option<&str>) -> Result<v1::Fallback, ApiError> {
    let Some(name) = name else {
        return Ok(v1::Fallback::Unspecified);
    };
    match from_name::<v1::Fallback>(name) {
        v1::Fallback::Unspecified => Err(ApiError::bad_request(format!(
            "fallback {name:?}: expected human, hold or planner"
        ))),
        fallback => Ok(fallback),
    }
}

fn preset_of(name: &str) -> Result<tandem_env::human::Preset, ApiError> {
    name.to_lowercase().replace('_', "-").parse().map_err(|_| {
        ApiError::bad_request(format!(
            "unknown simulated human {name:?} (expert, least-noisy, medium, random)"
        ))
    })
}

/// The orchestrator's specification of what the lobby asked for.
///
/// # Errors
/// 400 naming the field that makes no sense.
pub fn spec_of(req: &StartTrial) -> Result<(v1::TrialSpec, Option<String>, Timing), ApiError> {
    let with_operator = matches!(req.mode, Mode::Manual | Mode::Shared);
    let operator = if with_operator {
        Some(operator_name(&req.operator)?)
    } else if req.operator.trim().is_empty() {
        None
    } else {
        Some(operator_name(&req.operator)?)
    };
    let timing = timing_of(req.timing)?;
    if !with_operator && req.timing.is_some() {
        return Err(ApiError::bad_request(
            "timing is for trials with an operator (manual, shared)",
        ));
    }
    let human = match req.mode {
        Mode::Manual | Mode::Shared => HumanSource::Client(operator.clone().unwrap_or_default()),
        Mode::Simulated => {
            HumanSource::Preset(preset_of(req.human.as_deref().unwrap_or("medium"))?)
        }
        Mode::Autonomous => HumanSource::None,
    };
    if req.human.is_some() && req.mode != Mode::Simulated {
        return Err(ApiError::bad_request(
            "human (a simulated preset) is for simulated trials",
        ));
    }
    let named = req.agent.as_deref().and_then(AgentSource::named);
    let agent = match (req.mode, named) {
        (Mode::Manual, None) => AgentSource::None,
        (Mode::Manual, Some(_)) => {
            return Err(ApiError::bad_request(
                "a manual trial has no agent (its suggestion is recorded)",
            ));
        }
        (Mode::Shared, Some(AgentSource::None)) => {
            return Err(ApiError::bad_request(
                "a shared trial needs an agent (a manual one has none)",
            ));
        }
        (_, Some(agent)) => agent,
        (_, None) => AgentSource::default_for(&human),
    };
    let request = TrialRequest::new(&human, &agent);
    let request = match timing {
        Timing::Realtime { tick_ms } => request.realtime(tick_ms),
        Timing::Lockstep => request.lockstep(
            req.human_timeout_ms
                .filter(|&ms| ms > 0)
                .map(std::time::Duration::from_millis),
        ),
    };
    // DESIGN §3's c = [10, 10] where the request says none.
    let default_assist = tandem_env::AssistConfig::default();
    let spec = request
        .seed(req.seed)
        .assist(Some(v1::AssistSettings {
            c1: req.c1.unwrap_or(default_assist.c1),
            c2: req.c2.unwrap_or(default_assist.c2),
            override_enabled: req.override_enabled.unwrap_or(false),
            override_probability: req.override_probability.unwrap_or(0.0),
            r1_scale: v1::R1Scale::Unspecified as i32,
        }))
        .record(req.record.unwrap_or(true))
        .record_suggestion(req.mode == Mode::Manual)
        .label("source", "web")
        .labels(operator.iter().map(|name| ("operator", name.as_str())))
        .operator_assist(req.mode == Mode::Shared && req.adjustable.unwrap_or(true))
        .time_scale(req.time_scale.unwrap_or(0.0))
        .fallback(fallback_of(req.fallback.as_deref())?)
        .build();
    Ok((spec, operator, timing))
}

/// `POST /api/v1/trials`: starts a trial; manual and shared trials come with
/// the operator's token.
pub async fn start_trial(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    body: Result<Json<StartTrial>, JsonRejection>,
) -> Result<(StatusCode, Json<Started>), ApiError> {
    let Json(req) = body?;
    let (spec, operator, timing) = spec_of(&req)?;
    // An operator starts only trials it plays itself.
    let caller = caller.map(|Extension(c)| c);
    let playing = operator.as_deref().unwrap_or_default();
    may_act(caller.as_ref(), playing, "start")?;
    let trial = gw
        .orchestrator()
        .start_trial(v1::StartTrialRequest { spec: Some(spec) })
        .await?
        .into_inner();
    let token = match (req.mode, operator) {
        (Mode::Manual | Mode::Shared, Some(name)) => {
            Some(gw.claims().grant(&trial.id, &name, timing)?)
        }
        _ => None,
    };
    tracing::info!(trial = %trial.id, mode = ?req.mode, "trial started from the web");
    Ok((
        StatusCode::CREATED,
        Json(Started {
            trial: gw.view(&trial),
            token,
        }),
    ))
}

/// Who claims a trial.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClaimTrial {
    /// The operator.
    pub operator: String,
    /// Lockstep (default) or real time.
    #[serde(default)]
    pub timing: Option<Timing>,
}

/// `POST /api/v1/trials/{id}/claim`: takes an open trial that waits for a
/// client human (started by a researcher, say) for this operator.
pub async fn claim_trial(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    Path(id): Path<String>,
    body: Result<Json<ClaimTrial>, JsonRejection>,
) -> Result<Json<Started>, ApiError> {
    let Json(req) = body?;
    let operator = operator_name(&req.operator)?;
    let caller = caller.map(|Extension(c)| c);
    may_act(caller.as_ref(), &operator, "play")?;
    let timing = timing_of(req.timing)?;
    let trial = gw
        .orchestrator()
        .get_trial(v1::GetTrialRequest { id: id.clone() })
        .await?
        .into_inner();
    let view = gw.view(&trial);
    may_act(caller.as_ref(), &view.operator, "play")?;
    if !matches!(view.mode, Mode::Manual | Mode::Shared) {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!(
                "trial {id} has no operator to play as (it is {:?})",
                view.mode
            ),
        ));
    }
    if view.state == "ended" {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("trial {id} has ended"),
        ));
    }
    if view.joined {
        return Err(ApiError::new(
            StatusCode::CONFLICT,
            format!("another client is playing trial {id}"),
        ));
    }
    if let Timing::Realtime { tick_ms } = timing
        && view.human_timeout_ms <= tick_ms
    {
        return Err(ApiError::bad_request(format!(
            "trial {id} has a human timeout of {} ms, too short for real-time steps of {tick_ms} ms",
            view.human_timeout_ms
        )));
    }
    // The same operator claiming again (another device, a lost token)
    // gets the claim back; another operator is refused while it holds.
    let token = gw.claims().grant_or_renew(&id, &operator, timing)?;
    Ok(Json(Started {
        trial: view,
        token: Some(token),
    }))
}

/// Who stops a trial.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StopTrial {
    /// The operator's token, for a claimed trial.
    #[serde(default)]
    pub token: Option<String>,
}

/// `POST /api/v1/trials/{id}/stop`: ends a trial (its recorded steps stay).
/// A claimed trial only with its operator's token.
pub async fn stop_trial(
    State(gw): State<Gateway>,
    caller: Option<Extension<Caller>>,
    Path(id): Path<String>,
    body: Result<Json<StopTrial>, JsonRejection>,
) -> Result<Json<TrialView>, ApiError> {
    let Json(req) = body?;
    if let Some(Extension(caller)) = &caller
        && caller.role == tandem_serving::auth::Role::Operator
    {
        let trial = gw
            .orchestrator()
            .get_trial(v1::GetTrialRequest { id: id.clone() })
            .await?
            .into_inner();
        may_act(Some(caller), &gw.view(&trial).operator, "stop")?;
    }
    if gw.claims().is_claimed(&id) {
        gw.claims()
            .check(&id, req.token.as_deref().unwrap_or_default())?;
    }
    let trial = gw
        .orchestrator()
        .terminate_trial(v1::TerminateTrialRequest { id: id.clone() })
        .await?
        .into_inner();
    gw.claims().forget(&id);
    Ok(Json(gw.view(&trial)))
}

#[cfg(test)]
mod tests;
