//! The web UI's sessions: who each session cookie logged in as, checked
//! against the token file's callers ([`crate::login`] has the routes).

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tandem_serving::auth::{Caller, Guard};

/// Sessions held at once, at most (a login beyond is refused until one
/// logs out or the gateway restarts).
pub const MAX_LOGINS: usize = 10_000;

/// The token file's callers and the sessions logged in with them.
#[derive(Debug)]
pub struct Logins {
    guard: Guard,
    sessions: Mutex<HashMap<String, Caller>>,
}

impl Logins {
    /// Logins checked against `guard` (from the token file).
    pub fn new(guard: Guard) -> Arc<Self> {
        Arc::new(Self {
            guard,
            sessions: Mutex::default(),
        })
    }

    /// Who session `id` is, if it is logged in.
    pub(crate) fn session(&self, id: &str) -> Option<Caller> {
        self.sessions().get(id).cloned()
    }

    /// The token file's caller with `token`.
    pub(crate) fn caller(&self, token: &str) -> Option<Caller> {
        self.guard.caller(token)
    }

    /// Logs session `id` in as `caller`.
    ///
    /// # Errors
    /// [`LoginsFull`] when [`MAX_LOGINS`] sessions are logged in.
    pub(crate) fn insert(&self, id: String, caller: Caller) -> Result<(), LoginsFull> {
        let mut sessions = self.sessions();
        if sessions.len() >= MAX_LOGINS {
            return Err(LoginsFull(MAX_LOGINS));
        }
        sessions.insert(id, caller);
        Ok(())
    }

    /// Logs session `id` out.
    pub(crate) fn remove(&self, id: &str) {
        self.sessions().remove(id);
    }

    fn sessions(&self) -> std::sync::MutexGuard<'_, HashMap<String, Caller>> {
        self.sessions.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A login refused: this many sessions are logged in already.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct LoginsFull(pub(crate) usize);
