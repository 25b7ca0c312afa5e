//! The one size every service bounds alike: a name a client sends (a trial
//! id, a model version, an operator name), refused with INVALID_ARGUMENT and
//! its length, never its text. The orchestrator's other limits are its own
//! (`tandem_orchestrator::limits`); the trainer bounds a job's names with
//! this one.

use tonic::Status;

/// Longest trial id, model version or operator name, in bytes (trial ids are
/// 36-character UUIDs).
pub const MAX_NAME_BYTES: usize = 128;

/// `value` as a name of `what`: at most [`MAX_NAME_BYTES`].
///
/// # Errors
/// INVALID_ARGUMENT with its length, not its text.
pub fn name<'a>(what: &str, value: &'a str) -> Result<&'a str, Status> {
    if value.len() > MAX_NAME_BYTES {
        return Err(Status::invalid_argument(format!(
            "{what} is {} bytes, more than the {MAX_NAME_BYTES} allowed",
            value.len()
        )));
    }
    Ok(value)
}
