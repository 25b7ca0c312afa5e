//! The orchestrators sharing one datastore: where each is reached.

use super::error::DatastoreError;
use super::fence::SOLE;
use super::store::Datastore;

impl Datastore {
    /// The replicas whose lease holds at `now_us`: name and address (the
    /// leases themselves are `lease.rs`'s).
    ///
    /// # Errors
    /// The database's error.
    pub async fn live_replicas(
        &self,
        now_us: i64,
    ) -> Result<Vec<(String, String)>, DatastoreError> {
        Ok(sqlx::query_as(
            "SELECT name, address FROM replicas WHERE lease_until_us > $1 AND name <> $2 ORDER BY name",
        )
        .bind(now_us)
        .bind(SOLE)
        .fetch_all(self.pool())
        .await?)
    }
}
