//! URLs as they may be shown: a URL's password never reaches a message, a
//! log line or `--help` (a datastore's `postgres://user:PASS@…`, a client's
//! `--server http://user:PASS@…`).

/// `url` with its password replaced by `***`, and unchanged when it has
/// none. A bare `host:port` (what `--server` also takes) is read as
/// `http://host:port`; text that does not parse as a URL is shown as
/// `<unparsable URL>`, since it might be a password typed in the wrong
/// place.
pub fn redacted(url: &str) -> String {
    let parsed = if url.contains("://") {
        ::url::Url::parse(url)
    } else {
        ::url::Url::parse(&format!("http://{url}"))
    };
    match parsed {
        Ok(mut parsed) if parsed.password().is_some() => {
            // Only URLs that cannot have credentials refuse a password.
            let _ = parsed.set_password(Some("***"));
            parsed.to_string()
        }
        Ok(_) => url.to_owned(),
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

    #[test]
    fn server_addresses_keep_their_form_and_lose_their_password() {
        assert_eq!(redacted("http://127.0.0.1:50051"), "http://127.0.0.1:50051");
        assert_eq!(redacted("lab.example:50051"), "lab.example:50051");
        assert_eq!(
            redacted("https://ann:s3cret@lab.example:50051"),
            "https://ann:***@lab.example:50051/"
        );
        assert_eq!(
            redacted("ann:s3cret@lab.example:50051"),
            "http://ann:***@lab.example:50051/"
        );
    }
}
