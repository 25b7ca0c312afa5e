//! The config file against a small command tree of the same shape as the
//! binaries' (a global option, servers, a nested client command).

use std::ffi::OsString;
use std::io::Write;

use clap::{Args, Parser, Subcommand};

use super::{ConfigArg, mask, with_file};

#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
    #[command(flatten)]
    config: ConfigArg,
    /// A global option.
    #[arg(
        long,
        global = true,
        env = "TANDEM_CONFIG_TEST_TOKEN",
        hide_env_values = true
    )]
    token: Option<String>,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    Orchestrator(Serve),
    Trial {
        #[command(subcommand)]
        command: Trial,
        #[arg(long, default_value = "http://127.0.0.1:50051")]
        server: String,
    },
}

#[derive(Debug, Args)]
struct Serve {
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: String,
    #[arg(long, hide_env_values = true)]
    datastore: String,
    #[arg(long, default_value_t = 10.0)]
    lease_seconds: f64,
    #[arg(long)]
    open_web: bool,
    #[arg(long = "allowed-host", value_delimiter = ',')]
    allowed_hosts: Vec<String>,
}

#[derive(Debug, Subcommand)]
enum Trial {
    Start {
        #[arg(long, default_value = "expert")]
        human: String,
        /// A command's own `--config` (as `tandem job start --config JSON`).
        #[arg(long)]
        config: Option<String>,
    },
}

/// Parses `args` with the config `text`.
fn parse(text: &str, args: &[&str]) -> anyhow::Result<Cli> {
    let mut file = tempfile::NamedTempFile::new()?;
    file.write_all(text.as_bytes())?;
    let mut argv: Vec<OsString> = vec!["tandem".into(), "--config".into()];
    argv.push(file.path().into());
    argv.extend(args.iter().map(OsString::from));
    let argv = with_file(<Cli as clap::CommandFactory>::command(), argv)?;
    Ok(Cli::try_parse_from(argv)?)
}

fn serve(cli: Cli) -> Serve {
    match cli.command {
        Cmd::Orchestrator(s) => s,
        Cmd::Trial { .. } => panic!("not the orchestrator"),
    }
}

#[test]
fn the_file_gives_what_the_command_line_does_not() {
    let text = r#"
        token = "from-the-top"
        datastore = "sqlite://top.db"
        [orchestrator]
        listen = "0.0.0.0:1"
        lease_seconds = 2.5
        open-web = true
        allowed-host = ["a.example", "b.example"]
    "#;
    let cli = parse(text, &["orchestrator", "--listen", "127.0.0.1:9"]).unwrap();
    assert_eq!(cli.token.as_deref(), Some("from-the-top"));
    let s = serve(cli);
    assert_eq!(s.listen, "127.0.0.1:9", "the command line wins");
    assert_eq!(
        s.datastore, "sqlite://top.db",
        "a key at the top reaches a command"
    );
    assert!((s.lease_seconds - 2.5).abs() < 1e-12);
    assert!(s.open_web);
    assert_eq!(s.allowed_hosts, ["a.example", "b.example"]);
}

#[test]
fn a_commands_table_wins_over_the_top() {
    let text = r#"
        datastore = "sqlite://top.db"
        [orchestrator]
        datastore = "sqlite://own.db"
    "#;
    let s = serve(parse(text, &["orchestrator"]).unwrap());
    assert_eq!(s.datastore, "sqlite://own.db");
}

#[test]
fn options_of_an_outer_command_go_after_its_word() {
    let text = r#"
        [trial]
        server = "https://lab:50051"
        [trial.start]
        human = "random"
    "#;
    let cli = parse(text, &["trial", "start", "--config", "{\"epochs\": 2}"]).unwrap();
    let Cmd::Trial {
        command: Trial::Start { human, config },
        server,
    } = cli.command
    else {
        panic!("not trial start");
    };
    assert_eq!(server, "https://lab:50051");
    assert_eq!(human, "random");
    assert_eq!(
        config.as_deref(),
        Some("{\"epochs\": 2}"),
        "its own --config stays its own"
    );
}

#[test]
fn a_false_switch_and_an_unused_table_change_nothing() {
    let text = r#"
        [orchestrator]
        datastore = "sqlite://a.db"
        open_web = false
        [trial.start]
        human = "random"
    "#;
    let s = serve(parse(text, &["orchestrator"]).unwrap());
    assert!(!s.open_web);
    assert_eq!(s.listen, "127.0.0.1:50051", "the default stays");
}

#[test]
fn a_bad_key_fails_and_names_it() {
    let err = parse("[orchestrator]\nlisten_on = \"x\"\n", &["orchestrator"]).unwrap_err();
    let msg = format!("{err:#}");
    assert!(msg.contains("`orchestrator.listen_on`"), "{msg}");
    assert!(msg.contains("`listen`"), "says what it takes: {msg}");

    let err = parse("[orchestrater]\nlisten = \"x\"\n", &["trial", "start"]).unwrap_err();
    assert!(
        format!("{err:#}").contains("[orchestrater] names no command"),
        "{err:#}"
    );

    let err = parse("colour = 1\n", &["orchestrator"]).unwrap_err();
    assert!(format!("{err:#}").contains("`colour`"), "{err:#}");

    let err = parse("[orchestrator]\nopen-web = \"yes\"\n", &["orchestrator"]).unwrap_err();
    assert!(
        format!("{err:#}").contains("`orchestrator.open-web` is a switch"),
        "{err:#}"
    );

    let err = parse("[orchestrator\n", &["orchestrator"]).unwrap_err();
    assert!(format!("{err:#}").contains("config file"), "{err:#}");
}

#[test]
fn a_bad_value_is_refused_as_on_the_command_line() {
    let err = parse(
        "[orchestrator]\ndatastore = \"x\"\nlease-seconds = \"soon\"\n",
        &["orchestrator"],
    )
    .unwrap_err();
    assert!(format!("{err}").contains("--lease-seconds"), "{err}");
}

#[test]
fn secrets_are_masked_but_not_what_locates_them() {
    assert_eq!(
        mask("postgres://tandem:hunter2@db:5432/tandem?sslmode=verify-full"),
        "postgres://tandem:****@db:5432/tandem?sslmode=verify-full"
    );
    assert_eq!(
        mask("postgres://db/tandem?user=t&password=hunter2"),
        "postgres://db/tandem?user=t&password=****"
    );
    assert_eq!(mask("sqlite://tandem.db"), "sqlite://tandem.db");
    assert_eq!(mask("abc:hunter2"), "****", "a token is hidden whole");
}
