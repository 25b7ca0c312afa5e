//! The sizes every service bounds alike: a name a client sends (a trial id,
//! a model version, an operator name), a list of trial ids, a page of a
//! `List…` call. Each is refused with INVALID_ARGUMENT and its length,
//! never its text. The orchestrator's other limits are its own
//! (`tandem_orchestrator::limits`); the trainer bounds a job's names with
//! these.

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
/// Most trial ids in one request (a replay table, samples, a deletion).
pub const MAX_IDS: usize = 1000;

/// A list of trial ids: at most [`MAX_IDS`], each a valid name.
///
/// # Errors
/// INVALID_ARGUMENT saying which limit it passes.
pub fn ids(what: &str, ids: &[String]) -> Result<(), Status> {
    if ids.len() > MAX_IDS {
        return Err(Status::invalid_argument(format!(
            "{what} lists {} trials, more than the {MAX_IDS} one request may",
            ids.len()
        )));
    }
    for id in ids {
        name("a trial id", id)?;
    }
    Ok(())
}

/// Largest page of a `List…` call.
pub const MAX_PAGE: usize = 1000;

/// A `List…` page from its request fields: the offset the token encodes
/// and the page size (0 and anything over [`MAX_PAGE`] mean [`MAX_PAGE`]).
///
/// # Errors
/// INVALID_ARGUMENT for a token this service did not give.
pub fn page(token: &str, size: u32) -> Result<(usize, usize), Status> {
    let offset = if token.is_empty() {
        0
    } else {
        token
            .parse()
            .map_err(|_| Status::invalid_argument("page_token is not one this service gave"))?
    };
    let size = match size as usize {
        0 => MAX_PAGE,
        n => n.min(MAX_PAGE),
    };
    Ok((offset, size))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pages_default_to_the_largest_and_refuse_foreign_tokens() {
        assert_eq!(page("", 0).unwrap(), (0, MAX_PAGE));
        assert_eq!(page("40", 20).unwrap(), (40, 20));
        assert_eq!(page("", 5000).unwrap(), (0, MAX_PAGE));
        let err = page("abc", 10).unwrap_err();
        assert_eq!(err.code(), tonic::Code::InvalidArgument);
    }
}
