//! The processes' own guards: secrets stay out of what they print (a
//! datastore URL's password is neither in `--help`, which would show an
//! environment variable's value, nor in the error of a datastore that
//! cannot be opened), a server without tokens, or the web UI, does not
//! start on an address other machines reach, and the web UI does not serve
//! logins there over plain HTTP.

use assert_cmd::Command;
use predicates::prelude::PredicateBooleanExt;
use predicates::str::contains;

const PASSWORD: &str = "s3cret-pw-9f2";

fn tandem() -> Command {
    Command::cargo_bin("tandem").unwrap()
}

#[test]
fn help_does_not_show_secrets_from_the_environment() {
    let url = format!("postgres://lab:{PASSWORD}@db.example/tandem");
    for (args, variable) in [
        (&["up", "--help"][..], "TANDEM_DATASTORE"),
        (&["orchestrator", "--help"][..], "TANDEM_DATASTORE"),
        (&["orchestrator", "--help"][..], "TANDEM_TOKEN"),
        (&["trial", "list", "--help"][..], "TANDEM_TOKEN"),
    ] {
        tandem()
            .args(args)
            .env("TANDEM_DATASTORE", &url)
            .env("TANDEM_TOKEN", PASSWORD)
            .assert()
            .success()
            .stdout(contains(variable).and(contains(PASSWORD).not()));
    }
}

/// `up` and `orchestrator` serving gRPC on `addr`, each up to its data or
/// cache directory argument.
fn servers(addr: &str) -> Vec<Vec<&str>> {
    vec![
        vec!["up", "--grpc", addr, "--http", "127.0.0.1:0", "--data"],
        vec!["orchestrator", "--listen", addr, "--cache"],
    ]
}

/// Runs `tandem ARGS… DIR EXTRA…`, which must fail (within a minute).
fn fails(args: &[&str], dir: &std::path::Path, extra: &[&str]) -> assert_cmd::assert::Assert {
    tandem()
        .args(args)
        .arg(dir)
        .args(extra)
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .failure()
}

#[test]
fn a_datastore_that_cannot_be_opened_is_named_without_its_password() {
    let url = format!("mysql://lab:{PASSWORD}@127.0.0.1:9/tandem");
    let dir = tempfile::tempdir().unwrap();
    for args in servers("127.0.0.1:0") {
        fails(&args, dir.path(), &["--datastore", &url])
            .stderr(contains("mysql://lab:***@127.0.0.1:9/tandem").and(contains(PASSWORD).not()));
    }
}

#[test]
fn an_open_server_off_loopback_refuses_to_start_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let mut commands = servers("0.0.0.0:0");
    commands.push(vec![
        "agent",
        "--listen",
        "0.0.0.0:0",
        "--registry",
        "127.0.0.1:9",
        "--cache",
    ]);
    for args in commands {
        fails(&args, dir.path(), &[]).stderr(contains("without tokens").and(contains("--tokens")));
    }
}

/// The web UI has no logins of its own: off loopback it does not start
/// unless told `--open-web`, tokens or not.
#[test]
fn a_web_ui_off_loopback_refuses_to_start_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let said = || contains("no logins").and(contains("--open-web"));
    fails(
        &[
            "up",
            "--grpc",
            "127.0.0.1:0",
            "--http",
            "0.0.0.0:0",
            "--data",
        ],
        dir.path(),
        &[],
    )
    .stderr(said());
    tandem()
        .args([
            "gateway",
            "--listen",
            "0.0.0.0:0",
            "--orchestrator",
            "http://127.0.0.1:9",
        ])
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .failure()
        .stderr(said());
}

#[test]
fn tokens_are_made_listed_and_removed_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("tokens.json");
    let file = file.to_str().unwrap();
    let made = tandem()
        .args(["token", "add", "ada", "--role", "operator", "--file", file])
        .assert()
        .success();
    let token = String::from_utf8(made.get_output().stdout.clone()).unwrap();
    let token = token.trim();
    assert!(token.starts_with("tdm_") && token.len() == 68, "{token}");
    let kept = std::fs::read_to_string(file).unwrap();
    assert!(!kept.contains(token), "the file keeps the token itself");
    tandem()
        .args(["token", "list", "--file", file])
        .assert()
        .success()
        .stdout("ada\toperator\n");
    tandem()
        .args(["token", "add", "ada", "--role", "admin", "--file", file])
        .assert()
        .failure()
        .stderr(contains("exists"));
    tandem()
        .args(["token", "add", "eve", "--role", "root", "--file", file])
        .assert()
        .failure()
        .stderr(contains("operator, researcher or admin"));
    tandem()
        .args(["token", "remove", "ada", "--file", file])
        .assert()
        .success();
    tandem()
        .args(["token", "remove", "ada", "--file", file])
        .assert()
        .failure()
        .stderr(contains("no token named"));
}

/// With logins, a web UI off loopback does not serve them over plain HTTP
/// (tokens and session cookies in clear text) unless told
/// `--insecure-http`: `up` and the gateway alone both refuse and say what
/// to give instead; with the flag the gateway starts.
#[test]
fn logins_off_loopback_are_not_served_over_plain_http() {
    let dir = tempfile::tempdir().unwrap();
    let tokens = dir.path().join("tokens.json");
    let tokens = tokens.to_str().unwrap();
    tandem()
        .args([
            "token", "add", "ada", "--role", "operator", "--file", tokens,
        ])
        .assert()
        .success();
    let said = || {
        contains("plain HTTP")
            .and(contains("--tls-cert"))
            .and(contains("--insecure-http"))
    };
    let up = [
        "up",
        "--grpc",
        "127.0.0.1:0",
        "--http",
        "0.0.0.0:0",
        "--tokens",
        tokens,
        "--data",
    ];
    fails(&up, dir.path(), &[]).stderr(said());
    let gateway = [
        "gateway",
        "--listen",
        "0.0.0.0:0",
        "--orchestrator",
        "http://127.0.0.1:9",
        "--tokens",
        tokens,
    ];
    tandem()
        .args(gateway)
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .failure()
        .stderr(said());

    // Told to, it serves (behind a proxy that terminates TLS, say).
    let mut served = std::process::Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(gateway)
        .arg("--insecure-http")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stdout = served.stdout.take().unwrap();
    let (line, first) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(stdout), &mut text);
        let _ = line.send(text);
    });
    // A guard against a hang, not the signal: the line comes at start.
    let first = first.recv_timeout(std::time::Duration::from_secs(60));
    served.kill().unwrap();
    served.wait().unwrap();
    let first = first.expect("the gateway prints where it serves");
    assert!(
        first.starts_with("tandem gateway: on http://0.0.0.0:"),
        "{first}"
    );
}
