//! The orchestrators sharing one datastore: each one's address and lease.

use super::error::DatastoreError;
use super::store::Datastore;

impl Datastore {
    /// Records (or renews) orchestrator `name`, reached at `address`, as
    /// alive until `lease_until_us`.
    ///
    /// # Errors
    /// The database's error.
    pub async fn renew_replica(
        &self,
        name: &str,
        address: &str,
        lease_until_us: i64,
    ) -> Result<(), DatastoreError> {
        sqlx::query(
            "INSERT INTO replicas (name, address, lease_until_us) VALUES ($1, $2, $3) \
             ON CONFLICT (name) DO UPDATE SET address = excluded.address, lease_until_us = excluded.lease_until_us",
        )
        .bind(name)
        .bind(address)
        .bind(lease_until_us)
        .execute(self.pool())
        .await?;
        Ok(())
    }

    /// The orchestrators whose lease holds at `now_us`: name and address.
    ///
    /// # Errors
    /// The database's error.
    pub async fn live_replicas(
        &self,
        now_us: i64,
    ) -> Result<Vec<(String, String)>, DatastoreError> {
        Ok(sqlx::query_as(
            "SELECT name, address FROM replicas WHERE lease_until_us > $1 ORDER BY name",
        )
        .bind(now_us)
        .fetch_all(self.pool())
        .await?)
    }

    /// Removes the orchestrators whose lease ran out by `now_us`; returns
    /// their names (each is returned to one caller only).
    ///
    /// # Errors
    /// The database's error.
    pub async fn take_expired_replicas(&self, now_us: i64) -> Result<Vec<String>, DatastoreError> {
        let expired: Vec<String> =
            sqlx::query_scalar("SELECT name FROM replicas WHERE lease_until_us <= $1")
                .bind(now_us)
                .fetch_all(self.pool())
                .await?;
        let mut taken = Vec::new();
        for name in expired {
            let gone = sqlx::query("DELETE FROM replicas WHERE name = $1 AND lease_until_us <= $2")
                .bind(&name)
                .bind(now_us)
                .execute(self.pool())
                .await?;
            if gone.rows_affected() > 0 {
                taken.push(name);
            }
        }
        Ok(taken)
    }

    /// Removes orchestrator `name` (it stopped cleanly).
    ///
    /// # Errors
    /// The database's error.
    pub async fn remove_replica(&self, name: &str) -> Result<(), DatastoreError> {
        sqlx::query("DELETE FROM replicas WHERE name = $1")
            .bind(name)
            .execute(self.pool())
            .await?;
        Ok(())
    }
}
