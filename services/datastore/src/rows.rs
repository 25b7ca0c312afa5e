//! Rows as the tables hold them: records to columns (JSON for the
//! structured ones) and back, a column that cannot be read back being
//! [`DatastoreError::Corrupt`].

use sqlx::Row;
use sqlx::any::AnyRow;

use tandem_proto::names::{WireEnum, from_name, name};

use super::error::DatastoreError;
use super::records::{StepRow, TrialRow};

pub(super) fn json<T: serde::Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_else(|e| unreachable!("records serialise: {e}"))
}

pub(super) fn parse<T: serde::de::DeserializeOwned>(
    text: &str,
    what: &str,
) -> Result<T, DatastoreError> {
    serde_json::from_str(text).map_err(|e| DatastoreError::Corrupt(format!("{what}: {e}")))
}

/// The column text of a wire enum's value (its short name, as people and
/// SQL read it).
pub(super) fn enum_text<E: WireEnum>(value: E) -> String {
    name(value)
}

/// The wire enum a column names; a name this build does not know (or
/// none) is corrupt.
fn enum_from<E: WireEnum + PartialEq>(text: &str, what: &str) -> Result<E, DatastoreError> {
    let value = from_name::<E>(text);
    if value == E::ALL[0] {
        return Err(DatastoreError::Corrupt(format!("{what} {text:?}")));
    }
    Ok(value)
}

/// A trial's row as read from the `trials` table (also joined by the
/// study tables).
pub(crate) fn trial_from(row: &AnyRow) -> Result<TrialRow, DatastoreError> {
    let metrics: Option<String> = row.try_get("metrics_json")?;
    let layout: String = row.try_get("layout_json")?;
    Ok(TrialRow {
        id: row.try_get("id")?,
        kind: enum_from(&row.try_get::<String, _>("kind")?, "trial kind")?,
        human: row.try_get("human")?,
        agent_version: row.try_get("agent_version")?,
        spec_json: row.try_get("spec_json")?,
        layout: parse(&layout, "layout")?,
        started_us: row.try_get("started_us")?,
        ended_us: row.try_get("ended_us")?,
        outcome: row
            .try_get::<Option<String>, _>("outcome")?
            .map(|o| enum_from(&o, "outcome"))
            .transpose()?,
        metrics: metrics.map(|m| parse(&m, "metrics")).transpose()?,
        error: row.try_get("error")?,
    })
}

fn small(v: i32, what: &str) -> Result<i8, DatastoreError> {
    i8::try_from(v).map_err(|_| DatastoreError::Corrupt(format!("{what} {v}")))
}

fn flag(row: &AnyRow, column: &str) -> Result<bool, DatastoreError> {
    Ok(row.try_get::<i32, _>(column)? != 0)
}

pub(super) fn step_from(row: &AnyRow) -> Result<StepRow, DatastoreError> {
    let state: String = row.try_get("state_json")?;
    let trees: String = row.try_get("trees_json")?;
    let z1: String = row.try_get("z1_json")?;
    let after: Option<String> = row.try_get("after_json")?;
    let options: Option<String> = row.try_get("options_json")?;
    let step: i32 = row.try_get("step")?;
    let agent: Option<i32> = row.try_get("agent_action")?;
    Ok(StepRow {
        trial_id: row.try_get("trial_id")?,
        step: u32::try_from(step).map_err(|_| DatastoreError::Corrupt(format!("step {step}")))?,
        state: parse(&state, "state")?,
        trees: parse(&trees, "trees")?,
        after: after.map(|a| parse(&a, "after")).transpose()?,
        options: options.map(|o| parse(&o, "options")).transpose()?,
        human_action: small(row.try_get("human_action")?, "human action")?,
        agent_action: agent.map(|a| small(a, "agent action")).transpose()?,
        executed_action: small(row.try_get("executed_action")?, "executed action")?,
        overridden: flag(row, "overridden")?,
        z1: parse(&z1, "z1")?,
        r1: row.try_get("r1")?,
        r2: row.try_get("r2")?,
        reward: row.try_get("reward")?,
        event: enum_from(&row.try_get::<String, _>("event")?, "event")?,
        terminated: flag(row, "terminated")?,
        truncated: flag(row, "truncated")?,
        time_us: row.try_get("time_us")?,
        degraded: flag(row, "degraded")?,
    })
}
