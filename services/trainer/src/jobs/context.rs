//! What a job runs with (the registry, the orchestrator) and what a
//! finished stage hands back.

use std::collections::BTreeMap;
use std::sync::Arc;

use tandem_registry::Registry;
use tandem_serving::auth::AuthChannel;

/// Where jobs read from and publish to.
#[derive(Debug, Clone)]
pub struct JobContext {
    /// The model registry (in this process).
    pub registry: Arc<Registry>,
    /// The orchestrator (and its datastore service), for Stages II–IV.
    pub orchestrator: Option<AuthChannel>,
}

/// What a finished stage hands back.
#[derive(Debug, Default)]
pub struct Outcome {
    /// The published `name:version`, if one.
    pub model_version: String,
    /// Final metrics.
    pub metrics: BTreeMap<String, f64>,
    /// The published candidate against the live version.
    pub evaluation: Option<tandem_proto::v1::Evaluation>,
}
