//! The sizes a client controls, bounded: what one request may ask of the
//! orchestrator (names, lists of ids and pages are every service's, in
//! `tandem_serving::limits`). Each limit is refused with
//! INVALID_ARGUMENT and a message that says the limit, and never echoes the
//! oversized value back.

use std::collections::HashMap;

pub use tandem_serving::limits::{LimitError, MAX_IDS, MAX_NAME_BYTES, ids, name};

use crate::config::SpecError;

/// Most labels on one trial.
pub const MAX_LABELS: usize = 32;

/// Longest label key, in bytes.
pub const MAX_LABEL_KEY_BYTES: usize = 64;

/// Longest label value, in bytes.
pub const MAX_LABEL_VALUE_BYTES: usize = 1024;

/// A trial's labels within their limits.
///
/// # Errors
/// [`SpecError::Labels`], or a [`LimitError::TooLong`] key or value.
pub fn labels(labels: &HashMap<String, String>) -> Result<(), SpecError> {
    if labels.len() > MAX_LABELS {
        return Err(SpecError::Labels {
            count: labels.len(),
            max: MAX_LABELS,
        });
    }
    for (key, value) in labels {
        if key.len() > MAX_LABEL_KEY_BYTES {
            return Err(LimitError::TooLong {
                what: "a label key".to_owned(),
                len: key.len(),
                max: MAX_LABEL_KEY_BYTES,
            }
            .into());
        }
        if value.len() > MAX_LABEL_VALUE_BYTES {
            return Err(LimitError::TooLong {
                what: format!("label {key:?}"),
                len: value.len(),
                max: MAX_LABEL_VALUE_BYTES,
            }
            .into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_limit_is_inclusive_and_refusals_do_not_echo_the_value() {
        let at = "x".repeat(MAX_NAME_BYTES);
        assert!(name("a trial id", &at).is_ok());
        let over = "y".repeat(MAX_NAME_BYTES + 1);
        // Refused as INVALID_ARGUMENT (serving's status.rs), without the value.
        let e = name("a trial id", &over).unwrap_err().to_string();
        assert!(!e.contains("yy"), "{e}");

        let mut list: Vec<String> = (0..MAX_IDS).map(|i| i.to_string()).collect();
        assert!(ids("samples", &list).is_ok());
        list.push("one more".into());
        assert!(ids("samples", &list).is_err());
        assert!(ids("samples", &[over]).is_err());

        let full: HashMap<_, _> = (0..MAX_LABELS)
            .map(|i| (i.to_string(), String::new()))
            .collect();
        assert!(labels(&full).is_ok());
        let mut many = full;
        many.insert("one more".into(), String::new());
        assert!(labels(&many).is_err());
        let long_value = HashMap::from([("k".to_owned(), "v".repeat(MAX_LABEL_VALUE_BYTES + 1))]);
        let e = labels(&long_value).unwrap_err().to_string();
        assert!(!e.contains("vv"), "{e}");
        let long_key = HashMap::from([("k".repeat(MAX_LABEL_KEY_BYTES + 1), String::new())]);
        assert!(labels(&long_key).is_err());
    }
}
