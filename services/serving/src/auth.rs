//! Who may call what: bearer tokens with a role, checked on every gRPC call
//! a Tandem server answers, and attached to every call a Tandem service or
//! command makes.
//!
//! A token is `tdm_` and 64 hex digits of randomness, shown once when it is
//! made (`tandem token add NAME --role ROLE --file FILE`); the file keeps its
//! name, its role and its SHA-256, never the token. Roles, each allowed
//! what the ones before it are:
//! - **operator**: join, as the client actor, a trial whose client human
//!   bears its name (`JoinTrial`; the service checks the name);
//! - **researcher**: trials, watching, the datastore's reads and exports,
//!   training jobs, the registry's reads, the agent's and encoder's calls;
//! - **admin**: deleting recorded trials and publishing models.
//!
//! Health and reflection stay open (probes, stock tools). A server without
//! a token file is open to anyone who reaches it — the single-machine
//! default on loopback; on any other address it refuses to start unless
//! told `--insecure-open` ([`refuse_open`]).

mod denied;
mod error;
mod role;
mod tokens;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;
use std::task::{Context, Poll};

use futures_util::future::{Either, Ready, ready};
use tonic::Status;
use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::Interceptor;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::Channel;

pub use denied::Denied;
pub use error::AuthError;
pub use role::Role;
pub use tokens::{TokenEntry, add_token, fresh_token, list_tokens, remove_token};
use tokens::{digest, read_file};

/// Who made a call, as the server's handlers find it in the request's
/// extensions (absent on an open server).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The token's name (an operator's name is the client human's).
    pub name: String,
    /// Its role.
    pub role: Role,
}

/// The metadata key a front end (the gateway) sets to the name of the
/// person it calls for, logged in there, so a service can record who acted
/// beside who called (see [`acting_person`]).
pub const ON_BEHALF_OF: &str = "x-tandem-on-behalf-of";

/// Marks `request` as made for `person` (see [`ON_BEHALF_OF`]); a name that
/// cannot go in a header is left out.
pub fn on_behalf_of<T>(request: &mut tonic::Request<T>, person: &str) {
    if let Ok(value) = person.parse() {
        request.metadata_mut().insert(ON_BEHALF_OF, value);
    }
}

/// Who made `request`, in words for a record: the caller's token name, or
/// `PERSON via NAME` when an authenticated caller made it for a person (an
/// unauthenticated one cannot claim to), or `anonymous (ADDRESS)` on a
/// server without tokens.
pub fn acting_person<T>(request: &tonic::Request<T>) -> String {
    let person = request
        .metadata()
        .get(ON_BEHALF_OF)
        .and_then(|v| v.to_str().ok());
    match (request.extensions().get::<Caller>(), person) {
        (Some(caller), Some(person)) => format!("{person} via {}", caller.name),
        (Some(caller), None) => caller.name.clone(),
        (None, _) => match request.remote_addr() {
            Some(addr) => format!("anonymous ({})", addr.ip()),
            None => "anonymous".to_owned(),
        },
    }
}

/// What a server checks calls against.
#[derive(Debug, Clone, Default)]
pub struct Guard {
    /// By token hash; `None`: open to anyone.
    tokens: Option<Arc<HashMap<String, Caller>>>,
}

impl Guard {
    /// A server open to anyone.
    pub fn open() -> Self {
        Self::default()
    }

    /// The tokens of the file at `path`, plus `extra` (a process's own
    /// token for its calls to itself).
    ///
    /// # Errors
    /// The file's error.
    pub fn from_file(path: &Path, extra: &[(String, Caller)]) -> Result<Self, AuthError> {
        let mut by_hash: HashMap<String, Caller> = read_file(path)?
            .tokens
            .into_iter()
            .map(|t| {
                (
                    t.sha256.to_ascii_lowercase(),
                    Caller {
                        name: t.name,
                        role: t.role,
                    },
                )
            })
            .collect();
        for (token, caller) in extra {
            by_hash.insert(digest(token), caller.clone());
        }
        Ok(Self {
            tokens: Some(Arc::new(by_hash)),
        })
    }

    /// Whether calls need a token.
    pub fn is_open(&self) -> bool {
        self.tokens.is_none()
    }

    /// Who `token` is, if this guard knows it (an open guard knows no one).
    pub fn caller(&self, token: &str) -> Option<Caller> {
        self.tokens.as_ref()?.get(&digest(token.trim())).cloned()
    }

    /// The caller of a call to `path` with `authorization`, if it may.
    ///
    /// # Errors
    /// [`Denied`]: without a known token, or for a role below the method's.
    pub fn check(&self, path: &str, authorization: Option<&str>) -> Result<Option<Caller>, Denied> {
        let Some(tokens) = &self.tokens else {
            return Ok(None);
        };
        let Some(needed) = required(path) else {
            return Ok(None);
        };
        // The scheme's name is case-insensitive (RFC 9110 §11.1).
        let token = authorization
            .and_then(|h| h.split_once(' '))
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
            .map(|(_, token)| token)
            .ok_or(Denied::NoToken)?;
        let caller = tokens
            .get(&digest(token.trim()))
            .ok_or(Denied::UnknownToken)?;
        if caller.role < needed {
            return Err(Denied::Role {
                path: path.to_owned(),
                needed,
                name: caller.name.clone(),
                role: caller.role,
            });
        }
        Ok(Some(caller.clone()))
    }
}

