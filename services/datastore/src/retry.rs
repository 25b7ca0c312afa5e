//! Retrying what the database failed (not what it refused).

use std::time::Duration;

use super::error::DatastoreError;

/// The longest wait between two attempts.
const MAX_BACKOFF: Duration = Duration::from_secs(1);

/// How long a read may keep failing before its caller is told: a
/// PostgreSQL backend killed or a server restarting is back well within it,
/// and a watcher waits no longer than that for an answer.
pub const READ_OUTAGE: Duration = Duration::from_secs(30);

/// Runs `attempt` until it succeeds, the database refuses it (which no
/// retry changes, [`DatastoreError::is_transient`]), or it has failed for
/// `budget`; waits 50 ms, doubling up to a second, between attempts. The
/// log says when it failed and when it went through again.
///
/// # Errors
/// The last attempt's.
pub async fn retry<T, F, Fut>(budget: Duration, mut attempt: F) -> Result<T, DatastoreError>
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Result<T, DatastoreError>>,
{
    let started = tokio::time::Instant::now();
    let mut delay = Duration::from_millis(50);
    let mut n = 1u32;
    loop {
        match attempt().await {
            Ok(done) => {
                if n > 1 {
                    tracing::info!(attempts = n, "the datastore is back; the call went through");
                }
                return Ok(done);
            }
            // Only the database failing (a lost connection, a server
            // restarting) may pass; a refusal or a bad record will not.
            Err(e) if !e.is_transient() || started.elapsed() >= budget => return Err(e),
            Err(e) => {
                if n == 1 || n.is_power_of_two() {
                    tracing::warn!(error = %e, attempt = n, "a datastore call failed; retrying");
                }
                tokio::time::sleep(delay).await;
                delay = (delay * 2).min(MAX_BACKOFF);
                n += 1;
            }
        }
    }
}
