//! One config file for every command: a service takes its options from it,
//! a `TANDEM_…` variable wins over it, `tandem config print` shows the
//! effective options with secrets masked, and a bad key stops the service
//! at start, naming the key.

use std::process::Command;

use tandem_proto::v1;
use tandem_proto::v1::orchestrator_client::OrchestratorClient;
use tempfile::TempDir;

use crate::support::{Process, e2e};

/// A config file in `dir` with an `[orchestrator]` table and a top key.
fn write_config(dir: &TempDir, db: &str) -> String {
    let path = dir.path().join("tandem.toml");
    let text = format!(
        "token = \"s3cret-token\"\n\n\
         [orchestrator]\n\
         listen = \"127.0.0.1:0\"\n\
         datastore = \"sqlite://{db}\"\n\
         cache = \"{cache}\"\n\n\
         [gateway]\n\
         orchestrator = \"http://127.0.0.1:50051\"\n\
         allowed-host = [\"ui.lab.example\"]\n",
        cache = dir.path().join("cache").display(),
    );
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

/// `tandem ARGS…` to its end, with `env` set.
fn tandem(args: &[&str], env: &[(&str, &str)]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tandem"))
        .args(args)
        .env_remove("TANDEM_DATASTORE")
        .env_remove("TANDEM_TOKEN")
        .envs(env.iter().copied())
        .output()
        .expect("tandem runs")
}

#[test]
fn an_orchestrator_runs_on_the_file_and_the_environment_wins_over_it() {
    e2e(async {
        let dir = TempDir::new().unwrap();
        let from_file = dir.path().join("file.db");
        let config = write_config(&dir, from_file.to_str().unwrap());

        // From the file alone: its listen address (port 0) and datastore.
        let orchestrator = Process::start(&["--config", &config, "orchestrator"]);
        let mut client = OrchestratorClient::new(orchestrator.channel().await)
            .max_decoding_message_size(1 << 24);
        let trials = client
            .list_trials(v1::ListTrialsRequest::default())
            .await
            .expect("the orchestrator of the file answers")
            .into_inner();
        assert!(trials.trials.is_empty());
        assert!(from_file.exists(), "the file's datastore is the one opened");
        assert!(orchestrator.stop().success());

        // TANDEM_DATASTORE and TANDEM_CONFIG: the variable wins over the file.
        let from_env = dir.path().join("env.db");
        let url = format!("sqlite://{}", from_env.display());
        std::fs::remove_file(&from_file).unwrap();
        let orchestrator = Process::start_with(
            &["orchestrator"],
            &[("TANDEM_CONFIG", &config), ("TANDEM_DATASTORE", &url)],
        );
        orchestrator.channel().await;
        assert!(from_env.exists(), "TANDEM_DATASTORE's datastore is opened");
        assert!(!from_file.exists(), "the file's datastore is not");
        assert!(orchestrator.stop().success());
    });
}

#[test]
fn config_print_shows_each_value_and_its_source_with_secrets_masked() {
    e2e(async { print_shows_sources() });
}

fn print_shows_sources() {
    let dir = TempDir::new().unwrap();
    let config = write_config(&dir, "/tmp/unused.db");
    let out = tandem(
        &[
            "--config",
            &config,
            "config",
            "print",
            "orchestrator",
            "gateway",
        ],
        &[(
            "TANDEM_DATASTORE",
            "postgres://tandem:hunter2@db:5432/tandem",
        )],
    );
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(!text.contains("hunter2"), "the password shows:\n{text}");
    assert!(!text.contains("s3cret-token"), "the token shows:\n{text}");
    for line in [
        "token = \"****\"  # file: token",
        "[orchestrator]",
        "listen = \"127.0.0.1:0\"  # file: orchestrator.listen",
        "datastore = \"postgres://tandem:****@db:5432/tandem\"  # env TANDEM_DATASTORE",
        "lease-seconds = 10  # default",
        "# agent = (unset)",
        "[gateway]",
        "allowed-host = [\"ui.lab.example\"]  # file: gateway.allowed-host",
        "open-web = false  # default",
    ] {
        assert!(
            text.lines().any(|l| l == line),
            "no line {line:?} in:\n{text}"
        );
    }
    // What it prints is a config file itself: TOML.
    let parsed: toml::Table = text.parse().expect("config print writes TOML");
    assert!(parsed["orchestrator"]["listen"].is_str());

    // A command's own `--config` (a grid's JSON here) is still its own,
    // with a Tandem config file given too.
    let grid = dir.path().join("grid.json");
    std::fs::write(&grid, "{\"n_c\": 4}").unwrap();
    let grid = grid.to_str().unwrap();
    let out = tandem(
        &["env", "sample", "--count", "1", "--config", grid],
        &[("TANDEM_CONFIG", &config)],
    );
    assert!(out.status.success(), "{out:?}");
    let layout: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(layout.is_object(), "{layout}");

    // By default: every server.
    let out = tandem(&["config", "print"], &[]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8(out.stdout).unwrap();
    for table in [
        "[up]",
        "[orchestrator]",
        "[agent]",
        "[encoder]",
        "[gateway]",
        "[trainer]",
    ] {
        assert!(text.lines().any(|l| l == table), "no {table} in:\n{text}");
    }
}

#[test]
fn a_bad_key_stops_a_service_at_start_and_names_the_key() {
    // A key that went unnoticed would leave the orchestrator running:
    // e2e's limit fails that.
    e2e(async { bad_keys_stop() });
}

fn bad_keys_stop() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("bad.toml");
    std::fs::write(
        &path,
        "[orchestrator]\nlisten = \"127.0.0.1:0\"\ndatstore = \"sqlite://x.db\"\n",
    )
    .unwrap();
    let path = path.to_str().unwrap();
    for (args, env) in [
        (vec!["--config", path, "orchestrator"], vec![]),
        (vec!["orchestrator"], vec![("TANDEM_CONFIG", path)]),
        (vec!["--config", path, "trial", "list"], vec![]),
    ] {
        let out = tandem(&args, &env);
        assert!(!out.status.success(), "{args:?} ran with a bad key");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("`orchestrator.datstore`"), "{err}");
        assert!(
            err.contains("`datastore`"),
            "it says what the orchestrator takes: {err}"
        );
    }
    let out = tandem(
        &["--config", "/nonexistent/tandem.toml", "orchestrator"],
        &[],
    );
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("/nonexistent/tandem.toml"),
        "{out:?}"
    );
}
