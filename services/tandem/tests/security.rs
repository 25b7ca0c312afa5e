//! The processes' own guards: secrets stay out of what they print (a
//! datastore URL's password is neither in `--help`, which would show an
//! environment variable's value, nor in the error of a datastore that
//! cannot be opened), and a server without tokens does not start on an
//! address other machines reach.

use assert_cmd::Command;
use predicates::prelude::PredicateBooleanExt;
use predicates::str::contains;

const PASSWORD: &str = "s3cret-pw-9f2";

fn tandem() -> Command {
    Command::cargo_bin("tandem").unwrap()
}

#[test]
fn help_does_not_show_the_datastore_from_the_environment() {
    let url = format!("postgres://lab:{PASSWORD}@db.example/tandem");
    for command in ["up", "orchestrator"] {
        tandem()
            .args([command, "--help"])
            .env("TANDEM_DATASTORE", &url)
            .assert()
            .success()
            .stdout(contains("TANDEM_DATASTORE").and(contains(PASSWORD).not()));
    }
}

#[test]
fn a_datastore_that_cannot_be_opened_is_named_without_its_password() {
    let url = format!("mysql://lab:{PASSWORD}@127.0.0.1:9/tandem");
    let dir = tempfile::tempdir().unwrap();
    for args in [
        vec![
            "up",
            "--grpc",
            "127.0.0.1:0",
            "--http",
            "127.0.0.1:0",
            "--data",
        ],
        vec!["orchestrator", "--listen", "127.0.0.1:0", "--cache"],
    ] {
        tandem()
            .args(args)
            .arg(dir.path())
            .args(["--datastore", &url])
            .timeout(std::time::Duration::from_secs(60))
            .assert()
            .failure()
            .stderr(contains("mysql://lab:***@127.0.0.1:9/tandem").and(contains(PASSWORD).not()));
    }
}

#[test]
fn an_open_server_off_loopback_refuses_to_start_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        vec![
            "up",
            "--grpc",
            "0.0.0.0:0",
            "--http",
            "127.0.0.1:0",
            "--data",
        ],
        vec!["orchestrator", "--listen", "0.0.0.0:0", "--cache"],
        vec![
            "agent",
            "--listen",
            "0.0.0.0:0",
            "--registry",
            "127.0.0.1:9",
            "--cache",
        ],
    ] {
        tandem()
            .args(&args)
            .arg(dir.path())
            .timeout(std::time::Duration::from_secs(60))
            .assert()
            .failure()
            .stderr(contains("without tokens").and(contains("--tokens")));
    }
}
