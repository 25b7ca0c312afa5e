//! Datastore URLs as they may be shown: a URL's password never reaches a
//! message, a log line or `--help`.

/// `url` with its password replaced by `***` (and unchanged when it has
/// none); text that does not parse as a URL is shown as `<unparsable URL>`,
/// since it might be a password typed in the wrong place.
pub fn redacted(url: &str) -> String {
    match ::url::Url::parse(url) {
        Ok(mut parsed) => {
            if parsed.password().is_some() {
                // Only URLs that cannot have credentials refuse a password.
                let _ = parsed.set_password(Some("***"));
            }
            parsed.to_string()
        }
        Err(_) => "<unparsable URL>".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::redacted;

    #[test]
    fn passwords_are_replaced_and_the_rest_kept() {
        assert_eq!(
            redacted("postgres://lab:s3cret@db.example:5432/tandem?sslmode=require"),
            "postgres://lab:***@db.example:5432/tandem?sslmode=require"
        );
        assert_eq!(
            redacted("postgres://lab@db.example/tandem"),
            "postgres://lab@db.example/tandem"
        );
        assert_eq!(redacted("sqlite://tandem.db"), "sqlite://tandem.db");
        assert_eq!(redacted("not a url s3cret"), "<unparsable URL>");
    }
}
