//! A PostgreSQL database made for one run (the fault suite's, an end-to-end
//! test's) on a server the caller names, and dropped after it.

use anyhow::{Context, Result};
use tandem_serving::redact::redacted;

/// A fresh database, `PREFIX_PID`, and a connection to its server's
/// default database to drop it with.
#[derive(Debug)]
pub struct ScratchDatabase {
    admin: sqlx::AnyPool,
    name: String,
    url: url::Url,
}

impl ScratchDatabase {
    /// Creates `PREFIX_PID` on the server of `server` (the URL of any of
    /// its databases), dropping a leftover of that name first.
    ///
    /// # Errors
    /// If the server cannot be reached or refuses.
    pub async fn create(server: &str, prefix: &str) -> Result<Self> {
        sqlx::any::install_default_drivers();
        let admin = sqlx::AnyPool::connect(server)
            .await
            .with_context(|| format!("connecting to PostgreSQL at {}", redacted(server)))?;
        let name = format!("{prefix}_{}", std::process::id());
        for sql in [
            format!("DROP DATABASE IF EXISTS {name}"),
            format!("CREATE DATABASE {name}"),
        ] {
            sqlx::query(sqlx::AssertSqlSafe(sql))
                .execute(&admin)
                .await
                .with_context(|| format!("creating the database {name}"))?;
        }
        let mut url = url::Url::parse(server)?;
        url.set_path(&name);
        Ok(Self { admin, name, url })
    }

    /// Its URL.
    pub fn url(&self) -> &url::Url {
        &self.url
    }

    /// Its name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The connection to its server's default database.
    pub fn admin(&self) -> &sqlx::AnyPool {
        &self.admin
    }

    /// Drops it, whoever is still connected.
    ///
    /// # Errors
    /// If the server refuses.
    pub async fn drop_it(self) -> Result<()> {
        sqlx::query(sqlx::AssertSqlSafe(format!(
            "DROP DATABASE IF EXISTS {} WITH (FORCE)",
            self.name
        )))
        .execute(&self.admin)
        .await?;
        self.admin.close().await;
        Ok(())
    }
}
