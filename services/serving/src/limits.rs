//! The sizes every service bounds alike: a name a client sends (a trial id,
//! a model version, an operator name), a list of trial ids, a page of a
//! `List…` call. Each is refused with a [`LimitError`] (INVALID_ARGUMENT on
//! the wire, `crate::status`) that says its length, never its text. The
//! orchestrator's other limits are its own (`tandem_orchestrator::limits`);
//! the trainer bounds a job's names with these.

/// A request past one of the limits; the message says the limit and the
/// size, never the value.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LimitError {
    /// A name or text longer than its limit.
    #[error("{what} is {len} bytes, more than the {max} allowed")]
    TooLong {
        /// What it is (`a trial id`, `label "k"`).
        what: String,
        /// Its length in bytes.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// More trial ids than one request may list.
    #[error("{what} lists {count} trials, more than the {max} one request may")]
    TooManyIds {
        /// What lists them.
        what: String,
        /// How many it lists.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A page token this service did not give.
    #[error("page_token is not one this service gave")]
    PageToken,
}

/// Longest trial id, model version or operator name, in bytes (trial ids are
/// 36-character UUIDs).
pub const MAX_NAME_BYTES: usize = 128;

/// `value` as a name of `what`: at most [`MAX_NAME_BYTES`].
///
/// # Errors
/// [`LimitError::TooLong`] with its length, not its text.
pub fn name<'a>(what: &str, value: &'a str) -> Result<&'a str, LimitError> {
    if value.len() > MAX_NAME_BYTES {
        return Err(LimitError::TooLong {
            what: what.to_owned(),
            len: value.len(),
            max: MAX_NAME_BYTES,
        });
    }
    Ok(value)
}
/// Most trial ids in one request (a replay table, samples, a deletion).
pub const MAX_IDS: usize = 1000;

/// A list of trial ids: at most [`MAX_IDS`], each a valid name.
///
/// # Errors
/// [`LimitError::TooManyIds`], or [`LimitError::TooLong`] for an id.
pub fn ids(what: &str, ids: &[String]) -> Result<(), LimitError> {
    if ids.len() > MAX_IDS {
        return Err(LimitError::TooManyIds {
            what: what.to_owned(),
            count: ids.len(),
            max: MAX_IDS,
        });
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
/// [`LimitError::PageToken`] for a token this service did not give.
pub fn page(token: &str, size: u32) -> Result<(usize, usize), LimitError> {
    let offset = if token.is_empty() {
        0
    } else {
        token.parse().map_err(|_| LimitError::PageToken)?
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
        assert_eq!(page("abc", 10), Err(LimitError::PageToken));
        assert_eq!(page("-1", 10), Err(LimitError::PageToken));
    }

    #[test]
    fn names_and_id_lists_are_bounded_and_refusals_do_not_echo_the_value() {
        let at = "x".repeat(MAX_NAME_BYTES);
        assert_eq!(name("a trial id", &at), Ok(at.as_str()));
        let over = "y".repeat(MAX_NAME_BYTES + 1);
        let e = name("a trial id", &over).unwrap_err();
        assert!(!e.to_string().contains("yy"), "{e}");
        assert_eq!(
            e.to_string(),
            format!(
                "a trial id is {} bytes, more than the {MAX_NAME_BYTES} allowed",
                MAX_NAME_BYTES + 1
            )
        );
        let many = vec!["t".to_owned(); MAX_IDS + 1];
        assert!(
            matches!(ids("samples", &many), Err(LimitError::TooManyIds { count, .. }) if count == MAX_IDS + 1)
        );
        assert!(matches!(
            ids("samples", &[over]),
            Err(LimitError::TooLong { .. })
        ));
        assert_eq!(ids("samples", &many[..MAX_IDS]), Ok(()));
    }
}