/// The role a method needs; `None` for what stays open (health, reflection).
pub fn required(path: &str) -> Option<Role> {
    if path.starts_with("/grpc.health.") || path.starts_with("/grpc.reflection.") {
        return None;
    }
    Some(match path {
        "/tandem.v1.Orchestrator/JoinTrial" => Role::Operator,
        "/tandem.v1.Datastore/DeleteTrials"
        | "/tandem.v1.Studies/DeleteStudy"
        | "/tandem.v1.ModelRegistry/Publish"
        | "/tandem.v1.ModelRegistry/Promote"
        | "/tandem.v1.ModelRegistry/Rollback" => Role::Admin,
        _ => Role::Researcher,
    })
}

/// An operator may act only in trials whose client human bears its name;
/// other roles (and an open server's callers) in any.
///
/// # Errors
/// [`Denied::OthersTrial`] for another operator's trial.
pub fn may_join(caller: Option<&Caller>, client_name: &str) -> Result<(), Denied> {
    match caller {
        Some(c) if c.role == Role::Operator && c.name != client_name => {
            Err(Denied::OthersTrial(c.name.clone()))
        }
        _ => Ok(()),
    }
}

/// Refuses to serve open on an address other machines can reach, unless
/// `insecure` says to.
///
/// # Errors
/// What to do instead.
pub fn refuse_open(addr: SocketAddr, guard: &Guard, insecure: bool) -> Result<(), String> {
    if guard.is_open() && !addr.ip().is_loopback() && !insecure {
        return Err(format!(
            "refusing to serve {addr} without tokens: anyone who reaches it could run, delete and \
             publish anything. Give --tokens FILE (made with `tandem token add`), or \
             --insecure-open to serve it open"
        ));
    }
    Ok(())
}

/// The tower layer that checks every call (see [`Guard::check`]); the
/// caller goes into the request's extensions.
#[derive(Debug, Clone)]
pub struct GuardLayer(pub Guard);

impl<S> tower_layer::Layer<S> for GuardLayer {
    type Service = GuardService<S>;

    fn layer(&self, inner: S) -> Self::Service {
        GuardService {
            inner,
            guard: self.0.clone(),
        }
    }
}

/// [`GuardLayer`]'s service.
#[derive(Debug, Clone)]
pub struct GuardService<S> {
    inner: S,
    guard: Guard,
}

impl<S, B> tower_service::Service<http::Request<B>> for GuardService<S>
where
    S: tower_service::Service<http::Request<B>, Response = http::Response<tonic::body::Body>>,
{
    type Response = S::Response;
    type Error = S::Error;
    // No allocation per call: the inner call, or the refusal at once.
    type Future = Either<S::Future, Ready<Result<Self::Response, Self::Error>>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Self::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, mut req: http::Request<B>) -> Self::Future {
        let authorization = req
            .headers()
            .get(http::header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok());
        match self.guard.check(req.uri().path(), authorization) {
            Ok(caller) => {
                if let Some(caller) = caller {
                    req.extensions_mut().insert(caller);
                }
                Either::Left(self.inner.call(req))
            }
            Err(denied) => {
                let status: Status = denied.into();
                Either::Right(ready(Ok(status.into_http())))
            }
        }
    }
}

/// Attaches a bearer token to every call (none: calls go without).
#[derive(Debug, Clone, Default)]
pub struct Bearer(Option<MetadataValue<Ascii>>);

impl Bearer {
    /// The interceptor for `token`.
    ///
    /// # Errors
    /// [`AuthError::Header`] for a token that cannot go in a header.
    pub fn new(token: Option<&str>) -> Result<Self, AuthError> {
        token
            .map(|t| format!("Bearer {t}").parse().map_err(|_| AuthError::Header))
            .transpose()
            .map(Self)
    }
}

impl Interceptor for Bearer {
    fn call(&mut self, mut request: tonic::Request<()>) -> Result<tonic::Request<()>, Status> {
        if let Some(value) = &self.0 {
            request
                .metadata_mut()
                .insert("authorization", value.clone());
        }
        Ok(request)
    }
}

/// A channel whose calls carry a token: what every Tandem client holds.
pub type AuthChannel = InterceptedService<Channel, Bearer>;

/// `channel` with `bearer`'s token on every call.
pub fn authed(channel: Channel, bearer: Bearer) -> AuthChannel {
    InterceptedService::new(channel, bearer)
}

/// Connects to `url` at once (not lazily, as a test or a one-off client
/// wants), every call carrying `bearer`'s token.
///
/// # Errors
/// A bad URL, or no server there.
pub async fn connect(url: String, bearer: Bearer) -> Result<AuthChannel, tonic::transport::Error> {
    let channel = tonic::transport::Endpoint::from_shared(url)?
        .connect()
        .await?;
    Ok(authed(channel, bearer))
}

#[cfg(test)]
mod tests;
